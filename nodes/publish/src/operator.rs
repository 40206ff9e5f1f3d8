//! The operator's view in Rerun (the blueprint's first tab): the state at a glance, a lamp in
//! the tolerance band's colour with the inclination in large type; the readout beside it; and
//! the bullseye, the pile top's offset from vertical as a point with its trail inside the
//! tolerance circles, the global +X (north) or the bow marked.

use plumb_runtime::config::Tolerance;
use plumb_runtime::viz::{rerun, Viz};
use plumb_shm_types::{measurement_flags, measurement_status, tolerance_band, PileMeasurement};
use std::collections::VecDeque;

/// Points of the bullseye's trail.
const TRAIL: usize = 150;
/// The lamp's size, px; redrawn at most every `LAMP_EVERY_NS`, or at once when its words change.
const LAMP_W: usize = 560;
const LAMP_H: usize = 200;
const LAMP_EVERY_NS: i64 = 500_000_000;

/// The band's colour: green within, amber near, red outside, grey with no measurement.
pub fn band_colour(band: u32) -> [u8; 3] {
    match band {
        tolerance_band::WITHIN => [30, 150, 60],
        tolerance_band::NEAR => [225, 150, 0],
        tolerance_band::OUTSIDE => [200, 30, 30],
        _ => [90, 90, 90],
    }
}

/// What the operator's panels last showed.
#[derive(Debug, Default)]
pub struct Operator {
    trail: VecDeque<[f32; 2]>,
    lamp_words: String,
    lamp_t_ns: i64,
    reference: Option<bool>,
    drawn_static: bool,
}

/// The bullseye's coordinates of a lean, in millidegrees: north (+X of the global frame, or
/// the bow) up, +Y to the right, so that the point sits where the top leans to.
fn bullseye_point(inclination_deg: f64, azimuth_deg: f64) -> [f32; 2] {
    let (s, c) = azimuth_deg.to_radians().sin_cos();
    [(1000.0 * inclination_deg * s) as f32, (-1000.0 * inclination_deg * c) as f32]
}

fn circle(radius: f32) -> Vec<[f32; 2]> {
    (0..=96)
        .map(|i| {
            let a = i as f32 / 96.0 * std::f32::consts::TAU;
            [radius * a.cos(), radius * a.sin()]
        })
        .collect()
}

/// The lamp: `lines` of text, centred, each as large as fits, white on the band's colour.
fn lamp(lines: &[&str], colour: [u8; 3]) -> Vec<u8> {
    let mut rgb: Vec<u8> = std::iter::repeat_n(colour, LAMP_W * LAMP_H).flatten().collect();
    let row_h = (LAMP_H / lines.len().max(1)) as i64;
    for (i, text) in lines.iter().enumerate() {
        let chars = text.chars().count().max(1) as i64;
        let scale = ((LAMP_W as i64 - 24) / (8 * chars)).min((row_h - 12) / 8).max(1);
        let x0 = (LAMP_W as i64 - plumb_runtime::glyphs::width(text, scale)) / 2;
        let y0 = i as i64 * row_h + (row_h - 8 * scale) / 2;
        for (x, y) in plumb_runtime::glyphs::pixels(text, scale) {
            let (x, y) = (x0 + x, y0 + y);
            if (0..LAMP_W as i64).contains(&x) && (0..LAMP_H as i64).contains(&y) {
                let at = 3 * (y as usize * LAMP_W + x as usize);
                rgb[at..at + 3].copy_from_slice(&[255, 255, 255]);
            }
        }
    }
    rgb
}

impl Operator {
    /// Logs one measurement's part of the operator's view.
    pub fn log(&mut self, viz: &Viz, m: &PileMeasurement, status: String) {
        if !viz.enabled() {
            return;
        }
        let tol = viz.tolerance;
        let ok = m.status == measurement_status::OK;
        let alarm = m.flags & measurement_flags::ALARM != 0;
        let hull = m.flags & measurement_flags::NO_HEADING != 0;
        if ok {
            self.trail.push_back(bullseye_point(m.inclination_deg, m.azimuth_deg));
            if self.trail.len() > TRAIL {
                self.trail.pop_front();
            }
        }
        let first = !self.drawn_static;
        self.drawn_static = true;
        let reference = (ok && self.reference != Some(hull)).then(|| {
            self.reference = Some(hull);
            hull
        });

        let band = tolerance_band::name(m.tolerance).map(str::to_uppercase);
        let words = match (&band, alarm) {
            (Some(b), true) => format!("{b} - ALARM"),
            (Some(b), false) => b.clone(),
            (None, true) => "NO MEASUREMENT - ALARM".into(),
            (None, false) => "NO MEASUREMENT".into(),
        };
        let figure = if ok { format!("{:.3}°", m.inclination_deg) } else { status.clone() };
        let lamp_due = words != self.lamp_words || m.t_ns - self.lamp_t_ns >= LAMP_EVERY_NS || first;
        // What the lamp says and its colour; it is drawn on the logging thread, not here.
        let lamp_text = lamp_due.then(|| {
            self.lamp_words = words.clone();
            self.lamp_t_ns = m.t_ns;
            // With no measurement, a raised alarm keeps the lamp red.
            let colour = if ok || !alarm { band_colour(m.tolerance) } else { band_colour(tolerance_band::OUTSIDE) };
            (words, figure, colour)
        });
        let readout = readout(m, &status, &tol, hull, alarm);
        let trail: Vec<[f32; 2]> = self.trail.iter().copied().collect();
        let colour = band_colour(m.tolerance);
        viz.log_at(m.seq, m.t_ns, move |rec| {
            if first {
                log_rings(rec, &tol)?;
            }
            if let Some(hull) = reference {
                let (north, east) = if hull { ("bow", "starboard +Y") } else { ("N  +X", "+Y") };
                let r = 1000.0 * tol.inclination_deg as f32;
                rec.log_static(
                    "operator/bullseye/marks",
                    &rerun::Points2D::new([[0.0, -1.9 * r], [1.9 * r, 0.0]])
                        .with_labels([north, east])
                        .with_radii([rerun::Radius::new_ui_points(3.0)])
                        .with_colors([[200, 200, 200]]),
                )?;
            }
            if let Some((words, figure, colour)) = lamp_text {
                let rgb = lamp(&[&words, &figure], colour);
                rec.log(
                    "operator/lamp",
                    &rerun::Image::from_color_model_and_bytes(
                        rgb,
                        [LAMP_W as u32, LAMP_H as u32],
                        rerun::ColorModel::RGB,
                        rerun::ChannelDatatype::U8,
                    ),
                )?;
            }
            rec.log("operator/readout", &rerun::TextDocument::from_markdown(readout))?;
            if let Some(last) = trail.last().filter(|_| ok) {
                rec.log(
                    "operator/bullseye/trail",
                    &rerun::LineStrips2D::new([trail.clone()]).with_colors([[140, 140, 140]]),
                )?;
                rec.log(
                    "operator/bullseye/pile_top",
                    &rerun::Points2D::new([*last])
                        .with_radii([rerun::Radius::new_ui_points(9.0)])
                        .with_colors([colour]),
                )?;
            }
            Ok(())
        });
    }
}

