//! `plumb plan`: where the cameras go (paper §3.5, Eq. 16–19): for a distance S from the
//! cameras' baseline to the pile and a range of optical-axis angles θ, the camera spacing L, the
//! camera–pile distance D and the verticality error ω expected from the error ω0 at 90°.

use crate::plot::{Chart, Series, PALETTE};
use anyhow::{bail, Result};
use plumb_model::error_model::{camera_distance, camera_spacing, error_at_axis_angle};
use serde_json::json;
use std::process::ExitCode;

#[derive(Debug, clap::Args)]
pub struct PlanArgs {
    /// Distance S from the cameras' baseline to the pile, metres.
    #[arg(long, default_value_t = 30.0)]
    distance_m: f64,
    /// Smallest optical-axis angle θ between the cameras, degrees.
    #[arg(long, default_value_t = 60.0)]
    angle_min_deg: f64,
    /// Largest optical-axis angle, degrees.
    #[arg(long, default_value_t = 120.0)]
    angle_max_deg: f64,
    #[arg(long, default_value_t = 5.0)]
    step_deg: f64,
    /// The verticality error at θ = 90° (the extraction's error), degrees.
    #[arg(long, default_value_t = 0.5)]
    omega0_deg: f64,
    /// The largest verticality error the installation allows, degrees: angles that keep below it
    /// are marked.
    #[arg(long)]
    target_deg: Option<f64>,
    /// Write the error against the optical-axis angle as a PNG (paper Figure 10).
    #[arg(long)]
    plot: Option<std::path::PathBuf>,
    #[arg(long)]
    json: bool,
}

pub fn run(a: PlanArgs) -> Result<ExitCode> {
    let ok = |v: f64| v.is_finite() && v > 0.0;
    if !(ok(a.distance_m) && ok(a.step_deg) && ok(a.omega0_deg) && a.omega0_deg < 45.0) {
        bail!("--distance-m, --step-deg and --omega0-deg must be positive (ω0 < 45°)");
    }
    if !(a.angle_min_deg > 0.0 && a.angle_max_deg < 180.0 && a.angle_min_deg <= a.angle_max_deg) {
        bail!("angles must satisfy 0 < --angle-min-deg ≤ --angle-max-deg < 180");
    }
    let mut rows = Vec::new();
    let mut theta = a.angle_min_deg;
    while theta <= a.angle_max_deg + 1e-9 {
        let t = theta.to_radians();
        let l = camera_spacing(a.distance_m, t);
        let d = camera_distance(a.distance_m, l);
        let w = error_at_axis_angle(a.omega0_deg.to_radians(), t).to_degrees();
        rows.push((theta, l, d, w));
        theta += a.step_deg;
    }
    if let Some(path) = &a.plot {
        let mut chart = Chart {
            title: format!("Verticality error vs optical-axis angle (S = {} m, ω0 = {}°)", a.distance_m, a.omega0_deg),
            x_label: "optical-axis angle θ (°)".into(),
            y_label: "expected verticality error ω (°)".into(),
            series: vec![Series {
                label: "ω(θ) = ω0 / sin θ".into(),
                points: dense_curve(&a).collect(),
                color: PALETTE[0],
            }],
            ..Chart::default()
        };
        if let Some(g) = a.target_deg {
            chart.h_lines.push((g, format!("target {g}°")));
        }
        chart.save(path)?;
        if !a.json {
            plumb_runtime::outln!("plot: {}", path.display());
        }
    }
    if a.json {
        let out: Vec<_> = rows
            .iter()
            .map(|(t, l, d, w)| json!({ "axis_angle_deg": t, "spacing_m": l, "distance_m": d, "verticality_error_deg": w, "within_target": a.target_deg.map(|g| *w <= g) }))
            .collect();
        plumb_runtime::outln!("{}", serde_json::to_string_pretty(&out)?);
        return Ok(ExitCode::SUCCESS);
    }
    plumb_runtime::outln!("S = {} m from the baseline to the pile, ω0 = {}° at 90°", a.distance_m, a.omega0_deg);
    if let Some(g) = a.target_deg {
        let within: Vec<&(f64, f64, f64, f64)> = rows.iter().filter(|r| r.3 <= g).collect();
        let span = |f: fn(&(f64, f64, f64, f64)) -> f64| {
            within.iter().map(|r| f(r)).fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| (lo.min(v), hi.max(v)))
        };
        if within.is_empty() {
            plumb_runtime::outln!("no angle in the range keeps ω ≤ {g}°: the extraction error ω0 must come down");
        } else {
            let ((t0, t1), (l0, l1), (d0, d1)) = (span(|r| r.0), span(|r| r.1), span(|r| r.2));
            plumb_runtime::outln!(
                "θ from {t0:.1}° to {t1:.1}° keeps ω ≤ {g}°: cameras {l0:.2}–{l1:.2} m apart, {d0:.2}–{d1:.2} m from the pile"
            );
        }
    }
    plumb_runtime::outln!("{:>10} {:>12} {:>12} {:>12}", "θ (°)", "L (m)", "D (m)", "ω (°)");
    for (t, l, d, w) in &rows {
        let mark = match a.target_deg {
            Some(g) if *w <= g => "  ok",
            Some(_) => "  over target",
            None => "",
        };
        plumb_runtime::outln!("{t:>10.1} {l:>12.2} {d:>12.2} {w:>12.4}{mark}");
    }
    Ok(ExitCode::SUCCESS)
}

/// ω(θ) over the range every half degree, for the plot.
fn dense_curve(a: &PlanArgs) -> impl Iterator<Item = (f64, f64)> + '_ {
    let n = ((a.angle_max_deg - a.angle_min_deg) / 0.5).ceil().max(1.0) as usize;
    (0..=n).map(move |i| {
        let theta = a.angle_min_deg + (a.angle_max_deg - a.angle_min_deg) * i as f64 / n as f64;
        (theta, error_at_axis_angle(a.omega0_deg.to_radians(), theta.to_radians()).to_degrees())
    })
}
