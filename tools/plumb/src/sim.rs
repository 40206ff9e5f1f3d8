//! `plumb sim`: record a dataset from the simulator (`record`), look at a scene (`preview`), and
//! render calibration data with its truth (`chessboard`, `calib`), and serve a recording as a
//! GigE Vision camera (`gige`).

use anyhow::{bail, Context, Result};
use clap::Subcommand;
use plumb_model::camera::{CameraModel, Intrinsics};
use plumb_model::{Mat3, Vec3};
use plumb_runtime::csv_file;
use plumb_sim::calib::{chessboard_views, render_planes, Imaging, LensRays};
use plumb_sim::{Renderer, Scene};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

#[derive(Debug, Subcommand)]
pub enum SimCommand {
    /// Write a dataset folder (INTERFACES.md §3) from the simulator.
    Record {
        dataset: PathBuf,
        /// The scene file (default: the built-in pipeline's scene).
        #[arg(long)]
        scene: Option<PathBuf>,
        #[arg(long, default_value_t = 3.0)]
        seconds: f64,
        /// Frame pairs per second.
        #[arg(long, default_value_t = 10.0)]
        rate: f64,
        /// Write the attitude as raw sentences of this protocol (attitude.log: tss1, pashr,
        /// psxn23, phtro_hdt, inclinometer, csv) instead of attitude.csv. The scene's
        /// [sensor] sets the rate, noise, bias and latency.
        #[arg(long)]
        attitude_log: Option<String>,
        /// With a protocol that carries no heading (tss1): a gyro compass's `$HEHDT` lines at
        /// this rate in the same log (0 = none: the heading is then unknown).
        #[arg(long, default_value_t = 10.0)]
        gyro_hz: f64,
    },
    /// Render one frame of a scene to a PNG, to look at it.
    Preview {
        /// The scene file (e.g. scenes/full_gripper.toml).
        scene: PathBuf,
        /// A camera of the scene (left, right, or an extra one).
        #[arg(long, default_value = "left")]
        camera: String,
        /// Shrink the image by this factor (1 = full size).
        #[arg(long, default_value_t = 1)]
        shrink: u32,
        #[arg(long)]
        out: PathBuf,
    },
    /// Chessboard views through one camera's lens (PNG files) and that camera's true intrinsics
    /// (truth.toml), for checking `plumb calib intrinsics`.
    Chessboard {
        dir: PathBuf,
        /// The scene whose camera's lens is used (default: the built-in pipeline's scene).
        #[arg(long)]
        scene: Option<PathBuf>,
        #[arg(long, default_value = "left")]
        camera: String,
        /// A camera file (flat keys, or one [cameras.NAME] table) to use instead of a scene's.
        #[arg(long)]
        intrinsics: Option<PathBuf>,
        #[arg(long, default_value_t = 18)]
        views: usize,
        /// Inner corners, COLSxROWS.
        #[arg(long, default_value = "11x8")]
        board: String,
        #[arg(long, default_value_t = 30.0)]
        square_mm: f64,
        /// Sensor noise, grey levels (σ).
        #[arg(long, default_value_t = 2.0)]
        noise: f64,
    },
    /// A whole calibration campaign of a scene's rig: per camera, chessboard views and a view of
    /// surveyed ArUco targets (with their picked pixel centres); the targets' survey; the true rig.
    Calib {
        dir: PathBuf,
        #[arg(long)]
        scene: Option<PathBuf>,
        #[arg(long, default_value_t = 18)]
        views: usize,
        /// Targets placed in each camera's view.
        #[arg(long, default_value_t = 12)]
        targets: usize,
        /// ArUco dictionary of the targets.
        #[arg(long, default_value = "4x4_50")]
        dictionary: String,
        /// Survey noise of the targets' centres, mm (σ per axis).
        #[arg(long, default_value_t = 1.0)]
        survey_noise_mm: f64,
        /// Noise of the picked pixel centres in targets.csv, px (σ per axis).
        #[arg(long, default_value_t = 0.2)]
        pixel_noise_px: f64,
    },
    /// Serve one camera's frames of a dataset (e.g. from `plumb sim record`), in turn and
    /// looped, as a GigE Vision camera on an address of this host (Aravis's fake camera in this
    /// process: the real GVCP and GVSP), until killed or --seconds.
    Gige {
        dataset: PathBuf,
        #[arg(long, default_value = "left")]
        camera: String,
        /// An address of one of this host's interfaces, e.g. 127.0.0.1.
        #[arg(long, default_value = "127.0.0.1")]
        address: String,
        /// Frames per second (default: the dataset's rate).
        #[arg(long)]
        fps: Option<f64>,
        #[arg(long)]
        seconds: Option<f64>,
    },
}

