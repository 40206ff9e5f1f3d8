//! Camera capture node: produces one camera's frames on `plumb/<camera>/frames`, written in
//! place into loaned shared memory (no copy on the way to the extractor).
//!
//! Sources:
//! - `sim`: the built-in simulator renders the scene. Frames are triggered on the run clock's
//!   grid `k · period`, so the two cameras' exposures coincide.
//! - `dataset`: the frames of a dataset folder (INTERFACES.md §3), PNG (or JPEG) decoded
//!   straight into the loaned sample, paced at `speed` × real time (0 = as fast as the graph
//!   takes them; with `[services] lossless` the graph applies backpressure and no frame is
//!   dropped). Grey files give Mono8 frames, colour files RGB8 (colour is kept: the extractor
//!   uses it), and a rig's `pixel_format = "BayerRG8"` marks grey files as raw mosaics. After
//!   the last frame an end-of-stream frame follows, and the node idles until it is stopped, so
//!   frames still queued stay valid.
//! - `aravis`: a GigE Vision or USB3 Vision camera, opened by address ([`gige`]).
//! - `video`: a video file (any format FFmpeg reads), its frames exposed at `start_ns` plus their
//!   presentation times, paced like a dataset; `rtsp`: an RTSP stream, its presentation times
//!   mapped onto the run clock, reopened when it goes away (`plumb_vision::video`).

use anyhow::{anyhow, bail, Context, Result};
use iceoryx2::prelude::*;
use plumb_runtime::clock::{mono_ns, run_clock_ns};
use plumb_runtime::contract::{rig_camera, NodeContext, NodeContract, Port, Ports};
use plumb_runtime::dataset::{read_frames, FrameRow};
use plumb_runtime::viz::{decimate_frame, log_image, rerun, Viz};
use plumb_runtime::{ports, NodeSpec, PipelineConfig};
use plumb_shm_types::{frame_flags, names, pixel_format, FrameHeader, Stage, Trace};
use serde::Deserialize;
use std::path::{Path, PathBuf};
use std::sync::atomic::Ordering;
use std::time::Duration;

pub mod fake_gige;
mod gige;

use plumb_vision::video;

const SOURCES: &str = "\"sim\", \"dataset\", \"aravis\", \"video\", \"rtsp\"";

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Params {
    /// Where frames come from: "sim", "dataset", "aravis", "video" or "rtsp".
    source: String,
    /// For `dataset`: the folder.
    #[serde(default)]
    dataset: Option<PathBuf>,
    /// For `video`: the file.
    #[serde(default)]
    file: Option<PathBuf>,
    /// For `video`: the exposure time of the file's presentation time 0, ns on the run clock
    /// (a recording's own clock when replayed with its attitude; the run's start when absent).
    #[serde(default)]
    start_ns: Option<i64>,
    /// For `rtsp`: the stream's URL, `rtsp://HOST[:PORT]/PATH`.
    #[serde(default)]
    url: Option<String>,
    /// For `rtsp`: `tcp` (RTP interleaved on the RTSP connection) or `udp`.
    #[serde(default = "default_transport")]
    transport: String,
    /// For `dataset` and `video`: playback speed (1 = real time, 0 = unpaced).
    #[serde(default = "default_speed")]
    speed: f64,
    /// Stop after this many frames (0 = until stopped or the end of the source).
    #[serde(default)]
    max_frames: u64,
    /// For `sim`: a still scene's frames are this many noise realisations rendered at start and
    /// sent in turn (0: render every frame), so the source keeps up with the camera rate.
    #[serde(default = "default_pool_frames")]
    pool_frames: usize,
    /// For `aravis`: the camera's Aravis device id (an IP address, or vendor-model-serial).
    #[serde(default)]
    device: Option<String>,
    /// For `aravis`: the GenICam pixel format to set (`Mono8`, `BayerRG8`, …).
    #[serde(default)]
    pixel_format: Option<String>,
    /// For `aravis`: exposure time, µs, and gain, dB (the camera's own when absent).
    #[serde(default)]
    exposure_us: Option<f64>,
    #[serde(default)]
    gain_db: Option<f64>,
    /// For `aravis`: `[x, y, width, height]` on the sensor.
    #[serde(default)]
    roi: Option<[u32; 4]>,
    /// For `aravis`: GigE Vision packet size, bytes (negotiated when absent).
    #[serde(default)]
    packet_size: Option<u32>,
    /// For `aravis`: `free` (the camera's rate), `software` (fired on the run clock's grid), or
    /// `line0` … `line15` (an edge at that input line: a trigger box).
    #[serde(default = "default_trigger")]
    trigger: String,
    /// For `aravis`: enable the camera's PTP clock (`PtpEnable` / `GevIEEE1588`).
    #[serde(default)]
    ptp: bool,
}

fn default_trigger() -> String {
    "free".into()
}

fn default_transport() -> String {
    "tcp".into()
}

fn default_speed() -> f64 {
    1.0
}

fn default_pool_frames() -> usize {
    16
}

