//! `source = "aravis"`: a GigE Vision or USB3 Vision camera through Aravis, opened by its
//! address or id (never discovered: discovery broadcasts on every interface), free-running or
//! triggered by software on the run clock's grid. Each frame's exposure is the camera's own
//! timestamp mapped onto the run clock; the stream's statistics are logged; a camera that stops
//! answering is reopened, and the frame slots without frames are sent flagged.

use anyhow::{anyhow, bail, Context, Result};
use aravis::glib::prelude::Cast;
use aravis::prelude::*;
use aravis::{BufferStatus, PixelFormat};
use plumb_shm_types::pixel_format;
use std::collections::VecDeque;

/// How a camera is opened and set up (the camera node's table).
#[derive(Debug, Clone)]
pub struct Settings {
    /// An Aravis device id: an IP address, or vendor-model-serial.
    pub device: String,
    /// A GenICam pixel format name (`Mono8`, `BayerRG8`, …); the camera's own when `None`.
    pub pixel_format: Option<String>,
    pub exposure_us: Option<f64>,
    pub gain_db: Option<f64>,
    /// `[x, y, width, height]` on the sensor; the whole sensor when `None`.
    pub roi: Option<[u32; 4]>,
    /// GigE Vision packet size, bytes; negotiated with the camera when `None`.
    pub packet_size: Option<u32>,
    pub trigger: Trigger,
    /// Enable the camera's PTP (IEEE 1588) clock, so its timestamps are the network's time
    /// (`PtpEnable`, or GigE Vision's `GevIEEE1588`); opening fails when it has neither.
    pub ptp: bool,
}

/// When the camera exposes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Trigger {
    /// At its own rate.
    Free,
    /// When the node fires it, on the run clock's frame grid (cameras of a rig expose together).
    Software,
    /// On an edge at the camera's input line N (GenICam `LineN`): a trigger box wired to every
    /// camera of the rig.
    Line(u8),
}

impl Trigger {
    /// `free`, `software`, or `line0` … `line15`.
    pub fn parse(s: &str) -> Result<Self, String> {
        match s {
            "free" => Ok(Self::Free),
            "software" => Ok(Self::Software),
            _ => match s.strip_prefix("line").map(str::parse::<u8>) {
                Some(Ok(n)) if n < 16 => Ok(Self::Line(n)),
                _ => Err(format!("trigger {s:?} is not one of \"free\", \"software\", \"line0\" … \"line15\"")),
            },
        }
    }
}

/// How a camera's pixels become the 8-bit frame plumb sends.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Unpack {
    /// 8 bits a pixel, as they come.
    Bytes,
    /// 16 bits a pixel (little-endian) holding this many: the top 8 are kept.
    Wide(u32),
    /// GigE Vision's packed 10- or 12-bit mono: two pixels in three bytes, the first and third
    /// byte each a pixel's top 8 bits.
    Packed,
}

impl Unpack {
    /// `raw` (one frame of the camera's bytes) as 8-bit pixels into `out`: whether they filled
    /// it exactly.
    pub fn apply(self, raw: &[u8], out: &mut [u8]) -> bool {
        let pixels = match self {
            Self::Bytes => raw.len(),
            Self::Wide(_) => raw.len() / 2,
            Self::Packed => raw.len() / 3 * 2,
        };
        if pixels != out.len() {
            return false;
        }
        match self {
            Self::Bytes => out.copy_from_slice(raw),
            Self::Wide(bits) => {
                let shift = bits.saturating_sub(8).min(8);
                for (o, p) in out.iter_mut().zip(raw.chunks_exact(2)) {
                    *o = (u16::from_le_bytes([p[0], p[1]]) >> shift).min(255) as u8;
                }
            }
            Self::Packed => {
                for (o, p) in out.chunks_exact_mut(2).zip(raw.chunks_exact(3)) {
                    (o[0], o[1]) = (p[0], p[2]);
                }
            }
        }
        true
    }
}

/// plumb's pixel format of a camera's, and how its pixels are unpacked to 8 bits.
fn plumb_format(f: PixelFormat) -> Option<(u32, Unpack)> {
    Some(match f {
        PixelFormat::MONO_8 => (pixel_format::GRAY8, Unpack::Bytes),
        PixelFormat::MONO_10 => (pixel_format::GRAY8, Unpack::Wide(10)),
        PixelFormat::MONO_12 => (pixel_format::GRAY8, Unpack::Wide(12)),
        PixelFormat::MONO_16 => (pixel_format::GRAY8, Unpack::Wide(16)),
        PixelFormat::MONO_10_PACKED | PixelFormat::MONO_12_PACKED => (pixel_format::GRAY8, Unpack::Packed),
        PixelFormat::BAYER_RG_8 => (pixel_format::BAYER_RG8, Unpack::Bytes),
        PixelFormat::BAYER_BG_8 => (pixel_format::BAYER_BG8, Unpack::Bytes),
        PixelFormat::BAYER_GR_8 => (pixel_format::BAYER_GR8, Unpack::Bytes),
        PixelFormat::BAYER_GB_8 => (pixel_format::BAYER_GB8, Unpack::Bytes),
        _ => return None,
    })
}

