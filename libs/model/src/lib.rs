//! The measurement model of Li et al., Sensors 2025, 25, 7374 (paper §3), as plain functions.
//!
//! Frames and units follow `INTERFACES.md` §1: hull frame S, global frame G (Z up), OpenCV camera
//! frame C, lengths in millimetres, angles in radians unless a name ends in `_deg`.
//! Nothing here knows about images, processes or files: it is the math that every node and tool
//! shares, tested against the paper's worked numbers.

pub mod angles;
pub mod attitude;
pub mod camera;
pub mod error_model;
pub mod plane;
pub mod stats;
pub mod survey;
pub mod tolerance;

pub use angles::PileAngles;
pub use attitude::{global_from_hull_relative, rotation_from_euler_deg, EulerDeg, InclinometerDeg};
pub use camera::{CameraModel, Intrinsics, ModelError};
pub use plane::{axis_from_planes, axis_plane_from_tangents, ImageLine};

/// 3-vector of f64, the only vector type the model uses.
pub type Vec3 = nalgebra::Vector3<f64>;
/// 3×3 matrix of f64 (rotations, intrinsics).
pub type Mat3 = nalgebra::Matrix3<f64>;
