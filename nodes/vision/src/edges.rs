//! Silhouette edge points along image rows, with subpixel positions by the area method.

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

/// How edges are searched along rows.
#[derive(Debug, Clone, Copy)]
pub struct EdgeParams {
    /// Search every `row_step`-th row.
    pub row_step: usize,
    /// Smallest grey-level step across an edge that counts.
    pub min_contrast: f32,
    /// Half-width of the window over which an edge's area is summed, px.
    pub half_window: usize,
    /// Pixels beyond the window averaged for each side's level.
    pub flank: usize,
}

impl Default for EdgeParams {
    fn default() -> Self {
        Self { row_step: 2, min_contrast: 12.0, half_window: 3, flank: 4 }
    }
}

/// One edge found in a row: subpixel column (distorted pixels) and grey-level step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EdgePoint {
    pub u: f64,
    pub v: f64,
    pub step: f32,
}

/// Subpixel position of a step edge between gradient index `i` and `i + 1`.
///
/// The area method: with levels `a` left and `b` right of the window, each pixel's value is a
/// mix `a + (b − a)·t`, and the `t`s add up to the length of the window lying right of the edge.
/// That is exact for an area-sampled edge and unchanged by any symmetric blur.
fn subpixel_edge(row: &[u8], i: usize, p: &EdgeParams) -> Option<(f64, f32)> {
    let hw = p.half_window;
    let lo = i.checked_sub(hw + p.flank)?.checked_add(1)?;
    let hi = i + hw + p.flank;
    if hi >= row.len() {
        return None;
    }
    let mean = |s: &[u8]| s.iter().map(|&x| f32::from(x)).sum::<f32>() / s.len() as f32;
    let a = mean(&row[lo..lo + p.flank]);
    let b = mean(&row[i + hw + 1..=hi]);
    let step = b - a;
    if step.abs() < p.min_contrast {
        return None;
    }
    let window = &row[i + 1 - hw..=i + hw];
    let covered: f32 = window.iter().map(|&x| ((f32::from(x) - a) / step).clamp(0.0, 1.0)).sum();
    let u = (i + hw) as f64 + 0.5 - f64::from(covered);
    Some((u, step))
}

/// Finds, in every `row_step`-th row, the strongest rising and falling steps and locates them to
/// a fraction of a pixel. The pile lies between them; `left` and `right` receive the edge on each
/// side. Rows where either edge is weak or the two are too close are skipped.
pub fn find_edge_points(img: &GrayView, p: &EdgeParams, left: &mut Vec<EdgePoint>, right: &mut Vec<EdgePoint>) {
    left.clear();
    right.clear();
    let margin = p.half_window + p.flank + 1;
    if img.width() <= 2 * margin + 2 {
        return;
    }
    for v in (0..img.height()).step_by(p.row_step.max(1)) {
        let row = img.row(v);
        // Strongest rise and fall over two-pixel steps (an area-sampled edge spreads over two).
        let (mut best_up, mut i_up) = (0i16, 0usize);
        let (mut best_down, mut i_down) = (0i16, 0usize);
        for i in margin..row.len() - margin - 1 {
            let d = i16::from(row[i + 1]) - i16::from(row[i.saturating_sub(1)]);
            if d > best_up {
                best_up = d;
                i_up = i;
            }
            if d < best_down {
                best_down = d;
                i_down = i;
            }
        }
        if f32::from(best_up) < p.min_contrast || f32::from(-best_down) < p.min_contrast {
            continue;
        }
        let (i_l, i_r) = if i_up < i_down { (i_up, i_down) } else { (i_down, i_up) };
        if i_r - i_l < 2 * margin {
            continue;
        }
        // The two-pixel difference at i peaks when the edge is in pixel i: centre the window on
        // the better of the gradient indices i−1 and i.
        let pick = |i: usize| {
            let g0 = (i16::from(row[i]) - i16::from(row[i - 1])).abs();
            let g1 = (i16::from(row[i + 1]) - i16::from(row[i])).abs();
            if g0 > g1 {
                i - 1
            } else {
                i
            }
        };
        let (Some((ul, sl)), Some((ur, sr))) = (subpixel_edge(row, pick(i_l), p), subpixel_edge(row, pick(i_r), p))
        else {
            continue;
        };
        let vf = v as f64;
        left.push(EdgePoint { u: ul, v: vf, step: sl });
        right.push(EdgePoint { u: ur, v: vf, step: sr });
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An area-sampled step from level a to b at position e.
    fn row_with_edge(n: usize, e: f64, a: f32, b: f32) -> Vec<u8> {
        (0..n)
            .map(|i| {
                let x = i as f64;
                let t = ((x + 0.5) - e.max(x - 0.5)).clamp(0.0, 1.0) as f32;
                (a + (b - a) * t).round() as u8
            })
            .collect()
    }

    #[test]
    fn subpixel_area_method_is_exact_to_quantisation() {
        let p = EdgeParams::default();
        for k in 0..20 {
            let e = 40.0 + k as f64 * 0.05;
            let row = row_with_edge(100, e, 50.0, 200.0);
            let i = e.floor() as usize;
            let (u, _) = subpixel_edge(&row, i, &p).unwrap();
            // One grey level of rounding in one pixel is 1/150 px.
            assert!((u - e).abs() < 0.01, "edge {e}: got {u}");
        }
    }
}