/// The run clock from a camera's clock: the offset is the smallest `arrival − camera stamp` of
/// the last frames, so the quickest delivery counts as no delay (a frame's exposure is never
/// put after its arrival), and a drift between the clocks is followed.
#[derive(Debug, Default)]
pub struct ClockOffset {
    recent: VecDeque<i64>,
}

/// Frames whose delivery the offset is the least of.
const OFFSET_WINDOW: usize = 64;

impl ClockOffset {
    /// The exposure on the run clock of a frame stamped `camera_ns` that arrived at `arrival_ns`.
    pub fn exposure_ns(&mut self, camera_ns: u64, arrival_ns: i64) -> i64 {
        let camera_ns = i64::try_from(camera_ns).unwrap_or(i64::MAX);
        self.recent.push_back(arrival_ns.saturating_sub(camera_ns));
        if self.recent.len() > OFFSET_WINDOW {
            self.recent.pop_front();
        }
        camera_ns.saturating_add(self.offset_ns().unwrap_or(0))
    }

    pub fn offset_ns(&self) -> Option<i64> {
        self.recent.iter().copied().min()
    }
}

/// How the error of a camera that does not answer at all begins.
pub const NOT_THERE: &str = "no GigE Vision camera answers";

/// GigE Vision's control port.
const GVCP_PORT: u16 = 3956;

/// Whether a GigE Vision camera answers at `ip`: a discovery command sent to that address
/// alone (unicast), its acknowledgement awaited for `timeout`.
///
/// Why: when the camera at an address does not answer, Aravis falls back to discovering devices
/// by broadcast on every interface. plumb asks first, and opens only a camera that answered.
pub fn answers(ip: std::net::Ipv4Addr, timeout: std::time::Duration) -> std::io::Result<bool> {
    let socket = std::net::UdpSocket::bind((std::net::Ipv4Addr::UNSPECIFIED, 0))?;
    socket.set_read_timeout(Some(timeout))?;
    // GVCP header: key 0x42, flags (acknowledge), DISCOVERY_CMD 0x0002, no payload, request 1.
    let cmd = [0x42u8, 0x01, 0x00, 0x02, 0x00, 0x00, 0x00, 0x01];
    socket.send_to(&cmd, (ip, GVCP_PORT))?;
    let mut ack = [0u8; 512];
    let deadline = std::time::Instant::now() + timeout;
    while std::time::Instant::now() < deadline {
        match socket.recv_from(&mut ack) {
            // DISCOVERY_ACK 0x0003, status 0, for request 1, from the address asked.
            Ok((n, from)) if n >= 8 && from.ip() == ip && ack[2..4] == [0x00, 0x03] && ack[6..8] == [0x00, 0x01] => {
                return Ok(true)
            }
            Ok(_) => {}
            Err(e) if matches!(e.kind(), std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut) => {
                return Ok(false)
            }
            Err(e) if e.kind() == std::io::ErrorKind::ConnectionRefused => return Ok(false),
            Err(e) => return Err(e),
        }
    }
    Ok(false)
}

/// An open camera, acquiring.
pub struct Source {
    camera: aravis::Camera,
    stream: aravis::Stream,
    pub format: u32,
    unpack: Unpack,
    trigger: Trigger,
}

/// Buffers queued on the stream.
const BUFFERS: usize = 4;