impl Params {
    fn check(&self, cfg: &PipelineConfig, camera: &str) -> Result<(), String> {
        match self.source.as_str() {
            "sim" => match scene(cfg)?.camera(camera) {
                None => Err(format!("the scene has no camera {camera}")),
                Some(_) => Ok(()),
            },
            "dataset" if self.dataset.is_none() => Err("source = \"dataset\" needs dataset = \"DIR\"".into()),
            "dataset" if !self.dataset.as_deref().is_some_and(|d| d.join("frames.csv").is_file()) => {
                Err(format!("dataset {:?} has no frames.csv", self.dataset.as_deref().unwrap_or(Path::new(""))))
            }
            "dataset" if !(self.speed.is_finite() && self.speed >= 0.0) => {
                Err(format!("speed must be ≥ 0, got {}", self.speed))
            }
            "dataset" => Ok(()),
            "aravis" if self.device.as_deref().is_none_or(str::is_empty) => {
                Err("source = \"aravis\" needs device = \"ADDRESS\" (an IP address or an Aravis device id)".into())
            }
            "aravis" => gige::Trigger::parse(&self.trigger).map(|_| ()),
            "video" => match self.file.as_deref() {
                None => Err("source = \"video\" needs file = \"PATH\"".into()),
                Some(f) if !f.is_file() => Err(format!("video file {} is not there", f.display())),
                Some(_) if !(self.speed.is_finite() && self.speed >= 0.0) => {
                    Err(format!("speed must be ≥ 0, got {}", self.speed))
                }
                Some(_) => Ok(()),
            },
            "rtsp" if !self.url.as_deref().is_some_and(|u| u.starts_with("rtsp://")) => {
                Err("source = \"rtsp\" needs url = \"rtsp://HOST[:PORT]/PATH\"".into())
            }
            "rtsp" if !matches!(self.transport.as_str(), "tcp" | "udp") => {
                Err(format!("transport must be \"tcp\" or \"udp\", got {:?}", self.transport))
            }
            "rtsp" => Ok(()),
            other => Err(format!("source {other:?} is not one of {SOURCES}")),
        }
    }
}

/// The pipeline's simulated scene: only the sources that simulate read `[scene]`.
fn scene(cfg: &PipelineConfig) -> Result<plumb_sim::Scene, String> {
    plumb_sim::Scene::of_pipeline(cfg.scene.as_ref())
}

/// `kind = "camera"`: one rig camera's frames, from the simulator or a dataset folder.
#[derive(Debug)]
pub struct Camera;

impl NodeContract for Camera {
    fn kind(&self) -> &'static str {
        "camera"
    }

    fn check(&self, cfg: &PipelineConfig, spec: &NodeSpec) -> Result<Ports, String> {
        let camera = rig_camera(cfg, spec)?;
        let params: Params = spec.params()?;
        params.check(cfg, camera)?;
        Ok(Ports { inputs: vec![], outputs: vec![Port::of::<FrameHeader>(names::frames(camera))] })
    }

    fn run(&self, ctx: NodeContext<'_>) -> Result<()> {
        run(ctx.cfg, ctx.spec, ctx.viz)
    }
}

type FrameOutlet = plumb_runtime::Outlet<ipc::Service, [u8], FrameHeader>;

/// Whether this process has logged a frame's image to Rerun yet.
static FIRST_IMAGE_LOGGED: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

/// Sends one frame: `fill` writes the pixels in place and returns the header's flags. Every
/// `image_every`-th frame is also decimated for Rerun (when the logger has room) and logged
/// with the stage's latency, after the frame has left.
fn send_frame(
    outlet: &FrameOutlet,
    header: FrameHeader,
    len: usize,
    viz: &Viz,
    fill: impl FnOnce(&mut [u8]) -> u32,
) -> Result<()> {
    let start = mono_ns();
    let mut sample = outlet.publisher.loan_slice(len).map_err(|e| anyhow!("{}: loan: {e:?}", outlet.name()))?;
    let flags = fill(sample.payload_mut());
    let r = &viz.settings;
    // The first frame is logged whatever its number, so the operator's camera panels show an
    // image from the start, not only from the first multiple of `image_every`.
    let due =
        r.image_every > 0 && (header.seq.is_multiple_of(r.image_every) || !FIRST_IMAGE_LOGGED.load(Ordering::Relaxed));
    let image =
        (flags & (frame_flags::SOURCE_ERROR | frame_flags::END_OF_STREAM) == 0 && len > 0 && due && viz.has_room())
            .then(|| {
                FIRST_IMAGE_LOGGED.store(true, Ordering::Relaxed);
                let (w, h, stride) = (header.width as usize, header.height as usize, header.stride as usize);
                decimate_frame(sample.payload(), (w, h, stride), header.pixel_format, r.image_scale as usize)
            });
    let end = mono_ns();
    let mut trace = Trace::default();
    trace.push(Stage::Camera, header.camera as u8, start, end);
    *sample.user_header_mut() = FrameHeader { flags, trace, ..header };
    sample.send().map_err(|e| anyhow!("{}: send: {e:?}", outlet.name()))?;
    outlet.notify()?;
    if viz.enabled() && flags & frame_flags::END_OF_STREAM == 0 {
        let (camera, node, quality) = (viz.camera_entity(), viz.node().to_string(), r.jpeg_quality);
        viz.log_at(header.seq, header.exposure_ns, move |rec| {
            rec.log(format!("latency/{node}_ms"), &rerun::Scalars::single((end - start) as f64 / 1e6))?;
            match image {
                Some(img) => log_image(rec, &format!("{camera}/image"), img, quality),
                None => Ok(()),
            }
        });
    }
    Ok(())
}

