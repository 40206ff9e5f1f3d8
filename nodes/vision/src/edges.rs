//! Silhouette edge points: along each row, the step nearest a predicted edge, located to a
//! fraction of a pixel by the area method.

/// A borrowed 8-bit grey image: `height` rows of `stride` bytes, `width` of them used.
#[derive(Debug, Clone, Copy)]
pub struct GrayView<'a> {
    data: &'a [u8],
    width: usize,
    height: usize,
    stride: usize,
}

impl<'a> GrayView<'a> {
    /// Wraps a buffer; `None` when it is too short for the stated size.
    pub fn new(data: &'a [u8], width: usize, height: usize, stride: usize) -> Option<Self> {
        let needed = if height == 0 { 0 } else { stride.checked_mul(height - 1)?.checked_add(width)? };
        (width > 0 && height > 0 && stride >= width && data.len() >= needed).then_some(Self {
            data,
            width,
            height,
            stride,
        })
    }

    pub fn width(&self) -> usize {
        self.width
    }

    pub fn height(&self) -> usize {
        self.height
    }

    /// Row `v` (`v < height`).
    pub fn row(&self, v: usize) -> &'a [u8] {
        let start = v * self.stride;
        &self.data[start..start + self.width]
    }
}

/// How edges are located along rows.
#[derive(Debug, Clone, Copy)]
pub struct EdgeParams {
    /// Use every `row_step`-th row.
    pub row_step: usize,
    /// Smallest grey-level step across an edge that counts.
    pub min_contrast: f32,
    /// Half-width of the window over which an edge's area is summed, px (covers the blur).
    pub half_window: usize,
    /// Pixels beyond the window that give each side's level (fitted as a line, so shading
    /// that changes across the flank does not bias the edge).
    pub flank: usize,
    /// How far from the predicted position the step is searched, px.
    pub search_px: usize,
    /// Rows averaged around each row before the edge is located.
    pub row_average: usize,
}

impl Default for EdgeParams {
    fn default() -> Self {
        Self { row_step: 2, min_contrast: 8.0, half_window: 3, flank: 6, search_px: 8, row_average: 5 }
    }
}

/// One edge found in a row: subpixel column (distorted pixels) and grey-level step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EdgePoint {
    pub u: f64,
    pub v: f64,
    pub step: f32,
}

/// The least-squares line through samples at x = first_x, first_x + 1, …: (intercept, slope).
fn flank_line(values: &[f32], first_x: f32) -> (f32, f32) {
    let n = values.len() as f32;
    let mean_x = first_x + (n - 1.0) / 2.0;
    let mean_y = values.iter().sum::<f32>() / n;
    let (mut sxy, mut sxx) = (0.0, 0.0);
    for (i, &v) in values.iter().enumerate() {
        let dx = first_x + i as f32 - mean_x;
        sxy += dx * (v - mean_y);
        sxx += dx * dx;
    }
    let slope = if sxx > 0.0 { sxy / sxx } else { 0.0 };
    (mean_y - slope * mean_x, slope)
}

/// Subpixel position of a step edge centred near index `i` of `row`.
///
/// The area method: with levels `a(x)` left and `b(x)` right of the window (each a line fitted to
/// its flank), each window pixel's value is a mix `a + (b − a)·t`, and the `t`s add up to the
/// length of the window lying right of the edge. That is exact for an area-sampled edge, and a
/// symmetric blur moves no area across it.
pub fn subpixel_edge(row: &[f32], i: usize, p: &EdgeParams) -> Option<(f64, f32)> {
    let hw = p.half_window;
    let lo = i.checked_sub(hw + p.flank)?;
    let hi = i + hw + p.flank;
    if hi >= row.len() || p.flank < 2 {
        return None;
    }
    let (ca, sa) = flank_line(&row[lo..lo + p.flank], lo as f32);
    let (cb, sb) = flank_line(&row[i + hw + 1..=hi], (i + hw + 1) as f32);
    // Levels at the window's middle decide the step's size and sign.
    let mid = i as f32;
    let step = (cb + sb * mid) - (ca + sa * mid);
    if step.abs() < p.min_contrast {
        return None;
    }
    let mut covered = 0.0f32;
    for (x, &value) in row.iter().enumerate().take(i + hw + 1).skip(i - hw) {
        let (a, b) = (ca + sa * x as f32, cb + sb * x as f32);
        let d = b - a;
        if d.abs() < 1e-3 {
            return None;
        }
        covered += ((value - a) / d).clamp(0.0, 1.0);
    }
    let u = (i + hw) as f64 + 0.5 - f64::from(covered);
    // An edge found outside its window is a poor fit of the model (e.g. two steps).
    ((u - i as f64).abs() <= hw as f64).then_some((u, step))
}

