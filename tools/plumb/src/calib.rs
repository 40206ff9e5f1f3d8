//! `plumb calib extrinsics`: a camera's pose in the hull frame from surveyed targets (EPnP, then
//! Levenberg–Marquardt), written as the camera's table of the rig file (INTERFACES.md §2).

use anyhow::{bail, Context, Result};
use clap::Subcommand;
use plumb_model::camera::Intrinsics;
use plumb_model::Vec3;
use plumb_vision::calib::pose_from_targets;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

#[derive(Debug, Subcommand)]
pub enum CalibCommand {
    /// Merge two cameras' tables (from `calib extrinsics`) into a rig file for `plumb run` and
    /// `plumb replay`.
    Rig {
        /// The left camera's table (a file with one [cameras.NAME] table, or flat keys).
        #[arg(long)]
        left: PathBuf,
        #[arg(long)]
        right: PathBuf,
        /// An [attitude] table to include (protocol, signs, latency_ms, reference_deg, …).
        #[arg(long)]
        attitude: Option<PathBuf>,
        #[arg(long)]
        out: PathBuf,
    },
    /// Hull→camera pose from targets: `id,x_mm,y_mm,z_mm,u_px,v_px` (hull-frame centres, pixels).
    Extrinsics {
        /// One camera's intrinsics: flat keys (width, height, fx, fy, cx, cy, dist) or a single
        /// [cameras.NAME] table.
        #[arg(long)]
        intrinsics: PathBuf,
        #[arg(long)]
        points: PathBuf,
        /// Where the camera's rig table goes.
        #[arg(long)]
        out: PathBuf,
        #[arg(long)]
        json: bool,
    },
}

/// One camera's intrinsics from a file (flat keys, or one `[cameras.NAME]` table) and its name.
pub fn read_intrinsics(path: &Path) -> Result<(String, Intrinsics)> {
    let (name, keys) = camera_keys(path)?;
    Ok((name, plumb_runtime::rig::intrinsics_from_table(&keys, &path.display().to_string())?))
}

/// A surveyed target: its id, hull-frame centre (mm) and pixel centre.
type Target = (String, Vec3, (f64, f64));

fn read_targets(path: &Path) -> Result<Vec<Target>> {
    let text = std::fs::read_to_string(path).with_context(|| format!("{}", path.display()))?;
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap_or("").split(',').map(str::trim).collect();
    let names = ["id", "x_mm", "y_mm", "z_mm", "u_px", "v_px"];
    let cols: Vec<usize> = names
        .iter()
        .map(|n| {
            header
                .iter()
                .position(|h| h == n)
                .with_context(|| format!("{}: no column {n:?} (needs {})", path.display(), names.join(",")))
        })
        .collect::<Result<_>>()?;
    let mut out = Vec::new();
    for (i, line) in lines.enumerate().filter(|(_, l)| !l.trim().is_empty()) {
        let f: Vec<&str> = line.split(',').map(str::trim).collect();
        let get = |c: usize| {
            f.get(cols[c]).copied().with_context(|| format!("{}:{}: too few columns", path.display(), i + 2))
        };
        let num = |c: usize| -> Result<f64> {
            let s = get(c)?;
            s.parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .with_context(|| format!("{}:{}: {s:?} is not a number", path.display(), i + 2))
        };
        out.push((get(0)?.to_string(), Vec3::new(num(1)?, num(2)?, num(3)?), (num(4)?, num(5)?)));
    }
    Ok(out)
}

/// One camera's name and keys from a file: the single `[cameras.NAME]` table, or flat keys
/// (named "camera").
fn camera_keys(path: &Path) -> Result<(String, toml::Table)> {
    let text = std::fs::read_to_string(path).with_context(|| format!("{}", path.display()))?;
    let table: toml::Table = toml::from_str(&text).with_context(|| format!("{}", path.display()))?;
    match table.get("cameras").and_then(|c| c.as_table()) {
        Some(cams) if cams.len() == 1 => {
            let (name, v) = cams.iter().next().context("empty [cameras]")?;
            Ok((
                name.clone(),
                v.as_table().cloned().with_context(|| format!("{}: cameras.{name} is not a table", path.display()))?,
            ))
        }
        Some(cams) => bail!("{}: {} cameras; give a file with one", path.display(), cams.len()),
        None => Ok(("camera".into(), table)),
    }
}

