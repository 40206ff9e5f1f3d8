//! Wire types and service names of the plumb graph: what crosses iceoryx2 shared memory.
//!
//! Every type is `#[repr(C)]`, fixed-size, pointer-free and `ZeroCopySend`, with documented
//! units. Times are `i64` nanoseconds: `*_ns` fields that describe the world (exposure, sample
//! time) are on the run clock (UNIX epoch), `Trace` stamps are on the host's monotonic clock
//! (CLOCK_MONOTONIC, shared by all processes), so latency per stage is read from data.
//! This crate knows nothing of OpenCV, Rerun or the model's math.

use iceoryx2::prelude::ZeroCopySend;

/// Service names, part of the contract (ARCHITECTURE.md): an integrator's node subscribes to
/// any of them by name. Each publish-subscribe service has an event service of the same name
/// beside it, so readers sleep until data arrives.
pub mod names {
    /// Frames of one camera: `[u8]` slices with a [`super::FrameHeader`] user header.
    pub fn frames(camera: &str) -> String {
        format!("plumb/{camera}/frames")
    }
    /// Axis observations of one camera: [`super::AxisObservation`].
    pub fn axis(camera: &str) -> String {
        format!("plumb/{camera}/axis")
    }
    /// Attitude samples: [`super::AttitudeSample`].
    pub const ATTITUDE: &str = "plumb/attitude";
    /// Fused pile measurements: [`super::PileMeasurement`].
    pub const MEASUREMENT: &str = "plumb/measurement";
    /// Each node's status once a second: [`super::NodeStatus`] (read by `plumb status`).
    pub const STATUS: &str = "plumb/status";
}

/// Bytes of a name or message in a [`NodeStatus`] (UTF-8, NUL-padded, cut at a char boundary).
pub const STATUS_NAME_LEN: usize = 48;
pub const STATUS_TEXT_LEN: usize = 160;
/// Services a node reports on.
pub const STATUS_SERVICES: usize = 4;

/// Fixed-size UTF-8 text: `s` cut to fit, NUL-padded.
pub fn fixed_text<const N: usize>(s: &str) -> [u8; N] {
    let mut out = [0u8; N];
    let mut end = s.len().min(N);
    while !s.is_char_boundary(end) {
        end -= 1;
    }
    out[..end].copy_from_slice(&s.as_bytes()[..end]);
    out
}

/// The text of a [`fixed_text`] field (invalid bytes are replaced, never trusted).
pub fn text_of(bytes: &[u8]) -> String {
    let end = bytes.iter().position(|b| *b == 0).unwrap_or(bytes.len());
    String::from_utf8_lossy(&bytes[..end]).into_owned()
}

/// What one service of a node has sent: its name, the count, and the rate over the last period.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
pub struct ServiceRate {
    pub name: [u8; STATUS_NAME_LEN],
    pub sent: u64,
    pub rate_hz: f64,
}

impl Default for ServiceRate {
    fn default() -> Self {
        Self { name: [0; STATUS_NAME_LEN], sent: 0, rate_hz: 0.0 }
    }
}

/// A node's status, published on [`names::STATUS`] once a second.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
pub struct NodeStatus {
    /// When it was sent, run clock, ns.
    pub t_ns: i64,
    pub pid: u32,
    pub services_len: u32,
    pub node: [u8; STATUS_NAME_LEN],
    pub services: [ServiceRate; STATUS_SERVICES],
    /// Warnings and errors logged so far, and the last of them.
    pub errors: u64,
    pub last_error: [u8; STATUS_TEXT_LEN],
    /// The last turn of the node's main loop (run clock, ns; 0 before the first): a live node
    /// whose loop stopped turning is hung, and the launcher restarts it.
    pub beat_ns: i64,
    /// How many times the launcher has started this node again within the run.
    pub restarts: u32,
}

impl Default for NodeStatus {
    fn default() -> Self {
        Self {
            t_ns: 0,
            pid: 0,
            services_len: 0,
            node: [0; STATUS_NAME_LEN],
            services: [ServiceRate::default(); STATUS_SERVICES],
            errors: 0,
            last_error: [0; STATUS_TEXT_LEN],
            beat_ns: 0,
            restarts: 0,
        }
    }
}

/// The stages a message passes through, as recorded in its [`Trace`].
#[repr(u8)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stage {
    Camera = 1,
    Axis = 2,
    Attitude = 3,
    Fusion = 4,
    Publish = 5,
}

