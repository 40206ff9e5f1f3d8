//! The JSON form of a measurement and the run's summary: counts, drops, latency percentiles per
//! stage (from the traces the stages stamped), and errors against the truth.

use plumb_model::angles::{wrap_diff_deg, wrap_diff_half_turn_deg};
use plumb_model::stats::{quantile, ErrorStats};
use plumb_model::PileAngles;
use plumb_runtime::output::{
    finite, CameraLine, ErrorLine, FramesLine, LatencyLine, LatestSample, MeasurementLine, SigmaLine, SummaryFile,
};
use plumb_shm_types::{axis_status, measurement_flags, measurement_status, text_of, PileMeasurement, Stage, NO_CAMERA};
use std::collections::BTreeMap;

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
        latency_us: lat,
    }
}

fn error_line(e: &ErrorStats) -> ErrorLine {
    let some = |v: f64| (e.n > 0).then_some(v).and_then(finite);
    ErrorLine { n: e.n, max_abs: some(e.max_abs), rms: some(e.rms()) }
}

/// Stage names in graph order, each hop just before the stage it goes into, then the
/// end-to-end figures (for tables and plots).
pub fn stage_order(k: &str) -> (Option<usize>, String) {
    const ORDER: [&str; 7] = ["camera", "attitude", "axis", "fusion", "publish", "frame_to_out", "total"];
    let (hop, stage) = match k.strip_prefix("hop:") {
        Some(rest) => (true, rest),
        None => (false, k),
    };
    let rank = ORDER.iter().position(|p| stage.starts_with(p)).map(|i| 2 * i + usize::from(!hop));
    (rank, stage.to_string())
}

/// The per-stage latency table (ms) for a person: count, p50, p90, p99, max.
pub fn latency_table(latencies: &BTreeMap<String, Vec<f64>>) -> String {
    let mut s = format!("{:<17} {:>6} {:>9} {:>9} {:>9} {:>9}", "latency (ms)", "count", "p50", "p90", "p99", "max");
    let mut keys: Vec<&String> = latencies.keys().collect();
    keys.sort_by_key(|k| stage_order(k));
    for k in keys {
        let mut v = latencies[k].clone();
        v.sort_by(f64::total_cmp);
        let q = |p: f64| quantile(&v, p) / 1e3;
        let max = v.last().copied().unwrap_or(f64::NAN) / 1e3;
        s.push_str(&format!("\n{k:<17} {:>6} {:>9.3} {:>9.3} {:>9.3} {max:>9.3}", v.len(), q(0.5), q(0.9), q(0.99)));
    }
    if latencies.keys().any(|k| k.starts_with("hop:")) {
        s.push_str("\n(hop:X is the transport and wait into stage X; frame_to_out runs from the later frame leaving its camera)");
    }
    s
}

/// Accumulates a run's measurements into its summary.
#[derive(Debug)]
pub struct Summary {
    cameras: Vec<String>,
    truth: Option<PileAngles>,
    total: u64,
    by_status: BTreeMap<String, u64>,
    latencies: BTreeMap<String, Vec<f64>>,
    /// Per camera: frames seen in measurements, first and last frame sequence numbers, and ok
    /// measurements that it went into.
    frames: Vec<(u64, u64, u64, u64)>,
    errors: BTreeMap<&'static str, ErrorStats>,
    /// Of the ok measurements: σ, and whether |verticality error| ≤ 3σ.
    sigmas: Vec<f64>,
    within_3_sigma: u64,
    first_t_ns: Option<i64>,
    last_t_ns: Option<i64>,
}

impl Summary {
    pub fn new(cameras: Vec<String>, truth: Option<PileAngles>) -> Self {
        let frames = vec![(0, u64::MAX, 0, 0); cameras.len()];
        Self {
            cameras,
            truth,
            total: 0,
            by_status: BTreeMap::new(),
            latencies: BTreeMap::new(),
            frames,
            errors: BTreeMap::new(),
            sigmas: Vec::new(),
            within_3_sigma: 0,
            first_t_ns: None,
            last_t_ns: None,
        }
    }