/// The strongest step in `row[lo..=hi]`: where the two-pixel difference peaks. `None` when it is
/// weaker than half the contrast floor.
pub fn strongest_step(row: &[f32], lo: usize, hi: usize, p: &EdgeParams) -> Option<usize> {
    let (mut best, mut at) = (0.0f32, None);
    for i in lo.max(1)..=hi.min(row.len().saturating_sub(2)) {
        let d = (row[i + 1] - row[i - 1]).abs();
        if d > best {
            best = d;
            at = Some(i);
        }
    }
    at.filter(|_| best >= p.min_contrast * 0.5)
}

/// Edge points along a predicted curve `u = predict(v)`, in every `row_step`-th row of `rows`:
/// the strongest step near the prediction, located by the area method on the mean of
/// `row_average` neighbouring rows (a near-vertical edge barely moves over a few rows, and the
/// noise drops by √n).
pub fn edge_points_near(
    img: &GrayView,
    rows: std::ops::Range<usize>,
    predict: impl Fn(f64) -> f64,
    p: &EdgeParams,
    segment: &mut Vec<f32>,
    out: &mut Vec<EdgePoint>,
) {
    out.clear();
    let reach = p.search_px + p.half_window + p.flank + 1;
    let half = p.row_average / 2;
    let w = img.width();
    for v in rows.step_by(p.row_step.max(1)) {
        if v >= img.height() {
            break;
        }
        let c = predict(v as f64);
        if !c.is_finite() {
            continue;
        }
        let c = c.round() as i64;
        let (lo, hi) = (c - reach as i64, c + reach as i64);
        if lo < 0 || hi >= w as i64 {
            continue;
        }
        let (lo, hi) = (lo as usize, hi as usize);
        let (r0, r1) = (v.saturating_sub(half), (v + half).min(img.height() - 1));
        segment.clear();
        segment.resize(hi - lo + 1, 0.0);
        for r in r0..=r1 {
            for (s, &x) in segment.iter_mut().zip(&img.row(r)[lo..=hi]) {
                *s += f32::from(x);
            }
        }
        let n = (r1 - r0 + 1) as f32;
        segment.iter_mut().for_each(|s| *s /= n);
        let centre = c as usize - lo;
        let margin = p.half_window + p.flank;
        let Some(i) = strongest_step(
            segment,
            centre.saturating_sub(p.search_px).max(margin),
            (centre + p.search_px).min(segment.len() - margin - 1),
            p,
        ) else {
            continue;
        };
        if let Some((u, step)) = subpixel_edge(segment, i, p) {
            // The mean row of the average is the row the point belongs to.
            out.push(EdgePoint { u: u + lo as f64, v: (r0 + r1) as f64 / 2.0, step });
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An area-sampled step from level a to b at position e, with a shading slope on the right.
    fn row_with_edge(n: usize, e: f64, a: f32, b: f32, slope_b: f32) -> Vec<f32> {
        (0..n)
            .map(|i| {
                let x = i as f64;
                let t = ((x + 0.5) - e.max(x - 0.5)).clamp(0.0, 1.0) as f32;
                let bb = b + slope_b * (x as f32 - e as f32);
                (a + (bb - a) * t).round()
            })
            .collect()
    }

    #[test]
    fn subpixel_area_method_is_exact_to_quantisation() {
        let p = EdgeParams::default();
        for k in 0..20 {
            let e = 40.0 + k as f64 * 0.05;
            for (a, b, slope) in [(50.0, 200.0, 0.0), (200.0, 50.0, 0.0), (60.0, 180.0, 3.0)] {
                let row = row_with_edge(100, e, a, b, slope);
                let i = strongest_step(&row, 34, 50, &p).unwrap();
                let (u, _) = subpixel_edge(&row, i, &p).unwrap();
                // A grey level of rounding in one pixel is under 1/100 px at these steps.
                assert!((u - e).abs() < 0.03, "edge {e} ({a}→{b}, slope {slope}): got {u}");
            }
        }
    }

    #[test]
    fn no_edge_in_a_flat_row() {
        let row = vec![100.0f32; 100];
        assert!(strongest_step(&row, 10, 90, &EdgeParams::default()).is_none());
    }
}
