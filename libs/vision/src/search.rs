//! The full search, on start-up and when the pile is lost: the pile's two silhouette edges among
//! the near-vertical lines of the image (or of the operator's region), found by a vote over
//! sampled rows.
//!
//! The pile's silhouette edges run the whole visible height; occluders, waves, glints and the
//! platform give steps too, but short or scattered ones. Each sampled row contributes its
//! strongest local steps (colour differences in colour frames), every one votes for the
//! near-vertical lines through it, and the best-supported lines are the candidates. Two edges
//! belong to one pile when they are seen together over the same rows: a pair is scored by the
//! rows where both have a step (a far tower beside the pile, or a sleeve over its top, shares
//! only a few rows with the pile's other edge). Of two coaxial pairs stacked one above the other
//! (a hammer's sleeve on the pile), the lower and narrower one is the pile.

use crate::image::ImageView;

/// A line `u = u_mid + k·(v − v_mid)` in distorted pixels.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RoughLine {
    pub u_mid: f64,
    pub k: f64,
    pub v_mid: f64,
    pub votes: u32,
}

impl RoughLine {
    pub fn u_at(&self, v: f64) -> f64 {
        self.u_mid + self.k * (v - self.v_mid)
    }
}

/// A region of the image, in pixels: columns `u0..u1`, rows `v0..v1`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Roi {
    pub u0: usize,
    pub v0: usize,
    pub u1: usize,
    pub v1: usize,
}

impl Roi {
    pub fn full(img: &ImageView) -> Self {
        Self { u0: 0, v0: 0, u1: img.width(), v1: img.height() }
    }

    /// The region clamped to the image; `None` when empty.
    pub fn clamp(self, img: &ImageView) -> Option<Self> {
        let r = Self { u0: self.u0, v0: self.v0, u1: self.u1.min(img.width()), v1: self.v1.min(img.height()) };
        (r.u1 > r.u0 + 16 && r.v1 > r.v0 + 16).then_some(r)
    }
}

/// How the full search looks.
#[derive(Debug, Clone, Copy)]
pub struct SearchParams {
    /// Rows sampled for the vote: every `row_step`-th.
    pub row_step: usize,
    /// Steps kept per sampled row.
    pub per_row: usize,
    /// Smallest two-pixel grey-level difference that is a step.
    pub min_step: i16,
    /// Steepest edge slope considered, |du/dv|.
    pub max_slope: f64,
    /// Narrowest pile, px.
    pub min_width_px: f64,
}

impl Default for SearchParams {
    fn default() -> Self {
        // 0.3: a limb of a pile off the centre of a wide lens pitched down leans by its
        // distance from the centre over the vertical's vanishing point's (900 px of 2600 at
        // f 1500 px and 30° down: 0.35), and a heeled vessel rolls the camera on top of it.
        Self { row_step: 16, per_row: 8, min_step: 8, max_slope: 0.3, min_width_px: 24.0 }
    }
}

/// How much a line looks like a silhouette edge rather than a thin object (a wire, a mast, a
/// far tower), alone or beside the pile: over the rows that support it, the colour difference
/// across it at 4, 8, 16 and 32 px to each side, its smallest over its largest (the upper
/// quartile over up to 24 rows, because a lit limb's shading can cross the background's level
/// over part of its height, as a floor below a wall; 1 with too few rows to tell). A wire shows a step only within its own width
/// (and, beside the pile, again once the far side reaches the pile); a silhouette edge has the
/// pile on one side and the background on the other at every scale.
fn silhouette_score(img: &ImageView, line: &RoughLine, rows: &[f64], min_step: f32) -> f32 {
    const REACH: i64 = 34;
    let nc = img.channels();
    let n = (2 * REACH + 1) as usize;
    let mut ratios = Vec::new();
    let mut seg = Vec::new();
    let step = (rows.len() / 24).max(1);
    for &v in rows.iter().step_by(step) {
        let u = line.u_at(v).round() as i64;
        let (lo, hi) = (u - REACH, u + REACH);
        if lo < 0 || hi >= img.width() as i64 {
            continue;
        }
        let vi = v as usize;
        img.mean_rows(vi, vi, lo as usize, n, &mut seg);
        // Mean colour of 5 px centred at offset d from the line.
        let at =
            |d: i64, c: usize| -> f32 { (0..5).map(|k| seg[c * n + (REACH + d - 2 + k) as usize]).sum::<f32>() / 5.0 };
        let dist = |d: i64| -> f32 { (0..nc).map(|c| (at(d, c) - at(-d, c)).powi(2)).sum::<f32>().sqrt() };
        let steps = [4, 8, 16, 32].map(dist);
        let (least, most) = steps.iter().fold((f32::MAX, 0.0f32), |(a, b), s| (a.min(*s), b.max(*s)));
        if most >= min_step {
            ratios.push(least / most);
        }
    }
    if ratios.len() < 4 {
        return 1.0;
    }
    let upper = ratios.len() * 3 / 4;
    ratios.select_nth_unstable_by(upper, f32::total_cmp);
    ratios[upper]
}

