//! Small PNG line charts (the planner's Figure 10, the report's latency CDFs): axes with round
//! ticks, labelled in an 8×8 bitmap font, so a plot needs no font files or system libraries.

use anyhow::{Context, Result};
use image::{Rgb, RgbImage};
use std::path::Path;

/// One line of a chart.
#[derive(Debug, Clone)]
pub struct Series {
    pub label: String,
    pub points: Vec<(f64, f64)>,
    pub color: [u8; 3],
}

/// A chart: series, axis labels, and optional horizontal reference lines (e.g. a tolerance).
#[derive(Debug, Clone, Default)]
pub struct Chart {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    pub series: Vec<Series>,
    /// `(y, label)`: dashed horizontal lines.
    pub h_lines: Vec<(f64, String)>,
    /// Start the y axis at zero.
    pub y_from_zero: bool,
    /// A logarithmic x axis (decades); points with x ≤ 0 are left out.
    pub x_log: bool,
}

/// Colours that stay apart when printed or seen by the colour-blind (Okabe–Ito).
/// Black is last: `PALETTE[..PALETTE.len() - 1]` cycles through the colours.
pub const PALETTE: [[u8; 3]; 9] = [
    [0, 114, 178],
    [213, 94, 0],
    [0, 158, 115],
    [204, 121, 167],
    [230, 159, 0],
    [86, 180, 233],
    [120, 120, 120],
    [140, 40, 40],
    [0, 0, 0],
];

const W: u32 = 960;
const H: u32 = 600;
const LEFT: i64 = 90;
const RIGHT: i64 = 30;
const TOP: i64 = 50;
const BOTTOM: i64 = 70;
const INK: Rgb<u8> = Rgb([30, 30, 30]);
const GRID: Rgb<u8> = Rgb([225, 225, 225]);

/// Round tick values covering `[lo, hi]` (about `n` of them, steps of 1, 2 or 5 × 10ᵏ).
fn ticks(lo: f64, hi: f64, n: usize) -> Vec<f64> {
    let span = (hi - lo).max(1e-12);
    let raw = span / n.max(1) as f64;
    let mag = 10f64.powf(raw.log10().floor());
    let step = [1.0, 2.0, 5.0, 10.0].iter().map(|m| m * mag).find(|s| *s >= raw).unwrap_or(10.0 * mag);
    let first = (lo / step).ceil() as i64;
    let last = (hi / step).floor() as i64;
    (first..=last).map(|i| i as f64 * step).collect()
}

/// A tick label with as many decimals as the step needs.
fn tick_label(v: f64, step: f64) -> String {
    let decimals = if step >= 1.0 { 0 } else { (-step.log10().floor()) as usize };
    format!("{v:.decimals$}")
}

fn put(img: &mut RgbImage, x: i64, y: i64, c: Rgb<u8>) {
    if x >= 0 && y >= 0 && (x as u32) < img.width() && (y as u32) < img.height() {
        img.put_pixel(x as u32, y as u32, c);
    }
}

/// A line `thick` px wide; `dash` draws every other 6 px.
fn line(img: &mut RgbImage, (x0, y0): (f64, f64), (x1, y1): (f64, f64), c: Rgb<u8>, thick: i64, dash: bool) {
    let n = ((x1 - x0).abs().max((y1 - y0).abs()).ceil() as i64).max(1);
    for i in 0..=n {
        if dash && (i / 6) % 2 == 1 {
            continue;
        }
        let t = i as f64 / n as f64;
        let (x, y) = ((x0 + t * (x1 - x0)).round() as i64, (y0 + t * (y1 - y0)).round() as i64);
        for dx in 0..thick {
            for dy in 0..thick {
                put(img, x + dx - thick / 2, y + dy - thick / 2, c);
            }
        }
    }
}

/// Text at (x, y) (top-left), `scale`× the 8 px font; `vertical` writes bottom-to-top.
fn text(img: &mut RgbImage, s: &str, x: i64, y: i64, scale: i64, c: Rgb<u8>, vertical: bool) {
    for (px, py) in plumb_runtime::glyphs::pixels(s, scale) {
        if vertical {
            put(img, x + py, y - px, c);
        } else {
            put(img, x + px, y + py, c);
        }
    }
}

fn text_width(s: &str, scale: i64) -> i64 {
    plumb_runtime::glyphs::width(s, scale)
}

impl Chart {
    /// Draws the chart into a PNG file.
    pub fn save(&self, path: &Path) -> Result<()> {
        self.render().save(path).with_context(|| format!("writing {}", path.display()))
    }

