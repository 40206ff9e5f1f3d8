//! The extractor on rendered frames of the built-in simulator recovers the true axis plane, and
//! agrees with OpenCV's own point undistortion.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)] // test code: a failed unwrap is a failed test

use opencv::core::{Mat, Point2f, Vector};
use plumb_model::camera::Intrinsics;
use plumb_sim::{render_frame, Scene};
use plumb_vision::{extract_axis, ExtractError, ExtractParams, ImageView};

fn scene(dist: [f64; 5]) -> Scene {
    let mut t: plumb_sim::scene::SceneToml = toml::from_str(
        r#"
        pile_diameter_mm = 5000.0
        pile_top_mm = 25000.0
        inclination_deg = 0.5
        azimuth_deg = 30.0
        [layout]
        distance_s_mm = 30000.0
        axis_angle_deg = 90.0
        [camera]
        width = 2048
        height = 4096
        fx = 7360.27
        fy = 7359.57
        cx = 1043.91
        cy = 2071.70
        "#,
    )
    .unwrap();
    t.camera.dist = dist;
    Scene::from_toml(&t).unwrap()
}

fn true_axis_normal(scene: &Scene, i: usize) -> plumb_model::Vec3 {
    // The plane through the camera centre containing the pile axis.
    let cam = &scene.cameras[i].model;
    let r = scene.global_from_hull().transpose();
    let (p0, d) = (r * scene.pile_base_global_mm, r * scene.axis_global);
    (p0 - cam.centre_in_hull_mm()).cross(&d).normalize()
}

fn check(dist: [f64; 5], tol_rad: f64) {
    let scene = scene(dist);
    for i in 0..2 {
        let cam = &scene.cameras[i].model;
        let (w, h) = (cam.intrinsics.width as usize, cam.intrinsics.height as usize);
        let mut img = vec![0u8; w * h];
        assert!(render_frame(&scene, cam, 0.0, &mut img, w));
        let view = ImageView::gray(&img, w, h, w).unwrap();
        let fit = extract_axis(&view, cam, &ExtractParams::default()).unwrap();
        let truth = true_axis_normal(&scene, i);
        let err = fit.normal_hull.cross(&truth).norm();
        assert!(err < tol_rad, "camera {i}: plane normal off by {err:.2e} rad");
        assert!(fit.residual_rms_px < 0.05, "rms {}", fit.residual_rms_px);
        // The propagated uncertainty is small but not zero.
        let sigma = fit.normal_cov.trace().sqrt();
        assert!(sigma > 0.0 && sigma < 1e-4, "sigma {sigma}");
    }
}

#[test]
fn recovers_the_axis_plane_of_a_pinhole_camera() {
    check([0.0; 5], 2e-5);
}

#[test]
fn recovers_the_axis_plane_through_lens_distortion() {
    check([-0.08, 0.12, 2e-4, -1e-4, 0.0], 2e-5);
}

#[test]
fn a_blank_frame_is_an_error_not_a_measurement() {
    let scene = scene([0.0; 5]);
    let cam = &scene.cameras[0].model;
    let img = vec![90u8; 2048 * 4096];
    let view = ImageView::gray(&img, 2048, 4096, 2048).unwrap();
    let r = extract_axis(&view, cam, &ExtractParams::default());
    assert!(matches!(r, Err(ExtractError::NotFound)), "{r:?}");
    assert!(ImageView::gray(&img[..100], 2048, 4096, 2048).is_none());
}

