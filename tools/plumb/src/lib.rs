//! The `plumb` command line: `plumb run` (the launcher), `plumb node` (one node process, started
//! by the launcher), and the tools. Every failure prints one line naming the input at fault and
//! exits non-zero.

pub mod blueprint;
pub mod calib;
pub mod dataset;
pub mod eval;
pub mod launcher;
pub mod node;
pub mod plan;
pub mod plot;
pub mod registry;
pub mod report;
pub mod sim;
pub mod soak;
pub mod status;
pub mod survey;

use clap::{Parser, Subcommand};
use std::path::PathBuf;
use std::process::ExitCode;

/// The default pipeline, embedded so that `plumb run` works from any directory.
pub const DEFAULT_PIPELINE: &str = include_str!("../../../pipeline.toml");

#[derive(Debug, Parser)]
#[command(name = "plumb", version, about = "Monopile verticality from two cameras and an attitude sensor")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

/// Where a run's Rerun recording goes, beyond `[rerun]` of the pipeline.
#[derive(Debug, clap::Args)]
struct RerunArgs {
    /// Stream to a live Rerun viewer too, e.g. rerun+http://127.0.0.1:9876/proxy.
    #[arg(long)]
    viewer: Option<String>,
    /// No Rerun logging in this run.
    #[arg(long)]
    no_rerun: bool,
}

impl RerunArgs {
    /// Hands the choice to the launcher and, through it, to every node.
    fn apply(&self) -> anyhow::Result<()> {
        if let Some(v) = &self.viewer {
            if !(v.starts_with("rerun+http://") || v.starts_with("rerun+https://")) {
                anyhow::bail!("--viewer {v:?}: expected rerun+http://HOST:PORT/proxy");
            }
            std::env::set_var(plumb_runtime::viz::VIEWER_ENV, v);
        }
        if self.no_rerun {
            std::env::set_var(plumb_runtime::viz::ENABLED_ENV, "0");
        }
        Ok(())
    }
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Start every node of a pipeline as its own process and run until N seconds, Ctrl-C or
    /// the end of the sources.
    Run {
        /// The pipeline file (default: ./pipeline.toml, else the built-in default).
        pipeline: Option<PathBuf>,
        /// Stop after this many seconds (default: run until Ctrl-C).
        #[arg(long)]
        seconds: Option<f64>,
        /// Where the outputs go (default: [pipeline] out, "out").
        #[arg(long)]
        out: Option<PathBuf>,
        /// Simulate this scene file instead of the pipeline's [scene] (the rig follows it).
        #[arg(long)]
        scene: Option<PathBuf>,
        #[command(flatten)]
        rerun: RerunArgs,
    },
    /// Accuracy of plumb and of the naive baseline on simulated scenes.
    Eval {
        /// Scene files (e.g. scenes/*.toml).
        #[arg(required = true)]
        scenes: Vec<PathBuf>,
        /// Frames per scene (fresh sensor noise in each).
        #[arg(long, default_value_t = 10)]
        frames: usize,
        /// Machine-readable output on stdout.
        #[arg(long)]
        json: bool,
        /// Say on stderr why a frame gave no measurement, and each frame's error and σ.
        #[arg(long)]
        verbose: bool,
        /// Skip the baseline (Canny + HoughLinesP), which takes ~0.3 s a frame.
        #[arg(long)]
        no_baseline: bool,
        /// Fail (exit 1) when a scene's largest |verticality error| of an ok pair exceeds this,
        /// or fewer than --min-ok of its pairs are ok, or fewer than --min-3sigma of its ok
        /// pairs lie within 3σ of the truth.
        #[arg(long)]
        max_deg: Option<f64>,
        #[arg(long, default_value_t = 0.95)]
        min_ok: f64,
        #[arg(long = "min-3sigma", default_value_t = 0.90)]
        min_within_3_sigma: f64,
        /// Write each frame's edge points and residuals as CSV into this folder.
        #[arg(long)]
        dump: Option<PathBuf>,
        /// Fusion's precision gate: a σ over this is `imprecise` (default: the fusion node's).
        #[arg(long)]
        max_sigma_deg: Option<f64>,
        /// The cameras' tone curve exponent, as the rig's or the axis node's `gamma`: `scene`
        /// (the default) takes each scene's own, as the rig that the simulator writes states it;
        /// a number takes that for every scene (1: a rig that states none).
        #[arg(long)]
        gamma: Option<String>,
        /// The fit of a blurred step to each edge profile after the area method: `on`, `off`,
        /// or `auto` (the default, as the axis node: on when the camera's tone curve is not 1).
        #[arg(long, default_value = "auto")]
        profile_fit: String,
    },
    /// The built-in simulator: preview a scene, record a dataset, render calibration views.
    Sim {
        #[command(subcommand)]
        command: sim::SimCommand,
    },
    /// Run the node graph over a recorded dataset; exits 0 after the last frame pair.
    Replay {
        dataset: PathBuf,
        #[arg(long)]
        out: Option<PathBuf>,
        /// Playback speed: 1 = real time, 0 = as fast as the graph goes (lossless either way).
        #[arg(long, default_value_t = 0.0)]
        speed: f64,
        /// Measure with this rig instead of the dataset's own rig.toml (e.g. one from
        /// `plumb calib rig`).
        #[arg(long)]
        rig: Option<PathBuf>,
        /// Read each camera's frames from its video in this folder (`plumb video`) instead of
        /// the dataset's image files.
        #[arg(long)]
        video: Option<PathBuf>,
        #[command(flatten)]
        rerun: RerunArgs,
    },
    /// Encode a dataset's frames as one video file per camera (for `source = "video"`, an RTSP
    /// server, or `plumb replay --video`).
    Video {
        dataset: PathBuf,
        /// Where the files go (`<camera>.mkv`, or `.avi` for Motion JPEG).
        #[arg(long)]
        out: PathBuf,
        /// ffv1 (lossless), mjpeg, mjpeg:QUALITY, or h264.
        #[arg(long, default_value = "ffv1")]
        codec: String,
    },
    /// The live graph of a running pipeline: nodes with their rate and last error, services.
    Status {
        /// The pipeline whose run to look at (its iceoryx2 prefix; PLUMB_IOX_PREFIX overrides).
        pipeline: Option<PathBuf>,
        /// How long to listen to the nodes' status, seconds (each sends one a second).
        #[arg(long, default_value_t = 1.5)]
        listen_s: f64,
        #[arg(long)]
        json: bool,
    },
    /// A long run at camera rate, sampled from outside: every process's memory and file
    /// descriptors, the shared memory, the measurements' rate and latency; fails when
    /// descriptors or shared memory grow.
    Soak(soak::SoakArgs),
    /// Per-stage latency (count, p50, p90, p99, max) and drops of a finished run, from the
    /// stages' own timestamps; also into DIR/summary.json and DIR/latency_cdf.png.
    Report {
        dir: PathBuf,
        #[arg(long)]
        json: bool,
    },
    /// Calibration: a camera's intrinsics from chessboards, its pose from surveyed targets, a rig.
    Calib {
        #[command(subcommand)]
        command: calib::CalibCommand,
    },
    /// The camera layout and its expected error (paper §3.5, Figure 10).
    Plan(plan::PlanArgs),
    /// Total-station survey: the pile's axis and angles from surveyed points.
    Survey {
        #[command(subcommand)]
        command: survey::SurveyCommand,
    },
    /// Run one node of a pipeline in this process (the launcher starts these).
    #[command(hide = true)]
    Node {
        /// camera | attitude | axis | fusion | publish
        kind: String,
        #[arg(long)]
        pipeline: PathBuf,
        #[arg(long)]
        name: String,
        #[arg(long)]
        out: PathBuf,
    },
}