/// `sim gige`: the camera's frames as Mono8, then served until `seconds` (or for ever).
fn serve_gige(dataset: &Path, camera: &str, address: &str, fps: Option<f64>, seconds: Option<f64>) -> Result<()> {
    let frames = plumb_runtime::dataset::read_frames(dataset)?;
    let mine: Vec<_> = frames.iter().filter(|f| f.camera == camera).collect();
    if mine.is_empty() {
        bail!("{}: no frames of camera {camera}", dataset.display());
    }
    let fps = fps.unwrap_or_else(|| crate::dataset::frame_rate_hz(&frames, camera));
    let mut size = None;
    let mut pixels = Vec::with_capacity(mine.len());
    for f in &mine {
        let img = image::open(&f.file).with_context(|| format!("{}", f.file.display()))?.to_luma8();
        if *size.get_or_insert(img.dimensions()) != img.dimensions() {
            bail!("{}: {:?}, not the size of the first frame", f.file.display(), img.dimensions());
        }
        pixels.push(img.into_raw());
    }
    let size = size.unwrap_or_default();
    let _camera = plumb_camera::fake_gige::FakeGige::start(address, &format!("PLUMB-{camera}"), size, fps, pixels)
        .with_context(|| format!("serving camera {camera} at {address}"))?;
    plumb_runtime::outln!(
        "serving {} frames of camera {camera} ({}×{} Mono8) at {fps} fps as a GigE Vision camera at {address}",
        mine.len(),
        size.0,
        size.1
    );
    match seconds {
        Some(s) if s.is_finite() && s >= 0.0 => std::thread::sleep(std::time::Duration::from_secs_f64(s)),
        Some(s) => bail!("--seconds must be ≥ 0, got {s}"),
        None => loop {
            std::thread::sleep(std::time::Duration::from_secs(3600));
        },
    }
    Ok(())
}

fn save_gray(path: &Path, w: u32, h: u32, pixels: Vec<u8>) -> Result<()> {
    let img = image::GrayImage::from_raw(w, h, pixels).context("image buffer")?;
    img.save(path).with_context(|| format!("writing {}", path.display()))
}

/// Renders `views` chessboard views through `intrinsics` into `dir` (view_NN.png) and its
/// truth (truth.toml), two views at a time.
fn write_chessboards(
    dir: &Path,
    intrinsics: &Intrinsics,
    board: (u32, u32),
    square_mm: f64,
    views: usize,
    noise: f64,
) -> Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let rays = LensRays::new(*intrinsics);
    let camera = CameraModel::new(*intrinsics, Mat3::identity(), Vec3::zeros())?;
    let planes = chessboard_views(intrinsics, board.0, board.1, square_mm, views);
    let bar = crate::progress(planes.len() as u64, "rendering chessboards");
    use rayon::prelude::*;
    planes.par_iter().enumerate().try_for_each(|(i, plane)| -> Result<()> {
        let imaging = Imaging { noise, seed: 1000 + i as u64, ..Imaging::default() };
        let img = render_planes(&rays, &camera, std::slice::from_ref(plane), &imaging);
        save_gray(&dir.join(format!("view_{i:02}.png")), intrinsics.width, intrinsics.height, img)?;
        bar.inc(1);
        Ok(())
    })?;
    bar.finish_and_clear();
    let truth = format!(
        "# The lens these views were rendered through ({views} views of {}x{} inner corners, {square_mm} mm squares).\n{}",
        board.0,
        board.1,
        plumb_runtime::rig::intrinsics_toml(intrinsics)?
    );
    std::fs::write(dir.join("truth.toml"), truth).with_context(|| format!("writing {}/truth.toml", dir.display()))?;
    Ok(())
}

/// A line of a campaign's `survey.csv`, and with the pixel centres, of a camera's
/// `targets.csv` (the inputs of `calib extrinsics`).
#[derive(Debug, serde::Serialize)]
struct TargetRow {
    id: u32,
    x_mm: f64,
    y_mm: f64,
    z_mm: f64,
    #[serde(skip_serializing_if = "Option::is_none")]
    u_px: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    v_px: Option<f64>,
}

impl TargetRow {
    fn new(id: u32, p: &Vec3, pixel: Option<(f64, f64)>) -> Self {
        Self { id, x_mm: p.x, y_mm: p.y, z_mm: p.z, u_px: pixel.map(|q| q.0), v_px: pixel.map(|q| q.1) }
    }
}