/// The pixel format of a dataset's frames: the rig's word for it, else what the first
/// readable file holds (grey → Mono8, colour → RGB8).
fn dataset_format(frames: &[FrameRow], stated: Option<u32>) -> u32 {
    if let Some(f) = stated {
        return f;
    }
    for f in frames.iter().take(8) {
        if let Ok(reader) = image::ImageReader::open(&f.file).and_then(|r| r.with_guessed_format()) {
            if let Ok(colour) = reader.into_decoder().map(|d| image::ImageDecoder::color_type(&d)) {
                return if colour.has_color() { pixel_format::RGB8 } else { pixel_format::GRAY8 };
            }
        }
    }
    pixel_format::GRAY8
}

/// Whether a JPEG file carries its colour at a lower resolution than its luma (4:2:0, 4:2:2:
/// a chroma component with smaller sampling factors than the first), from its frame header;
/// `None` when the bytes are not a JPEG file with one.
pub fn jpeg_chroma_subsampled(bytes: &[u8]) -> Option<bool> {
    if bytes.get(..2)? != [0xFF, 0xD8] {
        return None;
    }
    let mut at = 2;
    loop {
        // Markers may be padded with any number of 0xFF.
        while *bytes.get(at)? == 0xFF && *bytes.get(at + 1)? == 0xFF {
            at += 1;
        }
        if *bytes.get(at)? != 0xFF {
            return None;
        }
        let marker = *bytes.get(at + 1)?;
        if marker == 0x01 || (0xD0..=0xD8).contains(&marker) {
            at += 2;
            continue;
        }
        let len = usize::from(u16::from_be_bytes([*bytes.get(at + 2)?, *bytes.get(at + 3)?]));
        let segment = bytes.get(at + 4..at + 2 + len)?;
        match marker {
            // Start of frame (any coding but the DHT, JPG and DAC markers in that range).
            0xC0..=0xCF if ![0xC4, 0xC8, 0xCC].contains(&marker) => {
                let components = usize::from(*segment.get(5)?);
                let factors = |i: usize| segment.get(6 + 3 * i + 1).map(|hv| (hv >> 4, hv & 0x0F));
                let (h0, v0) = factors(0)?;
                let mut subsampled = false;
                for i in 1..components {
                    let (h, v) = factors(i)?;
                    subsampled |= h < h0 || v < v0;
                }
                return Some(subsampled);
            }
            // The scan began without a frame header: not a file this reads.
            0xDA | 0xD9 => return None,
            _ => at += 2 + len,
        }
    }
}

/// Decodes a frame file (PNG, JPEG, ...) into `out` (`w × h` pixels of `format`): straight into
/// it when the file already holds that layout, else through a conversion. Returns the frame's
/// flags: [`frame_flags::CHROMA_SUBSAMPLED`] for a colour frame from a 4:2:0 or 4:2:2 JPEG file.
/// The error names the file.
pub fn decode_frame(path: &Path, (w, h): (u32, u32), format: u32, out: &mut [u8]) -> Result<u32> {
    use image::ImageDecoder;
    let bytes = std::fs::read(path).with_context(|| format!("{}", path.display()))?;
    let reader = image::ImageReader::new(std::io::Cursor::new(&bytes[..]))
        .with_guessed_format()
        .with_context(|| format!("{}", path.display()))?;
    let decoder = reader.into_decoder().with_context(|| format!("{}", path.display()))?;
    if decoder.dimensions() != (w, h) {
        bail!("{}: image is {:?}, the rig says {w}×{h}", path.display(), decoder.dimensions());
    }
    let bpp = pixel_format::bytes_per_pixel(format).unwrap_or(1);
    let flags =
        if bpp == 3 && jpeg_chroma_subsampled(&bytes) == Some(true) { frame_flags::CHROMA_SUBSAMPLED } else { 0 };
    let want = if bpp == 3 { image::ColorType::Rgb8 } else { image::ColorType::L8 };
    if decoder.color_type() == want && out.len() == (w * h) as usize * bpp {
        decoder.read_image(out).with_context(|| format!("{}", path.display()))?;
        return Ok(flags);
    }
    let img = image::DynamicImage::from_decoder(decoder).with_context(|| format!("{}", path.display()))?;
    if bpp == 3 {
        out.copy_from_slice(img.to_rgb8().as_raw());
    } else {
        out.copy_from_slice(img.to_luma8().as_raw());
    }
    Ok(flags)
}

/// Idles until SIGINT/SIGTERM: the frames already sent stay valid while this node lives.
fn idle(node: &Node<ipc::Service>) {
    while plumb_runtime::serve::wait(node, Duration::from_millis(200)).is_ok() {}
}