impl Stage {
    pub fn from_u8(v: u8) -> Option<Self> {
        Some(match v {
            1 => Self::Camera,
            2 => Self::Axis,
            3 => Self::Attitude,
            4 => Self::Fusion,
            5 => Self::Publish,
            _ => return None,
        })
    }

    pub fn name(self) -> &'static str {
        match self {
            Self::Camera => "camera",
            Self::Axis => "axis",
            Self::Attitude => "attitude",
            Self::Fusion => "fusion",
            Self::Publish => "publish",
        }
    }
}

/// No camera: the stamp belongs to a stage that is not per camera.
pub const NO_CAMERA: u8 = u8::MAX;

/// One stage's work on a message: monotonic ns when it started and finished.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend)]
pub struct StageStamp {
    /// A [`Stage`] as u8; 0 is an empty slot.
    pub stage: u8,
    /// Camera index in the rig (0, 1, ...) or [`NO_CAMERA`].
    pub camera: u8,
    pub _pad: [u8; 6],
    pub start_mono_ns: i64,
    pub end_mono_ns: i64,
}

/// Room for every stage of a fused measurement: (camera, axis) per camera, attitude, fusion,
/// publish, and one spare.
pub const MAX_STAMPS: usize = 2 * MAX_CAMERAS + 4;

/// The per-stage trace a message carries; stages append, fusion merges its inputs' traces.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend)]
pub struct Trace {
    pub len: u32,
    /// Stamps that did not fit (should stay 0; a wider graph needs a larger [`MAX_STAMPS`]).
    pub overflow: u32,
    pub stamps: [StageStamp; MAX_STAMPS],
}

impl Trace {
    /// Appends a stamp; counts it in `overflow` when the trace is full.
    pub fn push(&mut self, stage: Stage, camera: u8, start_mono_ns: i64, end_mono_ns: i64) {
        let i = self.len as usize;
        if let Some(slot) = self.stamps.get_mut(i) {
            *slot = StageStamp { stage: stage as u8, camera, _pad: [0; 6], start_mono_ns, end_mono_ns };
            self.len += 1;
        } else {
            self.overflow += 1;
        }
    }

    /// Appends all stamps of another trace (fusion merging its inputs).
    pub fn extend(&mut self, other: &Trace) {
        for s in other.iter() {
            if let Some(stage) = Stage::from_u8(s.stage) {
                self.push(stage, s.camera, s.start_mono_ns, s.end_mono_ns);
            }
        }
        self.overflow += other.overflow;
    }

    /// The filled stamps (a corrupt `len` is clamped, never trusted).
    pub fn iter(&self) -> impl Iterator<Item = &StageStamp> {
        self.stamps.iter().take((self.len as usize).min(MAX_STAMPS))
    }

    /// The first stamp of a stage (and camera, unless [`NO_CAMERA`] is asked for any).
    pub fn find(&self, stage: Stage, camera: u8) -> Option<&StageStamp> {
        self.iter().find(|s| s.stage == stage as u8 && (camera == NO_CAMERA || s.camera == camera))
    }
}

/// Pixel layouts of frame payloads (GenICam names), row-major, `stride` bytes per row.
pub mod pixel_format {
    /// 8-bit grey (`Mono8`).
    pub const GRAY8: u32 = 1;
    /// 8-bit R, G, B per pixel (`RGB8`).
    pub const RGB8: u32 = 2;
    /// 8-bit Bayer mosaics, named by the colours of the first row (`BayerRG8`: R G / G B).
    pub const BAYER_RG8: u32 = 3;
    pub const BAYER_BG8: u32 = 4;
    pub const BAYER_GR8: u32 = 5;
    pub const BAYER_GB8: u32 = 6;

    /// Bytes per pixel, or `None` for an unknown format.
    pub fn bytes_per_pixel(format: u32) -> Option<usize> {
        match format {
            GRAY8 | BAYER_RG8 | BAYER_BG8 | BAYER_GR8 | BAYER_GB8 => Some(1),
            RGB8 => Some(3),
            _ => None,
        }
    }