/// Writes a calibration campaign of a scene's rig (see `SimCommand::Calib`; the simulator
/// renders it): per camera its chessboard views, its targets' image and picks; the survey; the
/// true rig.
fn write_campaign(
    dir: &Path,
    scene: &Scene,
    (views, count): (usize, usize),
    dictionary: &str,
    noise: (f64, f64),
) -> Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let side = 120;
    let campaign = plumb_sim::calib::campaign(scene, count, noise, side, |id| {
        plumb_vision::aruco::marker_image(dictionary, id, side)
    })?;
    let survey = campaign.survey.iter().map(|(id, p)| TargetRow::new(*id, p, None));
    csv_file::write(&dir.join("survey.csv"), survey)?;
    for (cam, shot) in scene.cameras.iter().zip(&campaign.cameras) {
        let k = cam.model.intrinsics;
        let cam_dir = dir.join(&shot.name);
        write_chessboards(&cam_dir.join("chessboard"), &k, (11, 8), 30.0, views, 2.0)?;
        save_gray(&cam_dir.join("targets.png"), k.width, k.height, shot.targets_image.clone())?;
        let picks = shot.picks.iter().map(|(id, p, q)| TargetRow::new(*id, p, Some(*q)));
        csv_file::write(&cam_dir.join("targets.csv"), picks)?;
    }
    let rig = plumb_runtime::Rig {
        cameras: scene.cameras.iter().map(|c| (c.name.clone(), c.model)).collect(),
        attitude: Default::default(),
        pixel_formats: Default::default(),
        gammas: Default::default(),
    };
    std::fs::write(dir.join("truth.toml"), rig.to_toml()?)
        .with_context(|| format!("writing {}/truth.toml", dir.display()))?;
    Ok(())
}

pub fn run(cmd: SimCommand) -> Result<ExitCode> {
    match cmd {
        SimCommand::Gige { dataset, camera, address, fps, seconds } => {
            serve_gige(&dataset, &camera, &address, fps, seconds)?;
            Ok(ExitCode::SUCCESS)
        }
        SimCommand::Chessboard { dir, scene, camera, intrinsics, views, board, square_mm, noise } => {
            let board = plumb_vision::workflow::parse_board(&board).map_err(|e| anyhow::anyhow!("--board: {e}"))?;
            if !(square_mm.is_finite() && square_mm > 0.0 && noise.is_finite() && noise >= 0.0) || views == 0 {
                bail!("--square-mm must be > 0, --noise ≥ 0 and --views ≥ 1");
            }
            let k = match intrinsics {
                Some(path) => crate::calib::read_intrinsics(&path)?.1,
                None => {
                    let s = crate::dataset::load_scene(scene.as_deref())?;
                    s.camera(&camera).with_context(|| format!("the scene has no camera {camera:?}"))?.model.intrinsics
                }
            };
            write_chessboards(&dir, &k, board, square_mm, views, noise)?;
            plumb_runtime::outln!("wrote {views} views and truth.toml to {}", dir.display());
            Ok(ExitCode::SUCCESS)
        }
        SimCommand::Calib { dir, scene, views, targets, dictionary, survey_noise_mm, pixel_noise_px } => {
            let s = crate::dataset::load_scene(scene.as_deref())?;
            if targets < 4 || views == 0 {
                bail!("--targets must be ≥ 4 and --views ≥ 1");
            }
            write_campaign(&dir, &s, (views, targets), &dictionary, (survey_noise_mm, pixel_noise_px))?;
            plumb_runtime::outln!(
                "wrote {}: survey.csv, truth.toml and per camera chessboard/, targets.png, targets.csv",
                dir.display()
            );
            Ok(ExitCode::SUCCESS)
        }
        SimCommand::Record { dataset, scene, seconds, rate, attitude_log, gyro_hz } => {
            let protocol = attitude_log
                .map(|p| p.parse::<plumb_sensors::Protocol>())
                .transpose()
                .map_err(|e| anyhow::anyhow!("--attitude-log: {e}"))?;
            crate::dataset::record(&dataset, scene.as_deref(), (seconds, rate), protocol, gyro_hz)
        }
        SimCommand::Preview { scene, camera, shrink, out } => {
            let s = Scene::from_file(&scene)?;
            let cam = s.camera(&camera).with_context(|| format!("{}: no camera {camera:?}", scene.display()))?;
            let index = s.cameras.iter().position(|c| c.name == camera).unwrap_or(0);
            let (w, h) = (cam.model.intrinsics.width, cam.model.intrinsics.height);
            let bpp = s.optics.output.bytes_per_pixel();
            let mut img = vec![0u8; (w * h) as usize * bpp];
            let visible = Renderer::new().render(&s, &cam.model, index, 0.0, 0, &mut img, w as usize * bpp);
            let full = if bpp == 3 {
                image::DynamicImage::ImageRgb8(image::RgbImage::from_raw(w, h, img).context("image buffer")?)
            } else {
                image::DynamicImage::ImageLuma8(image::GrayImage::from_raw(w, h, img).context("image buffer")?)
            };
            let shrink = shrink.max(1);
            let shown = if shrink > 1 {
                full.resize_exact(w / shrink, h / shrink, image::imageops::FilterType::Triangle)
            } else {
                full
            };
            shown.save(&out).with_context(|| format!("writing {}", out.display()))?;
            plumb_runtime::outln!(
                "{} ({camera}): {}×{} → {}{}",
                scene.display(),
                w,
                h,
                out.display(),
                if visible { "" } else { " (pile not in view)" }
            );
            Ok(ExitCode::SUCCESS)
        }
    }
}