pub fn run(cfg: &PipelineConfig, spec: &NodeSpec, viz: &Viz) -> Result<()> {
    let params: Params = spec.params().map_err(|e| anyhow!(e))?;
    let camera = spec.camera.as_deref().context("camera node without camera")?;
    let (index, rig_cam) = cfg.rig.camera(camera).with_context(|| format!("camera {camera} not in the rig"))?;
    let (w, h) = (rig_cam.intrinsics.width, rig_cam.intrinsics.height);
    let stated = cfg.rig.pixel_formats.get(camera).copied();
    let header = |format: u32| {
        let bpp = pixel_format::bytes_per_pixel(format).unwrap_or(1) as u32;
        FrameHeader {
            width: w,
            height: h,
            stride: w * bpp,
            pixel_format: format,
            camera: index as u32,
            ..FrameHeader::default()
        }
    };
    match params.source.as_str() {
        "sim" => {
            let format = stated.unwrap_or(pixel_format::GRAY8);
            run_sim(cfg, spec, &params, (camera, index), header(format), viz)
        }
        "dataset" => {
            let dir = params.dataset.as_deref().context("source = \"dataset\" needs dataset = \"DIR\"")?;
            if !(params.speed.is_finite() && params.speed >= 0.0) {
                bail!("node {}: speed must be ≥ 0, got {}", spec.name, params.speed);
            }
            let frames: Vec<FrameRow> = read_frames(dir)?.into_iter().filter(|f| f.camera == camera).collect();
            if frames.is_empty() {
                bail!("{}: no frames of camera {camera}", dir.join("frames.csv").display());
            }
            let format = dataset_format(&frames, stated);
            let header = header(format);
            let len = (header.stride * h) as usize;
            let node = ports::create_node::<ipc::Service>(cfg, &spec.name)?;
            let outlet = ports::frames_outlet(&node, &names::frames(camera), &cfg.qos, len)?;
            tracing::info!(node = %spec.name, "{} {} frames of {camera} from {} at {}× real time", frames.len(), pixel_format::name(format), dir.display(), params.speed);
            if !outlet.wait_for_readers(&node, 1, Duration::from_secs(30))? {
                return Ok(());
            }
            let (t0, start) = (plumb_runtime::dataset::earliest_t_ns(dir).unwrap_or(frames[0].t_ns), mono_ns());
            let (mut sent, mut bad) = (0u64, 0u64);
            for (seq, f) in frames.iter().enumerate() {
                if params.speed > 0.0 {
                    let due = start + ((f.t_ns - t0) as f64 / params.speed) as i64;
                    let now = mono_ns();
                    if plumb_runtime::serve::wait(&node, Duration::from_nanos((due - now).max(0) as u64)).is_err() {
                        return Ok(());
                    }
                } else if plumb_runtime::serve::wait(&node, Duration::ZERO).is_err() {
                    return Ok(());
                }
                let hdr = FrameHeader { seq: seq as u64, exposure_ns: f.t_ns, ..header };
                send_frame(&outlet, hdr, len, viz, |buf| match decode_frame(&f.file, (w, h), format, buf) {
                    Ok(flags) => flags,
                    Err(e) => {
                        bad += 1;
                        tracing::warn!(node = %spec.name, "skipping an unreadable frame: {e:#}");
                        frame_flags::SOURCE_ERROR
                    }
                })?;
                sent += 1;
                if params.max_frames > 0 && sent >= params.max_frames {
                    break;
                }
            }
            let eos =
                FrameHeader { seq: frames.len() as u64, exposure_ns: frames.last().map_or(0, |f| f.t_ns), ..header };
            send_frame(&outlet, eos, 0, viz, |_| frame_flags::END_OF_STREAM)?;
            tracing::info!(node = %spec.name, "end of {}: {sent} frames sent, {bad} unreadable", dir.display());
            idle(&node);
            Ok(())
        }
        "aravis" => run_aravis(cfg, spec, &params, camera, header, viz),
        "video" => run_video(cfg, spec, &params, camera, header, viz),
        "rtsp" => run_rtsp(cfg, spec, &params, camera, header, viz),
        other => bail!("node {}: source {other:?} is not one of {SOURCES}", spec.name),
    }
}

fn run_sim(
    cfg: &PipelineConfig,
    spec: &NodeSpec,
    params: &Params,
    (camera, index): (&str, usize),
    header: FrameHeader,
    viz: &Viz,
) -> Result<()> {
    let scene = &scene(cfg).map_err(|e| anyhow!(e))?;
    // The simulator renders with the scene's true camera; the rig may hold a calibration of it.
    let true_cam = scene.camera(camera).with_context(|| format!("the scene has no camera {camera}"))?.model;
    if (header.width, header.height) != (true_cam.intrinsics.width, true_cam.intrinsics.height) {
        bail!(
            "camera {camera}: the rig says {}×{} but the scene renders {}×{}",
            header.width,
            header.height,
            true_cam.intrinsics.width,
            true_cam.intrinsics.height
        );
    }
    let len = (header.stride * header.height) as usize;
    let node = ports::create_node::<ipc::Service>(cfg, &spec.name)?;
    let outlet = ports::frames_outlet(&node, &names::frames(camera), &cfg.qos, len)?;
    let period_ns = cfg.frame_period_ns();
    tracing::info!(node = %spec.name, service = %outlet.name(), "{}×{} frames at {} Hz from the simulator", header.width, header.height, cfg.frame_rate_hz);
    if scene.moves() {
        tracing::warn!(node = %spec.name, "the vessel moves: every frame is rendered anew (~0.3 s each on this machine), so the live rate drops; record and replay a moving scene for full rate");
    }
    // A still scene's frames repeat after `pool_frames` of them: a copy each, not a render.
    let mut pool = plumb_sim::FramePool::new(params.pool_frames);
    // Render the scene once before the first slot, so the first frames are not late (the
    // noise-free image is kept while the pose stays, and a still scene's first frame kept).
    let stride = header.stride as usize;
    pool.frame(scene, &true_cam, index, plumb_sim::live_time_s(run_clock_ns()), 0, &mut vec![0u8; len], stride);
    // The first exposure is the first slot at or after the run's start (when the launcher set
    // one and this camera is ready by then), so all cameras of a run begin on the same slot.
    let first_slot = plumb_runtime::clock::run_start_ns().map_or(0, |t| (t + period_ns - 1).div_euclid(period_ns));
    let mut last_slot = (run_clock_ns() / period_ns).max(first_slot - 1);
    let mut sent = 0u64;
    loop {
        // Sleep to the next slot of the frame grid; iceoryx2's wait returns an error on
        // SIGINT/SIGTERM. It is called every turn, even when behind, so a stop is never missed.
        let next = (last_slot + 1) * period_ns;
        if plumb_runtime::serve::wait(&node, Duration::from_nanos((next - run_clock_ns()).max(0) as u64)).is_err() {
            break;
        }
        let now = run_clock_ns();
        if now < next {
            continue;
        }
        let slot = now / period_ns;
        last_slot = slot;
        let hdr = FrameHeader { seq: slot as u64, exposure_ns: slot * period_ns, ..header };
        let t_s = plumb_sim::live_time_s(hdr.exposure_ns);
        let mut visible = true;
        let flags = if scene.subsampled_chroma() { frame_flags::CHROMA_SUBSAMPLED } else { 0 };
        send_frame(&outlet, hdr, len, viz, |buf| {
            visible = pool.frame(scene, &true_cam, index, t_s, slot as u64, buf, stride);
            flags
        })?;
        if !visible {
            tracing::warn!(node = %spec.name, "the pile is not in view of camera {camera}");
        }
        sent += 1;
        if params.max_frames > 0 && sent >= params.max_frames {
            let eos = FrameHeader { seq: slot as u64 + 1, exposure_ns: slot * period_ns, ..header };
            send_frame(&outlet, eos, 0, viz, |_| frame_flags::END_OF_STREAM)?;
            idle(&node);
            break;
        }
    }
    tracing::info!(node = %spec.name, "stopped after {sent} frames");
    Ok(())
}

