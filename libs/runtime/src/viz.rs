//! Rerun logging off the hot path: a node hands closures to its own logging thread through a
//! bounded queue; when the queue is full the call is dropped and counted, never waited for.
//! Every node of a run logs with the same application and recording id (the launcher chooses
//! it), to `OUT/rerun/<node>.rrd` and/or a live viewer, so the files open as one recording.
//!
//! Entity layout (one tree across processes):
//! - `world` (global frame, Z up, mm) · `world/hull` (the hull's pose, from attitude) ·
//!   `world/hull/<camera>` (pinhole at the camera's pose, images shrunk by `image_scale`) ·
//!   `world/hull/<camera>/image` (frames) · `…/image/edges`, `…/image/lines` (axis extraction)
//! - `world/hull/axis`, `world/axis` (the pile's axis in hull and global frames),
//!   `world/hull/planes/<camera>` (the axis planes)
//! - `series/*` (angles and their tolerance band), `attitude/*`, `quality/<camera>/*`,
//!   `latency/<node>_ms`, `drops/<node>/*`, `log/status`.

use crate::config::{NodeSpec, PipelineConfig, RerunSettings, Tolerance};
use crossbeam::channel::{bounded, Sender, TrySendError};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;

pub use rerun;
use rerun::RecordingStream;

/// The application id of every plumb recording.
pub const APP_ID: &str = "plumb";
/// The recording id the launcher hands to its nodes.
pub const RECORDING_ID_ENV: &str = "PLUMB_RERUN_RECORDING_ID";
/// A live viewer's URL the launcher hands to its nodes (`plumb run --viewer`).
pub const VIEWER_ENV: &str = "PLUMB_RERUN_VIEWER";
/// Set to `0` to switch logging off for a run (`plumb run --no-rerun`).
pub const ENABLED_ENV: &str = "PLUMB_RERUN";

type Job = Box<dyn FnOnce(&RecordingStream) -> Result<(), rerun::RecordingStreamError> + Send>;

/// A node's Rerun logger. Cheap to call: a disabled logger does nothing, an enabled one queues
/// the closure for its thread.
pub struct Viz {
    tx: Option<Sender<Job>>,
    thread: Option<std::thread::JoinHandle<()>>,
    dropped: Arc<AtomicU64>,
    queued: Arc<AtomicU64>,
    stats_path: Option<PathBuf>,
    node: String,
    camera: Option<String>,
    /// What to log, from `[rerun]`.
    pub settings: RerunSettings,
    /// `[tolerance]`, for the bands drawn on the series and the bullseye.
    pub tolerance: Tolerance,
}

impl std::fmt::Debug for Viz {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Viz").field("node", &self.node).field("enabled", &self.enabled()).finish()
    }
}

/// The sinks of a run: where a node's (or the launcher's) stream goes.
#[derive(Debug, Clone, PartialEq)]
pub struct Sinks {
    pub file: Option<PathBuf>,
    pub viewer: Option<String>,
}

impl Sinks {
    /// The sinks of `node` in this run (the environment of the launcher overrides the file).
    pub fn of(cfg: &PipelineConfig, node: &str, out: &Path) -> Option<Self> {
        let r = &cfg.rerun;
        if !r.enabled || std::env::var(ENABLED_ENV).is_ok_and(|v| v == "0") {
            return None;
        }
        let viewer = std::env::var(VIEWER_ENV).ok().filter(|v| !v.is_empty()).or_else(|| r.viewer.clone());
        // A node started again within the run writes a file of its own beside the first
        // (`<node>.restart<N>.rrd`, the same recording), so what it logged before is kept.
        let name = match crate::env::restarts() {
            0 => format!("{node}.rrd"),
            n => format!("{node}.restart{n}.rrd"),
        };
        let file = r.files.then(|| out.join("rerun").join(name));
        (file.is_some() || viewer.is_some()).then_some(Self { file, viewer })
    }

