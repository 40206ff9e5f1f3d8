//! The launcher's part of a run's Rerun recording: one recording id for every node, old files
//! of an earlier run cleared, and the default layout (blueprint) of the views.

use plumb_runtime::viz::{self, rerun, Sinks};
use plumb_runtime::PipelineConfig;
use rerun::blueprint::components::{PanelState, PlayState};
use rerun::blueprint::{
    Blueprint, BlueprintActivation, BlueprintPanel, Horizontal, SelectionPanel, Spatial2DView, Spatial3DView, Tabs,
    TextDocumentView, TextLogView, TimePanel, TimeSeriesView, Vertical,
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
            if let Err(e) = rec.send_recording_name(recording_name(cfg, out)) {
                tracing::warn!("rerun recording name: {e}");
            }
            if let Err(e) = layout(cfg).send(&rec, BlueprintActivation::default()) {
                tracing::warn!("rerun blueprint: {e}");
            }
            rec.flush_blocking().ok();
        }
        Err(e) => tracing::warn!("rerun: {e}"),
    }
    Some(id)
}

/// The recording's name, as the viewer lists it: the pipeline, the output folder and the
/// run's start (UTC).
fn recording_name(cfg: &PipelineConfig, out: &Path) -> String {
    let file = |p: &Path| p.file_name().map_or_else(|| p.display().to_string(), |n| n.to_string_lossy().into_owned());
    let secs = plumb_runtime::clock::run_clock_ns().div_euclid(1_000_000_000);
    let (days, day) = (secs.div_euclid(86_400), secs.rem_euclid(86_400));
    let (y, m, d) = civil_from_days(days);
    format!("plumb {} → {} {y:04}-{m:02}-{d:02} {:02}:{:02} UTC", file(&cfg.path), file(out), day / 3600, day / 60 % 60)
}

/// The proleptic Gregorian date of a day count from 1970-01-01 (H. Hinnant's algorithm).
fn civil_from_days(z: i64) -> (i64, u32, u32) {
    let z = z + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = (doy - (153 * mp + 2) / 5 + 1) as u32;
    let m = if mp < 10 { mp + 3 } else { mp - 9 } as u32;
    (yoe + era * 400 + i64::from(m <= 2), m, d)
}

/// The default layout, two tabs. **operator**: the state at a glance (lamp, readout, bullseye),
/// each camera's latest image with its edges and axis, the 3-D view of the pile and cameras,
/// and the inclination against its tolerance. **engineer**: the angles and the attitude, the
/// latency per stage and hop, the drops, and the log.
fn layout(cfg: &PipelineConfig) -> Blueprint {
    let cameras: Vec<_> = cfg
        .rig
        .cameras
        .iter()
        .map(|(name, _)| Spatial2DView::new(format!("camera {name}")).with_origin(viz::camera_entity(name)).into())
        .collect();
    let series = |name: &str, origin: &str| TimeSeriesView::new(name).with_origin(origin).into();
    let operator = Horizontal::new([
        Vertical::new([
            Spatial2DView::new("state").with_origin("operator/lamp").into(),
            TextDocumentView::new("readout").with_origin("operator/readout").into(),
            Spatial2DView::new("where the top leans (m°)").with_origin("operator/bullseye").into(),
        ])
        .with_row_shares([1.0, 1.5, 2.5])
        .into(),
        Horizontal::new(cameras).into(),
        Vertical::new([
            Spatial3DView::new("pile and cameras").with_origin("world").into(),
            series("inclination (°) and tolerance", "series/inclination"),
        ])
        .with_row_shares([1.5, 1.0])
        .into(),
    ])
    .with_column_shares([1.0, 1.1, 1.3])
    .with_name("operator");
    let engineer = Horizontal::new([
        Vertical::new([
            series("verticality (°)", "series/verticality"),
            series("roll, pitch of the pile (°)", "series/roll_pitch"),
            series("vessel attitude (°)", "attitude"),
        ])
        .into(),
        Vertical::new([series("latency per stage and hop (ms)", "latency"), series("drops", "drops")]).into(),
        TextLogView::new("log").with_origin("log").into(),
    ])
    .with_name("engineer");
    // The views get the screen: the side panels start collapsed, and the time follows the
    // newest data (a live run's now; a recording's end, where the trail is whole).
    Blueprint::new(Tabs::new([operator.into(), engineer.into()]))
        .with_blueprint_panel(BlueprintPanel::new().with_state(PanelState::Collapsed))
        .with_selection_panel(SelectionPanel::new().with_state(PanelState::Collapsed))
        .with_time_panel(TimePanel::new().with_state(PanelState::Collapsed).with_play_state(PlayState::Following))
}

#[cfg(test)]
mod tests {
    #[test]
    fn days_become_dates() {
        assert_eq!(super::civil_from_days(0), (1970, 1, 1));
        assert_eq!(super::civil_from_days(11_016), (2000, 2, 29));
        assert_eq!(super::civil_from_days(20_805), (2026, 12, 18));
    }
}
