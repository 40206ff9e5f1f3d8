//! Axis extraction: the pile's two silhouette edges in a grey frame, located to a fraction of a
//! pixel, undistorted as points, fitted robustly as lines, and turned into the plane through the
//! camera that contains the pile's axis (the bisector of the two tangent planes). The pile is
//! tracked from frame to frame, with a full search on start-up and on loss.
//!
//! Functions borrow the image (`GrayView`), so a shared-memory sample is the input with no copy;
//! the extractor owns its scratch buffers, so the hot path does not allocate once warm.

pub mod aruco;
pub mod baseline;
pub mod calib;
pub mod chessboard;
pub mod edges;
pub mod fit;
pub mod search;

pub use edges::{EdgeParams, GrayView};
pub use fit::{extract_axis, AxisFit, ExtractError, ExtractParams, Extractor};
pub use search::{Roi, SearchParams};