    /// The format's name ("Mono8", "BayerRG8", ...).
    pub fn name(format: u32) -> &'static str {
        match format {
            GRAY8 => "Mono8",
            RGB8 => "RGB8",
            BAYER_RG8 => "BayerRG8",
            BAYER_BG8 => "BayerBG8",
            BAYER_GR8 => "BayerGR8",
            BAYER_GB8 => "BayerGB8",
            _ => "unknown",
        }
    }

    /// A format by its name, as in a rig file (`pixel_format = "BayerRG8"`), any case.
    pub fn from_name(name: &str) -> Option<u32> {
        [GRAY8, RGB8, BAYER_RG8, BAYER_BG8, BAYER_GR8, BAYER_GB8]
            .into_iter()
            .find(|f| self::name(*f).eq_ignore_ascii_case(name))
    }
}

/// The user header of a frame sample; the payload is the `[u8]` image itself.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend)]
#[type_name("plumb::FrameHeader")]
pub struct FrameHeader {
    pub seq: u64,
    /// Exposure mid-time on the run clock, ns.
    pub exposure_ns: i64,
    pub width: u32,
    pub height: u32,
    /// Bytes per row in the payload.
    pub stride: u32,
    /// One of [`pixel_format`].
    pub pixel_format: u32,
    /// Camera index in the rig.
    pub camera: u32,
    /// [`frame_flags`] bits (1 = the source marked this frame bad, e.g. an unreadable file;
    /// the payload is then not an image).
    pub flags: u32,
    pub trace: Trace,
}

/// Frame flags.
pub mod frame_flags {
    /// The source could not produce this frame; the payload is empty.
    pub const SOURCE_ERROR: u32 = 1;
    /// The last frame of a finite source (replay): downstream may finish after it.
    pub const END_OF_STREAM: u32 = 2;
    /// A good frame whose colours were carried at half resolution (a 4:2:0 or 4:2:2 JPEG file,
    /// a decoded video stream): its hue is coarser than its luma, and the extractor weighs it
    /// so. Not an error: the payload is the image.
    pub const CHROMA_SUBSAMPLED: u32 = 4;
}

/// One attitude sample, already mapped to `R_sg` (global_from_hull) by the attitude node:
/// signs, mounting and reference attitude applied.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("plumb::AttitudeSample")]
pub struct AttitudeSample {
    pub seq: u64,
    /// Sample time on the run clock, ns (sensor time, or arrival minus latency).
    pub t_ns: i64,
    /// `R_sg` as a unit quaternion `[w, x, y, z]`.
    pub global_from_hull_wxyz: [f64; 4],
    /// The same rotation as Euler angles (paper Eq. 6), degrees, for display and logs.
    pub roll_deg: f64,
    pub pitch_deg: f64,
    pub yaw_deg: f64,
    /// Heave, mm, positive up (NaN when the source has none).
    pub heave_mm: f64,
    /// [`attitude_flags`] bits; 0 = a full attitude.
    pub flags: u32,
    pub _pad: u32,
    pub trace: Trace,
}

/// Bits of [`AttitudeSample::flags`].
pub mod attitude_flags {
    /// The sensor gave no heading (TSS1 without a gyro compass): yaw is 0, so the global frame's
    /// X axis is the hull's heading, not a geographic direction.
    pub const NO_HEADING: u32 = 1;
}

/// Bytes of a status detail text (UTF-8, NUL-padded).
pub const DETAIL_LEN: usize = 64;

/// Status of a per-camera axis observation; `detail` says what failed.
pub mod axis_status {
    pub const OK: u32 = 0;
    /// No pile in the frame: no two edges that bound one cylinder, or too few edge points.
    pub const PILE_NOT_FOUND: u32 = 1;
    /// Edges were found but fail a check: residuals, coverage of the height, straightness, one
    /// cylinder over the whole height, agreement with the recent frames.
    pub const POOR_FIT: u32 = 2;
    /// The frame could not be read (bad header, truncated payload, source error).
    pub const BAD_FRAME: u32 = 3;
    /// Not an observation: the camera's source has ended (replay); nothing follows.
    pub const END_OF_STREAM: u32 = 100;
}

