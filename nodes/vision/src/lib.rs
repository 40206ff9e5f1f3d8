//! Axis extraction: silhouette edges, undistortion, robust line fits, axis planes
