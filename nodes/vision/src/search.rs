//! The full search, on start-up and when the pile is lost: the two longest near-vertical edges
//! of the image (or of the operator's region), found by a vote over sampled rows.
//!
//! The pile's silhouette edges run the whole visible height; occluders, waves, glints and the
//! platform give steps too, but short or scattered ones. Each sampled row contributes its
//! strongest local steps, every one votes for the near-vertical lines through it, and the two
//! best-supported lines far enough apart are the pile.

use crate::edges::GrayView;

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
    pub fn full(img: &GrayView) -> Self {
        Self { u0: 0, v0: 0, u1: img.width(), v1: img.height() }
    }

    /// The region clamped to the image; `None` when empty.
    pub fn clamp(self, img: &GrayView) -> Option<Self> {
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
        Self { row_step: 16, per_row: 8, min_step: 8, max_slope: 0.2, min_width_px: 24.0 }
    }
}

/// The left and right silhouette edges of the pile, roughly, or `None` when fewer than two
/// well-supported near-vertical lines exist.
pub fn find_pile(img: &GrayView, roi: Roi, p: &SearchParams) -> Option<(RoughLine, RoughLine)> {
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
    let mut peaks: Vec<(i16, usize)> = Vec::with_capacity(64);
    let mut rows_used = 0u32;
    for v in (roi.v0..roi.v1).step_by(p.row_step.max(1)) {
        let row = &img.row(v)[roi.u0..roi.u1];
        peaks.clear();
        // Local maxima of the two-pixel difference magnitude.
        let mut prev = 0i16;
        let mut cur = 0i16;
        for i in 1..row.len().saturating_sub(1) {
            let next = (i16::from(row[(i + 2).min(row.len() - 1)]) - i16::from(row[i])).abs();
            if cur >= p.min_step && cur >= prev && cur > next {
                peaks.push((cur, i + roi.u0));
            }
            prev = cur;
            cur = next;
        }
        peaks.sort_unstable_by_key(|p| std::cmp::Reverse(p.0));
        peaks.truncate(p.per_row);
        rows_used += 1;
        let dv = v as f64 - v_mid;
        for &(_, u) in &peaks {
            for (si, k) in slopes.iter().enumerate() {
                let x = (u as f64 + 0.5 - k * dv - u_lo) / bin_px;
                if x >= 0.0 && (x as usize) < bins {
                    acc[si * bins + x as usize] += 1;
                }
            }
        }
    }
    if rows_used < 4 {
        return None;
    }
    // The best lines, each suppressing its neighbourhood (± 3 bins, any slope).
    let mut lines: Vec<RoughLine> = Vec::new();
    let mut taken = vec![false; bins];
    for _ in 0..6 {
        let mut best = (0u32, 0usize, 0usize);
        for si in 0..slopes.len() {
            for b in 0..bins {
                let votes = acc[si * bins + b];
                if votes > best.0 && !taken[b] {
                    best = (votes, si, b);
                }
            }
        }
        let (votes, si, b) = best;
        // A pile edge is seen in a good share of the sampled rows.
        if votes < (rows_used / 5).max(3) {
            break;
        }
        lines.push(RoughLine { u_mid: u_lo + (b as f64 + 0.5) * bin_px, k: slopes[si], v_mid, votes });
        for t in taken.iter_mut().take((b + 4).min(bins)).skip(b.saturating_sub(3)) {
            *t = true;
        }
    }
    // The two best-supported lines that are far enough apart and nearly parallel.
    let mut best: Option<(u32, RoughLine, RoughLine)> = None;
    for (i, a) in lines.iter().enumerate() {
        for b in lines.iter().skip(i + 1) {
            let (l, r) = if a.u_mid < b.u_mid { (a, b) } else { (b, a) };
            if r.u_mid - l.u_mid < p.min_width_px || (l.k - r.k).abs() > 0.1 || (r.u_mid - l.u_mid).abs() < 4.0 * bin_px
            {
                continue;
            }
            let score = a.votes.min(b.votes);
            if best.as_ref().is_none_or(|(s, _, _)| score > *s) {
                best = Some((score, *l, *r));
            }
        }
    }
    best.map(|(_, l, r)| (l, r))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn finds_two_long_edges_among_short_ones() {
        let (w, h) = (400, 800);
        let mut img = vec![100u8; w * h];
        for v in 0..h {
            let row = &mut img[v * w..(v + 1) * w];
            let (l, r) = (120 + v / 40, 260 + v / 40);
            row[l..r].fill(180);
            // A short bright bar elsewhere (an occluder's edge).
            if (300..360).contains(&v) {
                row[40..60].fill(30);
            }
        }
        let view = GrayView::new(&img, w, h, w).unwrap();
        let (l, r) = find_pile(&view, Roi::full(&view), &SearchParams::default()).unwrap();
        assert!((l.u_at(400.0) - 130.0).abs() < 3.0, "{l:?}");
        assert!((r.u_at(400.0) - 270.0).abs() < 3.0, "{r:?}");
        assert!((l.k - 0.025).abs() < 0.011);
    }
}
