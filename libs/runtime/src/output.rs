//! A run's output files (README "Outputs", INTERFACES.md §5) as serde types: one line of
//! `measurements.jsonl`, and `summary.json`. Publish writes them through these types, and
//! readers (`plumb report`, the tests, an integrator's program) read them back with the same.
//! A number that is not finite is written as `null` (NaN is not JSON).

use plumb_model::stats::{quantile, Histogram};
use plumb_model::PileAngles;
use plumb_shm_types::{
    axis_status, measurement_flags, measurement_status, text_of, tolerance_band, PileMeasurement, Stage, NO_CAMERA,
};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// A finite number, or none (`null`).
pub fn finite(v: f64) -> Option<f64> {
    v.is_finite().then_some(v)
}

/// The `seq` of the last whole line of a `measurements.jsonl`, reading only the file's end (after
/// hours of measuring it is large); `None` when there is no file or no line with a `seq`.
pub fn last_seq_written(path: &std::path::Path) -> Option<u64> {
    use std::io::{Read, Seek};
    let tail = || -> std::io::Result<Vec<u8>> {
        let mut file = std::fs::File::open(path)?;
        let len = file.metadata()?.len();
        file.seek(std::io::SeekFrom::Start(len.saturating_sub(1 << 16)))?;
        let mut bytes = Vec::new();
        file.read_to_end(&mut bytes)?;
        Ok(bytes)
    };
    let bytes = tail().ok()?;
    String::from_utf8_lossy(&bytes)
        .lines()
        .rev()
        .find_map(|l| serde_json::from_str::<serde_json::Value>(l).ok()?.get("seq")?.as_u64())
}

/// Per-stage latencies of a measurement in µs, from the stamps of its trace:
/// - each stage's own work (end − start), keyed `stage` or `stage:camera`;
/// - each hop's transport and wait, from one stage's end to the next one's start, keyed
///   `hop:` and the stage it goes into (`hop:axis:left` from camera:left, `hop:fusion:left`
///   from axis:left, `hop:publish` from fusion);
/// - `frame_to_out`, from the later frame leaving its camera to the publish stamp's end;
/// - `total`, from the earliest camera start to the publish stamp's end.
///
/// Publish stamps its end after it has written the line, so a line carries its publish stage
/// as it started (0 µs of its own) and the summary the whole.
pub fn latencies_us(m: &PileMeasurement, cameras: &[String]) -> BTreeMap<String, f64> {
    let mut out = BTreeMap::new();
    let camera_name = |c: u8| cameras.get(c as usize).map_or("?", String::as_str).to_string();
    let us = |from: i64, to: i64| (to - from) as f64 / 1e3;
    let (mut camera_stamps, mut axis) = (BTreeMap::new(), BTreeMap::new());
    let (mut fusion, mut publish) = (None, None);
    for s in m.trace.iter() {
        let Some(stage) = Stage::from_u8(s.stage) else { continue };
        let key = if s.camera == NO_CAMERA {
            stage.name().to_string()
        } else {
            format!("{}:{}", stage.name(), camera_name(s.camera))
        };
        out.insert(key, us(s.start_mono_ns, s.end_mono_ns));
        match stage {
            Stage::Camera => {
                camera_stamps.insert(s.camera, (s.start_mono_ns, s.end_mono_ns));
            }
            Stage::Axis => {
                axis.insert(s.camera, (s.start_mono_ns, s.end_mono_ns));
            }
            Stage::Fusion => fusion = Some((s.start_mono_ns, s.end_mono_ns)),
            Stage::Publish => publish = Some((s.start_mono_ns, s.end_mono_ns)),
            Stage::Attitude => {}
        }
    }
    for (c, (start, end)) in &axis {
        if let Some((_, camera)) = camera_stamps.get(c) {
            out.insert(format!("hop:axis:{}", camera_name(*c)), us(*camera, *start));
        }
        if let Some((fusion_start, _)) = fusion {
            out.insert(format!("hop:fusion:{}", camera_name(*c)), us(*end, fusion_start));
        }
    }
    if let (Some((_, fusion_end)), Some((publish_start, _))) = (fusion, publish) {
        out.insert("hop:publish".into(), us(fusion_end, publish_start));
    }
    if let Some((_, publish_end)) = publish {
        if let Some(later) = camera_stamps.values().map(|(_, end)| *end).max() {
            out.insert("frame_to_out".into(), us(later, publish_end));
        }
        if let Some(first) = camera_stamps.values().map(|(start, _)| *start).min() {
            out.insert("total".into(), us(first, publish_end));
        }
    }
    out
}

