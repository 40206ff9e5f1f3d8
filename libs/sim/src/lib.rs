//! The built-in simulator: a scene (pile, camera layout, vessel), its exact truth, and a renderer
//! of each camera's view with an area-sampled silhouette, so that the truth is known exactly.

pub mod calib;
pub mod render;
pub mod scene;

use plumb_model::attitude::EulerDeg;

/// What the simulated attitude sensor reads at `t_s`, in the device's signs: the truth times
/// its `signs`, plus its bias and noise.
pub fn sensor_reading(scene: &Scene, t_s: f64, noise: &mut Gauss) -> EulerDeg {
    let e = scene.vessel_at(t_s);
    let s = &scene.sensor;
    EulerDeg::new(
        s.signs[0] * e.roll_deg + s.bias_deg[0] + s.noise_deg * noise.sample(),
        s.signs[1] * e.pitch_deg + s.bias_deg[1] + s.noise_deg * noise.sample(),
        s.signs[2] * e.yaw_deg + s.bias_deg[2] + s.noise_deg * noise.sample(),
    )
}

/// Seconds into a live run for the simulator's motion: the run clock's time of day, so every
/// node of a run agrees without sharing a start time.
pub fn live_time_s(t_ns: i64) -> f64 {
    t_ns.rem_euclid(86_400_000_000_000) as f64 / 1e9
}

pub use render::{render_clean, render_frame, FramePool, Gauss, Renderer};
pub use scene::{Look, Motion, Occluder, Output, Scene, SceneError, SensorSim, SimCamera};