#[test]
fn undistortion_agrees_with_opencv() {
    let k = Intrinsics {
        width: 2048,
        height: 4096,
        fx: 7360.27,
        fy: 7359.57,
        cx: 1043.91,
        cy: 2071.70,
        dist: [-0.08, 0.12, 2e-4, -1e-4, 0.01],
    };
    let kmat = Mat::from_slice_2d(&[[k.fx, 0.0, k.cx], [0.0, k.fy, k.cy], [0.0, 0.0, 1.0]]).unwrap();
    let dmat = Mat::from_slice(&k.dist).unwrap();
    let pixels = [(10.0f32, 20.0f32), (1024.0, 2048.0), (2000.0, 4000.0), (300.0, 3500.0)];
    let src: Vector<Point2f> = pixels.iter().map(|&(u, v)| Point2f::new(u, v)).collect();
    let mut dst = Vector::<Point2f>::new();
    // OpenCV's iterative undistortion, run to tight convergence.
    let criteria =
        opencv::core::TermCriteria::new(opencv::core::TermCriteria_COUNT + opencv::core::TermCriteria_EPS, 100, 1e-12)
            .unwrap();
    opencv::calib3d::undistort_points_iter(&src, &mut dst, &kmat, &dmat, &Mat::default(), &kmat, criteria).unwrap();
    for (i, &(u, v)) in pixels.iter().enumerate() {
        let ours = k.undistort_pixel(f64::from(u), f64::from(v)).unwrap();
        let theirs = dst.get(i).unwrap();
        assert!((ours.0 - f64::from(theirs.x)).abs() < 1e-2, "{ours:?} vs {theirs:?}");
        assert!((ours.1 - f64::from(theirs.y)).abs() < 1e-2, "{ours:?} vs {theirs:?}");
    }
}

#[test]
fn the_next_frame_is_tracked_not_searched_again() {
    let scene = scene([-0.08, 0.12, 2e-4, -1e-4, 0.0]);
    let cam = &scene.cameras[0].model;
    let (w, h) = (cam.intrinsics.width as usize, cam.intrinsics.height as usize);
    let mut img = vec![0u8; w * h];
    assert!(render_frame(&scene, cam, 0.0, &mut img, w));
    let view = ImageView::gray(&img, w, h, w).unwrap();
    let mut ex = plumb_vision::Extractor::new(ExtractParams::default());
    let first = ex.extract(&view, cam).unwrap();
    assert!(!first.tracked);
    let second = ex.extract(&view, cam).unwrap();
    assert!(second.tracked, "the second frame is tracked from the first");
    assert!((second.normal_hull - first.normal_hull).norm() < 1e-6);
}

#[test]
fn a_camera_on_its_side_or_upside_down_measures_as_it_would_upright() {
    use plumb_vision::{Roi, Turn};
    // The frame a camera on its side sends is the upright one turned: worked here by hand, and
    // the rig's camera is the same camera turned with it. The extractor must turn it back and
    // find the same plane, and hand its lines back in the frame's own pixels.
    let scene = scene([-0.12, 0.04, 0.0009, -0.0006, 0.0]);
    let cam = &scene.cameras[0].model;
    let (w, h) = (cam.intrinsics.width as usize, cam.intrinsics.height as usize);
    let mut img = vec![0u8; w * h];
    assert!(render_frame(&scene, cam, 0.0, &mut img, w));
    let roi = Roi { u0: 300, v0: 200, u1: 1900, v1: 3900 };
    let params = ExtractParams { roi: Some(roi), ..ExtractParams::default() };
    let upright = extract_axis(&ImageView::gray(&img, w, h, w).unwrap(), cam, &params).unwrap();
    for turn in [Turn::Quarter, Turn::Half, Turn::ThreeQuarters] {
        let (tw, th) = turn.size(w, h);
        let sent: Vec<u8> = (0..tw * th)
            .map(|i| {
                let (tu, tv) = (i % tw, i / tw);
                let (u, v) = match turn {
                    Turn::Quarter => (tv, h - 1 - tu),
                    Turn::Half => (w - 1 - tu, h - 1 - tv),
                    _ => (w - 1 - tv, tu),
                };
                img[v * w + u]
            })
            .collect();
        let side_cam = turn.camera(cam);
        assert_ne!(Turn::for_camera(&side_cam), Turn::Upright);
        let side_params = ExtractParams { roi: Some(turn.roi(roi, w, h)), ..params };
        let side = extract_axis(&ImageView::gray(&sent, tw, th, tw).unwrap(), &side_cam, &side_params).unwrap();
        let off = side.normal_hull.cross(&upright.normal_hull).norm();
        assert!(off < 1e-9, "{turn:?}: plane normal {off:.1e} rad off the upright camera's");
        assert!((side.normal_cov - upright.normal_cov).norm() < 1e-9 * upright.normal_cov.norm().max(1e-30));
        assert_eq!(side.inliers, upright.inliers, "{turn:?}");
        for (l_side, l_up) in side.edge_lines.iter().zip(&upright.edge_lines) {
            for v in [0.0, 2048.0, 4095.0] {
                let u = -(l_up.b * v + l_up.c) / l_up.a;
                let (su, sv) = turn.forward((u, v), w, h);
                let dist = l_side.eval(su, sv) / l_side.a.hypot(l_side.b);
                assert!(dist.abs() < 1e-6, "{turn:?}: the upright edge's pixel is {dist} px off the turned line");
            }
        }
        // Where each fit holds, and how it answers a bow (a rolling shutter's correction takes
        // both), come back in the frame's own pixels too: the same ends, and the same move at
        // the same points of the pile, along whichever way the frame's limbs run.
        for i in 0..2 {
            for (s_end, u_end) in side.edge_ends[i].iter().zip(&upright.edge_ends[i]) {
                let (fu, fv) = turn.forward(*u_end, w, h);
                assert!((s_end.0 - fu).abs() < 1e-6 && (s_end.1 - fv).abs() < 1e-6, "{turn:?}: end {s_end:?}");
            }
            let ([x0, at, per_px], [sx0, s_at, s_per_px]) = (upright.edge_bows[i], side.edge_bows[i]);
            let l_side = side.edge_lines[i];
            for v in [500.0, 2000.0, 3500.0] {
                let u = -(upright.edge_lines[i].b * v + upright.edge_lines[i].c) / upright.edge_lines[i].a;
                let (su, sv) = turn.forward((u, v), w, h);
                let along = if l_side.runs_down() { sv } else { su };
                let (up, sent) = (at + per_px * (v - x0), s_at + s_per_px * (along - sx0));
                assert!((up - sent).abs() < 1e-6 * up.abs().max(1.0), "{turn:?}: bow {sent} vs {up} at row {v}");
            }
        }
    }
}