pub fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        Err(e) => {
            let _ = e.print();
            return if e.use_stderr() { ExitCode::from(2) } else { ExitCode::SUCCESS };
        }
    };
    let result = match cli.command {
        Command::Run { pipeline, seconds, out, scene, rerun } => rerun.apply().and_then(|()| match scene {
            Some(scene) => launcher::run_with_scene(pipeline, &scene, seconds, out),
            None => launcher::run(pipeline, seconds, out),
        }),
        Command::Node { kind, pipeline, name, out } => node::run(&kind, &pipeline, &name, &out),
        Command::Sim { command } => sim::run(command),
        Command::Survey { command } => survey::run(command),
        Command::Plan(args) => plan::run(args),
        Command::Calib { command } => calib::run(command),
        Command::Replay { dataset: d, out, speed, rig, video, rerun } => {
            rerun.apply().and_then(|()| dataset::replay(&d, out, speed, rig.as_deref(), video.as_deref()))
        }
        Command::Video { dataset: d, out, codec } => plumb_vision::video::Codec::parse(&codec)
            .map_err(|e| anyhow::anyhow!("--codec: {e}"))
            .and_then(|codec| dataset::encode_video(&d, &out, codec)),
        Command::Report { dir, json } => report::run(&dir, json),
        Command::Soak(args) => soak::run(args),
        Command::Status { pipeline, listen_s, json } => status::run(pipeline, listen_s, json),
        Command::Eval {
            scenes,
            frames,
            json,
            verbose,
            no_baseline,
            max_deg,
            min_ok,
            min_within_3_sigma,
            dump,
            max_sigma_deg,
            gamma,
            profile_fit,
        } => eval::Tone::parse(gamma.as_deref()).and_then(|tone| {
            let profile_fit = match profile_fit.as_str() {
                "auto" => None,
                "on" => Some(true),
                "off" => Some(false),
                other => anyhow::bail!("--profile-fit must be auto, on or off, got {other:?}"),
            };
            eval::run(
                scenes,
                frames,
                (json, verbose, !no_baseline),
                eval::Targets { max_deg, min_ok, min_within_3_sigma },
                (dump, max_sigma_deg, (tone, profile_fit)),
            )
        }),
    };
    match result {
        Ok(code) => code,
        Err(e) => {
            eprintln!("plumb: {}", error_chain(&e));
            ExitCode::FAILURE
        }
    }
}

/// A progress bar on stderr (hidden when stderr is not a terminal, as in tests and logs).
pub fn progress(len: u64, what: &str) -> indicatif::ProgressBar {
    let bar = indicatif::ProgressBar::new(len);
    if let Ok(style) = indicatif::ProgressStyle::with_template("{msg} [{bar:30}] {pos}/{len} {elapsed}") {
        bar.set_style(style.progress_chars("=> "));
    }
    bar.set_message(what.to_string());
    bar
}

/// An error and its causes on one line.
pub fn error_chain(e: &anyhow::Error) -> String {
    e.chain().map(ToString::to_string).collect::<Vec<_>>().join(": ")
}