/// The least silhouette score of an edge (see [`silhouette_score`]).
const MIN_SILHOUETTE: f32 = 0.3;

/// A pair of candidate lines: the rows where both are supported and where they sit.
#[derive(Debug, Clone, Copy)]
struct PairCandidate {
    left: RoughLine,
    right: RoughLine,
    /// Sampled rows where both lines have a step.
    both: u32,
    /// Mean sampled-row index of those rows (larger is lower in the image).
    mean_row: f64,
    width: f64,
    /// `both`, discounted for edges that look less like a silhouette (the lesser score of the
    /// two): of a limb and a wire just outside it, the limb wins.
    score: f32,
}

/// The left and right silhouette edges of the pile, roughly, or `None` when no two
/// well-supported near-vertical lines are seen together over enough rows.
pub fn find_pile(img: &ImageView, roi: Roi, p: &SearchParams) -> Option<(RoughLine, RoughLine)> {
    let v_mid = (roi.v0 + roi.v1) as f64 / 2.0;
    let bin_px = 3.0;
    // Slopes a bin apart at the region's top and bottom rows, so a line's votes fall in one bin.
    let slopes: Vec<f64> = {
        let half_height = ((roi.v1 - roi.v0) as f64 / 2.0).max(1.0);
        let n = ((2.0 * p.max_slope * half_height / bin_px).ceil() as usize).max(2) + 1;
        (0..n).map(|i| -p.max_slope + 2.0 * p.max_slope * i as f64 / (n - 1) as f64).collect()
    };
    let half_span = p.max_slope * (roi.v1 - roi.v0) as f64 / 2.0;
    let u_lo = roi.u0 as f64 - half_span;
    let bins = (((roi.u1 - roi.u0) as f64 + 2.0 * half_span) / bin_px).ceil() as usize + 1;
    let mut acc = vec![0u32; slopes.len() * bins];
    let (width, nc) = (roi.u1 - roi.u0, img.channels());
    let mut seg: Vec<f32> = Vec::new();
    let mut diff: Vec<f32> = vec![0.0; width];
    // Per sampled row: its row and its steps' columns (kept to score pairs afterwards).
    let mut row_peaks: Vec<(f64, Vec<usize>)> = Vec::new();
    let mut peaks: Vec<(f32, usize)> = Vec::with_capacity(64);
    for v in (roi.v0..roi.v1).step_by(p.row_step.max(1)) {
        // Three rows averaged (noise ÷ √3), and the colour difference over four pixels, the sum
        // over channels of |x(i+2) − x(i−2)|: a defocused or noisy edge still stands out.
        img.mean_rows(v.saturating_sub(1), (v + 1).min(img.height() - 1), roi.u0, width, &mut seg);
        diff.iter_mut().for_each(|d| *d = 0.0);
        for ch in 0..nc {
            let row = &seg[ch * width..(ch + 1) * width];
            for i in 2..width.saturating_sub(2) {
                diff[i] += (row[i + 2] - row[i - 2]).abs();
            }
        }
        peaks.clear();
        // Local maxima of the difference.
        let min_step = f32::from(p.min_step);
        for i in 3..width.saturating_sub(3) {
            let (prev, cur, next) = (diff[i - 1], diff[i], diff[i + 1]);
            if cur >= min_step && cur >= prev && cur > next {
                peaks.push((cur, i + roi.u0));
            }
        }
        peaks.sort_unstable_by(|a, b| b.0.total_cmp(&a.0));
        peaks.truncate(p.per_row);
        let dv = v as f64 - v_mid;
        for &(_, u) in &peaks {
            for (si, k) in slopes.iter().enumerate() {
                let x = (u as f64 + 0.5 - k * dv - u_lo) / bin_px;
                if x >= 0.0 && (x as usize) < bins {
                    acc[si * bins + x as usize] += 1;
                }
            }
        }
        row_peaks.push((v as f64, peaks.iter().map(|p| p.1).collect()));
    }
    let rows_used = row_peaks.len() as u32;
    if rows_used < 4 {
        return None;
    }
    // The best lines, one at a time, each taking its steps' votes away from every other line
    // (so the same edge is not found again at a neighbouring slope or bin, while another line
    // a few pixels away, a wire beside a limb, keeps its own steps).
    let mut lines: Vec<RoughLine> = Vec::new();
    let mut used: Vec<Vec<bool>> = row_peaks.iter().map(|(_, us)| vec![false; us.len()]).collect();
    for _ in 0..16 {
        let mut best = (0u32, 0usize, 0usize);
        for si in 0..slopes.len() {
            for b in 0..bins {
                let votes = acc[si * bins + b];
                if votes > best.0 {
                    best = (votes, si, b);
                }
            }
        }
        let (votes, si, b) = best;
        // A pile edge is seen in a good share of the sampled rows.
        if votes < (rows_used / 8).max(3) {
            break;
        }
        let line = RoughLine { u_mid: u_lo + (b as f64 + 0.5) * bin_px, k: slopes[si], v_mid, votes };
        for ((v, us), taken) in row_peaks.iter().zip(used.iter_mut()) {
            for (&u, t) in us.iter().zip(taken.iter_mut()) {
                if *t || (u as f64 + 0.5 - line.u_at(*v)).abs() > 1.5 * bin_px {
                    continue;
                }
                *t = true;
                let dv = v - v_mid;
                for (sj, k) in slopes.iter().enumerate() {
                    let x = (u as f64 + 0.5 - k * dv - u_lo) / bin_px;
                    if x >= 0.0 && (x as usize) < bins {
                        let cell = &mut acc[sj * bins + x as usize];
                        *cell = cell.saturating_sub(1);
                    }
                }
            }
        }
        acc[si * bins + b] = 0;
        lines.push(line);
    }
    // Which sampled rows support each line: a step within 1.5 bins of it.
    let support: Vec<Vec<bool>> = lines
        .iter()
        .map(|l| {
            row_peaks
                .iter()
                .map(|(v, us)| us.iter().any(|&u| (u as f64 + 0.5 - l.u_at(*v)).abs() <= 1.5 * bin_px))
                .collect()
        })
        .collect();
    // A wire, a mast or a far tower is a thin line: a step near it but the same background on
    // both sides further out. A silhouette edge is a step at every scale up to the pile's width.
    let silhouette: Vec<f32> = lines
        .iter()
        .zip(&support)
        .map(|(l, sup)| {
            let rows: Vec<f64> = row_peaks.iter().zip(sup).filter(|(_, s)| **s).map(|(r, _)| r.0).collect();
            silhouette_score(img, l, &rows, f32::from(p.min_step))
        })
        .collect();
    let mut pairs: Vec<PairCandidate> = Vec::new();
    for (i, a) in lines.iter().enumerate() {
        if silhouette[i] < MIN_SILHOUETTE {
            continue;
        }
        for (j, b) in lines.iter().enumerate().skip(i + 1) {
            if silhouette[j] < MIN_SILHOUETTE {
                continue;
            }
            let (l, r) = if a.u_mid < b.u_mid { (a, b) } else { (b, a) };
            let width = r.u_mid - l.u_mid;
            // A pile's limbs converge on its axis's vanishing point, which lies outside the
            // view: a close pile seen from high up (a wide silhouette) converges fast, a far one
            // barely. Lines that would meet within the region's height of its middle are not
            // one pile's limbs.
            let max_dk = (width / (roi.v1 - roi.v0) as f64).max(0.1);
            if width < p.min_width_px.max(4.0 * bin_px) || (l.k - r.k).abs() > max_dk {
                continue;
            }
            let rows: Vec<usize> = (0..row_peaks.len()).filter(|&k| support[i][k] && support[j][k]).collect();
            if rows.is_empty() {
                continue;
            }
            let mean_row = rows.iter().sum::<usize>() as f64 / rows.len() as f64;
            let both = rows.len() as u32;
            let score = both as f32 * (0.5 + 0.5 * silhouette[i].min(silhouette[j]).min(1.0));
            pairs.push(PairCandidate { left: *l, right: *r, both, mean_row, width, score });
        }
    }
    let best = pairs.iter().max_by(|a, b| a.score.total_cmp(&b.score))?;
    if best.both < (rows_used / 10).max(3) {
        return None;
    }
    // A narrower pair below on the same axis (the pile under a sleeve or a ring) is the pile,
    // when it is seen over a fair share of the rows.
    let centre = |c: &PairCandidate| 0.5 * (c.left.u_mid + c.right.u_mid);
    let stacked = pairs
        .iter()
        .filter(|c| {
            c.width < best.width * 0.97
                && c.mean_row > best.mean_row + 0.15 * rows_used as f64
                && (centre(c) - centre(best)).abs() < 0.2 * best.width
                && c.both * 10 >= best.both * 3
        })
        .max_by(|a, b| a.score.total_cmp(&b.score));
    let chosen = stacked.unwrap_or(best);
    Some((chosen.left, chosen.right))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The pile that a full search finds in a `w`×`h` grey frame of level `background`, each
    /// row `v` drawn by `draw(v, row)`.
    fn pile_in(w: usize, h: usize, background: u8, draw: impl Fn(usize, &mut [u8])) -> (RoughLine, RoughLine) {
        let mut img = vec![background; w * h];
        for (v, row) in img.chunks_exact_mut(w).enumerate() {
            draw(v, row);
        }
        let view = ImageView::gray(&img, w, h, w).unwrap();
        find_pile(&view, Roi::full(&view), &SearchParams::default()).unwrap()
    }

    /// Both limbs within 3 px of `(left, right)` at row `v`.
    fn assert_limbs((l, r): &(RoughLine, RoughLine), v: f64, (left, right): (f64, f64)) {
        assert!((l.u_at(v) - left).abs() < 3.0 && (r.u_at(v) - right).abs() < 3.0, "{l:?} {r:?}");
    }

    #[test]
    fn wires_are_not_pile_edges() {
        let pile = pile_in(500, 800, 200, |v, row| {
            row[150..350].fill(120); // the pile, over 3/4 of the height
            if v < 200 {
                row[150..350].fill(200);
            }
            row[60..66].fill(30); // two dark wires the whole height, wider apart than the pile
            row[420..424].fill(40);
        });
        assert_limbs(&pile, 600.0, (150.0, 350.0));
    }

    #[test]
    fn a_bright_wire_just_outside_a_limb_is_not_the_limb() {
        let pile = pile_in(500, 800, 30, |_, row| {
            row[150..350].fill(190); // a floodlit pile on a dark night
            row[137..139].fill(150); // a lit wire 12 px left of its left limb, the whole height
        });
        assert_limbs(&pile, 400.0, (150.0, 350.0));
    }

    #[test]
    fn a_shaded_limb_that_crosses_the_floors_level_is_still_a_silhouette() {
        // A lab: a dark wall over the top third, a bright floor below; the lit tube's shading
        // falls from 175 at its middle to 105 at its limbs, through the floor's level.
        let pile = pile_in(600, 900, 0, |v, row| {
            row.fill(if v < 300 { 78 } else { 145 });
            for (u, px) in row.iter_mut().enumerate().take(425).skip(175) {
                let x = (u as f64 + 0.5 - 300.0) / 125.0;
                *px = (105.0 + 70.0 * (1.0 - x * x).max(0.0).sqrt()) as u8;
            }
        });
        assert_limbs(&pile, 600.0, (175.0, 425.0));
    }

    #[test]
    fn the_pile_under_a_wider_sleeve_is_the_pile() {
        let pile = pile_in(400, 800, 60, |v, row| {
            if v < 500 {
                row[100..300].fill(200); // the sleeve, over the top, taller than the pile's part
            } else {
                row[140..260].fill(170); // the pile below it
            }
        });
        assert_limbs(&pile, 600.0, (140.0, 260.0));
    }

    #[test]
    fn a_close_pile_seen_from_high_up_converges_and_is_still_a_pile() {
        // The limbs of a pile half the frame wide, seen from above, meet far below the frame:
        // slopes +0.09 and −0.09 (the seventh held-out set's p5).
        let pile = pile_in(1000, 800, 45, |v, row| {
            let (l, r) = (250 + v * 9 / 100, 750 - v * 9 / 100);
            row[l..r].fill(120);
        });
        assert_limbs(&pile, 400.0, (286.0, 714.0));
    }

    #[test]
    fn a_pile_leaning_steeply_in_the_image_is_found() {
        // Off the centre of a wide lens looking down: both limbs lean by 0.25 (14° in the image).
        let pile = pile_in(900, 800, 60, |v, row| {
            let l = 200 + v / 4;
            row[l..l + 300].fill(170);
        });
        assert_limbs(&pile, 400.0, (300.0, 600.0));
    }

    #[test]
    fn finds_two_long_edges_among_short_ones() {
        let pile = pile_in(400, 800, 100, |v, row| {
            let (l, r) = (120 + v / 40, 260 + v / 40);
            row[l..r].fill(180);
            // A short bright bar elsewhere (an occluder's edge).
            if (300..360).contains(&v) {
                row[40..60].fill(30);
            }
        });
        assert_limbs(&pile, 400.0, (130.0, 270.0));
        assert!((pile.0.k - 0.025).abs() < 0.011);
    }
}