/// The axis plane seen by one camera: the plane through its optical centre that contains the
/// pile's axis, in the hull frame, with the quality of the fit that produced it.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("plumb::AxisObservation")]
pub struct AxisObservation {
    pub seq: u64,
    /// Exposure mid-time of the frame, run clock, ns.
    pub exposure_ns: i64,
    pub camera: u32,
    /// One of [`axis_status`].
    pub status: u32,
    /// Unit normal of the axis plane in the hull frame.
    pub plane_normal_hull: [f64; 3],
    /// Covariance of `plane_normal_hull` (row-major 3×3), from the edge-fit covariances.
    pub plane_normal_cov: [f64; 9],
    /// The two silhouette edges as lines `a·u + b·v + c = 0` in undistorted pixels.
    pub edge_lines: [[f64; 3]; 2],
    /// Where each edge's fit holds: `[u₀, v₀, u₁, v₁]`, its line's points at its first and last
    /// inliers, undistorted pixels (all 0: not known, take the whole frame).
    pub edge_ends: [[f64; 4]; 2],
    /// How each edge's fitted line moves when its points move across by `x²` px, x the way
    /// along the edge from `x0` (rows, or columns of a camera on its side; undistorted pixels):
    /// `[x0, Δ at x0, Δ per px of x]` (all 0: not known).
    pub edge_bows: [[f64; 3]; 2],
    /// Edge points used by the two fits, together.
    pub inliers: u32,
    /// Edge points found before outlier rejection.
    pub candidates: u32,
    /// RMS residual of the edge fits, px.
    pub residual_rms_px: f64,
    /// Median grey-level (or colour-distance) step across the edges.
    pub edge_contrast: f64,
    /// Apparent half-width of the pile, radians: half the angle between the two tangent planes
    /// (with the distance to the axis, it gives the pile's radius).
    pub half_angle_rad: f64,
    /// Fraction of the silhouette's rows with edge points on both sides (0–1).
    pub coverage: f64,
    /// What failed when `status` is not OK (fixed text, see [`text_of`]).
    pub detail: [u8; DETAIL_LEN],
    pub trace: Trace,
}

/// Status of a pile measurement (INTERFACES.md §5 names these strings; `docs/STATUS.md` says
/// what each means and what the crew should do). Only `OK` carries angles.
pub mod measurement_status {
    pub const OK: u32 = 0;
    /// Attitude samples exist, but none within `attitude_stale_ms` of the exposure.
    pub const ATTITUDE_STALE: u32 = 1;
    /// The attitude is from one side of the exposure only (the sample after it did not come).
    pub const ATTITUDE_EXTRAPOLATED: u32 = 2;
    /// The two axis planes meet at too small an angle to intersect reliably.
    pub const DEGENERATE_GEOMETRY: u32 = 3;
    /// No frame of camera `status_camera` was paired with the other's.
    pub const CAMERA_LOST: u32 = 4;
    /// No attitude sample at all.
    pub const NO_ATTITUDE: u32 = 5;
    /// Camera `status_camera` saw no pile.
    pub const PILE_NOT_FOUND: u32 = 6;
    /// Camera `status_camera` found edges that fail a check.
    pub const POOR_FIT: u32 = 7;
    /// Camera `status_camera`'s frame could not be read.
    pub const BAD_FRAME: u32 = 8;
    /// The cameras disagree: the pile's radius implied by each camera differs (or differs from
    /// the configured diameter), or an axis plane misses the other camera's view of the pile.
    pub const INCONSISTENT_CAMERAS: u32 = 9;
    /// The pile's implied radius, or its axis's place, jumped against the recent measurements.
    pub const INCONSISTENT_FRAMES: u32 = 10;
    /// Every check passed, but σ is over the fusion node's `max_sigma_deg`: too imprecise to act on.
    pub const IMPRECISE: u32 = 11;
    /// Not a measurement: every camera's source has ended and fusion has flushed; nothing
    /// follows. The sink finishes the run on it.
    pub const END_OF_STREAM: u32 = 100;

    /// Every status a measurement can carry, for docs and tests.
    pub const ALL: [u32; 12] = [
        OK,
        ATTITUDE_STALE,
        ATTITUDE_EXTRAPOLATED,
        DEGENERATE_GEOMETRY,
        CAMERA_LOST,
        NO_ATTITUDE,
        PILE_NOT_FOUND,
        POOR_FIT,
        BAD_FRAME,
        INCONSISTENT_CAMERAS,
        INCONSISTENT_FRAMES,
        IMPRECISE,
    ];

