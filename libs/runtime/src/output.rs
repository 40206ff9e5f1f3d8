//! A run's output files (README "Outputs", INTERFACES.md §5) as serde types: one line of
//! `measurements.jsonl`, and `summary.json`. Publish writes them through these types, and
//! readers (`plumb report`, the tests, an integrator's program) read them back with the same.
//! A number that is not finite is written as `null` (NaN is not JSON).

use plumb_model::stats::{quantile, Histogram};
use plumb_model::PileAngles;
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
            status: "ok".into(),
            status_detail: None,
            azimuth_reference: "global".into(),
            latest_sample: LatestSample { verticality_deg: Some(89.49), roll_deg: None, pitch_deg: None },
            cameras: BTreeMap::from([
                ("left".to_string(), camera.clone()),
                ("right".to_string(), CameraLine { used: false, detail: Some("left out: why".into()), ..camera }),
            ]),
            cameras_used: 1,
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