/// A camera that gives no frame for this long is taken to be gone, and reopened.
const CAMERA_GONE_NS: i64 = 2_000_000_000;
/// How often a gone camera is tried again.
const REOPEN_EVERY_NS: i64 = 500_000_000;

/// A live source that has gone: until it is back, each slot of the frame grid gets a flagged
/// frame (downstream sees the gap for what it is), and the source is tried again every
/// `REOPEN_EVERY_NS`.
struct Gap {
    last_slot: i64,
    last_try: i64,
    period_ns: i64,
}

impl Gap {
    fn begin(period_ns: i64) -> Self {
        Self { last_slot: run_clock_ns() / period_ns, last_try: mono_ns(), period_ns }
    }

    /// Waits for the next slot (at most until the next try) and flags it: `None` when the node
    /// is asked to stop, else whether to try to open the source again now.
    fn step(
        &mut self,
        node: &Node<ipc::Service>,
        outlet: &FrameOutlet,
        viz: &Viz,
        header: FrameHeader,
        seq: &mut u64,
        flagged: &mut u64,
    ) -> Result<Option<bool>> {
        let next = (self.last_slot + 1) * self.period_ns;
        if plumb_runtime::serve::wait(
            node,
            Duration::from_nanos((next - run_clock_ns()).clamp(0, REOPEN_EVERY_NS) as u64),
        )
        .is_err()
        {
            return Ok(None);
        }
        let slot = run_clock_ns() / self.period_ns;
        if slot > self.last_slot {
            self.last_slot = slot;
            let hdr = FrameHeader { seq: *seq, exposure_ns: slot * self.period_ns, ..header };
            send_frame(outlet, hdr, 0, viz, |_| frame_flags::SOURCE_ERROR)?;
            (*seq, *flagged) = (*seq + 1, *flagged + 1);
        }
        let due = mono_ns() - self.last_try >= REOPEN_EVERY_NS;
        if due {
            self.last_try = mono_ns();
        }
        Ok(Some(due))
    }
}

