//! Property tests: random rigs and random pile axes are recovered from exact image lines.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)] // test code: a failed unwrap is a failed test

use plumb_model::angles::PileAngles;
use plumb_model::camera::{CameraModel, Intrinsics};
use plumb_model::plane::{axis_from_planes, axis_plane_from_tangents, ImageLine};
use plumb_model::{Mat3, Vec3};
use proptest::prelude::*;

/// A camera at `centre` looking at `target`, rolled by `roll` about its optical axis.
fn look_at(intrinsics: Intrinsics, centre: Vec3, target: Vec3, roll: f64) -> CameraModel {
    let z = (target - centre).normalize();
    let up = Vec3::z();
    let x = z.cross(&up).normalize(); // camera x: right, horizontal
    let y = z.cross(&x); // camera y: down
    let (s, c) = roll.sin_cos();
    let (x, y) = (c * x + s * y, -s * x + c * y);
    let cam_from_hull = Mat3::from_rows(&[x.transpose(), y.transpose(), z.transpose()]);
    let t = -(cam_from_hull * centre);
    CameraModel::new(intrinsics, cam_from_hull, t).unwrap()
}

fn lens(f: f64) -> Intrinsics {
    Intrinsics { width: 2048, height: 4096, fx: f, fy: f * 1.0001, cx: 1030.0, cy: 2050.0, dist: [0.0; 5] }
}

/// The image line of a hull-frame plane through the camera with normal n: ℓ = K⁻ᵀ·R·n.
fn image_line_of_plane(cam: &CameraModel, n: &Vec3) -> ImageLine {
    let k_inv_t = cam.intrinsics.k().try_inverse().unwrap().transpose();
    let l = k_inv_t * (cam.cam_from_hull * n);
    ImageLine { a: l.x, b: l.y, c: l.z }
}

/// Normals of the two planes through `c` tangent to the cylinder (p0, d, r).
fn tangent_normals(c: &Vec3, p0: &Vec3, d: &Vec3, r: f64) -> (Vec3, Vec3) {
    let w = p0 - c;
    let w_perp = w - d * d.dot(&w);
    let rho = w_perp.norm();
    let e1 = w_perp / rho;
    let e2 = d.cross(&e1);
    let sin_g = r / rho;
    let cos_g = (1.0 - sin_g * sin_g).sqrt();
    let t1 = cos_g * e1 + sin_g * e2;
    let t2 = cos_g * e1 - sin_g * e2;
    (d.cross(&t1), d.cross(&t2))
}

fn angle_between(a: &Vec3, b: &Vec3) -> f64 {
    let (a, b) = (a.normalize(), b.normalize());
    a.cross(&b).norm().atan2(a.dot(&b).abs())
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(500))]

    #[test]
    fn axis_recovered_from_exact_axis_lines(
        incl in 0.0f64..8.0, az in 0.0f64..360.0,
        dist in 3_000.0f64..60_000.0, sep_deg in 40.0f64..140.0, base_deg in 0.0f64..360.0,
        f in 2_000.0f64..12_000.0, roll_l in -0.2f64..0.2, roll_r in -0.2f64..0.2,
        h in -2_000.0f64..2_000.0,
    ) {
        let d = PileAngles::axis_from_inclination(incl, az);
        let p0 = Vec3::new(100.0, -50.0, 0.0);
        let place = |deg: f64| {
            let a = f64::to_radians(deg);
            p0 + Vec3::new(dist * a.cos(), dist * a.sin(), h)
        };
        let target = p0 + d * 2_000.0;
        let left = look_at(lens(f), place(base_deg), target, roll_l);
        let right = look_at(lens(f), place(base_deg + sep_deg), target, roll_r);
        let mut normals = Vec::new();
        for cam in [&left, &right] {
            let (a, b) = (p0 - d * 1_000.0, p0 + d * 5_000.0);
            let (pa, pb) = (cam.project(&a).unwrap(), cam.project(&b).unwrap());
            let line = ImageLine::through((pa.x, pa.y), (pb.x, pb.y));
            normals.push(cam.plane_normal_in_hull(&line));
        }
        let axis = axis_from_planes(&normals[0], &normals[1]);
        prop_assert!(angle_between(&axis, &d) < 1e-9, "error {} rad", angle_between(&axis, &d));
        let got = PileAngles::from_axis_global(&axis).unwrap();
        prop_assert!((got.inclination_deg - incl).abs() < 1e-7);
    }

    #[test]
    fn axis_recovered_from_exact_silhouette_edges(
        incl in 0.0f64..8.0, az in 0.0f64..360.0,
        dist in 3_000.0f64..60_000.0, sep_deg in 40.0f64..140.0,
        radius in 50.0f64..5_000.0, f in 2_000.0f64..12_000.0,
    ) {
        prop_assume!(radius < dist * 0.3);
        let d = PileAngles::axis_from_inclination(incl, az);
        let p0 = Vec3::new(0.0, 0.0, 0.0);
        let place = |deg: f64| {
            let a = f64::to_radians(deg);
            Vec3::new(dist * a.cos(), dist * a.sin(), 500.0)
        };
        let target = p0 + d * 1_000.0;
        let cams = [look_at(lens(f), place(10.0), target, 0.0),
                    look_at(lens(f), place(10.0 + sep_deg), target, 0.0)];
        let mut normals = Vec::new();
        let mut midline_normals = Vec::new();
        for cam in &cams {
            let c = cam.centre_in_hull_mm();
            let (n1, n2) = tangent_normals(&c, &p0, &d, radius);
            let (l1, l2) = (image_line_of_plane(cam, &n1), image_line_of_plane(cam, &n2));
            let (m1, m2) = (cam.plane_normal_in_hull(&l1), cam.plane_normal_in_hull(&l2));
            let interior = target - c;
            normals.push(axis_plane_from_tangents(&m1, &m2, &interior).unwrap());
            // The naive midline: average the two lines' u at two rows.
            let u_at = |l: &ImageLine, v: f64| -(l.b * v + l.c) / l.a;
            let (v0, v1) = (500.0, 3500.0);
            let mid = ImageLine::through(
                ((u_at(&l1, v0) + u_at(&l2, v0)) / 2.0, v0),
                ((u_at(&l1, v1) + u_at(&l2, v1)) / 2.0, v1));
            midline_normals.push(cam.plane_normal_in_hull(&mid));
        }
        let axis = axis_from_planes(&normals[0], &normals[1]);
        prop_assert!(angle_between(&axis, &d) < 1e-9, "bisector error {} rad", angle_between(&axis, &d));
        // Sanity of the test itself: the midline is a different (approximate) construction.
        let naive = axis_from_planes(&midline_normals[0], &midline_normals[1]);
        prop_assert!(naive.norm() > 0.0);
    }

    #[test]
    fn undistortion_round_trip(
        k1 in -0.3f64..0.3, k2 in -0.3f64..0.3, p1 in -1e-3f64..1e-3, p2 in -1e-3f64..1e-3,
        k3 in -0.3f64..0.3, u in 0.0f64..2048.0, v in 0.0f64..4096.0,
    ) {
        let mut k = lens(7000.0);
        k.dist = [k1, k2, p1, p2, k3];
        let (x, y) = k.undistort_pixel_normalized(u, v).unwrap();
        let (xd, yd) = k.distort_normalized(x, y);
        prop_assert!((k.fx * xd + k.cx - u).abs() < 1e-8);
        prop_assert!((k.fy * yd + k.cy - v).abs() < 1e-8);
    }
}
