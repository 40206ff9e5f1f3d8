//! Camera pose from surveyed targets (paper §4.2): EPnP, then Levenberg–Marquardt refinement,
//! with OpenCV; the reprojection error of every target says how far to trust it.

use opencv::core::{Mat, Point2d, Point3d, TermCriteria, Vector};
use opencv::prelude::*;
use plumb_model::camera::{CameraModel, Intrinsics};
use plumb_model::{Mat3, Vec3};

#[derive(Debug, thiserror::Error)]
pub enum CalibError {
    #[error("OpenCV: {0}")]
    OpenCv(#[from] opencv::Error),
    #[error("{0} targets: a pose needs at least 4")]
    TooFew(usize),
    #[error("EPnP found no pose")]
    NoPose,
    #[error("{0}")]
    Model(#[from] plumb_model::ModelError),
    #[error("{0}")]
    Input(String),
}

/// A pose from targets and its quality.
#[derive(Debug, Clone)]
pub struct PoseFit {
    pub camera: CameraModel,
    /// Reprojection error of each target, px.
    pub residuals_px: Vec<f64>,
    /// The targets' spread off their best-fit plane relative to their spread in it (0 = coplanar).
    pub planarity: f64,
}

/// `X_cam = R·X_hull + t` from hull-frame target centres (mm) and their pixel centres.
pub fn pose_from_targets(intrinsics: &Intrinsics, targets: &[(Vec3, (f64, f64))]) -> Result<PoseFit, CalibError> {
    if targets.len() < 4 {
        return Err(CalibError::TooFew(targets.len()));
    }
    let obj: Vector<Point3d> = targets.iter().map(|(p, _)| Point3d::new(p.x, p.y, p.z)).collect();
    let img: Vector<Point2d> = targets.iter().map(|(_, (u, v))| Point2d::new(*u, *v)).collect();
    let k = Mat::from_slice_2d(&[
        [intrinsics.fx, 0.0, intrinsics.cx],
        [0.0, intrinsics.fy, intrinsics.cy],
        [0.0, 0.0, 1.0],
    ])?;
    let d = Mat::from_slice(&intrinsics.dist)?;
    let (mut rvec, mut tvec) = (Mat::default(), Mat::default());
    if !opencv::calib3d::solve_pnp(&obj, &img, &k, &d, &mut rvec, &mut tvec, false, opencv::calib3d::SOLVEPNP_EPNP)? {
        return Err(CalibError::NoPose);
    }
    let criteria = TermCriteria::new(opencv::core::TermCriteria_COUNT + opencv::core::TermCriteria_EPS, 100, 1e-12)?;
    opencv::calib3d::solve_pnp_refine_lm(&obj, &img, &k, &d, &mut rvec, &mut tvec, criteria)?;
    let mut rmat = Mat::default();
    opencv::calib3d::rodrigues(&rvec, &mut rmat, &mut Mat::default())?;
    let mut r = Mat3::zeros();
    for i in 0..3 {
        for j in 0..3 {
            r[(i, j)] = *rmat.at_2d::<f64>(i as i32, j as i32)?;
        }
    }
    let t = Vec3::new(*tvec.at::<f64>(0)?, *tvec.at::<f64>(1)?, *tvec.at::<f64>(2)?);
    let camera = CameraModel::new(*intrinsics, r, t)?;
    let residuals_px = targets
        .iter()
        .map(|(p, (u, v))| camera.project(p).map_or(f64::INFINITY, |q| (q.x - u).hypot(q.y - v)))
        .collect();
    let mean = targets.iter().fold(Vec3::zeros(), |a, (p, _)| a + p) / targets.len() as f64;
    let mut cov = Mat3::zeros();
    for (p, _) in targets {
        cov += (p - mean) * (p - mean).transpose();
    }
    let mut ev: Vec<f64> = cov.symmetric_eigenvalues().iter().map(|v| v.max(0.0).sqrt()).collect();
    ev.sort_by(f64::total_cmp);
    let planarity = if ev[2] > 0.0 { ev[0] / ev[2] } else { 0.0 };
    Ok(PoseFit { camera, residuals_px, planarity })
}
