//! The JSON form of a measurement and the run's summary: counts, drops, latency percentiles per
//! stage (from the traces the stages stamped), and errors against the truth.

use plumb_model::angles::{wrap_diff_deg, wrap_diff_half_turn_deg};
use plumb_model::stats::{ErrorStats, Histogram};
use plumb_model::PileAngles;
use plumb_runtime::output::{finite, ErrorLine, FramesLine, LatencyLine, MeasurementLine, SigmaLine, SummaryFile};
use plumb_shm_types::{measurement_flags, measurement_status, PileMeasurement};
use std::collections::BTreeMap;

pub use plumb_runtime::output::{latencies_us, measurement_line};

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
pub fn latency_table(latencies: &BTreeMap<String, LatencyLine>) -> String {
    let mut s = format!("{:<17} {:>6} {:>9} {:>9} {:>9} {:>9}", "latency (ms)", "count", "p50", "p90", "p99", "max");
    let mut keys: Vec<&String> = latencies.keys().collect();
    keys.sort_by_key(|k| stage_order(k));
    for k in keys {
        let l = &latencies[k];
        let ms = |us: Option<f64>| us.map_or(f64::NAN, |us| us / 1e3);
        s.push_str(&format!(
            "\n{k:<17} {:>6} {:>9.3} {:>9.3} {:>9.3} {:>9.3}",
            l.count,
            ms(l.p50_us),
            ms(l.p90_us),
            ms(l.p99_us),
            ms(l.max_us)
        ));
    }
    if latencies.keys().any(|k| k.starts_with("hop:")) {
        s.push_str("\n(hop:X is the transport and wait into stage X; frame_to_out runs from the later frame leaving its camera)");
    }
    s
}

/// One camera's frame in a measurement: seen (its sequence number), and whether it went into an
/// ok one. `f` is (seen, first seq, last seq, in ok).
fn count_frame(f: &mut (u64, u64, u64, u64), seq: Option<u64>, in_ok: bool) {
    if let Some(seq) = seq {
        f.0 += 1;
        f.1 = f.1.min(seq);
        f.2 = f.2.max(seq);
    }
    f.3 += u64::from(in_ok);
}

/// What a measurement, or a line of it read back, gives the summary.
struct Angles {
    status: String,
    t_ns: i64,
    ok: bool,
    /// Verticality, roll, pitch, inclination, azimuth (°).
    measured: [f64; 5],
    sigma_deg: f64,
    latest_sample_deg: [f64; 3],
    /// The attitude had a heading: roll, pitch and azimuth are global.
    global: bool,
}

