//! What fusion logs to Rerun: the rig as pinholes at the cameras' poses (once), and per
//! measurement the axis planes, the pile's axis in the hull and global frames, and the angles
//! as series beside their tolerance band.

use plumb_model::camera::CameraModel;
use plumb_model::{Mat3, Vec3};
use plumb_runtime::viz::{camera_entity, rerun, Viz};
use plumb_shm_types::{measurement_status, PileMeasurement};

/// Half the length of the drawn axis, mm.
const AXIS_HALF_MM: f64 = 20_000.0;

fn v3(v: &Vec3) -> [f32; 3] {
    [v.x as f32, v.y as f32, v.z as f32]
}

/// The rig, logged once as static data: Z up, and each camera's pose and pinhole (its
/// intrinsics scaled to the logged images, so the images and 2-D overlays sit on it).
pub fn log_rig(viz: &Viz, names: &[String], cameras: &[CameraModel]) {
    if !viz.enabled() {
        return;
    }
    let scale = f64::from(viz.settings.image_scale.max(1));
    let rig: Vec<(String, CameraModel)> = names.iter().cloned().zip(cameras.iter().copied()).collect();
    viz.log(move |rec| {
        rec.log_static("world", &rerun::ViewCoordinates::RIGHT_HAND_Z_UP())?;
        // The series' names and colours: the tolerance red, the near band amber.
        for (path, name, colour, width) in [
            ("series/inclination/inclination_deg", "inclination", [60, 140, 255], 2.5),
            ("series/inclination/sigma_deg", "σ", [150, 150, 150], 1.0),
            ("series/inclination/tolerance_deg", "tolerance", [200, 30, 30], 2.0),
            ("series/inclination/near_deg", "near", [225, 150, 0], 1.5),
            ("series/verticality/verticality_deg", "verticality", [60, 140, 255], 2.5),
            ("series/verticality/tolerance_min_deg", "90° − tolerance", [200, 30, 30], 2.0),
            ("series/roll_pitch/roll_deg", "roll", [230, 90, 60], 1.5),
            ("series/roll_pitch/pitch_deg", "pitch", [60, 180, 90], 1.5),
        ] {
            rec.log_static(
                path,
                &rerun::SeriesLines::new().with_names([name]).with_colors([colour]).with_widths([width]),
            )?;
        }
        for (name, cam) in &rig {
            let hull_from_cam: Mat3 = cam.cam_from_hull.transpose();
            let m = hull_from_cam.transpose(); // column-major for Rerun = row-major of the transpose
            let cols = [
                [m[(0, 0)], m[(0, 1)], m[(0, 2)]],
                [m[(1, 0)], m[(1, 1)], m[(1, 2)]],
                [m[(2, 0)], m[(2, 1)], m[(2, 2)]],
            ];
            let cols = cols.map(|c| c.map(|x| x as f32));
            rec.log_static(
                camera_entity(name),
                &rerun::Transform3D::from_translation_mat3x3(v3(&cam.centre_in_hull_mm()), rerun::Mat3x3::from(cols)),
            )?;
            let k = &cam.intrinsics;
            rec.log_static(
                camera_entity(name),
                &rerun::Pinhole::from_focal_length_and_resolution(
                    [(k.fx / scale) as f32, (k.fy / scale) as f32],
                    [(f64::from(k.width) / scale) as f32, (f64::from(k.height) / scale) as f32],
                )
                .with_principal_point([(k.cx / scale) as f32, (k.cy / scale) as f32])
                .with_image_plane_distance(8000.0),
            )?;
        }
        Ok(())
    });
}

/// The measured pile as a wireframe: rings and lines on a cylinder of `radius_mm` from `lo` to
/// `hi` (hull frame, mm), so the 3-D view shows the pile itself between the cameras.
fn pile_wireframe(lo: &Vec3, hi: &Vec3, radius_mm: f64) -> rerun::LineStrips3D {
    let axis = (hi - lo).normalize();
    let side = if axis.x.abs() < 0.9 { Vec3::x() } else { Vec3::y() };
    let (u, w) = {
        let u = axis.cross(&side).normalize();
        (u, axis.cross(&u))
    };
    let at = |t: f64, a: f64| lo + (hi - lo) * t + (u * a.cos() + w * a.sin()) * radius_mm;
    let tau = std::f64::consts::TAU;
    let rings =
        (0..=8).map(|i| (0..=48).map(|j| v3(&at(f64::from(i) / 8.0, tau * f64::from(j) / 48.0))).collect::<Vec<_>>());
    let lines = (0..12).map(|j| {
        let a = tau * f64::from(j) / 12.0;
        vec![v3(&at(0.0, a)), v3(&at(1.0, a))]
    });
    rerun::LineStrips3D::new(rings.chain(lines).collect::<Vec<_>>()).with_colors([[230, 120, 30]])
}