/// `source = "aravis"`: frames from a GigE Vision or USB3 Vision camera (see [`gige`]).
fn run_aravis(
    cfg: &PipelineConfig,
    spec: &NodeSpec,
    params: &Params,
    camera: &str,
    header: impl Fn(u32) -> FrameHeader,
    viz: &Viz,
) -> Result<()> {
    let settings = gige::Settings {
        device: params.device.clone().context("source = \"aravis\" needs device")?,
        pixel_format: params.pixel_format.clone(),
        exposure_us: params.exposure_us,
        gain_db: params.gain_db,
        roi: params.roi,
        packet_size: params.packet_size,
        trigger: gige::Trigger::parse(&params.trigger).map_err(|e| anyhow!(e))?,
        ptp: params.ptp,
    };
    let size = {
        let h = header(pixel_format::GRAY8);
        (h.width, h.height)
    };
    // Opened before anything else: a camera that is not there fails the run in one line. One
    // that answers but times out on a command (a busy camera or link) is asked twice more.
    let mut first = gige::Source::open(&settings, size);
    for _ in 0..2 {
        match &first {
            Err(e) if !e.to_string().starts_with(gige::NOT_THERE) => {
                tracing::warn!(node = %spec.name, "camera {camera}: {e:#}; trying again");
                std::thread::sleep(Duration::from_millis(500));
                first = gige::Source::open(&settings, size);
            }
            _ => break,
        }
    }
    let first = first.with_context(|| format!("camera {camera}"))?;
    let header = header(first.format);
    let len = (header.stride * header.height) as usize;
    let mut source = Some(first);
    let node = ports::create_node::<ipc::Service>(cfg, &spec.name)?;
    let outlet = ports::frames_outlet(&node, &names::frames(camera), &cfg.qos, len)?;
    let period_ns = cfg.frame_period_ns();
    tracing::info!(node = %spec.name, service = %outlet.name(), "{}×{} {} frames from the camera at {} ({:?} trigger, PTP {})", header.width, header.height, pixel_format::name(header.pixel_format), settings.device, settings.trigger, if settings.ptp { "on" } else { "off: its own clock" });
    let mut clock = gige::ClockOffset::default();
    let (mut seq, mut sent, mut flagged) = (0u64, 0u64, 0u64);
    let (mut last_frame, mut last_stats) = (mono_ns(), mono_ns());
    let mut last_slot = run_clock_ns() / period_ns;
    let mut gap = Gap::begin(period_ns);
    let mut stats = gige::StreamStats::default();
    let flagged_frame = |seq: u64, exposure_ns: i64| FrameHeader { seq, exposure_ns, ..header };
    loop {
        if plumb_runtime::serve::wait(&node, Duration::ZERO).is_err() {
            break;
        }
        match &source {
            Some(src) => {
                if settings.trigger == gige::Trigger::Software {
                    // Fire on the next slot of the run clock's grid, as the simulator exposes.
                    let next = (last_slot + 1) * period_ns;
                    if plumb_runtime::serve::wait(&node, Duration::from_nanos((next - run_clock_ns()).max(0) as u64))
                        .is_err()
                    {
                        break;
                    }
                    last_slot = run_clock_ns() / period_ns;
                    src.trigger()?;
                }
                match src.next(100_000) {
                    Some(Ok(frame)) => {
                        let exposure_ns = clock.exposure_ns(frame.camera_ns, run_clock_ns());
                        let hdr = FrameHeader { seq, exposure_ns, ..header };
                        send_frame(&outlet, hdr, len, viz, |buf| {
                            if frame.unpack_into(buf) {
                                0
                            } else {
                                frame_flags::SOURCE_ERROR
                            }
                        })?;
                        (seq, sent, last_frame) = (seq + 1, sent + 1, mono_ns());
                    }
                    Some(Err(status)) => {
                        tracing::warn!(node = %spec.name, "camera {camera}: a frame came {status:?}");
                        send_frame(&outlet, flagged_frame(seq, run_clock_ns()), 0, viz, |_| frame_flags::SOURCE_ERROR)?;
                        (seq, flagged, last_frame) = (seq + 1, flagged + 1, mono_ns());
                    }
                    None => {}
                }
                if mono_ns() - last_frame > CAMERA_GONE_NS {
                    tracing::warn!(node = %spec.name, "camera {camera} at {} sent nothing for 2 s: reopening it", settings.device);
                    source = None;
                    gap = Gap::begin(period_ns);
                    last_slot = gap.last_slot;
                }
            }
            None => {
                let Some(try_now) = gap.step(&node, &outlet, viz, header, &mut seq, &mut flagged)? else { break };
                last_slot = gap.last_slot;
                if try_now {
                    match gige::Source::open(&settings, size) {
                        Ok(src) => {
                            tracing::info!(node = %spec.name, "camera {camera} is back");
                            (clock, last_frame, stats) =
                                (gige::ClockOffset::default(), mono_ns(), gige::StreamStats::default());
                            source = Some(src);
                        }
                        Err(e) => tracing::debug!(node = %spec.name, "camera {camera}: {e:#}"),
                    }
                }
            }
        }
        if let Some(src) = source.as_ref().filter(|_| mono_ns() - last_stats >= 1_000_000_000) {
            last_stats = mono_ns();
            let now = src.statistics();
            if now.failures > stats.failures || now.missing_packets > stats.missing_packets {
                tracing::warn!(node = %spec.name, "camera {camera}: {} frames failed, {} packets missing, {} resent so far", now.failures, now.missing_packets, now.resent_packets);
            }
            stats = now;
            let (name, offset_ns) = (spec.name.clone(), clock.offset_ns());
            viz.log_at(seq, run_clock_ns(), move |rec| {
                for (key, v) in [
                    ("completed", now.completed),
                    ("failures", now.failures),
                    ("underruns", now.underruns),
                    ("resent_packets", now.resent_packets),
                    ("missing_packets", now.missing_packets),
                ] {
                    rec.log(format!("stream/{name}/{key}"), &rerun::Scalars::single(v as f64))?;
                }
                match offset_ns {
                    Some(ns) => rec.log(
                        format!("stream/{name}/clock_offset_ms"),
                        &rerun::Scalars::single((ns % 1_000_000_000) as f64 / 1e6),
                    ),
                    None => Ok(()),
                }
            });
        }
        if params.max_frames > 0 && sent >= params.max_frames {
            send_frame(&outlet, flagged_frame(seq, run_clock_ns()), 0, viz, |_| frame_flags::END_OF_STREAM)?;
            idle(&node);
            break;
        }
    }
    let stats = source.as_ref().map_or(stats, gige::Source::statistics);
    tracing::info!(node = %spec.name, "stopped after {sent} frames ({flagged} flagged); stream: {} completed, {} failed, {} underruns, {} packets resent, {} missing", stats.completed, stats.failures, stats.underruns, stats.resent_packets, stats.missing_packets);
    Ok(())
}

/// The pixel format of a video's frames: the rig's word for it, else grey when the first frame
/// is grey, else RGB8.
fn video_format(stream: &video::Stream, stated: Option<u32>) -> u32 {
    stated.unwrap_or(if stream.is_grey() { pixel_format::GRAY8 } else { pixel_format::RGB8 })
}