/// The extractor's verdict on the hue of camera `c`'s first frames of the catalogue's `scene`,
/// rendered as its cameras would and handed over unflagged (as a PNG that went through 4:2:0
/// on the way would be), and whether the frame still measures.
fn hue_verdict_of(scene: &str, c: usize) -> (plumb_vision::hue::Verdict, bool) {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenes").join(scene);
    let scene = plumb_sim::Scene::from_file(&path).unwrap();
    let cam = &scene.cameras[c].model;
    let (w, h) = (cam.intrinsics.width as usize, cam.intrinsics.height as usize);
    let mut img = vec![0u8; w * h * 3];
    let mut renderer = plumb_sim::Renderer::new();
    let mut ex = plumb_vision::Extractor::new(ExtractParams::default());
    let mut measured = true;
    for f in 0..4 {
        assert!(renderer.render(&scene, cam, c, 0.1 * f as f64, f, &mut img, w * 3));
        let view = ImageView::new(&img, w, h, w * 3, plumb_vision::Layout::Rgb).unwrap();
        measured &= ex.extract(&view, cam).is_ok();
        if let Some(v) = ex.hue_verdict() {
            return (v, measured);
        }
    }
    panic!("no verdict on the hue after 4 frames");
}

#[test]
fn a_frame_that_went_through_4_2_0_is_told_from_its_pixels_and_a_full_chroma_one_is_not() {
    // The same cluttered scene (yellow pile, sleeve, far towers), through 4:2:0 JPEG at q75
    // and without JPEG; and a hard 4:4:4 JPEG (q45), whose hue is quantised harder than its
    // luma but not carried at half resolution: its right camera, whose few colour edges measure
    // nearest the line (0.69 px² against 0.75).
    let (coarse, ok) = hue_verdict_of("hard_cluttered_420.toml", 0);
    assert!(coarse.coarse && coarse.median_px2 > 0.9 && ok, "{coarse:?}");
    let (full, ok) = hue_verdict_of("hard_cluttered.toml", 0);
    assert!(!full.coarse && full.median_px2 < 0.3 && ok, "{full:?}");
    let (jpeg_444, ok) = hue_verdict_of("held_out/h7_shaded_limb_bands_jpeg.toml", 1);
    assert!(!jpeg_444.coarse && ok, "{jpeg_444:?}");
}