/// One measurement: series always; the 3-D axis and planes when it is ok.
///
/// `counts` are fusion's own drop counters: observations that came too late to pair, and
/// attitude samples rejected as implausible.
pub fn log_measurement(
    viz: &Viz,
    m: &PileMeasurement,
    (cameras, names): (&[CameraModel], &[String]),
    (busy_ns, late, rejected): (i64, u64, u64),
) {
    if !viz.enabled() {
        return;
    }
    let (tol, near) = (viz.tolerance.inclination_deg, viz.tolerance.near_deg);
    let (m, node) = (*m, viz.node().to_string());
    // The planes of the cameras in use, drawn through the axis point nearest their centroid.
    let used: Vec<(String, Vec3)> = names
        .iter()
        .zip(cameras)
        .zip(&m.cameras)
        .filter(|(_, q)| q.used == 1)
        .map(|((n, c), _)| (n.clone(), c.centre_in_hull_mm()))
        .collect();
    let (point, axis) = (Vec3::from(m.axis_point_hull_mm), Vec3::from(m.axis_hull));
    let radii: Vec<f64> =
        m.cameras.iter().filter(|q| q.used == 1 && q.radius_mm.is_finite()).map(|q| q.radius_mm).collect();
    let radius_mm = if radii.is_empty() { f64::NAN } else { radii.iter().sum::<f64>() / radii.len() as f64 };
    let geometry = (m.status == measurement_status::OK && !used.is_empty() && point.iter().all(|v| v.is_finite()))
        .then(|| {
            let centroid = used.iter().map(|(_, c)| c).sum::<Vec3>() / used.len() as f64;
            (point + axis * axis.dot(&(centroid - point)), used)
        });
    viz.log_at(m.seq, m.t_ns, move |rec| {
        rec.log(format!("latency/{node}_ms"), &rerun::Scalars::single(busy_ns as f64 / 1e6))?;
        rec.log(format!("drops/{node}/late_observations"), &rerun::Scalars::single(late as f64))?;
        rec.log(format!("drops/{node}/attitude_rejected"), &rerun::Scalars::single(rejected as f64))?;
        rec.log("series/verticality/tolerance_min_deg", &rerun::Scalars::single(90.0 - tol))?;
        rec.log("series/inclination/tolerance_deg", &rerun::Scalars::single(tol))?;
        rec.log("series/inclination/near_deg", &rerun::Scalars::single(near))?;
        if m.status != measurement_status::OK {
            return Ok(());
        }
        rec.log("series/verticality/verticality_deg", &rerun::Scalars::single(m.verticality_deg))?;
        rec.log("series/inclination/inclination_deg", &rerun::Scalars::single(m.inclination_deg))?;
        rec.log("series/inclination/sigma_deg", &rerun::Scalars::single(m.sigma_deg))?;
        rec.log("series/roll_pitch/roll_deg", &rerun::Scalars::single(m.roll_deg))?;
        rec.log("series/roll_pitch/pitch_deg", &rerun::Scalars::single(m.pitch_deg))?;
        rec.log("series/azimuth/azimuth_deg", &rerun::Scalars::single(m.azimuth_deg))?;
        let Some((p, centres)) = geometry else { return Ok(()) };
        let (lo, hi) = (p - axis * AXIS_HALF_MM, p + axis * AXIS_HALF_MM);
        if radius_mm.is_finite() {
            rec.log("world/hull/pile", &pile_wireframe(&lo, &hi, radius_mm))?;
        }
        rec.log(
            "world/hull/axis",
            &rerun::Arrows3D::from_vectors([v3(&(hi - lo))]).with_origins([v3(&lo)]).with_colors([[255, 140, 0]]),
        )?;
        for (name, c) in &centres {
            rec.log(
                format!("world/hull/planes/{name}"),
                &rerun::LineStrips3D::new([[v3(c), v3(&lo), v3(&hi), v3(c)]]).with_colors([[0, 200, 255]]),
            )?;
        }
        // The global frame's axis, drawn from the same base point turned into the global frame.
        let g = Vec3::from(m.axis_global);
        let [r, pch, y] = m.attitude_deg;
        let global_from_hull = plumb_model::attitude::EulerDeg::new(r, pch, y).global_from_hull();
        let base = global_from_hull * lo;
        rec.log(
            "world/axis",
            &rerun::Arrows3D::from_vectors([v3(&(g * 2.0 * AXIS_HALF_MM))])
                .with_origins([v3(&base)])
                .with_colors([[40, 220, 40]]),
        )
    });
}