fn rig(left: &Path, right: &Path, attitude: Option<&Path>, out: &Path) -> Result<ExitCode> {
    let mut cameras = toml::Table::new();
    cameras.insert("left".into(), toml::Value::Table(camera_keys(left)?.1));
    cameras.insert("right".into(), toml::Value::Table(camera_keys(right)?.1));
    let mut rig = toml::Table::new();
    if let Some(a) = attitude {
        let text = std::fs::read_to_string(a).with_context(|| format!("{}", a.display()))?;
        let mut t: toml::Table = toml::from_str(&text).with_context(|| format!("{}", a.display()))?;
        let table = match t.remove("attitude") {
            Some(toml::Value::Table(inner)) => inner,
            _ => t,
        };
        rig.insert("attitude".into(), toml::Value::Table(table));
    }
    rig.insert("cameras".into(), toml::Value::Table(cameras));
    let text = toml::to_string(&rig)?;
    // What is written must be a rig plumb accepts: check it with the rig reader.
    plumb_runtime::Rig::from_toml_str(&text, &out.display().to_string())?;
    std::fs::write(out, text).with_context(|| format!("writing {}", out.display()))?;
    println!("wrote {} (cameras left = {}, right = {})", out.display(), left.display(), right.display());
    Ok(ExitCode::SUCCESS)
}

pub fn run(cmd: CalibCommand) -> Result<ExitCode> {
    let (intrinsics, points, out, json) = match cmd {
        CalibCommand::Rig { left, right, attitude, out } => return rig(&left, &right, attitude.as_deref(), &out),
        CalibCommand::Extrinsics { intrinsics, points, out, json } => (intrinsics, points, out, json),
    };
    let (name, k) = read_intrinsics(&intrinsics)?;
    let targets = read_targets(&points)?;
    if targets.len() < 4 {
        bail!(
            "{}: {} targets; a pose needs at least 4 (6 or more, spread in depth, for a firm one)",
            points.display(),
            targets.len()
        );
    }
    let pairs: Vec<(Vec3, (f64, f64))> = targets.iter().map(|(_, p, q)| (*p, *q)).collect();
    let fit = pose_from_targets(&k, &pairs)?;
    let cam = &fit.camera;
    let mut warnings = Vec::new();
    if targets.len() < 6 {
        warnings.push(format!("only {} targets: the pose has little redundancy", targets.len()));
    }
    if fit.planarity < 0.05 {
        warnings
            .push(format!("the targets are nearly coplanar (off-plane spread {:.3} of their extent)", fit.planarity));
    }
    let worst = fit.residuals_px.iter().copied().fold(0.0, f64::max);
    if worst > 2.0 {
        warnings.push(format!("a target reprojects {worst:.2} px off: check its survey or its pixel centre"));
    }
    let r: Vec<String> = (0..9).map(|i| format!("{:.9}", cam.cam_from_hull[(i / 3, i % 3)])).collect();
    let t = &cam.t_cam_from_hull_mm;
    let table = format!(
        "[cameras.{name}]\nwidth = {}\nheight = {}\nfx = {}\nfy = {}\ncx = {}\ncy = {}\ndist = {:?}\nR_hull_cam = [{}]\nt_hull_cam_mm = [{:.3}, {:.3}, {:.3}]\n",
        k.width, k.height, k.fx, k.fy, k.cx, k.cy, k.dist, r.join(", "), t.x, t.y, t.z
    );
    std::fs::write(&out, &table).with_context(|| format!("writing {}", out.display()))?;
    if json {
        let v = serde_json::json!({
            "camera": name,
            "R_hull_cam": (0..9).map(|i| cam.cam_from_hull[(i / 3, i % 3)]).collect::<Vec<_>>(),
            "t_hull_cam_mm": [t.x, t.y, t.z],
            "residuals_px": targets.iter().zip(&fit.residuals_px).map(|((id, _, _), r)| serde_json::json!({ "id": id, "px": r })).collect::<Vec<_>>(),
            "warnings": warnings,
        });
        println!("{}", serde_json::to_string_pretty(&v)?);
    } else {
        for ((id, _, _), r) in targets.iter().zip(&fit.residuals_px) {
            println!("target {id:>6}: {r:.3} px");
        }
        for w in &warnings {
            eprintln!("warning: {w}");
        }
        println!("wrote {} ({name})", out.display());
    }
    Ok(ExitCode::SUCCESS)
}
