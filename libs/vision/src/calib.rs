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
    /// 1σ of the camera's orientation, radians (the largest over the axes), from the residuals:
    /// what the rig's `sigma_rotation_deg` carries into the measurement's σ.
    pub rotation_sigma_rad: f64,
}

/// 1σ of a pose's orientation from its targets: the Gauss–Newton covariance
/// `σ²·(JᵀJ)⁻¹` of a small rotation ω and shift δt applied to the camera
/// (`X_cam = exp(ω)·R·X + t + δt`), with σ² the residuals' variance per coordinate (over
/// 2N − 6 degrees of freedom, and not below 0.05 px). The largest σ over the rotation's axes.
fn rotation_sigma(camera: &CameraModel, targets: &[(Vec3, (f64, f64))], residuals_px: &[f64]) -> Option<f64> {
    let n = targets.len();
    if n < 4 {
        return None;
    }
    let project = |params: &[f64; 6], p: &Vec3| -> Option<(f64, f64)> {
        let w = Vec3::new(params[0], params[1], params[2]);
        let turn = nalgebra::Rotation3::from_scaled_axis(w).into_inner();
        let x =
            turn * (camera.cam_from_hull * p + camera.t_cam_from_hull_mm) + Vec3::new(params[3], params[4], params[5]);
        if x.z <= 0.0 {
            return None;
        }
        let k = &camera.intrinsics;
        Some(k.distort_pixel(k.fx * x.x / x.z + k.cx, k.fy * x.y / x.z + k.cy))
    };
    let mut jtj = nalgebra::Matrix6::<f64>::zeros();
    let steps = [1e-7, 1e-7, 1e-7, 1e-3, 1e-3, 1e-3];
    for (p, _) in targets {
        let base = project(&[0.0; 6], p)?;
        let mut rows = [[0.0f64; 6]; 2];
        for (j, h) in steps.iter().enumerate() {
            let mut q = [0.0; 6];
            q[j] = *h;
            let moved = project(&q, p)?;
            rows[0][j] = (moved.0 - base.0) / h;
            rows[1][j] = (moved.1 - base.1) / h;
        }
        for r in rows {
            let v = nalgebra::Vector6::from_row_slice(&r);
            jtj += v * v.transpose();
        }
    }
    let ss: f64 = residuals_px.iter().map(|r| r * r).sum();
    let dof = (2 * n).saturating_sub(6).max(1) as f64;
    let var = (ss / dof).max(0.05f64.powi(2));
    let cov = jtj.try_inverse()? * var;
    let rot = cov.fixed_view::<3, 3>(0, 0).into_owned();
    let worst = rot.symmetric_eigenvalues().max();
    worst.is_finite().then(|| worst.max(0.0).sqrt())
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
    let residuals_px: Vec<f64> = targets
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
    let mut camera = camera;
    let rotation_sigma_rad = rotation_sigma(&camera, targets, &residuals_px).unwrap_or(0.0);
    camera.rotation_sigma_rad = rotation_sigma_rad;
    Ok(PoseFit { camera, residuals_px, planarity, rotation_sigma_rad })
}
