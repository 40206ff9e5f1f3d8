//! Stereo fusion node: pairs the two cameras' axis planes by exposure time, interpolates the
//! attitude to that time, intersects the planes into the pile axis (paper Eq. 5), turns it into
//! the global frame (Eq. 7) and publishes a measurement on `plumb/measurement`.
//!
//! Every pair becomes a measurement, `ok` only when every check passes, else flagged with what
//! failed and where: a camera's observation (`camera_lost`, `bad_frame`, `pile_not_found`,
//! `poor_fit`, each `:camera`), nearly parallel planes (`degenerate_geometry`), cameras that do
//! not see one pile of one radius (`inconsistent_cameras`), a radius that jumped against the
//! recent frames (`inconsistent_frames`), the attitude (`no_attitude`, `attitude_stale`,
//! `attitude_extrapolated`), or a σ over `max_sigma_deg` (`imprecise`). A measurement that is
//! not ok carries no angles. The one exception is a live run's start-up: pairs that lack a
//! camera which had not begun streaming at their exposure are held back (for at most
//! `STARTUP_GRACE_NS`), so a run's first measurements are not `camera_lost` for a camera that
//! is still coming up.

pub mod solve;
pub mod viz;

use anyhow::{anyhow, Result};
use iceoryx2::prelude::*;
use plumb_runtime::clock::mono_ns;
use plumb_runtime::contract::{NodeContext, NodeContract, Port, Ports};
use plumb_runtime::{ports, Flow, NodeSpec, PipelineConfig};
use plumb_shm_types::{
    axis_status, measurement_status, names, AttitudeSample, AxisObservation, PileMeasurement, Stage, NO_CAMERA,
};
use serde::Deserialize;
use solve::{AttitudeBuffer, Pairing, PileHistory, SolveParams, StartUp};
use std::time::Duration;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Params {
    #[serde(default = "default_tolerance")]
    pair_tolerance_ms: f64,
    #[serde(default = "default_wait")]
    attitude_wait_ms: f64,
    #[serde(default = "default_stale")]
    attitude_stale_ms: f64,
    /// Planes meeting at less than this angle are degenerate, degrees.
    #[serde(default = "default_min_angle")]
    min_plane_angle_deg: f64,
    /// Half-width of the local fit that smooths attitude noise (0 = plain slerp). Fusion then
    /// waits for the samples up to the exposure plus this; keep `attitude_wait_ms` above it.
    #[serde(default)]
    attitude_smoothing_ms: f64,
    /// The pile's diameter, mm, when known: the radius each camera implies must match it.
    #[serde(default)]
    pile_diameter_mm: Option<f64>,
    /// How far the cameras' implied radii may differ: a share of the radius ...
    #[serde(default = "default_radius_tolerance")]
    radius_tolerance: f64,
    /// ... or pixels of apparent width in the narrower view, whichever is more.
    #[serde(default = "default_radius_tolerance_px")]
    radius_tolerance_px: f64,
    /// A measurement whose σ is over this is `imprecise`, degrees.
    #[serde(default = "default_max_sigma")]
    max_sigma_deg: f64,
}

fn default_max_sigma() -> f64 {
    SolveParams::default().max_sigma_deg
}

fn default_radius_tolerance() -> f64 {
    SolveParams::default().radius_tolerance
}
fn default_radius_tolerance_px() -> f64 {
    SolveParams::default().radius_tolerance_px
}

fn default_tolerance() -> f64 {
    20.0
}
fn default_wait() -> f64 {
    150.0
}
fn default_stale() -> f64 {
    500.0
}
fn default_min_angle() -> f64 {
    5.0
}

impl Params {
    fn check(&self) -> Result<(), String> {
        for (name, v) in [
            ("pair_tolerance_ms", self.pair_tolerance_ms),
            ("attitude_wait_ms", self.attitude_wait_ms),
            ("attitude_stale_ms", self.attitude_stale_ms),
            ("attitude_smoothing_ms", self.attitude_smoothing_ms),
            ("radius_tolerance", self.radius_tolerance),
            ("radius_tolerance_px", self.radius_tolerance_px),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(format!("{name} must be finite and ≥ 0, got {v}"));
            }
        }
        for (name, v) in [("max_sigma_deg", Some(self.max_sigma_deg)), ("pile_diameter_mm", self.pile_diameter_mm)] {
            if v.is_some_and(|v| !(v.is_finite() && v > 0.0)) {
                return Err(format!("{name} must be > 0, got {v:?}"));
            }
        }
        if !(self.min_plane_angle_deg > 0.0 && self.min_plane_angle_deg < 90.0) {
            return Err(format!("min_plane_angle_deg must be in (0, 90), got {}", self.min_plane_angle_deg));
        }
        Ok(())
    }
}