    /// A recording stream to these sinks, with the run's recording id.
    pub fn open(&self, recording_id: &str) -> Result<RecordingStream, String> {
        let builder = rerun::RecordingStreamBuilder::new(APP_ID).recording_id(recording_id.to_string());
        if let Some(dir) = self.file.as_ref().and_then(|f| f.parent()) {
            std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
        }
        // No footer: the SDK builds a file's footer (an index of every chunk) in memory for the
        // file's whole life, which grows by hundreds of MiB an hour at camera rate
        // (rerun-io/rerun#12623); a pile is driven for hours. The file is still a whole
        // recording, read in order; `rerun rrd optimize` adds the index afterwards.
        let file_sink = |file: &PathBuf| {
            let options = rerun::sink::FileSinkOptions { write_footer: false };
            rerun::sink::FileSink::with_options(file, options).map_err(|e| format!("{}: {e}", file.display()))
        };
        let rec = match (&self.file, &self.viewer) {
            (Some(file), Some(url)) => {
                let uri = url.parse().map_err(|e| format!("viewer {url}: {e}"))?;
                builder.set_sinks((rerun::sink::GrpcSink::new(uri), file_sink(file)?))
            }
            (Some(file), None) => builder.set_sinks((file_sink(file)?,)),
            (None, Some(url)) => builder.connect_grpc_opts(url.clone()),
            (None, None) => return Err("no sink".into()),
        };
        rec.map_err(|e| format!("rerun: {e}"))
    }
}

/// The entity of a camera: its pinhole at its pose in the hull, the parent of its images.
pub fn camera_entity(camera: &str) -> String {
    format!("world/hull/{camera}")
}

/// The recording id of this run: the launcher's, or a fresh one for a node run alone.
pub fn recording_id() -> String {
    std::env::var(RECORDING_ID_ENV).ok().filter(|v| !v.is_empty()).unwrap_or_else(new_recording_id)
}

/// A recording id unique to this host and moment.
pub fn new_recording_id() -> String {
    format!("plumb-{}-{}", crate::clock::run_clock_ns(), std::process::id())
}

/// The nice value of a node's logging threads (the node's own threads run at 0): on a busy host
/// the scheduler gives the measurement the CPU first.
const LOGGING_NICE: i32 = 10;

impl Viz {
    /// A logger that does nothing.
    pub fn disabled(node: &str) -> Self {
        Self::off(node, None, RerunSettings::default(), Tolerance::default())
    }

    fn off(node: &str, camera: Option<String>, settings: RerunSettings, tolerance: Tolerance) -> Self {
        Self {
            tx: None,
            thread: None,
            dropped: Arc::default(),
            queued: Arc::default(),
            stats_path: None,
            node: node.to_string(),
            camera,
            settings,
            tolerance,
        }
    }

    /// The logger of a node: its thread, stream and sinks. Logging is an aid, never a reason
    /// to stop: a sink that cannot be opened is warned about and logging is off.
    pub fn start(cfg: &PipelineConfig, spec: &NodeSpec, out: &Path) -> Self {
        let node = spec.name.as_str();
        let disabled = || Self::off(node, spec.camera.clone(), cfg.rerun.clone(), cfg.tolerance);
        let Some(sinks) = Sinks::of(cfg, node, out) else { return disabled() };
        let (tx, rx) = bounded::<Job>(cfg.rerun.queue);
        let dropped = Arc::new(AtomicU64::new(0));
        let queued = Arc::new(AtomicU64::new(0));
        let (d, name, id) = (dropped.clone(), node.to_string(), recording_id());
        let stats_path = sinks.file.as_ref().map(|f| f.with_extension("stats.json"));
        let (opened_tx, opened_rx) = bounded::<Result<(), String>>(1);
        let thread = std::thread::Builder::new().name(format!("{node}-rerun")).spawn(move || {
            // Logging must not take the CPU from the measurement: this thread, and the threads
            // the Rerun SDK starts as the stream opens (they inherit it), run at a lower
            // priority than the node's own.
            let _ = rustix::process::setpriority_process(None, LOGGING_NICE);
            let rec = match sinks.open(&id) {
                Ok(rec) => {
                    let _ = opened_tx.send(Ok(()));
                    rec
                }
                Err(e) => {
                    let _ = opened_tx.send(Err(e));
                    return;
                }
            };
            let mut failed = 0u64;
            let mut last_dropped = u64::MAX;
            for job in rx {
                if let Err(e) = job(&rec) {
                    failed += 1;
                    if failed.is_power_of_two() {
                        tracing::warn!(node = %name, "rerun: {e} ({failed} log calls failed)");
                    }
                }
                // The logger's own drops, as a series beside the stage's.
                let now = d.load(Ordering::Relaxed);
                if now != last_dropped {
                    last_dropped = now;
                    let _ = rec.log(format!("drops/{name}/rerun"), &rerun::Scalars::single(now as f64));
                }
            }
            rec.flush_blocking().ok();
        });
        match opened_rx.recv() {
            Ok(Ok(())) => {}
            Ok(Err(e)) => {
                tracing::warn!(node, "Rerun logging is off: {e}");
                return disabled();
            }
            Err(_) => {}
        }
        match thread {
            Ok(handle) => Self {
                tx: Some(tx),
                thread: Some(handle),
                dropped,
                queued,
                stats_path,
                node: node.to_string(),
                camera: spec.camera.clone(),
                settings: cfg.rerun.clone(),
                tolerance: cfg.tolerance,
            },
            Err(e) => {
                tracing::warn!(node, "Rerun logging is off: no thread: {e}");
                disabled()
            }
        }
    }

