//! `plumb eval SCENES…`: accuracy of plumb's extraction and of the naive baseline (Canny +
//! HoughLinesP midline + Eq. 4) on simulated scenes, frame by frame, through the same fusion
//! checks as the pipeline, with the true attitude (a moving scene is seen at 10 Hz). It prints,
//! per scene, the share of pairs that are ok, the errors of the ok ones, and how honest σ is
//! (the share within 3σ, the median σ; and the share whose azimuth is within 3 of its own σ);
//! with `--max-deg` it fails when a scene misses a target, so CI can hold the accuracy line.

use anyhow::{Context, Result};
use plumb_fusion::solve::{measure, narrowest_width_px, null_unless_ok, Interpolated, Pair, PileHistory, SolveParams};
use plumb_model::angles::{upward, wrap_diff_deg, wrap_diff_half_turn_deg};
use plumb_model::plane::axis_from_planes_weighted;
use plumb_model::stats::{median, ErrorStats};
use plumb_model::{PileAngles, Vec3};
use plumb_shm_types::{measurement_status, AxisObservation};
use plumb_sim::{Output, Renderer, Scene};
use plumb_vision::baseline::baseline_plane;
use plumb_vision::{EdgeParams, ExtractParams, Extractor, ImageView, Layout};
use serde_json::json;
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

/// What a scene must reach for `--max-deg` (and the shares beside it) to pass.
#[derive(Debug, Clone, Copy)]
pub struct Targets {
    /// Largest |verticality error| of an ok pair, degrees.
    pub max_deg: Option<f64>,
    /// Smallest share of pairs that are ok.
    pub min_ok: f64,
    /// Smallest share of ok pairs within 3σ of the truth.
    pub min_within_3_sigma: f64,
}

/// Errors of one method on one scene.
#[derive(Debug, Default, Clone)]
struct Stats {
    /// Cameras per pair (for the time per frame).
    cameras: usize,
    total: usize,
    ok: usize,
    vert: ErrorStats,
    max_roll: f64,
    max_pitch: f64,
    seconds: f64,
    /// σ of each ok pair, and how many were within 3σ.
    sigmas: Vec<f64>,
    within_3_sigma: usize,
    /// Ok pairs with an azimuth σ, and how many had their azimuth within 3 of it.
    azimuth_sigmas: usize,
    azimuth_within_3_sigma: usize,
    by_status: BTreeMap<String, usize>,
}

