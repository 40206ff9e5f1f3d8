//! `plumb survey axis`: the pile's axis and its angles from total-station points
//! (`section,x_mm,y_mm,z_mm`, a circle fit per section, outliers dropped), or from points on the
//! axis itself (`--from`/`--to`, or a CSV whose every section is one point).

use anyhow::{bail, Context, Result};
use clap::Subcommand;
use plumb_model::survey::{axis_through, fit_circle_robust};
use plumb_model::{PileAngles, Vec3};
use serde_json::{json, Value};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

#[derive(Debug, Subcommand)]
pub enum SurveyCommand {
    /// The axis through the centres of the surveyed sections, or through two given points.
    Axis {
        /// Total-station points: `section,x_mm,y_mm,z_mm` (≥ 3 points per section, ≥ 2 sections; or one
        /// point per section, each on the axis).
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

/// A surveyed point and the CSV line it came from.
type Point = (usize, Vec3);

/// A line of the survey CSV: `section,x_mm,y_mm,z_mm`.
#[derive(Debug, serde::Deserialize)]
struct PointRecord {
    section: String,
    x_mm: f64,
    y_mm: f64,
    z_mm: f64,
}

/// Points by section from the CSV (columns found by name); every coordinate must be finite.
fn read_points(path: &Path) -> Result<BTreeMap<String, Vec<Point>>> {
    let rows = plumb_runtime::csv_file::read::<PointRecord>(path, &["section", "x_mm", "y_mm", "z_mm"])?.all()?;
    let mut out: BTreeMap<String, Vec<Point>> = BTreeMap::new();
    for (line, r) in rows {
        let p = Vec3::new(r.x_mm, r.y_mm, r.z_mm);
        if !p.iter().all(|v| v.is_finite()) {
            bail!("{}:{line}: section {}: every coordinate must be finite", path.display(), r.section);
        }
        out.entry(r.section).or_default().push((line as usize, p));
    }
    Ok(out)
}

/// The centre of each section that gives one (a circle through its points, outliers dropped and
/// named), with its report; sections that give none are named and skipped. When every section
/// is a single point, the points are taken as points on the axis itself.
/// Returns the centres, their reports, and the reports of the sections skipped.
fn section_centres(path: &Path, by_section: &BTreeMap<String, Vec<Point>>) -> (Vec<Vec3>, Vec<Value>, Vec<Value>) {
    let file = path.display();
    let (mut centres, mut sections, mut skipped) = (Vec::new(), Vec::new(), Vec::new());
    if by_section.values().all(|p| p.len() == 1) {
        for (name, pts) in by_section {
            let c = pts[0].1;
            centres.push(c);
            sections.push(json!({ "section": name, "centre_mm": [c.x, c.y, c.z], "points": 1, "axis_point": true }));
        }
        return (centres, sections, skipped);
    }
    for (name, pts) in by_section {
        let xy: Vec<(f64, f64)> = pts.iter().map(|(_, p)| (p.x, p.y)).collect();
        let fit = match fit_circle_robust(name, &xy) {
            Ok(fit) => fit,
            Err(e) => {
                eprintln!("skipped {file}: {e}");
                skipped.push(json!({ "section": name, "points": pts.len(), "why": e.to_string() }));
                continue;
            }
        };
        let lines: Vec<usize> = fit.dropped.iter().map(|&i| pts[i].0).collect();
        if !lines.is_empty() {
            let list: Vec<String> = lines.iter().map(|l| format!("{file}:{l}")).collect();
            eprintln!("section {name}: dropped {} off the circle", list.join(", "));
        }
        let kept: Vec<Vec3> =
            pts.iter().enumerate().filter(|(i, _)| !fit.dropped.contains(i)).map(|(_, (_, p))| *p).collect();
        let z = kept.iter().map(|p| p.z).sum::<f64>() / kept.len() as f64;
        centres.push(Vec3::new(fit.x_mm, fit.y_mm, z));
        sections.push(json!({
            "section": name, "centre_mm": [fit.x_mm, fit.y_mm, z], "radius_mm": fit.radius_mm,
            "rms_mm": fit.rms_mm, "points": kept.len(), "dropped_lines": lines,
        }));
    }
    (centres, sections, skipped)
}

pub fn run(cmd: SurveyCommand) -> Result<ExitCode> {
    let SurveyCommand::Axis { points, from, to, json } = cmd;
    let (mut sections, mut skipped) = (Vec::new(), Vec::new());
    let (direction, through) = match (points, from, to) {
        (Some(path), _, _) => {
            let by_section = read_points(&path)?;
            let centres;
            (centres, sections, skipped) = section_centres(&path, &by_section);
            let (d, p) = axis_through(&centres).with_context(|| format!("{}", path.display()))?;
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
        out["skipped_sections"] = json!(skipped);
        plumb_runtime::outln!("{}", serde_json::to_string_pretty(&out)?);
    } else {
        for s in &sections {
            if s["axis_point"] == json!(true) {
                let c = &s["centre_mm"];
                let (x, y, z) = (c[0].as_f64(), c[1].as_f64(), c[2].as_f64());
                let f = |v: Option<f64>| v.unwrap_or(f64::NAN);
                plumb_runtime::outln!(
                    "axis point {:>6}: ({:.1}, {:.1}, {:.1}) mm",
                    s["section"].as_str().unwrap_or("?"),
                    f(x),
                    f(y),
                    f(z)
                );
                continue;
            }
            plumb_runtime::outln!(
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
        plumb_runtime::outln!(
            "axis ({:.6}, {:.6}, {:.6}): verticality {:.3}°, roll {:.3}°, pitch {:.3}°, inclination {:.3}°, azimuth {:.1}°",
            direction.x, direction.y, direction.z, angles.verticality_deg, angles.roll_deg, angles.pitch_deg, angles.inclination_deg, angles.azimuth_deg
        );
    }
    Ok(ExitCode::SUCCESS)
}