    pub fn enabled(&self) -> bool {
        self.tx.is_some()
    }

    pub fn node(&self) -> &str {
        &self.node
    }

    /// The entity of this node's camera (per-camera nodes): `world/hull/<camera>`.
    pub fn camera_entity(&self) -> String {
        camera_entity(self.camera.as_deref().unwrap_or("camera"))
    }

    /// Whether a log call now would be queued (lets a caller skip preparing data that would
    /// be dropped, such as a shrunk image).
    pub fn has_room(&self) -> bool {
        self.tx.as_ref().is_some_and(|tx| !tx.is_full())
    }

    /// Queues `job` for the logging thread; a full queue drops it (counted).
    pub fn log(&self, job: impl FnOnce(&RecordingStream) -> Result<(), rerun::RecordingStreamError> + Send + 'static) {
        let Some(tx) = &self.tx else { return };
        match tx.try_send(Box::new(job)) {
            Ok(()) => {
                self.queued.fetch_add(1, Ordering::Relaxed);
            }
            Err(TrySendError::Full(_)) | Err(TrySendError::Disconnected(_)) => {
                self.dropped.fetch_add(1, Ordering::Relaxed);
            }
        }
    }

    /// Like [`Viz::log`], on the `frame` (sequence) and `exposure` (time) timelines.
    pub fn log_at(
        &self,
        seq: u64,
        exposure_ns: i64,
        job: impl FnOnce(&RecordingStream) -> Result<(), rerun::RecordingStreamError> + Send + 'static,
    ) {
        self.log(move |rec| {
            set_time(rec, seq, exposure_ns);
            job(rec)
        });
    }

    /// Log calls dropped so far because the queue was full.
    pub fn dropped(&self) -> u64 {
        self.dropped.load(Ordering::Relaxed)
    }

    /// Drains the queue, flushes the sinks and writes `OUT/rerun/<node>.stats.json`.
    pub fn finish(mut self) {
        self.tx = None;
        if let Some(t) = self.thread.take() {
            if t.join().is_err() {
                tracing::warn!(node = %self.node, "the Rerun logging thread failed");
            }
        }
        if let Some(path) = &self.stats_path {
            let stats = serde_json::json!({
                "node": self.node,
                "logged": self.queued.load(Ordering::Relaxed),
                "dropped": self.dropped.load(Ordering::Relaxed),
            });
            if let Err(e) = std::fs::write(path, stats.to_string()) {
                tracing::warn!(node = %self.node, "{}: {e}", path.display());
            }
        }
    }
}

