//! `plumb eval SCENES…`: accuracy of plumb's extraction and of the naive baseline (Canny +
//! HoughLinesP midline + Eq. 4) on simulated scenes, frame by frame, through the same fusion
//! math as the pipeline, with the true attitude (a moving scene is seen at 10 Hz).

use anyhow::{Context, Result};
use plumb_fusion::solve::{measure, Interpolated, Pair};
use plumb_model::angles::wrap_diff_half_turn_deg;
use plumb_model::{PileAngles, Vec3};
use plumb_shm_types::{axis_status, measurement_status, AxisObservation};
use plumb_sim::{Renderer, Scene};
use plumb_vision::baseline::baseline_plane;
use plumb_vision::{ExtractParams, Extractor, GrayView};
use serde_json::json;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

/// Errors of one method on one scene.
#[derive(Debug, Default)]
struct Stats {
    total: usize,
    ok: usize,
    max_v: f64,
    sum_sq_v: f64,
    max_roll: f64,
    max_pitch: f64,
    seconds: f64,
}

impl Stats {
    fn add(&mut self, got: Option<PileAngles>, truth: &PileAngles) {
        self.total += 1;
        let Some(a) = got else { return };
        self.ok += 1;
        let dv = a.verticality_deg - truth.verticality_deg;
        self.max_v = self.max_v.max(dv.abs());
        self.sum_sq_v += dv * dv;
        self.max_roll = self.max_roll.max(wrap_diff_half_turn_deg(a.roll_deg, truth.roll_deg).abs());
        self.max_pitch = self.max_pitch.max(wrap_diff_half_turn_deg(a.pitch_deg, truth.pitch_deg).abs());
    }
    fn rms_v(&self) -> f64 {
        if self.ok == 0 {
            f64::NAN
        } else {
            (self.sum_sq_v / self.ok as f64).sqrt()
        }
    }
    fn json(&self) -> serde_json::Value {
        json!({
            "frames_ok": self.ok, "frames": self.total,
            "max_abs_verticality_deg": self.max_v, "rms_verticality_deg": self.rms_v(),
            "max_abs_roll_deg": self.max_roll, "max_abs_pitch_deg": self.max_pitch,
            "ms_per_frame": 1e3 * self.seconds / (2 * self.total.max(1)) as f64,
        })
    }
}

pub fn run(scenes: Vec<PathBuf>, frames: usize, json_out: bool, verbose: bool) -> Result<ExitCode> {
    let mut rows = Vec::new();
    for path in &scenes {
        let scene = Scene::from_file(path)?;
        let name = path.file_stem().map_or_else(|| path.display().to_string(), |s| s.to_string_lossy().to_string());
        let truth = scene.truth();
        let cams: Vec<_> = scene.cameras.iter().map(|c| c.model).collect();
        let mut renderers = [Renderer::new(), Renderer::new()];
        let mut extractors = [Extractor::new(ExtractParams::default()), Extractor::new(ExtractParams::default())];
        let mut bufs: Vec<Vec<u8>> =
            cams.iter().map(|c| vec![0u8; (c.intrinsics.width * c.intrinsics.height) as usize]).collect();
        let (mut ours, mut base) = (Stats::default(), Stats::default());
        for f in 0..frames {
            // A moving scene is seen at 10 Hz with its true attitude: this measures the vision;
            // the attitude sensor's part is measured by record → replay.
            let r_sg = scene.vessel_at(f as f64 * 0.1).global_from_hull();
            let mut pair = Pair { exposure_ns: f as i64, obs: vec![None, None], arrived_mono_ns: 0 };
            let mut base_normals = [None, None];
            for c in 0..2 {
                let cam = &cams[c];
                let (w, h) = (cam.intrinsics.width as usize, cam.intrinsics.height as usize);
                renderers[c].render(&scene, cam, c, &r_sg, f as u64, &mut bufs[c], w);
                let view = GrayView::new(&bufs[c], w, h, w).context("frame buffer")?;
                let t0 = Instant::now();
                let fit = extractors[c].extract(&view, cam);
                ours.seconds += t0.elapsed().as_secs_f64();
                let mut obs =
                    AxisObservation { camera: c as u32, exposure_ns: f as i64, seq: f as u64, ..Default::default() };
                match fit {
                    Ok(fit) => {
                        obs.plane_normal_hull = fit.normal_hull.into();
                        obs.plane_normal_cov.copy_from_slice(fit.normal_cov.transpose().as_slice());
                        obs.inliers = fit.inliers as u32;
                        obs.residual_rms_px = fit.residual_rms_px;
                    }
                    Err(e) => {
                        if verbose {
                            eprintln!("{name} frame {f} camera {c}: plumb: {e}");
                        }
                        obs.status = axis_status::EDGES_NOT_FOUND;
                    }
                }
                pair.obs[c] = Some(obs);
                let t0 = Instant::now();
                base_normals[c] = match baseline_plane(&view, cam, &bufs[c]) {
                    Ok(n) => Some(n),
                    Err(e) => {
                        if verbose {
                            eprintln!("{name} frame {f} camera {c}: baseline: {e}");
                        }
                        None
                    }
                };
                base.seconds += t0.elapsed().as_secs_f64();
            }
            let att = Interpolated { global_from_hull: Some(r_sg), status: measurement_status::OK, trace: None };
            let m = measure(&pair, &cams, &att, 5f64.to_radians().sin());
            let got = (m.status == measurement_status::OK).then_some(PileAngles {
                verticality_deg: m.verticality_deg,
                roll_deg: m.roll_deg,
                pitch_deg: m.pitch_deg,
                inclination_deg: m.inclination_deg,
                azimuth_deg: m.azimuth_deg,
            });
            ours.add(got, &truth);
            let got_base = match base_normals {
                [Some(a), Some(b)] => PileAngles::from_axis_global(&(r_sg * Vec3::cross(&a, &b))),
                _ => None,
            };
            base.add(got_base, &truth);
        }
        rows.push((name, truth, ours, base));
    }
    if json_out {
        let out: Vec<_> = rows
            .iter()
            .map(|(n, t, o, b)| json!({ "scene": n, "truth": t, "plumb": o.json(), "baseline": b.json() }))
            .collect();
        println!("{}", serde_json::to_string_pretty(&out)?);
    } else {
        println!(
            "{:<20} {:<9} {:>9} {:>12} {:>12} {:>11} {:>11} {:>9}",
            "scene", "method", "ok/total", "max|Δvert|°", "rms Δvert°", "max|Δroll|°", "max|Δpitch|°", "ms/frame"
        );
        for (name, _, ours, base) in &rows {
            for (method, s) in [("plumb", ours), ("baseline", base)] {
                println!(
                    "{:<20} {:<9} {:>9} {:>12.5} {:>12.5} {:>11.5} {:>11.5} {:>9.1}",
                    name,
                    method,
                    format!("{}/{}", s.ok, s.total),
                    s.max_v,
                    s.rms_v(),
                    s.max_roll,
                    s.max_pitch,
                    1e3 * s.seconds / (2 * s.total.max(1)) as f64
                );
            }
        }
    }
    Ok(ExitCode::SUCCESS)
}