/// `source = "video"`: a file's frames, exposed at `start_ns` + their presentation times, paced
/// at `speed` × real time by those times; then an end-of-stream frame, as a dataset ends.
fn run_video(
    cfg: &PipelineConfig,
    spec: &NodeSpec,
    params: &Params,
    camera: &str,
    header: impl Fn(u32) -> FrameHeader,
    viz: &Viz,
) -> Result<()> {
    let file = params.file.as_deref().context("source = \"video\" needs file = \"PATH\"")?;
    if !(params.speed.is_finite() && params.speed >= 0.0) {
        bail!("node {}: speed must be ≥ 0, got {}", spec.name, params.speed);
    }
    let size = {
        let h = header(pixel_format::GRAY8);
        (h.width, h.height)
    };
    let mut stream =
        video::Stream::open(&file.display().to_string(), size, false).with_context(|| format!("camera {camera}"))?;
    let header = header(video_format(&stream, cfg.rig.pixel_formats.get(camera).copied()));
    let (len, bpp) = ((header.stride * header.height) as usize, (header.stride / header.width.max(1)) as usize);
    let coded = coded_chroma(&stream, bpp);
    let node = ports::create_node::<ipc::Service>(cfg, &spec.name)?;
    let outlet = ports::frames_outlet(&node, &names::frames(camera), &cfg.qos, len)?;
    tracing::info!(node = %spec.name, "{}×{} {} frames of {camera} from {} at {}× real time", header.width, header.height, pixel_format::name(header.pixel_format), file.display(), params.speed);
    if !outlet.wait_for_readers(&node, 1, Duration::from_secs(30))? {
        return Ok(());
    }
    let (start_ns, start) = (params.start_ns.unwrap_or_else(run_clock_ns), mono_ns());
    let (mut seq, mut last_ns) = (0u64, start_ns);
    while let Some(pts_ns) = stream.next_frame()? {
        let wait = if params.speed > 0.0 { start + (pts_ns as f64 / params.speed) as i64 - mono_ns() } else { 0 };
        if plumb_runtime::serve::wait(&node, Duration::from_nanos(wait.max(0) as u64)).is_err() {
            return Ok(());
        }
        last_ns = start_ns + pts_ns;
        let hdr = FrameHeader { seq, exposure_ns: last_ns, ..header };
        send_frame(
            &outlet,
            hdr,
            len,
            viz,
            |buf| if stream.copy_into(bpp, buf) { coded } else { frame_flags::SOURCE_ERROR },
        )?;
        seq += 1;
        if params.max_frames > 0 && seq >= params.max_frames {
            break;
        }
    }
    send_frame(&outlet, FrameHeader { seq, exposure_ns: last_ns, ..header }, 0, viz, |_| frame_flags::END_OF_STREAM)?;
    tracing::info!(node = %spec.name, "end of {}: {seq} frames sent", file.display());
    idle(&node);
    Ok(())
}

/// The flags of a good frame from a video stream read as `bpp` bytes a pixel: its chroma's
/// resolution, for colour frames.
fn coded_chroma(stream: &video::Stream, bpp: usize) -> u32 {
    if bpp == 3 && stream.chroma_subsampled() {
        frame_flags::CHROMA_SUBSAMPLED
    } else {
        0
    }
}

