//! Axis extraction of one 2048×4096 8-bit frame: tracked (the steady state), full search (start-up
//! and loss), and the Canny + HoughLinesP baseline, on the default pipeline's scene and on scenes
//! of the catalogue; and a colour frame through 4:2:0 JPEG, tracked as coarse and as full chroma.
//!
//! Run single-core: `taskset -c 0 cargo bench -p plumb-vision --bench extract`.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)] // bench code: a failed unwrap is a failed bench

use criterion::{criterion_group, criterion_main, Criterion};
use plumb_sim::{Renderer, Scene};
use plumb_vision::baseline::baseline_plane;
use plumb_vision::{EdgeParams, ExtractParams, Extractor, ImageView, Turn};
use std::hint::black_box;
use std::path::PathBuf;

/// A catalogue scene, or (`pipeline`) the default pipeline's own `[scene]`: the frames that the
/// camera-rate run measures (a textured sea, whose steps make the fits take three rounds where
/// full_clean's take one).
fn frame(scene: &str) -> (Scene, Vec<u8>) {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..");
    let s = if scene == "pipeline" {
        let text = std::fs::read_to_string(root.join("pipeline.toml")).unwrap();
        let table: toml::Table = toml::from_str(&text).unwrap();
        Scene::of_pipeline(table.get("scene").and_then(|t| t.as_table())).unwrap()
    } else {
        Scene::from_file(&root.join("scenes").join(format!("{scene}.toml"))).unwrap()
    };
    let cam = s.cameras[0].model;
    let (w, h) = (cam.intrinsics.width as usize, cam.intrinsics.height as usize);
    let mut img = vec![0u8; w * h];
    Renderer::new().render(&s, &cam, 0, 0.0, 0, &mut img, w);
    (s, img)
}

fn bench(c: &mut Criterion) {
    for name in ["pipeline", "full_clean", "full_sea_glare", "full_gripper"] {
        let (scene, img) = frame(name);
        let cam = scene.cameras[0].model;
        let (w, h) = (cam.intrinsics.width as usize, cam.intrinsics.height as usize);
        let view = ImageView::gray(&img, w, h, w).unwrap();
        // As the axis node sets it up by default: the row step from the frame's height.
        let params = ExtractParams {
            edges: EdgeParams { row_step: EdgeParams::row_step_for(cam.intrinsics.height), ..EdgeParams::default() },
            ..ExtractParams::default()
        };
        let mut tracked = Extractor::new(params);
        tracked.extract(&view, &cam).unwrap();
        c.bench_function(&format!("extract/tracked/{name}"), |b| {
            b.iter(|| black_box(tracked.extract(&view, &cam).unwrap()))
        });
        if name == "pipeline" {
            // The same camera on its side: the frame it sends is this one turned a quarter
            // clockwise, and the extractor reads it turned back (a view, no copy).
            let side = Turn::Quarter;
            let side_cam = side.camera(&cam);
            let side_img: Vec<u8> = (0..w * h).map(|i| img[(h - 1 - i % h) * w + i / h]).collect();
            let side_view = ImageView::gray(&side_img, h, w, h).unwrap();
            let mut on_side = Extractor::new(params);
            on_side.extract(&side_view, &side_cam).unwrap();
            c.bench_function(&format!("extract/tracked_on_its_side/{name}"), |b| {
                b.iter(|| black_box(on_side.extract(&side_view, &side_cam).unwrap()))
            });
        }
        // As in the graph: the frame was just written by another process and no cache holds
        // it (64 MiB read in between evicts it from any L3 this host has).
        let mut cold = vec![0u8; img.len()];
        let mut evict = vec![1u8; 64 << 20];
        c.bench_function(&format!("extract/tracked_cold/{name}"), |b| {
            b.iter_custom(|iters| {
                let mut busy = std::time::Duration::ZERO;
                for _ in 0..iters {
                    cold.copy_from_slice(&img);
                    evict.iter_mut().step_by(64).for_each(|x| *x = x.wrapping_add(1));
                    if std::env::var_os("PLUMB_BENCH_SLEEP").is_some() {
                        std::thread::sleep(std::time::Duration::from_millis(25));
                    }
                    let start = std::time::Instant::now();
                    let view = ImageView::gray(&cold, w, h, w).unwrap();
                    black_box(tracked.extract(&view, &cam).unwrap());
                    busy += start.elapsed();
                }
                busy
            })
        });
        let mut full = Extractor::new(ExtractParams { track: false, ..params });
        c.bench_function(&format!("extract/full_search/{name}"), |b| {
            b.iter(|| black_box(full.extract(&view, &cam).unwrap()))
        });
        let mut g = c.benchmark_group("baseline");
        g.sample_size(10);
        g.bench_function(name, |b| b.iter(|| black_box(baseline_plane(&view, &cam).ok())));
        g.finish();
    }
    // A colour frame through 4:2:0 JPEG (hard_cluttered_420: a yellow pile whose shaded limb is
    // told from the sea by hue alone), tracked as it comes (coarse: luma first, the hue over
    // whole blocks) and the same pixels as if their chroma were full.
    let (scene, img) = frame_rgb("hard_cluttered_420");
    let cam = scene.cameras[0].model;
    let (w, h) = (cam.intrinsics.width as usize, cam.intrinsics.height as usize);
    let params = ExtractParams {
        edges: EdgeParams { row_step: EdgeParams::row_step_for(cam.intrinsics.height), ..EdgeParams::default() },
        detect_coarse_hue: false,
        ..ExtractParams::default()
    };
    for (label, coarse) in [("coarse", true), ("as_full_chroma", false)] {
        let view =
            ImageView::new(&img, w, h, 3 * w, plumb_vision::image::Layout::Rgb).unwrap().with_subsampled_chroma(coarse);
        let mut tracked = Extractor::new(params);
        tracked.extract(&view, &cam).unwrap();
        c.bench_function(&format!("extract/tracked_rgb420/{label}"), |b| {
            b.iter(|| black_box(tracked.extract(&view, &cam).unwrap()))
        });
    }
}

/// A catalogue scene's first frame in its colour output (3 bytes a pixel).
fn frame_rgb(scene: &str) -> (Scene, Vec<u8>) {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..");
    let s = Scene::from_file(&root.join("scenes").join(format!("{scene}.toml"))).unwrap();
    let cam = s.cameras[0].model;
    let (w, h) = (cam.intrinsics.width as usize, cam.intrinsics.height as usize);
    let mut img = vec![0u8; 3 * w * h];
    assert!(Renderer::new().render(&s, &cam, 0, 0.0, 0, &mut img, 3 * w));
    (s, img)
}

criterion_group!(benches, bench);
criterion_main!(benches);