/// `kind = "fusion"`: the pile's axis from every camera's plane and the vessel's attitude.
#[derive(Debug)]
pub struct Fusion;

impl NodeContract for Fusion {
    fn kind(&self) -> &'static str {
        "fusion"
    }

    fn check(&self, cfg: &PipelineConfig, spec: &NodeSpec) -> Result<Ports, String> {
        let params: Params = spec.params()?;
        params.check()?;
        let mut inputs: Vec<Port> =
            cfg.rig.cameras.iter().map(|(name, _)| Port::of::<AxisObservation>(names::axis(name))).collect();
        inputs.push(Port::of::<AttitudeSample>(names::ATTITUDE));
        Ok(Ports { inputs, outputs: vec![Port::of::<PileMeasurement>(names::MEASUREMENT)] })
    }

    fn run(&self, ctx: NodeContext<'_>) -> Result<()> {
        run(ctx.cfg, ctx.spec, ctx.out, ctx.viz)
    }
}

/// The first sequence number of this fusion process: 0, or, when the launcher has started it
/// again within a run, past every number the one before may have sent. Those are the ones in
/// `measurements.jsonl` and at most a subscriber's buffer (`messages_buffer`) more still on
/// their way to publish, so the new numbers start beyond that: the gap in `seq` shows the
/// restart, and no number is used twice.
fn first_seq(cfg: &PipelineConfig, out: &std::path::Path, node: &str) -> u64 {
    if plumb_runtime::env::restarts() == 0 {
        return 0;
    }
    let path = out.join("measurements.jsonl");
    let last = plumb_runtime::output::last_seq_written(&path);
    let in_flight = cfg.qos.messages_buffer as u64 + 2;
    match last {
        Some(seq) => {
            tracing::info!(node = %node, "started again: sequence numbers go on from {} (the last written was {seq})", seq + in_flight);
            seq + in_flight
        }
        None => {
            // No file to go by (another sink, or nothing written yet): the run clock's slot,
            // which no earlier measurement of a live run can have passed.
            let slot = (plumb_runtime::clock::run_clock_ns() / cfg.frame_period_ns()).max(0) as u64;
            tracing::warn!(node = %node, "started again, and {} gives no last seq: numbering from the frame slot {slot}", path.display());
            slot
        }
    }
}

/// The measurement's band against `[tolerance]`, and the alarm (raised while the last measured
/// band is outside). Fusion owns it, so every output (publish, NMEA, Modbus, Zenoh) carries the
/// same state; publish acts on it (Rerun, the alarm command).
fn apply_tolerance(alarm: &mut plumb_model::tolerance::Alarm, m: &mut PileMeasurement) {
    use plumb_model::tolerance::Band;
    use plumb_shm_types::{measurement_flags, tolerance_band};
    let ok = m.status == measurement_status::OK;
    m.tolerance = match alarm.update(ok.then_some(m.inclination_deg)) {
        None => tolerance_band::NONE,
        Some(Band::Within) => tolerance_band::WITHIN,
        Some(Band::Near) => tolerance_band::NEAR,
        Some(Band::Outside) => tolerance_band::OUTSIDE,
    };
    if alarm.raised() {
        m.flags |= measurement_flags::ALARM;
    }
}

/// How far past the newest exposure the attitude buffer reads ahead.
const ATTITUDE_LOOKAHEAD_NS: i64 = 2_000_000_000;
/// Live, how long after the first observation a camera that has sent nothing is taken to be
/// still starting (its pairs held back) rather than lost: see [`StartUp`].
const STARTUP_GRACE_NS: i64 = 5_000_000_000;

