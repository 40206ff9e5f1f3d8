//! Axis extraction: the pile's two silhouette edges in a grey frame, located to a fraction of a
//! pixel, undistorted as points, fitted robustly as lines, and turned into the plane through the
//! camera that contains the pile's axis (the bisector of the two tangent planes).
//!
//! Functions borrow the image (`GrayView`), so a shared-memory sample is the input with no copy;
//! the caller owns the scratch buffers, so the hot path does not allocate.

pub mod edges;
pub mod fit;

pub use edges::{find_edge_points, EdgeParams, GrayView};
pub use fit::{extract_axis, AxisFit, ExtractError, ExtractParams, Scratch};