    /// The status as written in `measurements.jsonl` (INTERFACES.md §5); `camera` names the
    /// camera at fault for the per-camera statuses (`pile_not_found:left`).
    pub fn name(status: u32, camera: Option<&str>) -> String {
        let cam = camera.unwrap_or("?");
        match status {
            OK => "ok".into(),
            ATTITUDE_STALE => "attitude_stale".into(),
            NO_ATTITUDE => "no_attitude".into(),
            ATTITUDE_EXTRAPOLATED => "attitude_extrapolated".into(),
            DEGENERATE_GEOMETRY => "degenerate_geometry".into(),
            CAMERA_LOST => format!("camera_lost:{cam}"),
            PILE_NOT_FOUND => format!("pile_not_found:{cam}"),
            POOR_FIT => format!("poor_fit:{cam}"),
            BAD_FRAME => format!("bad_frame:{cam}"),
            INCONSISTENT_CAMERAS => "inconsistent_cameras".into(),
            INCONSISTENT_FRAMES => "inconsistent_frames".into(),
            IMPRECISE => "imprecise".into(),
            END_OF_STREAM => "end_of_stream".into(),
            other => format!("unknown_status_{other}"),
        }
    }

    /// Whether the status names a camera.
    pub fn per_camera(status: u32) -> bool {
        matches!(status, CAMERA_LOST | PILE_NOT_FOUND | POOR_FIT | BAD_FRAME)
    }
}

/// Bits of [`PileMeasurement::flags`].
pub mod measurement_flags {
    /// The attitude had no heading: azimuth, roll and pitch are relative to the hull's heading
    /// (`"azimuth_reference": "hull"` in JSON), not to the global frame; verticality and
    /// inclination do not depend on it.
    pub const NO_HEADING: u32 = 1;
    /// A rig of three or more cameras measured without one of them: its observation failed, or
    /// its plane did not meet the others' axis ([`super::CameraQuality::used`] says which).
    pub const CAMERAS_LEFT_OUT: u32 = 2;
    /// The tolerance alarm is raised: the last measured inclination was outside `[tolerance]`
    /// (with hysteresis). It stays raised through measurements without angles, until one is
    /// back within.
    pub const ALARM: u32 = 4;
}

/// [`PileMeasurement::tolerance`]: where the inclination lies against `[tolerance]`.
pub mod tolerance_band {
    /// No angles (the measurement is not ok).
    pub const NONE: u32 = 0;
    pub const WITHIN: u32 = 1;
    /// Past `near_deg`, within `inclination_deg`.
    pub const NEAR: u32 = 2;
    /// Past `inclination_deg`.
    pub const OUTSIDE: u32 = 3;

    /// As written in `measurements.jsonl` (`null` for `NONE`).
    pub fn name(band: u32) -> Option<&'static str> {
        match band {
            WITHIN => Some("within"),
            NEAR => Some("near"),
            OUTSIDE => Some("outside"),
            _ => None,
        }
    }
}

impl Default for AxisObservation {
    fn default() -> Self {
        Self {
            seq: 0,
            exposure_ns: 0,
            camera: 0,
            status: axis_status::OK,
            plane_normal_hull: [0.0; 3],
            plane_normal_cov: [0.0; 9],
            edge_lines: [[0.0; 3]; 2],
            edge_ends: [[0.0; 4]; 2],
            edge_bows: [[0.0; 3]; 2],
            inliers: 0,
            candidates: 0,
            residual_rms_px: 0.0,
            edge_contrast: 0.0,
            half_angle_rad: 0.0,
            coverage: 0.0,
            detail: [0; DETAIL_LEN],
            trace: Trace::default(),
        }
    }
}

/// Per-camera quality carried into the measurement.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
pub struct CameraQuality {
    pub residual_rms_px: f64,
    pub inliers: u32,
    /// The camera's [`axis_status`], or `u32::MAX` when no observation was paired.
    pub status: u32,
    /// Sequence number of the camera's frame (`u64::MAX` when none was paired).
    pub frame_seq: u64,
    /// The observation's coverage of the silhouette's height (0–1).
    pub coverage: f64,
    /// The pile's radius this camera implies, mm (NaN when not computed).
    pub radius_mm: f64,
    /// 1 when the camera's plane went into the axis, 0 when it was left out (or none was paired).
    pub used: u32,
    pub _pad: u32,
    /// The observation's `detail`: what failed, when it is not OK, or why an ok observation was
    /// left out.
    pub detail: [u8; DETAIL_LEN],
}

impl Default for CameraQuality {
    fn default() -> Self {
        Self {
            residual_rms_px: 0.0,
            inliers: 0,
            status: 0,
            frame_seq: 0,
            coverage: 0.0,
            radius_mm: f64::NAN,
            used: 0,
            _pad: 0,
            detail: [0; DETAIL_LEN],
        }
    }
}

/// Room for the cameras of one rig (a rig has 2 to this many).
pub const MAX_CAMERAS: usize = 4;