pub fn run(cfg: &PipelineConfig, spec: &NodeSpec, out: &std::path::Path, viz: &plumb_runtime::viz::Viz) -> Result<()> {
    let p: Params = spec.params().map_err(|e| anyhow!(e))?;
    p.check().map_err(|e| anyhow!(e))?;
    let ms = |v: f64| (v * 1e6).round() as i64;
    let cameras: Vec<_> = cfg.rig.cameras.iter().map(|(_, m)| *m).collect();
    let camera_names: Vec<String> = cfg.rig.cameras.iter().map(|(n, _)| n.clone()).collect();
    viz::log_rig(viz, &camera_names, &cameras);
    let node = ports::create_node::<ipc::Service>(cfg, &spec.name)?;
    let axis_in: Vec<_> = cfg
        .rig
        .cameras
        .iter()
        .map(|(name, _)| ports::message_inlet::<ipc::Service, AxisObservation>(&node, &names::axis(name), &cfg.qos))
        .collect::<Result<_>>()?;
    let attitude_in = ports::message_inlet::<ipc::Service, AttitudeSample>(&node, names::ATTITUDE, &cfg.qos)?;
    let outlet = ports::message_outlet::<ipc::Service, PileMeasurement>(&node, names::MEASUREMENT, &cfg.qos)?;

    // Lossless runs lose nothing at start either: wait for the reader downstream.
    if cfg.qos.lossless && !outlet.wait_for_readers(&node, 1, std::time::Duration::from_secs(30))? {
        return Ok(());
    }
    // A tick to release pairs whose attitude never came within the wait.
    let tick = Duration::from_nanos((ms(p.attitude_wait_ms) / 4).max(5_000_000) as u64);

    // Live, a pair missing a camera is given up after 3 frame periods; lossless (replay), only
    // when that camera has moved past it or its stream has ended: nothing is given up for being
    // slow.
    let give_up_ns = if cfg.qos.lossless { i64::MAX } else { 3 * cfg.frame_period_ns() };
    let mut pairing = Pairing::new(cameras.len(), ms(p.pair_tolerance_ms), give_up_ns);
    let mut start_up = StartUp::new(cameras.len(), if cfg.qos.lossless { 0 } else { STARTUP_GRACE_NS });
    if !(p.attitude_smoothing_ms.is_finite() && p.attitude_smoothing_ms >= 0.0) {
        anyhow::bail!("node {}: attitude_smoothing_ms must be ≥ 0", spec.name);
    }
    let mut attitude = AttitudeBuffer::new(ms(p.attitude_wait_ms), ms(p.attitude_stale_ms))
        .with_smoothing(ms(p.attitude_smoothing_ms));
    let sensor_latency_ns = ms(cfg.rig.attitude.latency_ms);
    if let Some(d) = p.pile_diameter_mm.filter(|d| !(d.is_finite() && *d > 0.0)) {
        anyhow::bail!("node {}: pile_diameter_mm must be positive, got {d}", spec.name);
    }
    if !(p.max_sigma_deg.is_finite() && p.max_sigma_deg > 0.0) {
        anyhow::bail!("node {}: max_sigma_deg must be positive, got {}", spec.name, p.max_sigma_deg);
    }
    if !(p.radius_tolerance.is_finite() && p.radius_tolerance > 0.0 && p.radius_tolerance_px.is_finite()) {
        anyhow::bail!("node {}: radius_tolerance must be > 0 and radius_tolerance_px finite", spec.name);
    }
    let solve_params = SolveParams {
        min_sine: p.min_plane_angle_deg.to_radians().sin(),
        attitude_sigma_rad: cfg.rig.attitude.sigma_deg.map(f64::to_radians),
        attitude_bias_rad: cfg.rig.attitude.bias_deg.map(f64::to_radians),
        radius_tolerance: p.radius_tolerance,
        radius_tolerance_px: p.radius_tolerance_px,
        pile_diameter_mm: p.pile_diameter_mm,
        max_sigma_deg: p.max_sigma_deg,
    };
    let mut radii = PileHistory::new(15);
    let mut alarm = plumb_model::tolerance::Alarm::new(cfg.tolerance);
    let mut seq = first_seq(cfg, out, &spec.name);
    let mut counts = [0u64; measurement_status::ALL.len()];
    let mut rejected_attitude = 0u64;
    let mut ended = vec![false; cameras.len()];
    let mut flushed = false;
    let mut ended_at: Option<i64> = None;
    let mut last_exposure = i64::MIN;
    tracing::info!(node = %spec.name, "fusing {} cameras with attitude into {}", cameras.len(), names::MEASUREMENT);

    let step = || -> Result<Flow> {
        let received = (|| -> Result<()> {
            for inlet in &axis_in {
                inlet.for_each(|obs| {
                    if obs.status == axis_status::END_OF_STREAM {
                        if let Some(e) = ended.get_mut(obs.camera as usize) {
                            *e = true;
                        }
                        last_exposure = last_exposure.max(obs.exposure_ns);
                    } else {
                        start_up.saw(obs.camera as usize, obs.exposure_ns, mono_ns());
                        pairing.add(obs, mono_ns());
                    }
                })?;
            }
            attitude_in.drain_events();
            let newest = pairing.newest_exposure();
            while attitude.wants_more(newest, ATTITUDE_LOOKAHEAD_NS) {
                match attitude_in.subscriber.receive().map_err(|e| anyhow!("{}: receive: {e:?}", attitude_in.name()))? {
                    Some(s) => {
                        if !attitude.add(*s.payload()) {
                            rejected_attitude += 1;
                        }
                    }
                    None => break,
                }
            }
            Ok(())
        })();
        received?;
        // Every wake-up (data or tick) releases what is ready.
        let now = mono_ns();
        // At the end of every camera's stream, everything pending is measured with the
        // attitude there is, then the end is passed on.
        // The end waits (at most attitude_wait_ms) until the attitude reaches past the last
        // exposure, so the last pairs are interpolated, not extrapolated.
        let all_ended = !flushed && ended.iter().all(|e| *e);
        if all_ended && ended_at.is_none() {
            ended_at = Some(now);
        }
        let attitude_done =
            attitude.newest_t_ns().is_some_and(|t| t >= last_exposure.saturating_add(ms(p.attitude_smoothing_ms)));
        let at_end = all_ended && (attitude_done || ended_at.is_some_and(|t0| now - t0 >= ms(p.attitude_wait_ms)));
        let pairs = if at_end { pairing.drain_all() } else { pairing.ready(now) };
        let mut waiting = false;
        let in_grace = start_up.in_grace(now);
        for pair in pairs {
            if !at_end && start_up.holds_back(&pair, now) {
                pairing.done(pair.exposure_ns);
                continue;
            }
            // Measurements leave in exposure order: once one pair waits, the later ones wait too.
            let waited = if at_end { i64::MAX } else { now - pair.arrived_mono_ns };
            let interp = if waiting { None } else { attitude.at(pair.exposure_ns, waited) };
            let Some(interp) = interp else {
                // Not yet: the sample after the exposure may still come.
                waiting = true;
                pairing.hold(pair);
                continue;
            };
            pairing.done(pair.exposure_ns);
            let start = mono_ns();
            let mut m = solve::measure(&pair, &cameras, &interp, &solve_params);
            m.latest_sample_deg =
                solve::angles_with(&m, attitude.latest_arrived_by(pair.exposure_ns, sensor_latency_ns).as_ref());
            let narrow_px = solve::narrowest_width_px(&pair, &cameras, &m);
            radii.check(&mut m, narrow_px, &solve_params);
            solve::null_unless_ok(&mut m);
            apply_tolerance(&mut alarm, &mut m);
            m.seq = seq;
            seq += 1;
            for o in pair.obs.iter().flatten() {
                m.trace.extend(&o.trace);
            }
            if let Some(t) = interp.trace {
                m.trace.extend(&t);
            }
            let end = mono_ns();
            m.trace.push(Stage::Fusion, NO_CAMERA, start, end);
            viz::log_measurement(viz, &m, (&cameras, &camera_names), (end - start, pairing.late, rejected_attitude));
            let slot = (m.status as usize).min(counts.len() - 1);
            counts[slot] += 1;
            if m.status == measurement_status::ATTITUDE_EXTRAPOLATED || m.status == measurement_status::ATTITUDE_STALE {
                tracing::debug!(node = %spec.name, exposure_ns = pair.exposure_ns, newest_attitude_ns = ?attitude.newest_t_ns(), at_end, "attitude not bracketing the exposure");
            }
            if m.status != measurement_status::OK && counts[slot].is_power_of_two() {
                let camera = camera_names.get(m.status_camera as usize).map(String::as_str);
                tracing::warn!(
                    node = %spec.name,
                    "measurement {} ({} so far): {}",
                    measurement_status::name(m.status, camera),
                    counts[slot],
                    plumb_shm_types::text_of(&m.detail)
                );
            }
            outlet.send(m)?;
        }
        if in_grace && !start_up.in_grace(now) {
            let unheard: Vec<&str> =
                start_up.unheard().filter_map(|c| camera_names.get(c).map(String::as_str)).collect();
            if unheard.is_empty() {
                tracing::info!(node = %spec.name, "start-up over: {} pairs that lacked a camera still starting were held back", start_up.held_back);
            } else {
                tracing::warn!(node = %spec.name, "no frame from camera {} in the first {} s: its pairs are camera_lost from now", unheard.join(", "), STARTUP_GRACE_NS / 1_000_000_000);
            }
        }
        if at_end {
            flushed = true;
            let end = PileMeasurement {
                seq,
                t_ns: last_exposure,
                status: measurement_status::END_OF_STREAM,
                ..PileMeasurement::default()
            };
            outlet.send(end)?;
            tracing::info!(node = %spec.name, "end of stream after {seq} measurements");
        }
        Ok(Flow::Continue)
    };
    let mut inputs: Vec<_> = axis_in.iter().map(|i| &i.listener).collect();
    inputs.push(&attitude_in.listener);
    let result = plumb_runtime::serve(&inputs, Some(tick), step);
    tracing::info!(
        node = %spec.name,
        "stopped: {seq} measurements (by status {counts:?}), {} late observations, {rejected_attitude} attitude samples rejected",
        pairing.late
    );
    result
}