impl Source {
    /// Opens the camera at `s.device`, sets it up, checks it gives `(width, height)` frames, and
    /// starts acquiring. Errors name the device and what it refused.
    pub fn open(s: &Settings, (width, height): (u32, u32)) -> Result<Self> {
        let dev = &s.device;
        if let Ok(ip) = dev.parse::<std::net::Ipv4Addr>() {
            let there = answers(ip, std::time::Duration::from_millis(500))
                .map_err(|e| anyhow!("asking for a GigE Vision camera at {ip}: {e}"))?;
            if !there {
                bail!("{NOT_THERE} at {ip} (GVCP, UDP port {GVCP_PORT})");
            }
        }
        let camera = aravis::Camera::new(Some(dev)).map_err(|e| anyhow!("no camera answers at {dev:?}: {e}"))?;
        if let Some(f) = &s.pixel_format {
            camera.set_pixel_format_from_string(f).map_err(|e| anyhow!("camera {dev}: pixel format {f:?}: {e}"))?;
        }
        if let Some([x, y, w, h]) = s.roi {
            let as_i32 = |v: u32| i32::try_from(v).unwrap_or(i32::MAX);
            camera
                .set_region(as_i32(x), as_i32(y), as_i32(w), as_i32(h))
                .map_err(|e| anyhow!("camera {dev}: roi {:?}: {e}", s.roi))?;
        }
        if let Some(us) = s.exposure_us {
            camera.set_exposure_time(us).map_err(|e| anyhow!("camera {dev}: exposure {us} µs: {e}"))?;
        }
        if let Some(db) = s.gain_db {
            camera.set_gain(db).map_err(|e| anyhow!("camera {dev}: gain {db} dB: {e}"))?;
        }
        if camera.is_gv_device() {
            match s.packet_size {
                Some(p) => camera
                    .gv_set_packet_size(i32::try_from(p).unwrap_or(i32::MAX))
                    .map_err(|e| anyhow!("camera {dev}: packet size {p}: {e}"))?,
                None => camera.gv_auto_packet_size().map_err(|e| anyhow!("camera {dev}: packet size: {e}"))?,
            }
        }
        let (_, _, w, h) = camera.region().map_err(|e| anyhow!("camera {dev}: region: {e}"))?;
        let (w, h) = (u32::try_from(w).unwrap_or(0), u32::try_from(h).unwrap_or(0));
        if (w, h) != (width, height) {
            bail!("camera {dev} gives {w}×{h} frames, the rig says {width}×{height}");
        }
        let raw = camera.pixel_format().map_err(|e| anyhow!("camera {dev}: pixel format: {e}"))?;
        let (format, unpack) = plumb_format(raw).with_context(|| {
            format!(
                "camera {dev}: pixel format 0x{:08x} is not one plumb reads (Mono8/10/12/16, Mono10/12 packed, Bayer 8-bit)",
                raw.raw()
            )
        })?;
        camera.set_acquisition_mode(aravis::AcquisitionMode::Continuous).map_err(|e| anyhow!("camera {dev}: {e}"))?;
        match s.trigger {
            Trigger::Free => camera.clear_triggers().map_err(|e| anyhow!("camera {dev}: free run: {e}"))?,
            Trigger::Software => {
                camera.set_trigger("Software").map_err(|e| anyhow!("camera {dev}: software trigger: {e}"))?
            }
            Trigger::Line(n) => {
                camera.set_trigger(&format!("Line{n}")).map_err(|e| anyhow!("camera {dev}: trigger on Line{n}: {e}"))?
            }
        }
        if s.ptp {
            // The SFNC name, then GigE Vision's older one.
            let feature = ["PtpEnable", "GevIEEE1588"]
                .into_iter()
                .find(|f| camera.is_feature_available(f).unwrap_or(false))
                .with_context(|| format!("camera {dev}: ptp = true, but it has no PtpEnable or GevIEEE1588"))?;
            camera.set_boolean(feature, true).map_err(|e| anyhow!("camera {dev}: {feature}: {e}"))?;
        }
        let payload = camera.payload().map_err(|e| anyhow!("camera {dev}: payload: {e}"))? as usize;
        let stream = camera.create_stream().map_err(|e| anyhow!("camera {dev}: stream: {e}"))?;
        if let Some(gv) = stream.downcast_ref::<aravis::GvStream>() {
            // A socket buffer of a whole frame (the system's default, 208 KiB on Debian, holds a
            // few hundred packets): a receive thread held up for a few ms on a busy host then
            // loses no packets, and a camera that cannot resend them loses no frame. The kernel
            // caps it at net.core.rmem_max (README, "GigE Vision cameras").
            gv.set_socket_buffer(aravis::GvStreamSocketBuffer::Auto);
        }
        for _ in 0..BUFFERS {
            stream.push_buffer(aravis::Buffer::new_allocate(payload));
        }
        camera.start_acquisition().map_err(|e| anyhow!("camera {dev}: start: {e}"))?;
        Ok(Self { camera, stream, format, unpack, trigger: s.trigger })
    }

    /// Fires a software trigger (a free-running camera needs none).
    pub fn trigger(&self) -> Result<()> {
        if self.trigger == Trigger::Software {
            self.camera.software_trigger().map_err(|e| anyhow!("software trigger: {e}"))?;
        }
        Ok(())
    }