/// One line of `measurements.jsonl` (INTERFACES.md §5).
pub fn measurement_line(m: &PileMeasurement, cameras: &[String]) -> MeasurementLine {
    let mut cams = BTreeMap::new();
    for (name, q) in cameras.iter().zip(&m.cameras) {
        let status = match q.status {
            axis_status::OK => "ok",
            axis_status::PILE_NOT_FOUND => "pile_not_found",
            axis_status::POOR_FIT => "poor_fit",
            axis_status::BAD_FRAME => "bad_frame",
            _ => "lost",
        };
        let says_why = q.status != axis_status::OK || (q.used == 0 && m.status == measurement_status::OK);
        let camera = CameraLine {
            residual_px: finite(q.residual_rms_px),
            inliers: q.inliers,
            status: status.to_string(),
            coverage: finite(q.coverage),
            diameter_mm: finite(2.0 * q.radius_mm),
            used: q.used == 1,
            frame_seq: (q.frame_seq != u64::MAX).then_some(q.frame_seq),
            detail: says_why.then(|| text_of(&q.detail)),
        };
        cams.insert(name.clone(), camera);
    }
    // Publish's own time is not known until its line is written, so the line leaves it out
    // (the summary has it).
    let lat =
        latencies_us(m, cameras).into_iter().filter(|(k, _)| k != "publish").map(|(k, v)| (k, v.round())).collect();
    let camera = cameras.get(m.status_camera as usize).map(String::as_str);
    let three = |v: [f64; 3]| v.map(finite);
    MeasurementLine {
        t_ns: m.t_ns,
        seq: m.seq,
        verticality_deg: finite(m.verticality_deg),
        roll_deg: finite(m.roll_deg),
        pitch_deg: finite(m.pitch_deg),
        inclination_deg: finite(m.inclination_deg),
        azimuth_deg: finite(m.azimuth_deg),
        axis_global: three(m.axis_global),
        axis_hull: three(m.axis_hull),
        axis_point_hull_mm: three(m.axis_point_hull_mm),
        sigma_deg: finite(m.sigma_deg),
        azimuth_sigma_deg: finite(m.azimuth_sigma_deg),
        status: measurement_status::name(m.status, camera),
        status_detail: (m.status != measurement_status::OK).then(|| text_of(&m.detail)),
        azimuth_reference: if m.flags & measurement_flags::NO_HEADING != 0 { "hull" } else { "global" }.into(),
        latest_sample: LatestSample {
            verticality_deg: finite(m.latest_sample_deg[0]),
            roll_deg: finite(m.latest_sample_deg[1]),
            pitch_deg: finite(m.latest_sample_deg[2]),
        },
        cameras: cams,
        cameras_used: m.cameras.iter().take(cameras.len()).filter(|q| q.used == 1).count(),
        tolerance: tolerance_band::name(m.tolerance).map(str::to_string),
        alarm: m.flags & measurement_flags::ALARM != 0,
        latency_us: lat,
    }
}

