//! Axis extraction: the pile's two silhouette edges in a grey, RGB or Bayer frame, located to a
//! fraction of a pixel, undistorted as points, fitted robustly as lines, checked to be one
//! pile's, and turned into the plane through the camera that contains the pile's axis (the
//! bisector of the two tangent planes). The pile is tracked from frame to frame, with a full
//! search on start-up and on loss.
//!
//! Functions borrow the image (`ImageView`), so a shared-memory sample is the input with no copy;
//! the extractor owns its scratch buffers, so the hot path does not allocate once warm.

pub mod aruco;
pub mod baseline;
pub mod calib;
pub mod chessboard;
pub mod edges;
pub mod fit;
pub mod hue;
pub mod image;
pub mod search;
pub mod tone;
pub mod turn;
pub mod video;
pub mod workflow;

pub use edges::EdgeParams;
pub use fit::{extract_axis, AxisFit, ExtractError, ExtractParams, Extractor};
pub use image::{ImageView, Layout};
pub use search::{Roi, SearchParams};
pub use turn::Turn;