    /// The next frame within `timeout_us`: `Some(Ok(frame))`, or `Some(Err(status))` for a
    /// frame that came incomplete; `None` when none came. The buffer goes back to the stream.
    pub fn next(&self, timeout_us: u64) -> Option<Result<Frame, BufferStatus>> {
        let buffer = self.stream.timeout_pop_buffer(timeout_us)?;
        let status = buffer.status();
        let result = match status {
            BufferStatus::Success => {
                Some(Ok(Frame { camera_ns: buffer.timestamp(), raw: buffer.image_data(), unpack: self.unpack }))
            }
            // Handed back unfilled (Aravis does so with the buffers queued when a stream starts,
            // now and then): no frame was in it, so none is lost.
            BufferStatus::Cleared => None,
            other => Some(Err(other)),
        };
        self.stream.push_buffer(buffer);
        result
    }

    /// The stream's counts: frames completed, failed, underruns (no buffer free), and for
    /// GigE Vision, packets resent and missing.
    pub fn statistics(&self) -> StreamStats {
        let (completed, failures, underruns) = self.stream.statistics();
        let (resent, missing) = self.stream.downcast_ref::<aravis::GvStream>().map_or((0, 0), |gv| gv.statistics());
        StreamStats { completed, failures, underruns, resent_packets: resent, missing_packets: missing }
    }
}

impl Drop for Source {
    fn drop(&mut self) {
        // A camera that went away cannot be stopped; it is closed all the same.
        let _ = self.camera.stop_acquisition();
    }
}

/// A frame as the camera sent it: its stamp on the camera's clock, and its bytes, unpacked to
/// 8-bit pixels where they go ([`Frame::unpack_into`]: straight into the loaned sample).
pub struct Frame {
    pub camera_ns: u64,
    raw: Vec<u8>,
    unpack: Unpack,
}

impl Frame {
    /// The frame's 8-bit pixels into `out`: whether they filled it exactly.
    pub fn unpack_into(&self, out: &mut [u8]) -> bool {
        self.unpack.apply(&self.raw, out)
    }
}

/// A stream's counts since it was opened.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct StreamStats {
    pub completed: u64,
    pub failures: u64,
    pub underruns: u64,
    pub resent_packets: u64,
    pub missing_packets: u64,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_offset_is_the_quickest_delivery_of_the_last_frames() {
        let mut c = ClockOffset::default();
        // Camera stamps 40 ms apart, delivered 5, 3 and 9 ms after them, 1000 s on.
        let base = 1_000_000_000_000i64;
        assert_eq!(c.exposure_ns(0, base + 5_000_000), base + 5_000_000);
        assert_eq!(c.exposure_ns(40_000_000, base + 43_000_000), base + 43_000_000);
        // The 3 ms delivery is the quickest so far: later stamps map by it, never after arrival.
        assert_eq!(c.exposure_ns(80_000_000, base + 89_000_000), base + 83_000_000);
        assert_eq!(c.offset_ns(), Some(base + 3_000_000));
    }

    #[test]
    fn wide_and_packed_pixels_keep_their_top_8_bits() {
        let mut out = [0u8; 2];
        // Mono12 little-endian: 0xABC → 0xAB; Mono10: 0x3FF → 0xFF.
        assert!(Unpack::Wide(12).apply(&[0xBC, 0x0A, 0x00, 0x00], &mut out));
        assert_eq!(out, [0xAB, 0x00]);
        assert!(Unpack::Wide(10).apply(&[0xFF, 0x03, 0xFF, 0x03], &mut out));
        assert_eq!(out, [0xFF, 0xFF]);
        // Mono12Packed: pixels 0xABC and 0x123 as [0xAB, 0x3C, 0x12].
        assert!(Unpack::Packed.apply(&[0xAB, 0x3C, 0x12], &mut out));
        assert_eq!(out, [0xAB, 0x12]);
        assert!(Unpack::Bytes.apply(&[7, 8], &mut out));
        assert_eq!(out, [7, 8]);
        // A frame of the wrong size fills nothing.
        assert!(!Unpack::Bytes.apply(&[7, 8, 9], &mut out));
    }

    #[test]
    fn triggers_are_named() {
        assert_eq!(Trigger::parse("software"), Ok(Trigger::Software));
        assert_eq!(Trigger::parse("line1"), Ok(Trigger::Line(1)));
        for bad in ["line16", "line", "hardware", "Line1"] {
            assert!(Trigger::parse(bad).unwrap_err().contains("not one of"), "{bad}");
        }
    }
}