/// The tolerance circles and the cross, once (static).
fn log_rings(rec: &rerun::RecordingStream, tol: &Tolerance) -> Result<(), rerun::RecordingStreamError> {
    let (near, out) = (1000.0 * tol.near_deg as f32, 1000.0 * tol.inclination_deg as f32);
    rec.log_static(
        "operator/bullseye/tolerance",
        &rerun::LineStrips2D::new([circle(out)])
            .with_colors([band_colour(tolerance_band::OUTSIDE)])
            .with_radii([rerun::Radius::new_ui_points(2.0)]),
    )?;
    rec.log_static(
        "operator/bullseye/near",
        &rerun::LineStrips2D::new([circle(near)]).with_colors([band_colour(tolerance_band::NEAR)]),
    )?;
    // The circles' values on their rims, apart (a strip's label would sit at its centre).
    rec.log_static(
        "operator/bullseye/values",
        &rerun::Points2D::new([[out * 0.707, out * 0.707], [-near * 0.707, near * 0.707]])
            .with_labels([format!("{}°", tol.inclination_deg), format!("{}°", tol.near_deg)])
            .with_colors([band_colour(tolerance_band::OUTSIDE), band_colour(tolerance_band::NEAR)])
            .with_radii([rerun::Radius::new_ui_points(2.0)]),
    )?;
    let r = 2.0 * out;
    rec.log_static(
        "operator/bullseye/cross",
        &rerun::LineStrips2D::new([vec![[-r, 0.0], [r, 0.0]], vec![[0.0, -r], [0.0, r]], circle(r)])
            .with_colors([[110, 110, 110]]),
    )
}

/// The readout beside the lamp, as Markdown.
fn readout(m: &PileMeasurement, status: &str, tol: &Tolerance, hull: bool, alarm: bool) -> String {
    let alarm_line = if alarm {
        format!("**ALARM raised**: the last measured inclination is outside {}°", tol.inclination_deg)
    } else {
        format!("alarm: not raised (tolerance {}°, near {}°)", tol.inclination_deg, tol.near_deg)
    };
    if m.status != measurement_status::OK {
        return format!("# No measurement\n\n## {status}\n\n{alarm_line}\n\nseq {}", m.seq);
    }
    let towards = if hull { "relative to the bow (no heading)" } else { "from north (+X)" };
    format!(
        "# Inclination {:.3}°\n\n## Verticality {:.3}°\n\n## Leaning towards {:.1}° ± {:.1}° {towards}\n\n\
         roll {:.3}°  ·  pitch {:.3}°  ·  σ {:.4}°\n\n{alarm_line}\n\nseq {}",
        m.inclination_deg,
        m.verticality_deg,
        m.azimuth_deg,
        m.azimuth_sigma_deg,
        m.roll_deg,
        m.pitch_deg,
        m.sigma_deg,
        m.seq
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_point_sits_where_the_top_leans() {
        let [x, y] = bullseye_point(0.2, 0.0);
        assert!(x.abs() < 1e-3 && (y + 200.0).abs() < 1e-3, "north is up");
        let [x, y] = bullseye_point(0.1, 90.0);
        assert!((x - 100.0).abs() < 1e-3 && y.abs() < 1e-3, "+Y to the right");
    }

    #[test]
    fn the_lamp_is_the_band_colour_with_white_text() {
        let rgb = lamp(&["WITHIN", "0.123°"], band_colour(tolerance_band::WITHIN));
        assert_eq!(rgb.len(), LAMP_W * LAMP_H * 3);
        assert_eq!(&rgb[..3], &band_colour(tolerance_band::WITHIN));
        let white = rgb.chunks(3).filter(|p| p == &[255, 255, 255]).count();
        assert!(white > 1000, "{white} text pixels");
    }
}
