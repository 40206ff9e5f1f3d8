//! The built-in simulator: a scene (pile, camera layout, vessel), its exact truth, and a renderer
//! of each camera's view with an area-sampled silhouette, so that the truth is known exactly.

pub mod render;
pub mod scene;

pub use render::{render_clean, render_gray, Renderer};
pub use scene::{Look, Occluder, Scene, SceneError, SimCamera};