/// One line of `measurements.jsonl`. Not-ok measurements carry no angles (`null`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MeasurementLine {
    /// Exposure mid-time, run clock, ns.
    pub t_ns: i64,
    pub seq: u64,
    pub verticality_deg: Option<f64>,
    pub roll_deg: Option<f64>,
    pub pitch_deg: Option<f64>,
    pub inclination_deg: Option<f64>,
    pub azimuth_deg: Option<f64>,
    /// Unit axis, upward, global frame.
    pub axis_global: [Option<f64>; 3],
    /// Unit axis, hull frame.
    pub axis_hull: [Option<f64>; 3],
    /// The axis line's point nearest the hull origin, hull frame, mm.
    pub axis_point_hull_mm: [Option<f64>; 3],
    /// 1σ of the verticality, degrees.
    pub sigma_deg: Option<f64>,
    /// 1σ of the azimuth, degrees (180: a pile vertical within its σ leans any way). Absent
    /// in lines written before it was.
    #[serde(default)]
    pub azimuth_sigma_deg: Option<f64>,
    /// `"ok"` or what failed and where (docs/STATUS.md).
    pub status: String,
    pub status_detail: Option<String>,
    /// `"global"`, or `"hull"` when the attitude had no heading.
    pub azimuth_reference: String,
    /// The angles a "latest sample" fusion would have given.
    pub latest_sample: LatestSample,
    pub cameras: BTreeMap<String, CameraLine>,
    /// How many cameras went into the axis (fewer than the rig's when one was left out).
    pub cameras_used: usize,
    /// Where the inclination lies against `[tolerance]`: `"within"`, `"near"`, `"outside"`, or
    /// `null` when the measurement has no angles.
    #[serde(default)]
    pub tolerance: Option<String>,
    /// The tolerance alarm: raised while the last measured inclination was outside (with
    /// hysteresis); a measurement without angles does not clear it.
    #[serde(default)]
    pub alarm: bool,
    /// Each stage's own time (`stage` or `stage:camera`) and `total`, µs.
    pub latency_us: BTreeMap<String, f64>,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LatestSample {
    pub verticality_deg: Option<f64>,
    pub roll_deg: Option<f64>,
    pub pitch_deg: Option<f64>,
}

/// One camera's part of a measurement.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraLine {
    pub residual_px: Option<f64>,
    pub inliers: u32,
    /// `ok`, `pile_not_found`, `poor_fit`, `bad_frame`, or `lost` (no frame paired).
    pub status: String,
    pub coverage: Option<f64>,
    pub diameter_mm: Option<f64>,
    /// Whether its plane went into the axis.
    pub used: bool,
    /// The camera's sequence number of the frame (none when no frame was paired): gaps are
    /// frames that no measurement used.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub frame_seq: Option<u64>,
    /// What failed, or why an ok camera was left out.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub detail: Option<String>,
}

/// `summary.json`. `plumb report` adds its table under `report` (kept in `more`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SummaryFile {
    pub measurements: u64,
    pub by_status: BTreeMap<String, u64>,
    pub frames: BTreeMap<String, FramesLine>,
    pub latency_us: BTreeMap<String, LatencyLine>,
    pub duration_s: Option<f64>,
    /// On the simulator: the truth, the errors against it, and how honest σ was.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub truth: Option<PileAngles>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub error: Option<BTreeMap<String, ErrorLine>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sigma: Option<SigmaLine>,
    /// Of a `plumb run`: how many times the launcher started each node again.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub restarts: Option<BTreeMap<String, u64>>,
    /// Measurement lines that could not be written to `measurements.jsonl` (a full disk).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub unwritten_lines: Option<u64>,
    #[serde(flatten)]
    pub more: serde_json::Map<String, serde_json::Value>,
}

/// A camera's frames over the run.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FramesLine {
    /// Frames that went into a measurement (paired).
    pub in_measurements: u64,
    /// Frames missing between the first and the last paired one.
    pub dropped: u64,
    /// Ok measurements whose axis used this camera.
    pub in_ok: u64,
}

/// Latency statistics of one stage, µs.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LatencyLine {
    pub count: usize,
    pub p50_us: Option<f64>,
    pub p90_us: Option<f64>,
    pub p99_us: Option<f64>,
    pub max_us: Option<f64>,
}

impl LatencyLine {
    pub fn of(values_us: &[f64]) -> Self {
        let mut s = values_us.to_vec();
        s.sort_by(f64::total_cmp);
        let q = |p: f64| finite(quantile(&s, p));
        Self {
            count: s.len(),
            p50_us: q(0.50),
            p90_us: q(0.90),
            p99_us: q(0.99),
            max_us: s.last().copied().and_then(finite),
        }
    }

