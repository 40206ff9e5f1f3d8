//! Camera intrinsics from chessboard views (paper §4.1): OpenCV's corner detection (either
//! detector), sub-pixel refinement, `calibrateCamera`, then per-view reprojection errors so bad
//! views can be named and dropped.

use crate::calib::CalibError;
use opencv::core::{Mat, Point2f, Point3f, Size, TermCriteria, Vector};
use opencv::prelude::*;
use plumb_model::camera::Intrinsics;

/// Largest side at which corners are searched for; bigger images are searched downscaled and
/// refined at full resolution (the search is slow and no better on 8 Mpx).
const SEARCH_SIDE_PX: i32 = 1600;

/// Which of OpenCV's chessboard detectors to use.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Detector {
    /// `findChessboardCornersSB`: fails fast (0.2 s at 1600 px) whatever the view shows; copes
    /// with blur and glare. The default.
    SectorBased,
    /// `findChessboardCorners`: finds steeply tilted boards the sector-based one misses, but
    /// shown a board of another size than asked for it spends minutes failing (measured: > 2 min
    /// on one 1600 px view), and a board cut by the image edge takes it ~5 s. Use it only once
    /// the size is known to be right (another view's board was found).
    Classic,
}

/// A chessboard's inner corners (`cols × rows`, OpenCV's `patternSize`) in one 8-bit gray view,
/// refined to sub-pixel, in OpenCV's order; `None` when the board is not found whole.
pub fn find_chessboard(
    gray: &[u8],
    width: u32,
    height: u32,
    (cols, rows): (u32, u32),
    detector: Detector,
) -> Result<Option<Vec<(f64, f64)>>, CalibError> {
    let (w, h) = (width as i32, height as i32);
    if gray.len() < (width as usize) * (height as usize) {
        return Err(CalibError::Input(format!("image buffer of {} bytes for {width}×{height}", gray.len())));
    }
    let full = Mat::new_rows_cols_with_data(h, w, &gray[..(width as usize) * (height as usize)])?;
    let pattern = Size::new(cols as i32, rows as i32);
    let scale = f64::from(SEARCH_SIDE_PX) / f64::from(w.max(h));
    let small = if scale < 1.0 {
        let mut small = Mat::default();
        let size = Size::new((f64::from(w) * scale).round() as i32, (f64::from(h) * scale).round() as i32);
        opencv::imgproc::resize(&full, &mut small, size, 0.0, 0.0, opencv::imgproc::INTER_AREA)?;
        Some(small)
    } else {
        None
    };
    // Searched downscaled, then (sector-based only: it fails fast) at full resolution when the
    // squares were too small to survive the downscale.
    let mut corners: Vector<Point2f> = Vector::new();
    let mut on_small = small.is_some();
    let mut found = match &small {
        Some(s) => detect(s, pattern, &mut corners, detector)?,
        None => detect(&full, pattern, &mut corners, detector)?,
    };
    if !found && on_small && detector == Detector::SectorBased {
        found = detect(&full, pattern, &mut corners, detector)?;
        on_small = false;
    }
    if !found || corners.len() != (cols * rows) as usize {
        return Ok(None);
    }
    if let (true, Some(s)) = (on_small, &small) {
        // Back to full-resolution pixels (pixel centres at integers in both).
        let (sx, sy) = (f64::from(w) / f64::from(s.cols()), f64::from(h) / f64::from(s.rows()));
        corners = corners
            .iter()
            .map(|p| {
                Point2f::new(((f64::from(p.x) + 0.5) * sx - 0.5) as f32, ((f64::from(p.y) + 0.5) * sy - 0.5) as f32)
            })
            .collect();
    }
    // The refinement window: a third of the smallest corner spacing, so it never reaches the
    // next corner, and at least 5 px.
    let spacing = min_spacing(&corners, cols as usize).unwrap_or(15.0);
    let half = ((spacing / 3.0).floor() as i32).clamp(3, 40);
    let criteria = TermCriteria::new(opencv::core::TermCriteria_COUNT + opencv::core::TermCriteria_EPS, 100, 1e-4)?;
    opencv::imgproc::corner_sub_pix(&full, &mut corners, Size::new(half, half), Size::new(-1, -1), criteria)?;
    Ok(Some(corners.iter().map(|p| (f64::from(p.x), f64::from(p.y))).collect()))
}

/// One run of the chosen detector.
fn detect(
    img: &impl opencv::core::ToInputArray,
    pattern: Size,
    corners: &mut Vector<Point2f>,
    detector: Detector,
) -> opencv::Result<bool> {
    match detector {
        Detector::SectorBased => opencv::calib3d::find_chessboard_corners_sb(
            img,
            pattern,
            corners,
            opencv::calib3d::CALIB_CB_NORMALIZE_IMAGE,
        ),
        Detector::Classic => opencv::calib3d::find_chessboard_corners(
            img,
            pattern,
            corners,
            opencv::calib3d::CALIB_CB_ADAPTIVE_THRESH | opencv::calib3d::CALIB_CB_NORMALIZE_IMAGE,
        ),
    }
}

/// The smallest distance between neighbouring corners, px.
fn min_spacing(corners: &Vector<Point2f>, cols: usize) -> Option<f64> {
    let p: Vec<Point2f> = corners.to_vec();
    let mut best = f64::INFINITY;
    for (i, a) in p.iter().enumerate() {
        for j in [i + 1, i + cols] {
            if let Some(b) = p.get(j) {
                if j == i + 1 && (i + 1) % cols == 0 {
                    continue;
                }
                best = best.min(f64::from(a.x - b.x).hypot(f64::from(a.y - b.y)));
            }
        }
    }
    best.is_finite().then_some(best)
}

