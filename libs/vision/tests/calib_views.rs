//! Calibration views rendered with a known truth: chessboard corners land on the true corners'
//! projections and a calibration on them recovers the lens; ArUco centres land on the targets'.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use plumb_model::camera::{CameraModel, Intrinsics};
use plumb_model::{Mat3, Vec3};
use plumb_sim::calib::{chessboard_views, render_planes, Imaging, LensRays, Pattern};
use plumb_vision::chessboard::{calibrate_intrinsics, find_chessboard, Detector, LensModel};

fn lens() -> Intrinsics {
    Intrinsics {
        width: 1920,
        height: 1200,
        fx: 1710.0,
        fy: 1705.5,
        cx: 968.4,
        cy: 590.2,
        dist: [-0.21, 0.09, 0.0008, -0.0005, -0.015],
    }
}

#[test]
fn corners_are_within_a_tenth_of_a_pixel_and_the_lens_is_recovered() {
    let k = lens();
    let rays = LensRays::new(k);
    let cam = CameraModel::new(k, Mat3::identity(), Vec3::zeros()).unwrap();
    let planes = chessboard_views(&k, 11, 8, 30.0, 18);
    let mut views = Vec::new();
    let (mut worst, mut sum2, mut n) = (0.0f64, 0.0, 0);
    let mut bias = (0.0, 0.0);
    for (i, plane) in planes.iter().enumerate() {
        let img =
            render_planes(&rays, &cam, std::slice::from_ref(plane), &Imaging { seed: i as u64, ..Imaging::default() });
        let corners =
            find_chessboard(&img, k.width, k.height, (11, 8), Detector::SectorBased).unwrap().expect("board found");
        let Pattern::Checker { square_mm, .. } = plane.pattern else { unreachable!() };
        // OpenCV may order the corners from either end; compare with the nearer ordering.
        let truth: Vec<(f64, f64)> = (0..8)
            .flat_map(|j| (0..11).map(move |i| (i, j)))
            .map(|(i, j)| {
                let p = plane.world_from_plane * Vec3::new(f64::from(i) * square_mm, f64::from(j) * square_mm, 0.0)
                    + plane.origin_mm;
                let q = cam.project(&p).unwrap();
                (q.x, q.y)
            })
            .collect();
        let d = |a: &[(f64, f64)], b: &[(f64, f64)]| -> Vec<(f64, f64)> {
            a.iter().zip(b).map(|(p, q)| (p.0 - q.0, p.1 - q.1)).collect()
        };
        let fwd = d(&corners, &truth);
        let rev: Vec<(f64, f64)> = truth.iter().rev().copied().collect();
        let bwd = d(&corners, &rev);
        let size = |e: &[(f64, f64)]| e.iter().map(|(x, y)| x.hypot(*y)).fold(0.0, f64::max);
        let e = if size(&fwd) < size(&bwd) { fwd } else { bwd };
        for (x, y) in &e {
            worst = worst.max(x.hypot(*y));
            sum2 += x * x + y * y;
            bias.0 += x;
            bias.1 += y;
            n += 1;
        }
        views.push(corners);
    }
    let rms = (sum2 / f64::from(n)).sqrt();
    eprintln!(
        "corner error: RMS {rms:.4} px, worst {worst:.4} px, mean ({:.4}, {:.4}) px",
        bias.0 / f64::from(n),
        bias.1 / f64::from(n)
    );
    assert!(rms < 0.1 && worst < 0.3, "corners off: RMS {rms} px, worst {worst} px");
    let fit = calibrate_intrinsics(&views, (11, 8), 30.0, (k.width, k.height), LensModel::default()).unwrap();
    let f = fit.intrinsics;
    eprintln!("fx {} fy {} cx {} cy {} dist {:?} rms {}", f.fx, f.fy, f.cx, f.cy, f.dist, fit.rms_px);
    assert!((f.fx / k.fx - 1.0).abs() < 0.002 && (f.fy / k.fy - 1.0).abs() < 0.002);
    assert!((f.cx - k.cx).abs() < 2.0 && (f.cy - k.cy).abs() < 2.0);
}

#[test]
fn aruco_centres_land_on_the_targets_projections() {
    let k = Intrinsics {
        width: 2048,
        height: 4096,
        fx: 5200.0,
        fy: 5200.0,
        cx: 1030.0,
        cy: 2040.0,
        dist: [-0.18, 0.35, 0.0008, -0.0006, -0.25],
    };
    // A camera 20 m up, looking along +y of the hull.
    let cam_from_hull = Mat3::new(1.0, 0.0, 0.0, 0.0, 0.0, -1.0, 0.0, 1.0, 0.0);
    let cam = CameraModel::new(k, cam_from_hull, -(cam_from_hull * Vec3::new(0.0, 0.0, 20_000.0))).unwrap();
    let targets = plumb_sim::calib::targets_in_view(&cam, 8, 12_000.0, 40_000.0, 3);
    let planes: Vec<plumb_sim::calib::Plane> = targets
        .iter()
        .map(|t| plumb_sim::calib::Plane {
            world_from_plane: t.world_from_plane,
            origin_mm: t.centre_hull_mm,
            pattern: Pattern::Bitmap {
                pixels: plumb_vision::aruco::marker_image("4x4_50", t.id, 120).unwrap(),
                side: 120,
                size_mm: 700.0,
                margin_mm: 120.0,
            },
        })
        .collect();
    let img = render_planes(&LensRays::new(k), &cam, &planes, &Imaging::default());
    let found = plumb_vision::aruco::detect_markers(&img, k.width, k.height, "4x4_50", Some(&k)).unwrap();
    assert_eq!(found.iter().map(|m| m.id).collect::<Vec<_>>(), (3..11).collect::<Vec<_>>());
    for (m, t) in found.iter().zip(&targets) {
        let q = cam.project(&t.centre_hull_mm).unwrap();
        let e = (m.centre_px.0 - q.x).hypot(m.centre_px.1 - q.y);
        assert!(e < 0.3, "marker {}: centre {e} px from the target's projection", m.id);
    }
    assert!(plumb_vision::aruco::marker_image("4x4_50", 50, 120).is_err(), "id beyond the dictionary");
    assert!(plumb_vision::aruco::detect_markers(&img, k.width, k.height, "9x9_1", None).is_err(), "unknown dictionary");
}