impl Stats {
    /// One pair: its angles, σ and azimuth σ when ok.
    fn add(&mut self, got: Option<(PileAngles, f64, f64)>, truth: &PileAngles, status: String) {
        self.total += 1;
        *self.by_status.entry(status).or_default() += 1;
        let Some((a, sigma, azimuth_sigma)) = got else { return };
        self.ok += 1;
        let dv = a.verticality_deg - truth.verticality_deg;
        self.vert.add(dv);
        self.max_roll = self.max_roll.max(wrap_diff_half_turn_deg(a.roll_deg, truth.roll_deg).abs());
        self.max_pitch = self.max_pitch.max(wrap_diff_half_turn_deg(a.pitch_deg, truth.pitch_deg).abs());
        if sigma.is_finite() {
            self.sigmas.push(sigma);
            self.within_3_sigma += usize::from(dv.abs() <= 3.0 * sigma);
        }
        if azimuth_sigma.is_finite() {
            self.azimuth_sigmas += 1;
            let d = wrap_diff_deg(a.azimuth_deg, truth.azimuth_deg).abs();
            self.azimuth_within_3_sigma += usize::from(d <= 3.0 * azimuth_sigma);
        }
    }
    fn rms_v(&self) -> f64 {
        self.vert.rms()
    }
    fn ok_share(&self) -> f64 {
        self.ok as f64 / self.total.max(1) as f64
    }
    fn within_share(&self) -> f64 {
        if self.sigmas.is_empty() {
            f64::NAN
        } else {
            self.within_3_sigma as f64 / self.sigmas.len() as f64
        }
    }
    fn azimuth_share(&self) -> f64 {
        if self.azimuth_sigmas == 0 {
            f64::NAN
        } else {
            self.azimuth_within_3_sigma as f64 / self.azimuth_sigmas as f64
        }
    }
    fn median_sigma(&self) -> f64 {
        median(&self.sigmas)
    }
    fn ms_per_frame(&self) -> f64 {
        1e3 * self.seconds / (self.cameras.max(1) * self.total.max(1)) as f64
    }
    fn statuses(&self) -> String {
        self.by_status.iter().map(|(k, v)| format!("{v} {k}")).collect::<Vec<_>>().join(", ")
    }
    /// Why the scene misses the targets, if it does.
    fn misses(&self, t: &Targets) -> Vec<String> {
        let mut why = Vec::new();
        if let Some(max) = t.max_deg {
            if self.ok > 0 && self.vert.max_abs > max {
                why.push(format!("max |Δvert| {:.5}° > {max}°", self.vert.max_abs));
            }
            if self.ok_share() < t.min_ok {
                why.push(format!("{:.0}% ok < {:.0}%", 100.0 * self.ok_share(), 100.0 * t.min_ok));
            }
            if self.ok > 0 && self.within_share() < t.min_within_3_sigma {
                why.push(format!(
                    "{:.0}% within 3σ < {:.0}%",
                    100.0 * self.within_share(),
                    100.0 * t.min_within_3_sigma
                ));
            }
        }
        why
    }
    fn json(&self) -> serde_json::Value {
        json!({
            "frames_ok": self.ok, "frames": self.total,
            "max_abs_verticality_deg": self.vert.max_abs, "rms_verticality_deg": self.rms_v(),
            "max_abs_roll_deg": self.max_roll, "max_abs_pitch_deg": self.max_pitch,
            "within_3_sigma": self.within_share(), "median_sigma_deg": self.median_sigma(),
            "azimuth_within_3_sigma": self.azimuth_share(),
            "by_status": self.by_status,
            "ms_per_frame": self.ms_per_frame(),
        })
    }
}

/// The extractor's layout for what the simulator renders.
fn layout_of(output: Output) -> Layout {
    match output {
        Output::Gray => Layout::Gray,
        Output::Rgb => Layout::Rgb,
        Output::Bayer(cell) => Layout::Bayer(cell),
    }
}

/// Writes what the extractor saw in one frame: `DIR/NAME_fFRAME_cCAMERA.csv` with each edge
/// point (distorted and undistorted pixels, step, flank levels, width) and its residual from the
/// fitted line, for looking at an edge's structure along its length.
fn dump_edges(
    dir: &std::path::Path,
    tag: &str,
    ex: &Extractor,
    cam: &plumb_model::camera::CameraModel,
    (lines, truth): (Option<[plumb_model::plane::ImageLine; 2]>, Option<[Vec3; 2]>),
) -> Result<()> {
    use std::fmt::Write as _;
    let mut csv = String::from(
        "side,u,v,u_undist,v_undist,step,level_left,level_right,width_px,residual_px,true_residual_px,flank_residual\n",
    );
    for (side, points) in ex.edge_points().iter().enumerate() {
        for e in points.iter() {
            let Some((x, y)) = cam.intrinsics.undistort_pixel(e.u, e.v) else { continue };
            let r = lines.map_or(f64::NAN, |l| {
                let l = l[side];
                if l.a.abs() > 1e-12 {
                    x + (l.b * y + l.c) / l.a
                } else {
                    f64::NAN
                }
            });
            let t = truth.map_or(f64::NAN, |l| x + (l[side].y * y + l[side].z) / l[side].x);
            writeln!(
                csv,
                "{side},{:.4},{:.1},{x:.4},{y:.4},{:.2},{:.2},{:.2},{:.3},{r:.4},{t:.4},{:.2}",
                e.u, e.v, e.step, e.levels[0], e.levels[1], e.width_px, e.flank_residual
            )?;
        }
    }
    std::fs::create_dir_all(dir)?;
    std::fs::write(dir.join(format!("{tag}.csv")), csv)?;
    Ok(())
}