impl Drop for Viz {
    fn drop(&mut self) {
        self.tx = None;
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// Sets the `frame` and `exposure` timelines of the calling thread's log calls.
pub fn set_time(rec: &RecordingStream, seq: u64, exposure_ns: i64) {
    rec.set_time_sequence("frame", seq as i64);
    rec.set_timestamp_nanos_since_epoch("exposure", exposure_ns);
}

/// A decimated frame for logging: pixels, width, height, and 1 (grey) or 3 (RGB) channels.
pub type Decimated = (Vec<u8>, usize, usize, usize);

/// A frame decimated by `scale` per side (the centre pixel of each block), for logging. It reads
/// one pixel in `scale²`, so it is cheap enough to run beside the frame's own work; the
/// smoothing a box filter would add is not worth reading every pixel. RGB stays RGB; a Bayer
/// mosaic becomes RGB from the 2×2 cell at each block's centre.
pub fn decimate_frame(
    src: &[u8],
    (width, height, stride): (usize, usize, usize),
    format: u32,
    scale: usize,
) -> Decimated {
    use plumb_shm_types::pixel_format::*;
    let s = scale.max(1);
    let (w, h) = (width / s, height / s);
    let at = |x: usize, y: usize| src.get(y * stride + x).copied().unwrap_or(0);
    match format {
        RGB8 => {
            let mut out = Vec::with_capacity(3 * w * h);
            for y in 0..h {
                for x in 0..w {
                    let (u, v) = (x * s + s / 2, y * s + s / 2);
                    out.extend_from_slice(&[at(3 * u, v), at(3 * u + 1, v), at(3 * u + 2, v)]);
                }
            }
            (out, w, h, 3)
        }
        BAYER_RG8 | BAYER_BG8 | BAYER_GR8 | BAYER_GB8 => {
            // The colour of each cell position, row-major: 0 = R, 1 = G, 2 = B.
            let cell: [usize; 4] = match format {
                BAYER_RG8 => [0, 1, 1, 2],
                BAYER_BG8 => [2, 1, 1, 0],
                BAYER_GR8 => [1, 0, 2, 1],
                _ => [1, 2, 0, 1],
            };
            let mut out = Vec::with_capacity(3 * w * h);
            for y in 0..h {
                for x in 0..w {
                    let (u, v) = ((x * s + s / 2) & !1, (y * s + s / 2) & !1);
                    let mut rgb = [0u16; 3];
                    let mut n = [0u16; 3];
                    for (i, c) in cell.iter().enumerate() {
                        rgb[*c] += u16::from(at(u + i % 2, v + i / 2));
                        n[*c] += 1;
                    }
                    out.extend((0..3).map(|c| (rgb[c] / n[c].max(1)) as u8));
                }
            }
            (out, w, h, 3)
        }
        _ => {
            let mut out = Vec::with_capacity(w * h);
            for y in 0..h {
                let row = (y * s + s / 2) * stride;
                out.extend((0..w).map(|x| src.get(row + x * s + s / 2).copied().unwrap_or(0)));
            }
            (out, w, h, 1)
        }
    }
}

/// Logs an image (grey or RGB): raw, or JPEG at `quality` (1–100), encoded here, on the
/// logging thread.
pub fn log_image(
    rec: &RecordingStream,
    entity: &str,
    (pixels, w, h, channels): Decimated,
    quality: u8,
) -> Result<(), rerun::RecordingStreamError> {
    let (colour, model) = if channels == 3 {
        (image::ExtendedColorType::Rgb8, rerun::ColorModel::RGB)
    } else {
        (image::ExtendedColorType::L8, rerun::ColorModel::L)
    };
    if quality > 0 {
        let mut jpeg = Vec::new();
        let encoded = image::codecs::jpeg::JpegEncoder::new_with_quality(&mut jpeg, quality)
            .encode(&pixels, w as u32, h as u32, colour);
        if encoded.is_ok() {
            return rec
                .log(entity, &rerun::EncodedImage::from_file_contents(jpeg).with_media_type(rerun::MediaType::JPEG));
        }
    }
    rec.log(
        entity,
        &rerun::Image::from_color_model_and_bytes(pixels, [w as u32, h as u32], model, rerun::ChannelDatatype::U8),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn decimating_takes_each_blocks_centre() {
        let src: Vec<u8> = (0..16).map(|i| (i * 10) as u8).collect();
        let (out, w, h, _) = decimate_frame(&src, (4, 4, 4), plumb_shm_types::pixel_format::GRAY8, 2);
        assert_eq!((w, h), (2, 2));
        // Block (0,0)'s centre pixel is (1,1) = index 5; block (1,1)'s is (3,3) = 15.
        assert_eq!(out, vec![50, 70, 130, 150]);
    }

    #[test]
    fn a_disabled_logger_does_nothing_and_a_full_queue_counts_drops() {
        let v = Viz::disabled("x");
        v.log(|_| Ok(()));
        assert_eq!(v.dropped(), 0);
        assert!(!v.has_room());
        // A queue nobody drains: the second call is dropped and counted.
        let (tx, rx) = bounded::<Job>(1);
        let v = Viz {
            tx: Some(tx),
            thread: None,
            dropped: Arc::default(),
            queued: Arc::default(),
            stats_path: None,
            node: "y".into(),
            camera: None,
            settings: RerunSettings::default(),
            tolerance: Tolerance::default(),
        };
        v.log(|_| Ok(()));
        v.log(|_| Ok(()));
        assert_eq!(v.dropped(), 1);
        drop(rx);
    }
}