/// A fused pile measurement.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("plumb::PileMeasurement")]
pub struct PileMeasurement {
    pub seq: u64,
    /// Exposure mid-time of the frame pair, run clock, ns.
    pub t_ns: i64,
    /// One of [`measurement_status`].
    pub status: u32,
    /// For the per-camera statuses: the camera index at fault.
    pub status_camera: u32,
    /// [`measurement_flags`] bits.
    pub flags: u32,
    /// Where the inclination lies against `[tolerance]`: one of [`tolerance_band`] (`NONE`
    /// when the measurement has no angles). The alarm itself is [`measurement_flags::ALARM`].
    pub tolerance: u32,
    pub verticality_deg: f64,
    pub roll_deg: f64,
    pub pitch_deg: f64,
    pub inclination_deg: f64,
    pub azimuth_deg: f64,
    /// Unit pile axis, upward, global frame.
    pub axis_global: [f64; 3],
    /// Unit pile axis, hull frame (same orientation before R_sg).
    pub axis_hull: [f64; 3],
    /// The axis line's point nearest the hull origin, hull frame, mm: where the pile stands
    /// relative to the vessel.
    pub axis_point_hull_mm: [f64; 3],
    /// 1σ of the verticality, degrees.
    pub sigma_deg: f64,
    /// 1σ of the azimuth (the lean's direction), degrees: the axis's uncertainty across its
    /// lean over the lean itself, so it grows as the pile nears vertical (capped at 180°: any
    /// direction).
    pub azimuth_sigma_deg: f64,
    /// The attitude used (R_sg as Euler), degrees.
    pub attitude_deg: [f64; 3],
    /// Verticality, roll and pitch, degrees, as a "latest sample" fusion would have given them
    /// (the newest attitude sample that had arrived at the exposure; no interpolation, no
    /// latency correction): the comparison that shows what alignment in time is worth.
    pub latest_sample_deg: [f64; 3],
    pub cameras: [CameraQuality; MAX_CAMERAS],
    /// What failed when `status` is not OK (fixed text, see [`text_of`]).
    pub detail: [u8; DETAIL_LEN],
    pub trace: Trace,
}

impl Default for PileMeasurement {
    fn default() -> Self {
        Self {
            seq: 0,
            t_ns: 0,
            status: measurement_status::OK,
            status_camera: 0,
            flags: 0,
            tolerance: tolerance_band::NONE,
            verticality_deg: 0.0,
            roll_deg: 0.0,
            pitch_deg: 0.0,
            inclination_deg: 0.0,
            azimuth_deg: 0.0,
            axis_global: [0.0; 3],
            axis_hull: [0.0; 3],
            axis_point_hull_mm: [f64::NAN; 3],
            sigma_deg: 0.0,
            azimuth_sigma_deg: 0.0,
            attitude_deg: [0.0; 3],
            latest_sample_deg: [0.0; 3],
            cameras: [CameraQuality::default(); MAX_CAMERAS],
            detail: [0; DETAIL_LEN],
            trace: Trace::default(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fixed_text_cuts_at_a_char_boundary() {
        let t: [u8; 4] = fixed_text("aé€");
        assert_eq!(text_of(&t), "aé");
        assert_eq!(text_of(&fixed_text::<8>("plumb")), "plumb");
    }

    #[test]
    fn trace_appends_merges_and_counts_overflow() {
        let mut a = Trace::default();
        a.push(Stage::Camera, 0, 10, 20);
        a.push(Stage::Axis, 0, 30, 40);
        let mut b = Trace::default();
        b.push(Stage::Camera, 1, 11, 21);
        b.extend(&a);
        assert_eq!(b.len, 3);
        assert_eq!(b.find(Stage::Axis, 0).map(|s| s.end_mono_ns), Some(40));
        assert!(b.find(Stage::Axis, 1).is_none());
        for _ in 0..MAX_STAMPS + 2 {
            b.push(Stage::Fusion, NO_CAMERA, 0, 0);
        }
        assert_eq!(b.len as usize, MAX_STAMPS);
        assert_eq!(b.overflow, 5);
        // A corrupt length is clamped.
        b.len = 1000;
        assert_eq!(b.iter().count(), MAX_STAMPS);
    }

    #[test]
    fn service_names_follow_the_contract() {
        assert_eq!(names::frames("left"), "plumb/left/frames");
        assert_eq!(names::axis("right"), "plumb/right/axis");
    }
}
