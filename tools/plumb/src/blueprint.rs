//! The launcher's part of a run's Rerun recording: one recording id for every node, old files
//! of an earlier run cleared, and the default layout (blueprint) of the views.

use plumb_runtime::viz::{self, rerun, Sinks};
use plumb_runtime::PipelineConfig;
use rerun::blueprint::{
    Blueprint, BlueprintActivation, Horizontal, Spatial2DView, Spatial3DView, TimeSeriesView, Vertical,
};
use std::path::Path;

/// Chooses the run's recording id (the one in the environment, if a caller set it), clears
/// `OUT/rerun/` of an earlier run's files, and writes the blueprint. Returns the id, or `None`
/// when Rerun is off for this run.
pub fn prepare(cfg: &PipelineConfig, out: &Path) -> Option<String> {
    let sinks = Sinks::of(cfg, "blueprint", out)?;
    let dir = out.join("rerun");
    if let Ok(entries) = std::fs::read_dir(&dir) {
        for e in entries.flatten() {
            let name = e.file_name().to_string_lossy().into_owned();
            if name.ends_with(".rrd") || name.ends_with(".stats.json") {
                let _ = std::fs::remove_file(e.path());
            }
        }
    }
    let id = std::env::var(viz::RECORDING_ID_ENV).ok().filter(|v| !v.is_empty()).unwrap_or_else(viz::new_recording_id);
    match sinks.open(&id) {
        Ok(rec) => {
            if let Err(e) = layout(cfg).send(&rec, BlueprintActivation::default()) {
                tracing::warn!("rerun blueprint: {e}");
            }
            rec.flush_blocking().ok();
        }
        Err(e) => tracing::warn!("rerun: {e}"),
    }
    Some(id)
}

/// The default layout: the cameras' images with their fits on the left, the 3-D scene in the
/// middle, the series on the right.
fn layout(cfg: &PipelineConfig) -> Blueprint {
    let cameras: Vec<_> = cfg
        .rig
        .cameras
        .iter()
        .map(|(name, _)| Spatial2DView::new(format!("camera {name}")).with_origin(viz::camera_entity(name)).into())
        .collect();
    let series = |name: &str, origin: &str| TimeSeriesView::new(name).with_origin(origin).into();
    Blueprint::new(Horizontal::new([
        Vertical::new(cameras).into(),
        Spatial3DView::new("pile, planes and cameras").with_origin("world").into(),
        Vertical::new([
            series("verticality (°) and tolerance", "series/verticality"),
            series("inclination (°), σ and tolerance", "series/inclination"),
            series("roll, pitch of the pile (°)", "series/roll_pitch"),
            series("vessel attitude", "attitude"),
            series("latency per stage (ms)", "latency"),
            series("drops", "drops"),
        ])
        .into(),
    ]))
}