    pub fn add(&mut self, m: &PileMeasurement) {
        self.total += 1;
        let camera = self.cameras.get(m.status_camera as usize).map(String::as_str);
        *self.by_status.entry(measurement_status::name(m.status, camera)).or_default() += 1;
        for (k, v) in latencies_us(m, &self.cameras) {
            self.latencies.entry(k).or_default().push(v);
        }
        for (f, q) in self.frames.iter_mut().zip(m.cameras.iter()) {
            if q.frame_seq != u64::MAX {
                f.0 += 1;
                f.1 = f.1.min(q.frame_seq);
                f.2 = f.2.max(q.frame_seq);
            }
            f.3 += u64::from(q.used == 1 && m.status == measurement_status::OK);
        }
        self.first_t_ns.get_or_insert(m.t_ns);
        self.last_t_ns = Some(m.t_ns);
        if let (Some(t), measurement_status::OK) = (&self.truth, m.status) {
            let dv = m.verticality_deg - t.verticality_deg;
            if dv.is_finite() && m.sigma_deg.is_finite() {
                self.sigmas.push(m.sigma_deg);
                self.within_3_sigma += u64::from(dv.abs() <= 3.0 * m.sigma_deg);
            }
            let e = &mut self.errors;
            e.entry("verticality_deg").or_default().add(dv);
            e.entry("inclination_deg").or_default().add(m.inclination_deg - t.inclination_deg);
            // Without a heading, roll, pitch and azimuth are relative to the hull, not the truth's frame.
            let global = m.flags & measurement_flags::NO_HEADING == 0;
            if global {
                e.entry("roll_deg").or_default().add(wrap_diff_half_turn_deg(m.roll_deg, t.roll_deg));
                e.entry("pitch_deg").or_default().add(wrap_diff_half_turn_deg(m.pitch_deg, t.pitch_deg));
            }
            let l = m.latest_sample_deg;
            e.entry("latest_sample.verticality_deg").or_default().add(l[0] - t.verticality_deg);
            if global {
                e.entry("latest_sample.roll_deg").or_default().add(wrap_diff_half_turn_deg(l[1], t.roll_deg));
                e.entry("latest_sample.pitch_deg").or_default().add(wrap_diff_half_turn_deg(l[2], t.pitch_deg));
            }
            // The lean direction is only defined for a pile that leans.
            if t.inclination_deg > 0.05 && global {
                e.entry("azimuth_deg").or_default().add(wrap_diff_deg(m.azimuth_deg, t.azimuth_deg));
            }
        }
    }

    pub fn ok_count(&self) -> u64 {
        self.by_status.get("ok").copied().unwrap_or(0)
    }

    pub fn to_file(&self) -> SummaryFile {
        let frames = self
            .cameras
            .iter()
            .zip(&self.frames)
            .map(|(name, (seen, first, last, used))| {
                let span = if *seen > 0 { last - first + 1 } else { 0 };
                (name.clone(), FramesLine { in_measurements: *seen, dropped: span.saturating_sub(*seen), in_ok: *used })
            })
            .collect();
        let truth = self.truth.is_some();
        let mut s = self.sigmas.clone();
        s.sort_by(f64::total_cmp);
        SummaryFile {
            measurements: self.total,
            by_status: self.by_status.clone(),
            frames,
            latency_us: self.latencies.iter().map(|(k, v)| (k.clone(), LatencyLine::of(v))).collect(),
            duration_s: match (self.first_t_ns, self.last_t_ns) {
                (Some(a), Some(b)) => Some((b - a) as f64 / 1e9),
                _ => None,
            },
            // Added by the launcher at the end of the run.
            restarts: None,
            // Set by the writer of `measurements.jsonl`.
            unwritten_lines: None,
            truth: self.truth,
            error: truth.then(|| self.errors.iter().map(|(k, v)| ((*k).to_string(), error_line(v))).collect()),
            // How honest σ was: the share of ok measurements whose verticality error is within
            // 3σ, and the median σ.
            sigma: truth.then(|| SigmaLine {
                n: s.len(),
                within_3_sigma: (!s.is_empty()).then(|| self.within_3_sigma as f64 / s.len() as f64),
                median_deg: finite(quantile(&s, 0.5)),
            }),
            more: Default::default(),
        }
    }