    /// The same figures from a run's histogram (to within its 0.1%).
    pub fn of_histogram(h: &Histogram) -> Self {
        let q = |p: f64| finite(h.quantile(p));
        Self { count: h.len() as usize, p50_us: q(0.50), p90_us: q(0.90), p99_us: q(0.99), max_us: finite(h.max()) }
    }
}

/// Max |e| and RMS of an angle's errors (none when `n` is 0).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ErrorLine {
    pub n: usize,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_abs: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rms: Option<f64>,
}

/// The share of ok measurements within 3σ of the truth, and the median σ.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SigmaLine {
    pub n: usize,
    pub within_3_sigma: Option<f64>,
    pub median_deg: Option<f64>,
}

#[cfg(test)]
mod tests {
    use super::*;

    fn line() -> MeasurementLine {
        let camera = CameraLine {
            residual_px: Some(0.21),
            inliers: 1800,
            status: "ok".into(),
            coverage: Some(0.97),
            diameter_mm: Some(5000.3),
            used: true,
            frame_seq: Some(41),
            detail: None,
        };
        MeasurementLine {
            t_ns: 1_000_000_123,
            seq: 7,
            verticality_deg: Some(89.5),
            roll_deg: Some(0.1 + 0.2),
            pitch_deg: Some(-0.4),
            inclination_deg: Some(0.5),
            azimuth_deg: Some(30.000_000_000_001),
            axis_global: [Some(0.1), Some(0.2), Some(0.97)],
            axis_hull: [Some(0.1), Some(0.2), Some(0.97)],
            axis_point_hull_mm: [None; 3],
            sigma_deg: Some(0.001),
            azimuth_sigma_deg: Some(0.115),
            status: "ok".into(),
            status_detail: None,
            azimuth_reference: "global".into(),
            latest_sample: LatestSample { verticality_deg: Some(89.49), roll_deg: None, pitch_deg: None },
            cameras: BTreeMap::from([
                ("left".to_string(), camera.clone()),
                ("right".to_string(), CameraLine { used: false, detail: Some("left out: why".into()), ..camera }),
            ]),
            cameras_used: 1,
            tolerance: Some("outside".into()),
            alarm: true,
            latency_us: BTreeMap::from([("total".to_string(), 31_600.0)]),
        }
    }

    #[test]
    fn a_measurement_line_round_trips_and_nulls_what_is_not_finite() {
        let l = line();
        let text = serde_json::to_string(&l).unwrap();
        assert!(text.contains("\"axis_point_hull_mm\":[null,null,null]"), "{text}");
        assert_eq!(serde_json::from_str::<MeasurementLine>(&text).unwrap(), l);
        // A key the format does not have is an error, not silently dropped.
        let extra = text.replacen('{', "{\"verticality\":1,", 1);
        assert!(serde_json::from_str::<MeasurementLine>(&extra).is_err());
    }

    #[test]
    fn a_summary_round_trips_with_what_report_adds() {
        let mut more = serde_json::Map::new();
        more.insert("report".into(), serde_json::json!({ "latency_us": {} }));
        let s = SummaryFile {
            measurements: 3,
            by_status: BTreeMap::from([("ok".to_string(), 2), ("camera_lost:left".to_string(), 1)]),
            frames: BTreeMap::from([("left".to_string(), FramesLine { in_measurements: 2, dropped: 1, in_ok: 2 })]),
            latency_us: BTreeMap::from([("total".to_string(), LatencyLine::of(&[3.0, 1.0, 2.0]))]),
            duration_s: Some(0.2),
            restarts: Some(BTreeMap::from([("axis-left".to_string(), 1)])),
            unwritten_lines: Some(2),
            truth: None,
            error: Some(BTreeMap::from([(
                "verticality_deg".to_string(),
                ErrorLine { n: 0, max_abs: None, rms: None },
            )])),
            sigma: Some(SigmaLine { n: 0, within_3_sigma: None, median_deg: None }),
            more,
        };
        let text = serde_json::to_string_pretty(&s).unwrap();
        assert_eq!(serde_json::from_str::<SummaryFile>(&text).unwrap(), s);
        assert_eq!(s.latency_us["total"].max_us, Some(3.0));
        assert_eq!(LatencyLine::of(&[]).p50_us, None);
    }
}
