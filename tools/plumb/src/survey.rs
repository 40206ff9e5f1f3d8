//! `plumb survey axis`: the pile's axis and its angles from total-station points
//! (`section,x_mm,y_mm,z_mm`, a circle fit per section), or from two axis points.

use anyhow::{bail, Context, Result};
use clap::Subcommand;
use plumb_model::survey::{axis_through, fit_circle};
use plumb_model::{PileAngles, Vec3};
use serde_json::json;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

#[derive(Debug, Subcommand)]
pub enum SurveyCommand {
    /// The axis through the centres of the surveyed sections, or through two given points.
    Axis {
        /// Total-station points: `section,x_mm,y_mm,z_mm` (≥ 3 points per section, ≥ 2 sections).
        #[arg(long, conflicts_with_all = ["from", "to"])]
        points: Option<PathBuf>,
        /// A point on the axis, `x,y,z` in mm (with --to).
        #[arg(long, requires = "to", allow_hyphen_values = true)]
        from: Option<String>,
        /// A second point on the axis, `x,y,z` in mm.
        #[arg(long, requires = "from", allow_hyphen_values = true)]
        to: Option<String>,
        #[arg(long)]
        json: bool,
    },
}

fn point(s: &str) -> Result<Vec3> {
    let v: Vec<f64> = s
        .split(',')
        .map(|x| x.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .with_context(|| format!("point {s:?}: x,y,z in mm"))?;
    match v.as_slice() {
        [x, y, z] if v.iter().all(|c| c.is_finite()) => Ok(Vec3::new(*x, *y, *z)),
        _ => bail!("point {s:?}: needs three finite numbers x,y,z"),
    }
}

/// Points by section from the CSV (columns found by name).
fn read_points(path: &Path) -> Result<BTreeMap<String, Vec<Vec3>>> {
    let csv = crate::csv::Csv::read(path, &["section", "x_mm", "y_mm", "z_mm"])?;
    let mut out: BTreeMap<String, Vec<Vec3>> = BTreeMap::new();
    for r in csv.rows() {
        out.entry(r.str(0)?.to_string()).or_default().push(Vec3::new(r.num(1)?, r.num(2)?, r.num(3)?));
    }
    Ok(out)
}

pub fn run(cmd: SurveyCommand) -> Result<ExitCode> {
    let SurveyCommand::Axis { points, from, to, json } = cmd;
    let mut sections = Vec::new();
    let (direction, through) = match (points, from, to) {
        (Some(path), _, _) => {
            let by_section = read_points(&path)?;
            let mut centres = Vec::new();
            for (name, pts) in &by_section {
                let xy: Vec<(f64, f64)> = pts.iter().map(|p| (p.x, p.y)).collect();
                let (x, y, r, rms) = fit_circle(name, &xy)?;
                let z = pts.iter().map(|p| p.z).sum::<f64>() / pts.len() as f64;
                centres.push(Vec3::new(x, y, z));
                sections.push(json!({ "section": name, "centre_mm": [x, y, z], "radius_mm": r, "rms_mm": rms, "points": pts.len() }));
            }
            let (d, p) = axis_through(&centres)?;
            // How far each centre lies from the fitted axis.
            for (s, c) in sections.iter_mut().zip(&centres) {
                let off = (c - p) - d * d.dot(&(c - p));
                s["off_axis_mm"] = json!(off.norm());
            }
            (d, p)
        }
        (None, Some(a), Some(b)) => {
            let (a, b) = (point(&a)?, point(&b)?);
            let d = (b - a).try_normalize(1e-9).context("--from and --to are the same point")?;
            (if d.z < 0.0 { -d } else { d }, a)
        }
        _ => bail!("give --points CSV, or --from x,y,z --to x,y,z"),
    };
    let angles = PileAngles::from_axis_global(&direction).context("no axis direction")?;
    if json {
        let mut out = serde_json::to_value(angles)?;
        out["axis_global"] = json!([direction.x, direction.y, direction.z]);
        out["point_on_axis_mm"] = json!([through.x, through.y, through.z]);
        out["sections"] = json!(sections);
        println!("{}", serde_json::to_string_pretty(&out)?);
    } else {
        for s in &sections {
            println!(
                "section {:>6}: centre ({:.1}, {:.1}, {:.1}) mm, radius {:.1} mm, fit RMS {:.2} mm, {} points, {:.2} mm off the axis",
                s["section"].as_str().unwrap_or("?"),
                s["centre_mm"][0].as_f64().unwrap_or(f64::NAN),
                s["centre_mm"][1].as_f64().unwrap_or(f64::NAN),
                s["centre_mm"][2].as_f64().unwrap_or(f64::NAN),
                s["radius_mm"].as_f64().unwrap_or(f64::NAN),
                s["rms_mm"].as_f64().unwrap_or(f64::NAN),
                s["points"],
                s["off_axis_mm"].as_f64().unwrap_or(f64::NAN)
            );
        }
        println!(
            "axis ({:.6}, {:.6}, {:.6}): verticality {:.3}°, roll {:.3}°, pitch {:.3}°, inclination {:.3}°, azimuth {:.1}°",
            direction.x, direction.y, direction.z, angles.verticality_deg, angles.roll_deg, angles.pitch_deg, angles.inclination_deg, angles.azimuth_deg
        );
    }
    Ok(ExitCode::SUCCESS)
}