/// The tone curve that the edge fit models: `--gamma`.
#[derive(Debug, Clone, Copy)]
pub enum Tone {
    /// This exponent for every scene (1: the camera's levels taken as linear).
    Known(f32),
    /// Each scene's own, as the rig written from the scene states it (the default).
    Scene,
}

impl Tone {
    pub fn parse(arg: Option<&str>) -> Result<Self> {
        match arg {
            None | Some("scene") => Ok(Self::Scene),
            Some(x) => match x.parse::<f32>() {
                Ok(g) if g.is_finite() && (0.2..=5.0).contains(&g) => Ok(Self::Known(g)),
                _ => anyhow::bail!("--gamma must be a number in [0.2, 5] or `scene`, got {x:?}"),
            },
        }
    }

    fn gamma(self, scene: &Scene) -> f32 {
        match self {
            Self::Known(g) => g,
            Self::Scene => scene.look.gamma,
        }
    }
}

/// One scene, `frames` pairs: plumb's statistics and the baseline's (when run).
fn eval_scene(
    scene: &Scene,
    name: &str,
    frames: usize,
    (baseline, verbose): (bool, bool),
    (dump, params, (tone, profile_fit)): (Option<&std::path::Path>, &SolveParams, (Tone, Option<bool>)),
) -> Result<(Stats, Stats)> {
    let truth = scene.truth();
    let cams: Vec<_> = scene.cameras.iter().map(|c| c.model).collect();
    let names: Vec<String> = scene.cameras.iter().map(|c| c.name.clone()).collect();
    let output = scene.optics.output;
    let bpp = output.bytes_per_pixel();
    let mut renderers: Vec<Renderer> = cams.iter().map(|_| Renderer::new()).collect();
    // Each camera's extractor as the axis node sets it up by default.
    let extract = |height_px: u32| ExtractParams {
        edges: EdgeParams {
            gamma: tone.gamma(scene),
            row_step: EdgeParams::row_step_for(height_px),
            profile_fit: profile_fit.unwrap_or_else(|| EdgeParams::profile_fit_for(tone.gamma(scene))),
            ..EdgeParams::default()
        },
        ..ExtractParams::default()
    };
    let mut extractors: Vec<Extractor> = cams.iter().map(|c| Extractor::new(extract(c.intrinsics.height))).collect();
    let mut bufs: Vec<Vec<u8>> =
        cams.iter().map(|c| vec![0u8; (c.intrinsics.width * c.intrinsics.height) as usize * bpp]).collect();
    let per_pair = Stats { cameras: cams.len(), ..Stats::default() };
    let (mut ours, mut base) = (per_pair.clone(), per_pair);
    let params = *params;
    let mut radii = PileHistory::new(15);
    for f in 0..frames {
        // A moving scene is seen at 10 Hz with its true attitude: this measures the vision;
        // the attitude sensor's part is measured by record → replay.
        let t_s = f as f64 * 0.1;
        let r_sg = scene.vessel_at(t_s).global_from_hull();
        let mut pair = Pair { exposure_ns: f as i64, obs: vec![None; cams.len()], arrived_mono_ns: 0 };
        let mut base_normals = vec![None; cams.len()];
        for c in 0..cams.len() {
            let cam = &cams[c];
            let (w, h) = (cam.intrinsics.width as usize, cam.intrinsics.height as usize);
            renderers[c].render(scene, cam, c, t_s, f as u64, &mut bufs[c], w * bpp);
            let view = ImageView::new(&bufs[c], w, h, w * bpp, layout_of(output))
                .context("frame buffer")?
                .with_subsampled_chroma(scene.subsampled_chroma());
            let t0 = Instant::now();
            let fit = extractors[c].extract(&view, cam);
            ours.seconds += t0.elapsed().as_secs_f64();
            if let Some(dir) = dump {
                let truth = plumb_sim::render::true_edge_lines(scene, cam, &r_sg);
                let lines = fit.as_ref().ok().map(|f| f.edge_lines);
                dump_edges(dir, &format!("{name}_f{f:03}_c{c}"), &extractors[c], cam, (lines, truth))?;
            }
            let mut obs =
                AxisObservation { camera: c as u32, exposure_ns: f as i64, seq: f as u64, ..Default::default() };
            match fit {
                Ok(fit) => plumb_axis::observed(&mut obs, &fit),
                Err(e) => {
                    if verbose {
                        eprintln!("{name} frame {f} camera {c}: plumb: {e}");
                    }
                    plumb_axis::not_observed(&mut obs, &e);
                }
            }
            pair.obs[c] = Some(obs);
            if baseline {
                let t0 = Instant::now();
                base_normals[c] = match baseline_plane(&view, cam) {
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
        }
        // The pipeline's own checks, in its order: the pair, the history of radii, then angles
        // only when ok.
        // The truth's attitude, and its rate (body rates, which a rolling shutter's rows are
        // corrected by), from a millisecond either side.
        let rate = {
            let at = |dt: f64| scene.vessel_at(t_s + dt).global_from_hull();
            plumb_fusion::solve::as_rotation(&(at(-1e-3).transpose() * at(1e-3))).scaled_axis() / 2e-3
        };
        let mut m = measure(&pair, &cams, &Interpolated::exact_moving(r_sg, rate), &params);
        let narrow_px = narrowest_width_px(&pair, &cams, &m);
        radii.check(&mut m, narrow_px, &params);
        null_unless_ok(&mut m);
        let status = measurement_status::name(m.status, names.get(m.status_camera as usize).map(String::as_str));
        if verbose && m.status != measurement_status::OK {
            eprintln!("{name} frame {f}: {status}: {}", plumb_shm_types::text_of(&m.detail));
        }
        let got = (m.status == measurement_status::OK).then_some((
            PileAngles {
                verticality_deg: m.verticality_deg,
                roll_deg: m.roll_deg,
                pitch_deg: m.pitch_deg,
                inclination_deg: m.inclination_deg,
                azimuth_deg: m.azimuth_deg,
            },
            m.sigma_deg,
            m.azimuth_sigma_deg,
        ));
        if verbose {
            if let Some((a, s, s_az)) = &got {
                eprintln!(
                    "{name} frame {f}: ok, Δvert {:+.5}°, σ {:.5}°, Δazimuth {:+.3}°, σ_az {:.3}°",
                    a.verticality_deg - truth.verticality_deg,
                    s,
                    wrap_diff_deg(a.azimuth_deg, truth.azimuth_deg),
                    s_az
                );
            }
        }
        ours.add(got, &truth, status);
        if baseline {
            // Every camera's midline plane, met unweighted (for two, Eq. 5's cross product).
            let normals: Option<Vec<Vec3>> = base_normals.iter().copied().collect();
            let got_base = normals
                .and_then(|n| axis_from_planes_weighted(&n, &vec![plumb_model::Mat3::zeros(); n.len()]))
                .and_then(|a| PileAngles::from_axis_global(&upward(&(r_sg * a.axis))))
                .map(|a| (a, f64::NAN, f64::NAN));
            let status = if got_base.is_some() { "ok" } else { "not found" };
            base.add(got_base, &truth, status.into());
        }
    }
    if verbose {
        for (c, ex) in extractors.iter().enumerate() {
            if let Some(v) = ex.hue_verdict() {
                let word = if v.coarse { "coarse" } else { "full" };
                eprintln!(
                    "{name} camera {c}: hue {word} from the pixels ({:.2} px² over {} sharp edges of {})",
                    v.median_px2, v.edges, v.seen
                );
            }
        }
    }
    Ok((ours, base))
}

pub fn run(
    scenes: Vec<PathBuf>,
    frames: usize,
    (json_out, verbose, baseline): (bool, bool, bool),
    targets: Targets,
    (dump, max_sigma_deg, edges): (Option<PathBuf>, Option<f64>, (Tone, Option<bool>)),
) -> Result<ExitCode> {
    let mut params = SolveParams::default();
    if let Some(s) = max_sigma_deg {
        if !(s.is_finite() && s > 0.0) {
            anyhow::bail!("--max-sigma-deg must be positive, got {s}");
        }
        params.max_sigma_deg = s;
    }
    // Scenes on every core (each scene's noise is its own, so the figures do not depend on the
    // order), in the order given.
    use rayon::prelude::*;
    let rows = scenes
        .par_iter()
        .map(|path| {
            let scene = Scene::from_file(path)?;
            let name = path.file_stem().map_or_else(|| path.display().to_string(), |s| s.to_string_lossy().to_string());
            let (ours, base) =
                eval_scene(&scene, &name, frames, (baseline, verbose), (dump.as_deref(), &params, edges))?;
            Ok((name, scene.truth(), ours, base))
        })
        .collect::<Result<Vec<_>>>()?;
    let mut missed = Vec::new();
    for (name, _, ours, _) in &rows {
        for why in ours.misses(&targets) {
            missed.push(format!("{name}: {why}"));
        }
    }
    if json_out {
        let out: Vec<_> = rows
            .iter()
            .map(|(n, t, o, b)| {
                let mut row = json!({ "scene": n, "truth": t, "plumb": o.json() });
                if baseline {
                    row["baseline"] = b.json();
                }
                row
            })
            .collect();
        plumb_runtime::outln!("{}", serde_json::to_string_pretty(&out)?);
    } else {
        plumb_runtime::outln!(
            "{:<26} {:<9} {:>9} {:>12} {:>11} {:>11} {:>12} {:>9} {:>10} {:>9} {:>8}",
            "scene",
            "method",
            "ok/total",
            "max|Δvert|°",
            "rms Δvert°",
            "max|Δroll|°",
            "max|Δpitch|°",
            "≤3σ",
            "median σ°",
            "ms/frame",
            "az≤3σaz"
        );
        for (name, _, ours, base) in &rows {
            let methods: Vec<(&str, &Stats)> =
                if baseline { vec![("plumb", ours), ("baseline", base)] } else { vec![("plumb", ours)] };
            for (method, s) in methods {
                // A share is NaN when it has no pairs: "-".
                let percent =
                    |share: f64| if share.is_nan() { "-".to_string() } else { format!("{:.0}%", 100.0 * share) };
                let (within, azimuth) = (percent(s.within_share()), percent(s.azimuth_share()));
                plumb_runtime::outln!(
                    "{:<26} {:<9} {:>9} {:>12.5} {:>11.5} {:>11.5} {:>12.5} {:>9} {:>10.5} {:>9.1} {:>8}",
                    name,
                    method,
                    format!("{}/{}", s.ok, s.total),
                    s.vert.max_abs,
                    s.rms_v(),
                    s.max_roll,
                    s.max_pitch,
                    within,
                    s.median_sigma(),
                    s.ms_per_frame(),
                    azimuth
                );
            }
            if ours.ok < ours.total {
                plumb_runtime::outln!("{:<26}   statuses: {}", "", ours.statuses());
            }
        }
    }
    if missed.is_empty() {
        Ok(ExitCode::SUCCESS)
    } else {
        for m in &missed {
            eprintln!("plumb eval: {m}");
        }
        Ok(ExitCode::FAILURE)
    }
}