    /// The final summary for a person.
    pub fn human(&self) -> String {
        let mut s = format!("summary: {} measurements, {} ok", self.total, self.ok_count());
        for (k, v) in &self.by_status {
            if k != "ok" {
                s.push_str(&format!(", {v} {k}"));
            }
        }
        if !self.latencies.is_empty() {
            s.push('\n');
            s.push_str(&latency_table(&self.latencies));
        }
        if let Some(t) = &self.truth {
            s.push_str(&format!(
                "\ntruth: verticality {:.4}°, inclination {:.4}°, azimuth {:.2}°",
                t.verticality_deg, t.inclination_deg, t.azimuth_deg
            ));
            for k in [
                "verticality_deg",
                "roll_deg",
                "pitch_deg",
                "latest_sample.verticality_deg",
                "latest_sample.roll_deg",
                "latest_sample.pitch_deg",
            ] {
                if let Some(e) = self.errors.get(k).filter(|e| e.n > 0) {
                    s.push_str(&format!("\nerror {k}: max {:.6}°, rms {:.6}°", e.max_abs, e.rms()));
                }
            }
            if !self.sigmas.is_empty() {
                let mut v = self.sigmas.clone();
                v.sort_by(f64::total_cmp);
                s.push_str(&format!(
                    "\nσ: median {:.6}°, {:.1}% of ok measurements within 3σ of the truth",
                    quantile(&v, 0.5),
                    100.0 * self.within_3_sigma as f64 / v.len() as f64
                ));
            }
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use plumb_shm_types::Trace;

    #[test]
    fn latency_from_the_trace_and_errors_from_the_truth() {
        let cams = vec!["left".to_string(), "right".to_string()];
        let mut trace = Trace::default();
        trace.push(Stage::Camera, 0, 1_000, 3_000);
        trace.push(Stage::Axis, 0, 4_000, 9_000);
        trace.push(Stage::Camera, 1, 2_000, 3_500);
        trace.push(Stage::Axis, 1, 5_000, 8_000);
        trace.push(Stage::Fusion, NO_CAMERA, 12_000, 13_000);
        trace.push(Stage::Publish, NO_CAMERA, 20_000, 21_000);
        let m = PileMeasurement {
            verticality_deg: 89.6,
            roll_deg: -89.9,
            pitch_deg: 89.7,
            trace,
            ..PileMeasurement::default()
        };
        let lat = latencies_us(&m, &cams);
        assert_eq!(lat["camera:left"], 2.0);
        assert_eq!(lat["axis:left"], 5.0);
        // Hops: camera end → axis start, axis end → fusion start, fusion end → publish start.
        assert_eq!(lat["hop:axis:left"], 1.0);
        assert_eq!(lat["hop:axis:right"], 1.5);
        assert_eq!(lat["hop:fusion:left"], 3.0);
        assert_eq!(lat["hop:fusion:right"], 4.0);
        assert_eq!(lat["hop:publish"], 7.0);
        // From the later frame's end (3.5 µs) and from the first camera's start (1 µs).
        assert_eq!(lat["frame_to_out"], 17.5);
        assert_eq!(lat["total"], 20.0);
        let mut keys: Vec<&String> = lat.keys().collect();
        keys.sort_by_key(|k| stage_order(k));
        let order: Vec<&str> = keys.iter().map(|k| k.as_str()).collect();
        assert_eq!(
            order,
            [
                "camera:left",
                "camera:right",
                "hop:axis:left",
                "hop:axis:right",
                "axis:left",
                "axis:right",
                "hop:fusion:left",
                "hop:fusion:right",
                "fusion",
                "hop:publish",
                "publish",
                "frame_to_out",
                "total"
            ]
        );
        let truth = PileAngles {
            verticality_deg: 89.5,
            roll_deg: 89.9,
            pitch_deg: 89.7,
            inclination_deg: 0.5,
            azimuth_deg: 30.0,
        };
        let mut s = Summary::new(cams.clone(), Some(truth));
        s.add(&m);
        let j = s.to_file();
        let err = j.error.unwrap();
        assert!((err["verticality_deg"].max_abs.unwrap() - 0.1).abs() < 1e-9);
        // Roll wraps at ±90°: −89.9 is 0.2° from 89.9.
        assert!((err["roll_deg"].max_abs.unwrap() - 0.2).abs() < 1e-9);
        let line = measurement_line(&m, &cams);
        assert_eq!(line.status, "ok");
        assert!(!line.latency_us.contains_key("publish") && line.latency_us.contains_key("hop:publish"));
        assert!(line.sigma_deg.is_some());
    }
}