/// `source = "rtsp"`: a live stream's frames, its presentation times mapped onto the run clock.
/// A stream that gives nothing for 2 s is reopened every 0.5 s; meanwhile each slot of the frame
/// grid gets a flagged frame.
fn run_rtsp(
    cfg: &PipelineConfig,
    spec: &NodeSpec,
    params: &Params,
    camera: &str,
    header: impl Fn(u32) -> FrameHeader,
    viz: &Viz,
) -> Result<()> {
    let url = params.url.as_deref().context("source = \"rtsp\" needs url")?;
    // OpenCV's FFmpeg backend takes its demuxer options from this variable only; it is read when
    // a stream is opened, in this process alone (the node is its own process).
    if std::env::var_os("OPENCV_FFMPEG_CAPTURE_OPTIONS").is_none() {
        std::env::set_var("OPENCV_FFMPEG_CAPTURE_OPTIONS", format!("rtsp_transport;{}", params.transport));
    }
    let size = {
        let h = header(pixel_format::GRAY8);
        (h.width, h.height)
    };
    let first = video::Stream::open(url, size, true).with_context(|| format!("camera {camera}"))?;
    let header = header(video_format(&first, cfg.rig.pixel_formats.get(camera).copied()));
    let (len, bpp) = ((header.stride * header.height) as usize, (header.stride / header.width.max(1)) as usize);
    let mut stream = Some(first);
    let node = ports::create_node::<ipc::Service>(cfg, &spec.name)?;
    let outlet = ports::frames_outlet(&node, &names::frames(camera), &cfg.qos, len)?;
    let period_ns = cfg.frame_period_ns();
    tracing::info!(node = %spec.name, "{}×{} {} frames of {camera} from {url} over {}", header.width, header.height, pixel_format::name(header.pixel_format), params.transport);
    let mut clock = gige::ClockOffset::default();
    let (mut seq, mut sent, mut flagged) = (0u64, 0u64, 0u64);
    let (mut last_frame, mut gap) = (mono_ns(), Gap::begin(period_ns));
    let flagged_frame = |seq: u64, exposure_ns: i64| FrameHeader { seq, exposure_ns, ..header };
    loop {
        if plumb_runtime::serve::wait(&node, Duration::ZERO).is_err() {
            break;
        }
        match stream.as_mut() {
            Some(s) => {
                // A read blocks for at most READ_TIMEOUT_MS; an error is a stream gone as well.
                match s.next_frame() {
                    Ok(Some(pts_ns)) => {
                        let exposure_ns = clock.exposure_ns(pts_ns.max(0) as u64, run_clock_ns());
                        let hdr = FrameHeader { seq, exposure_ns, ..header };
                        send_frame(&outlet, hdr, len, viz, |buf| {
                            if s.copy_into(bpp, buf) {
                                coded_chroma(s, bpp)
                            } else {
                                frame_flags::SOURCE_ERROR
                            }
                        })?;
                        (seq, sent, last_frame) = (seq + 1, sent + 1, mono_ns());
                    }
                    Ok(None) => {}
                    Err(e) => tracing::debug!(node = %spec.name, "camera {camera}: {e:#}"),
                }
                if mono_ns() - last_frame > CAMERA_GONE_NS {
                    tracing::warn!(node = %spec.name, "camera {camera}: {url} sent nothing for 2 s: reopening it");
                    (stream, gap) = (None, Gap::begin(period_ns));
                }
            }
            None => {
                let Some(try_now) = gap.step(&node, &outlet, viz, header, &mut seq, &mut flagged)? else { break };
                if try_now {
                    match video::Stream::open(url, size, true) {
                        Ok(s) => {
                            tracing::info!(node = %spec.name, "camera {camera}: {url} is back");
                            (clock, last_frame, stream) = (gige::ClockOffset::default(), mono_ns(), Some(s));
                        }
                        Err(e) => tracing::debug!(node = %spec.name, "camera {camera}: {e:#}"),
                    }
                }
            }
        }
        if params.max_frames > 0 && sent >= params.max_frames {
            send_frame(&outlet, flagged_frame(seq, run_clock_ns()), 0, viz, |_| frame_flags::END_OF_STREAM)?;
            idle(&node);
            break;
        }
    }
    tracing::info!(node = %spec.name, "stopped after {sent} frames ({flagged} flagged) from {url}");
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The catalogue's cluttered colour scene through JPEG at `chroma` ("444" or "420"): its
    /// left camera's JPEG file (1024×1536).
    fn rendered_jpeg(chroma: &str) -> Vec<u8> {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../scenes/hard_cluttered.toml");
        let mut t: plumb_sim::scene::SceneToml = toml::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
        (t.look.jpeg_quality, t.look.jpeg_chroma) = (80, chroma.into());
        let scene = plumb_sim::Scene::from_toml(&t).unwrap();
        assert_eq!(scene.subsampled_chroma(), chroma == "420");
        let cam = scene.camera("left").unwrap().model;
        let (w, h) = (cam.intrinsics.width as usize, cam.intrinsics.height as usize);
        let mut out = vec![0u8; w * h * 3];
        let mut renderer = plumb_sim::render::Renderer::new();
        assert!(renderer.render(&scene, &cam, 0, 0.0, 0, &mut out, w * 3));
        renderer.last_jpeg().unwrap().to_vec()
    }

    #[test]
    fn a_jpeg_files_chroma_sampling_is_read_from_its_header() {
        assert_eq!(jpeg_chroma_subsampled(&rendered_jpeg("420")), Some(true));
        assert_eq!(jpeg_chroma_subsampled(&rendered_jpeg("444")), Some(false));
        // A grey JPEG has no chroma to subsample.
        let mut grey = Vec::new();
        image::codecs::jpeg::JpegEncoder::new_with_quality(&mut grey, 80)
            .encode(&[128u8; 64 * 32], 64, 32, image::ExtendedColorType::L8)
            .unwrap();
        assert_eq!(jpeg_chroma_subsampled(&grey), Some(false));
        // Not a JPEG, or one cut short before its frame header: no answer, and no panic.
        let jpeg = rendered_jpeg("420");
        let sof = jpeg.windows(2).position(|w| w == [0xFF, 0xC0]).unwrap();
        for bad in [&b"\x89PNG\r\n"[..], &[], &[0xFF, 0xD8], &jpeg[..sof + 6], &[0xFF, 0xD8, 0xFF, 0xE0, 0xFF, 0xFF]] {
            assert_eq!(jpeg_chroma_subsampled(bad), None, "{bad:?}");
        }
    }

    #[test]
    fn a_4_2_0_jpeg_frame_is_flagged_and_a_png_is_not() {
        let dir = tempfile::tempdir().unwrap();
        let jpg = dir.path().join("f.jpg");
        std::fs::write(&jpg, rendered_jpeg("420")).unwrap();
        let (w, h) = (1024u32, 1536u32);
        let mut out = vec![0u8; (w * h * 3) as usize];
        assert_eq!(decode_frame(&jpg, (w, h), pixel_format::RGB8, &mut out).unwrap(), frame_flags::CHROMA_SUBSAMPLED);
        // Read as grey, the frame has no chroma to flag.
        let mut grey = vec![0u8; (w * h) as usize];
        assert_eq!(decode_frame(&jpg, (w, h), pixel_format::GRAY8, &mut grey).unwrap(), 0);
        let png = dir.path().join("f.png");
        image::save_buffer(&png, &out, w, h, image::ExtendedColorType::Rgb8).unwrap();
        assert_eq!(decode_frame(&png, (w, h), pixel_format::RGB8, &mut out).unwrap(), 0);
    }
}
