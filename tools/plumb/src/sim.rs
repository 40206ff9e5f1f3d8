//! `plumb sim`: record a dataset from the simulator (`record`), look at a scene (`preview`).

use anyhow::{Context, Result};
use clap::Subcommand;
use plumb_sim::{Renderer, Scene};
use std::path::PathBuf;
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
    },
    /// Render one frame of a scene to a PNG, to look at it.
    Preview {
        /// The scene file (e.g. scenes/full_gripper.toml).
        scene: PathBuf,
        /// left or right.
        #[arg(long, default_value = "left")]
        camera: String,
        /// Shrink the image by this factor (1 = full size).
        #[arg(long, default_value_t = 1)]
        shrink: u32,
        #[arg(long)]
        out: PathBuf,
    },
}

pub fn run(cmd: SimCommand) -> Result<ExitCode> {
    match cmd {
        SimCommand::Record { dataset, scene, seconds, rate, attitude_log } => {
            let protocol = attitude_log
                .map(|p| p.parse::<plumb_sensors::Protocol>())
                .transpose()
                .map_err(|e| anyhow::anyhow!("--attitude-log: {e}"))?;
            crate::dataset::record(&dataset, scene.as_deref(), seconds, rate, protocol)
        }
        SimCommand::Preview { scene, camera, shrink, out } => {
            let s = Scene::from_file(&scene)?;
            let cam = s.camera(&camera).with_context(|| format!("{}: no camera {camera:?}", scene.display()))?;
            let index = s.cameras.iter().position(|c| c.name == camera).unwrap_or(0);
            let (w, h) = (cam.model.intrinsics.width, cam.model.intrinsics.height);
            let mut img = vec![0u8; (w * h) as usize];
            let visible = Renderer::new().render(&s, &cam.model, index, &s.global_from_hull(), 0, &mut img, w as usize);
            let gray = image::GrayImage::from_raw(w, h, img).context("image buffer")?;
            let shrink = shrink.max(1);
            let gray = if shrink > 1 {
                image::imageops::resize(&gray, w / shrink, h / shrink, image::imageops::FilterType::Triangle)
            } else {
                gray
            };
            gray.save(&out).with_context(|| format!("writing {}", out.display()))?;
            println!(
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