    pub fn render(&self) -> RgbImage {
        let mut img = RgbImage::from_pixel(W, H, Rgb([255, 255, 255]));
        let fx = |x: f64| {
            if self.x_log {
                if x > 0.0 {
                    x.log10()
                } else {
                    f64::NAN
                }
            } else {
                x
            }
        };
        let series: Vec<Vec<(f64, f64)>> =
            self.series.iter().map(|s| s.points.iter().map(|(x, y)| (fx(*x), *y)).collect()).collect();
        let pts = series.iter().flatten().filter(|(x, y)| x.is_finite() && y.is_finite());
        let (mut x0, mut x1, mut y0, mut y1) = (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY);
        for (x, y) in pts {
            (x0, x1, y0, y1) = (x0.min(*x), x1.max(*x), y0.min(*y), y1.max(*y));
        }
        for (y, _) in &self.h_lines {
            (y0, y1) = (y0.min(*y), y1.max(*y));
        }
        if !x0.is_finite() {
            (x0, x1, y0, y1) = (0.0, 1.0, 0.0, 1.0);
        }
        if self.y_from_zero {
            y0 = y0.min(0.0);
        }
        if x1 - x0 < 1e-12 {
            (x0, x1) = (x0 - 0.5, x1 + 0.5);
        }
        if self.x_log {
            (x0, x1) = (x0.floor(), x1.ceil().max(x0.floor() + 1.0));
        }
        let pad = (y1 - y0).max(1e-12) * 0.06;
        (y0, y1) = (if self.y_from_zero && y0 >= 0.0 { y0 } else { y0 - pad }, y1 + pad);
        let (pw, ph) = ((i64::from(W) - LEFT - RIGHT) as f64, (i64::from(H) - TOP - BOTTOM) as f64);
        let sx = |x: f64| LEFT as f64 + (x - x0) / (x1 - x0) * pw;
        let sy = |y: f64| TOP as f64 + (1.0 - (y - y0) / (y1 - y0)) * ph;
        let xt = if self.x_log { (x0 as i64..=x1 as i64).map(|d| d as f64).collect() } else { ticks(x0, x1, 8) };
        let yt = ticks(y0, y1, 6);
        let step = |t: &[f64]| if t.len() > 1 { t[1] - t[0] } else { 1.0 };
        for x in &xt {
            line(&mut img, (sx(*x), TOP as f64), (sx(*x), TOP as f64 + ph), GRID, 1, false);
            let l = if self.x_log { tick_label(10f64.powf(*x), 10f64.powf(*x)) } else { tick_label(*x, step(&xt)) };
            text(&mut img, &l, sx(*x) as i64 - text_width(&l, 1) / 2, TOP + ph as i64 + 8, 1, INK, false);
        }
        for y in &yt {
            line(&mut img, (LEFT as f64, sy(*y)), (LEFT as f64 + pw, sy(*y)), GRID, 1, false);
            let l = tick_label(*y, step(&yt));
            text(&mut img, &l, LEFT - 8 - text_width(&l, 1), sy(*y) as i64 - 4, 1, INK, false);
        }
        // The frame.
        let (l, r, t, b) = (LEFT as f64, LEFT as f64 + pw, TOP as f64, TOP as f64 + ph);
        for (p, q) in [((l, t), (r, t)), ((r, t), (r, b)), ((r, b), (l, b)), ((l, b), (l, t))] {
            line(&mut img, p, q, INK, 1, false);
        }
        for (y, label) in &self.h_lines {
            let c = Rgb([200, 30, 30]);
            line(&mut img, (l, sy(*y)), (r, sy(*y)), c, 1, true);
            text(&mut img, label, r as i64 - text_width(label, 1) - 4, sy(*y) as i64 - 12, 1, c, false);
        }
        for (s, points) in self.series.iter().zip(&series) {
            let c = Rgb(s.color);
            let ok: Vec<(f64, f64)> =
                points.iter().filter(|(x, y)| x.is_finite() && y.is_finite()).map(|(x, y)| (sx(*x), sy(*y))).collect();
            for w in ok.windows(2) {
                line(&mut img, w[0], w[1], c, 2, false);
            }
            if ok.len() == 1 {
                line(&mut img, ok[0], ok[0], c, 5, false);
            }
        }
        // Legend, top left inside the frame.
        for (i, s) in self.series.iter().enumerate() {
            let y = TOP + 10 + i as i64 * 14;
            line(&mut img, (l + 10.0, y as f64 + 4.0), (l + 30.0, y as f64 + 4.0), Rgb(s.color), 3, false);
            text(&mut img, &s.label, LEFT + 36, y, 1, INK, false);
        }
        let scale = if text_width(&self.title, 2) < i64::from(W) - 20 { 2 } else { 1 };
        text(&mut img, &self.title, (i64::from(W) - text_width(&self.title, scale)) / 2, 18, scale, INK, false);
        text(
            &mut img,
            &self.x_label,
            LEFT + (pw as i64 - text_width(&self.x_label, 1)) / 2,
            i64::from(H) - 28,
            1,
            INK,
            false,
        );
        text(&mut img, &self.y_label, 16, TOP + (ph as i64 + text_width(&self.y_label, 1)) / 2, 1, INK, true);
        img
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ticks_are_round_and_cover_the_range() {
        assert_eq!(ticks(60.0, 120.0, 8), vec![60.0, 70.0, 80.0, 90.0, 100.0, 110.0, 120.0]);
        let t = ticks(0.49, 0.58, 6);
        assert!(t.first().unwrap() >= &0.49 && t.last().unwrap() <= &0.58 && t.len() >= 4, "{t:?}");
        assert_eq!(tick_label(0.52, 0.02), "0.52");
    }

    #[test]
    fn a_chart_draws_its_series() {
        let chart = Chart {
            series: vec![Series { label: "a".into(), points: vec![(0.0, 0.0), (1.0, 1.0)], color: PALETTE[0] }],
            ..Chart::default()
        };
        let img = chart.render();
        let blue = img.pixels().filter(|p| p.0 == PALETTE[0]).count();
        assert!(blue > 500, "{blue} pixels of the series");
    }
}
