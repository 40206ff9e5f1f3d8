//! Camera capture node: produces one camera's frames on `plumb/<camera>/frames`, written in
//! place into loaned shared memory (no copy on the way to the extractor).
//!
//! Sources: `sim`, the built-in simulator (renders the scene on the frame grid). Frames are
//! triggered on the run clock's grid `k · period`, so the two cameras' exposures coincide.

use anyhow::{anyhow, bail, Context, Result};
use iceoryx2::prelude::*;
use plumb_runtime::clock::{mono_ns, run_clock_ns};
use plumb_runtime::{ports, NodeSpec, PipelineConfig};
use plumb_shm_types::{names, pixel_format, FrameHeader, Stage, Trace};
use serde::Deserialize;
use std::time::Duration;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Params {
    /// Where frames come from: "sim".
    source: String,
    /// Stop after this many frames (0 = until stopped).
    #[serde(default)]
    max_frames: u64,
}

/// Runs the node until SIGINT/SIGTERM or `max_frames`.
pub fn run(cfg: &PipelineConfig, spec: &NodeSpec) -> Result<()> {
    let params: Params = spec.params().map_err(|e| anyhow!(e))?;
    let camera = spec.camera.as_deref().context("camera node without camera")?;
    let (index, rig_cam) = cfg.rig.camera(camera).with_context(|| format!("camera {camera} not in the rig"))?;
    if params.source != "sim" {
        bail!("node {}: source {:?} is not supported here (use \"sim\")", spec.name, params.source);
    }
    let scene = cfg.scene.as_ref().context("source = \"sim\" needs a [scene] in the pipeline")?;
    // The simulator renders with the scene's true camera; the rig may hold a calibration of it.
    let true_cam = scene.camera(camera).with_context(|| format!("the scene has no camera {camera}"))?.model;
    let (w, h) = (true_cam.intrinsics.width as usize, true_cam.intrinsics.height as usize);
    if (rig_cam.intrinsics.width, rig_cam.intrinsics.height) != (true_cam.intrinsics.width, true_cam.intrinsics.height)
    {
        bail!(
            "camera {camera}: the rig says {}×{} but the scene renders {w}×{h}",
            rig_cam.intrinsics.width,
            rig_cam.intrinsics.height
        );
    }
    let node = ports::create_node::<ipc::Service>(cfg, &spec.name)?;
    let outlet = ports::frames_outlet(&node, &names::frames(camera), &cfg.qos, w * h)?;
    let period_ns = cfg.frame_period_ns();
    let global_from_hull = scene.global_from_hull();
    tracing::info!(node = %spec.name, service = %outlet.name(), "{w}×{h} frames at {} Hz from the simulator", cfg.frame_rate_hz);

    let mut last_slot = run_clock_ns() / period_ns;
    let mut sent = 0u64;
    let mut renderer = plumb_sim::Renderer::new();
    loop {
        // Sleep to the next slot of the frame grid; iceoryx2's wait returns an error on
        // SIGINT/SIGTERM. It is called every turn, even when behind, so a stop is never missed.
        let now = run_clock_ns();
        let next = (last_slot + 1) * period_ns;
        if node.wait(Duration::from_nanos((next - now).max(0) as u64)).is_err() {
            break;
        }
        let now = run_clock_ns();
        if now < next {
            continue;
        }
        let slot = now / period_ns;
        let exposure_ns = slot * period_ns;
        last_slot = slot;
        let start = mono_ns();
        let mut sample = outlet.publisher.loan_slice(w * h).map_err(|e| anyhow!("{}: loan: {e:?}", outlet.name()))?;
        let visible = renderer.render(scene, &true_cam, index, &global_from_hull, slot as u64, sample.payload_mut(), w);
        if !visible {
            tracing::warn!(node = %spec.name, "the pile is not in view of camera {camera}");
        }
        let mut trace = Trace::default();
        trace.push(Stage::Camera, index as u8, start, mono_ns());
        *sample.user_header_mut() = FrameHeader {
            seq: slot as u64,
            exposure_ns,
            width: w as u32,
            height: h as u32,
            stride: w as u32,
            pixel_format: pixel_format::GRAY8,
            camera: index as u32,
            flags: 0,
            trace,
        };
        sample.send().map_err(|e| anyhow!("{}: send: {e:?}", outlet.name()))?;
        outlet.notify()?;
        sent += 1;
        if params.max_frames > 0 && sent >= params.max_frames {
            break;
        }
    }
    tracing::info!(node = %spec.name, "stopped after {sent} frames");
    Ok(())
}
