//! The naive approach a user might pick instead, kept to be measured side by side: OpenCV
//! Canny + probabilistic Hough, the midline of the two strongest near-vertical segments, and the
//! paper's Eq. 4 for its plane.

use crate::image::ImageView;
use opencv::core::{Mat, Vec4i, Vector};
use plumb_model::camera::CameraModel;
use plumb_model::Vec3;

/// Why the baseline gave no plane.
#[derive(Debug, thiserror::Error)]
pub enum BaselineError {
    #[error("OpenCV: {0}")]
    OpenCv(#[from] opencv::Error),
    #[error("fewer than two near-vertical Hough segments")]
    NotFound,
    #[error("the image is not stored contiguously")]
    Layout,
}

/// The axis-plane normal (hull frame) of the midline of the two strongest near-vertical
/// segments (Canny 50/150, HoughLinesP 1 px, 0.05°, votes 80, length ≥ h/8, gap ≤ 20 px).
pub fn baseline_plane(img: &ImageView, cam: &CameraModel) -> Result<Vec3, BaselineError> {
    let (w, h) = (img.width(), img.height());
    let data = img.to_gray();
    if data.len() < w * h {
        return Err(BaselineError::Layout);
    }
    let src = Mat::new_rows_cols_with_data(h as i32, w as i32, &data[..w * h])?;
    let mut edges = Mat::default();
    opencv::imgproc::canny(&src, &mut edges, 50.0, 150.0, 3, false)?;
    let mut segments = Vector::<Vec4i>::new();
    // Fine angle bins (0.05°): a slanted pile edge must not smear over rho bins.
    opencv::imgproc::hough_lines_p(&edges, &mut segments, 1.0, 0.05f64.to_radians(), 80, h as f64 / 8.0, 20.0)?;
    // Near-vertical segments, longest first; the two strongest that are apart are the pile.
    let mut s: Vec<(f64, [f64; 4])> = segments
        .iter()
        .map(|l| [f64::from(l[0]), f64::from(l[1]), f64::from(l[2]), f64::from(l[3])])
        .filter(|l| (l[2] - l[0]).abs() < 0.2 * (l[3] - l[1]).abs())
        .map(|l| ((l[2] - l[0]).hypot(l[3] - l[1]), l))
        .collect();
    s.sort_by(|a, b| b.0.total_cmp(&a.0));
    let first = s.first().ok_or(BaselineError::NotFound)?.1;
    let u_at = |l: &[f64; 4], v: f64| l[0] + (l[2] - l[0]) * (v - l[1]) / (l[3] - l[1]);
    let mid_v = h as f64 / 2.0;
    let second = s
        .iter()
        .map(|x| x.1)
        .find(|l| (u_at(l, mid_v) - u_at(&first, mid_v)).abs() > 24.0)
        .ok_or(BaselineError::NotFound)?;
    // The midline through two rows, undistorted, as u = k·v + b, then Eq. 4.
    let (v0, v1) = (0.0, h as f64 - 1.0);
    let p0 = ((u_at(&first, v0) + u_at(&second, v0)) / 2.0, v0);
    let p1 = ((u_at(&first, v1) + u_at(&second, v1)) / 2.0, v1);
    let (a, b) = (cam.intrinsics.undistort_pixel(p0.0, p0.1), cam.intrinsics.undistort_pixel(p1.0, p1.1));
    let (Some(a), Some(b)) = (a, b) else { return Err(BaselineError::NotFound) };
    let k = (b.0 - a.0) / (b.1 - a.1);
    let n = cam.plane_normal_eq4(k, a.0 - k * a.1);
    n.try_normalize(1e-300).ok_or(BaselineError::NotFound)
}