/// The result of a chessboard calibration.
#[derive(Debug, Clone)]
pub struct IntrinsicsFit {
    pub intrinsics: Intrinsics,
    /// OpenCV's RMS reprojection error over all corners, px.
    pub rms_px: f64,
    /// RMS reprojection error of each view, px, in the order given.
    pub view_rms_px: Vec<f64>,
}

/// Which distortion terms are estimated; the others are held at zero. All five by default, as
/// OpenCV does. Narrow lenses constrain k3 and the tangential terms poorly (they trade off
/// against the principal point): hold them at zero there.
#[derive(Debug, Clone, Copy)]
pub struct LensModel {
    pub k3: bool,
    pub tangential: bool,
}

impl Default for LensModel {
    fn default() -> Self {
        Self { k3: true, tangential: true }
    }
}

impl LensModel {
    fn opencv_flags(self) -> i32 {
        let mut f = 0;
        if !self.k3 {
            f |= opencv::calib3d::CALIB_FIX_K3;
        }
        if !self.tangential {
            f |= opencv::calib3d::CALIB_ZERO_TANGENT_DIST;
        }
        f
    }
}

/// `calibrateCamera` on views of a `cols × rows` board of `square_mm` squares: fx, fy, cx, cy
/// and `[k1, k2, p1, p2, k3]`.
pub fn calibrate_intrinsics(
    views: &[Vec<(f64, f64)>],
    (cols, rows): (u32, u32),
    square_mm: f64,
    (width, height): (u32, u32),
    model: LensModel,
) -> Result<IntrinsicsFit, CalibError> {
    if views.len() < 3 {
        return Err(CalibError::Input(format!("{} usable views: calibration needs at least 3", views.len())));
    }
    let board: Vector<Point3f> = (0..rows)
        .flat_map(|j| {
            (0..cols).map(move |i| Point3f::new(i as f32 * square_mm as f32, j as f32 * square_mm as f32, 0.0))
        })
        .collect();
    let mut object_points: Vector<Vector<Point3f>> = Vector::new();
    let mut image_points: Vector<Vector<Point2f>> = Vector::new();
    for v in views {
        if v.len() != board.len() {
            return Err(CalibError::Input(format!("a view has {} corners, the board {}", v.len(), board.len())));
        }
        object_points.push(board.clone());
        image_points.push(v.iter().map(|(u, v)| Point2f::new(*u as f32, *v as f32)).collect());
    }
    let mut k = Mat::default();
    let mut dist = Mat::default();
    let mut rvecs: Vector<Mat> = Vector::new();
    let mut tvecs: Vector<Mat> = Vector::new();
    let criteria = TermCriteria::new(opencv::core::TermCriteria_COUNT + opencv::core::TermCriteria_EPS, 100, 1e-12)?;
    let rms_px = opencv::calib3d::calibrate_camera(
        &object_points,
        &image_points,
        Size::new(width as i32, height as i32),
        &mut k,
        &mut dist,
        &mut rvecs,
        &mut tvecs,
        model.opencv_flags(),
        criteria,
    )?;
    let mut view_rms_px = Vec::with_capacity(views.len());
    for (i, seen) in image_points.iter().enumerate() {
        let mut projected: Vector<Point2f> = Vector::new();
        opencv::calib3d::project_points(
            &board,
            &rvecs.get(i)?,
            &tvecs.get(i)?,
            &k,
            &dist,
            &mut projected,
            &mut Mat::default(),
            0.0,
        )?;
        let sum: f64 = seen
            .iter()
            .zip(projected.iter())
            .map(|(a, b)| f64::from(a.x - b.x).powi(2) + f64::from(a.y - b.y).powi(2))
            .sum();
        view_rms_px.push((sum / seen.len() as f64).sqrt());
    }
    let d: Vec<f64> = (0..5).map(|i| dist.at::<f64>(i).copied()).collect::<Result<_, _>>()?;
    let intrinsics = Intrinsics {
        width,
        height,
        fx: *k.at_2d::<f64>(0, 0)?,
        fy: *k.at_2d::<f64>(1, 1)?,
        cx: *k.at_2d::<f64>(0, 2)?,
        cy: *k.at_2d::<f64>(1, 2)?,
        dist: [d[0], d[1], d[2], d[3], d[4]],
    };
    intrinsics.validate()?;
    Ok(IntrinsicsFit { intrinsics, rms_px, view_rms_px })
}

/// The fraction of a 6×6 grid over the image that the views' corners reach: low coverage leaves
/// the distortion at the edges unconstrained.
pub fn coverage(views: &[Vec<(f64, f64)>], width: u32, height: u32) -> f64 {
    const N: usize = 6;
    let mut cells = [false; N * N];
    for (u, v) in views.iter().flatten() {
        let i = ((u / f64::from(width)) * N as f64).floor();
        let j = ((v / f64::from(height)) * N as f64).floor();
        if (0.0..N as f64).contains(&i) && (0.0..N as f64).contains(&j) {
            cells[j as usize * N + i as usize] = true;
        }
    }
    cells.iter().filter(|c| **c).count() as f64 / (N * N) as f64
}
