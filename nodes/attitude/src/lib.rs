//! Attitude acquisition node: publishes `R_sg` samples on `plumb/attitude`, with the rig's
//! reference attitude applied (paper Eq. 26–27).
//!
//! Sources: `sim`, the simulated vessel of the scene (static here), sampled on its own grid.

use anyhow::{anyhow, bail, Context, Result};
use iceoryx2::prelude::*;
use nalgebra::{Rotation3, UnitQuaternion};
use plumb_model::attitude::EulerDeg;
use plumb_runtime::clock::{mono_ns, run_clock_ns};
use plumb_runtime::{ports, NodeSpec, PipelineConfig};
use plumb_shm_types::{names, AttitudeSample, Stage, Trace, NO_CAMERA};
use serde::Deserialize;
use std::time::Duration;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Params {
    source: String,
    rate_hz: f64,
}

/// An attitude sample for a sensor reading (signs and reference applied).
pub fn sample_for(cfg: &PipelineConfig, seq: u64, t_ns: i64, reading: &EulerDeg, heave_mm: f64) -> AttitudeSample {
    let a = &cfg.rig.attitude;
    let signed =
        EulerDeg::new(reading.roll_deg * a.signs[0], reading.pitch_deg * a.signs[1], reading.yaw_deg * a.signs[2]);
    let r = a.global_from_hull(&signed);
    let q = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r));
    let e = EulerDeg::from_global_from_hull(&r);
    AttitudeSample {
        seq,
        t_ns,
        global_from_hull_wxyz: [q.w, q.i, q.j, q.k],
        roll_deg: e.roll_deg,
        pitch_deg: e.pitch_deg,
        yaw_deg: e.yaw_deg,
        heave_mm,
        flags: 0,
        _pad: 0,
        trace: Trace::default(),
    }
}

pub fn run(cfg: &PipelineConfig, spec: &NodeSpec) -> Result<()> {
    let params: Params = spec.params().map_err(|e| anyhow!(e))?;
    if params.source != "sim" {
        bail!("node {}: source {:?} is not supported here (use \"sim\")", spec.name, params.source);
    }
    if !(params.rate_hz.is_finite() && params.rate_hz > 0.0 && params.rate_hz <= 1000.0) {
        bail!("node {}: rate_hz must be in (0, 1000], got {}", spec.name, params.rate_hz);
    }
    let scene = cfg.scene.as_ref().context("source = \"sim\" needs a [scene] in the pipeline")?;
    let node = ports::create_node::<ipc::Service>(cfg, &spec.name)?;
    let outlet = ports::message_outlet::<ipc::Service, AttitudeSample>(&node, names::ATTITUDE, &cfg.qos)?;
    let period_ns = (1e9 / params.rate_hz).round() as i64;
    tracing::info!(node = %spec.name, service = names::ATTITUDE, "simulated vessel at {} Hz", params.rate_hz);
    let mut last_slot = run_clock_ns() / period_ns;
    let mut seq = 0u64;
    loop {
        // As in the camera: wait every turn, so a stop request is never missed.
        let now = run_clock_ns();
        let next = (last_slot + 1) * period_ns;
        if node.wait(Duration::from_nanos((next - now).max(0) as u64)).is_err() {
            break;
        }
        let now = run_clock_ns();
        if now < next {
            continue;
        }
        let start = mono_ns();
        last_slot = now / period_ns;
        let t_ns = last_slot * period_ns;
        let mut sample = sample_for(cfg, seq, t_ns, &scene.vessel, 0.0);
        sample.trace.push(Stage::Attitude, NO_CAMERA, start, mono_ns());
        outlet.send(sample)?;
        seq += 1;
    }
    tracing::info!(node = %spec.name, "stopped after {seq} samples");
    Ok(())
}