/// Accumulates a run's measurements into its summary. Its memory is bounded whatever the run's
/// length, and it can be saved and read back (a publish started again goes on counting).
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct Summary {
    cameras: Vec<String>,
    truth: Option<PileAngles>,
    total: u64,
    by_status: BTreeMap<String, u64>,
    /// Bounded whatever the run's length (a pile is driven for hours).
    latencies: BTreeMap<String, Histogram>,
    /// Per camera: frames seen in measurements, first and last frame sequence numbers, and ok
    /// measurements that it went into.
    frames: Vec<(u64, u64, u64, u64)>,
    errors: BTreeMap<String, ErrorStats>,
    /// Of the ok measurements: σ, and whether |verticality error| ≤ 3σ.
    sigmas: Histogram,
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
            sigmas: Histogram::default(),
            within_3_sigma: 0,
            first_t_ns: None,
            last_t_ns: None,
        }
    }

    pub fn add(&mut self, m: &PileMeasurement) {
        let camera = self.cameras.get(m.status_camera as usize).map(String::as_str);
        let angles = Angles {
            status: measurement_status::name(m.status, camera),
            t_ns: m.t_ns,
            ok: m.status == measurement_status::OK,
            measured: [m.verticality_deg, m.roll_deg, m.pitch_deg, m.inclination_deg, m.azimuth_deg],
            sigma_deg: m.sigma_deg,
            latest_sample_deg: m.latest_sample_deg,
            global: m.flags & measurement_flags::NO_HEADING == 0,
        };
        self.add_angles(&angles, latencies_us(m, &self.cameras));
        for (f, q) in self.frames.iter_mut().zip(m.cameras.iter()) {
            count_frame(f, (q.frame_seq != u64::MAX).then_some(q.frame_seq), q.used == 1 && angles.ok);
        }
    }

    /// A line of `measurements.jsonl` read back (a publish started again counts the lines
    /// written after its last checkpoint): everything but publish's own time, which a line
    /// does not carry.
    pub fn add_line(&mut self, l: &MeasurementLine) {
        let v = |x: Option<f64>| x.unwrap_or(f64::NAN);
        let angles = Angles {
            status: l.status.clone(),
            t_ns: l.t_ns,
            ok: l.status == "ok",
            measured: [l.verticality_deg, l.roll_deg, l.pitch_deg, l.inclination_deg, l.azimuth_deg].map(v),
            sigma_deg: v(l.sigma_deg),
            latest_sample_deg: [l.latest_sample.verticality_deg, l.latest_sample.roll_deg, l.latest_sample.pitch_deg]
                .map(v),
            global: l.azimuth_reference != "hull",
        };
        self.add_angles(&angles, l.latency_us.clone());
        for (f, name) in self.frames.iter_mut().zip(&self.cameras) {
            let Some(c) = l.cameras.get(name) else { continue };
            count_frame(f, c.frame_seq, c.used && angles.ok);
        }
    }

    fn add_angles(&mut self, a: &Angles, latencies: BTreeMap<String, f64>) {
        self.total += 1;
        *self.by_status.entry(a.status.clone()).or_default() += 1;
        for (k, v) in latencies {
            self.latencies.entry(k).or_default().add(v);
        }
        self.first_t_ns.get_or_insert(a.t_ns);
        self.last_t_ns = Some(a.t_ns);
        let Some(t) = self.truth.filter(|_| a.ok) else { return };
        let [vert, roll, pitch, incl, az] = a.measured;
        let dv = vert - t.verticality_deg;
        if dv.is_finite() && a.sigma_deg.is_finite() {
            self.sigmas.add(a.sigma_deg);
            self.within_3_sigma += u64::from(dv.abs() <= 3.0 * a.sigma_deg);
        }
        let mut add = |k: &str, e: f64| self.errors.entry(k.to_string()).or_default().add(e);
        add("verticality_deg", dv);
        add("inclination_deg", incl - t.inclination_deg);
        // Without a heading, roll, pitch and azimuth are relative to the hull, not the truth's frame.
        if a.global {
            add("roll_deg", wrap_diff_half_turn_deg(roll, t.roll_deg));
            add("pitch_deg", wrap_diff_half_turn_deg(pitch, t.pitch_deg));
        }
        let l = a.latest_sample_deg;
        add("latest_sample.verticality_deg", l[0] - t.verticality_deg);
        if a.global {
            add("latest_sample.roll_deg", wrap_diff_half_turn_deg(l[1], t.roll_deg));
            add("latest_sample.pitch_deg", wrap_diff_half_turn_deg(l[2], t.pitch_deg));
        }
        // The lean direction is only defined for a pile that leans.
        if t.inclination_deg > 0.05 && a.global {
            add("azimuth_deg", wrap_diff_deg(az, t.azimuth_deg));
        }
    }

    fn latency_lines(&self) -> BTreeMap<String, LatencyLine> {
        self.latencies.iter().map(|(k, h)| (k.clone(), LatencyLine::of_histogram(h))).collect()
    }

    /// Measurements counted so far.
    pub fn count(&self) -> u64 {
        self.total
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
        let s = &self.sigmas;
        SummaryFile {
            measurements: self.total,
            by_status: self.by_status.clone(),
            frames,
            latency_us: self.latency_lines(),
            duration_s: match (self.first_t_ns, self.last_t_ns) {
                (Some(a), Some(b)) => Some((b - a) as f64 / 1e9),
                _ => None,
            },
            // Added by the launcher at the end of the run.
            restarts: None,
            // Set by the writer of `measurements.jsonl`.
            unwritten_lines: None,
            truth: self.truth,
            error: truth.then(|| self.errors.iter().map(|(k, v)| (k.clone(), error_line(v))).collect()),
            // How honest σ was: the share of ok measurements whose verticality error is within
            // 3σ, and the median σ.
            sigma: truth.then(|| SigmaLine {
                n: s.len() as usize,
                within_3_sigma: (!s.is_empty()).then(|| self.within_3_sigma as f64 / s.len() as f64),
                median_deg: finite(s.quantile(0.5)),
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
            s.push_str(&latency_table(&self.latency_lines()));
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
                s.push_str(&format!(
                    "\nσ: median {:.6}°, {:.1}% of ok measurements within 3σ of the truth",
                    self.sigmas.quantile(0.5),
                    100.0 * self.within_3_sigma as f64 / self.sigmas.len() as f64
                ));
            }
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use plumb_shm_types::{Stage, Trace, NO_CAMERA};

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
