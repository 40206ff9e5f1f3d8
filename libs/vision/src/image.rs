//! A borrowed frame in any of the layouts cameras deliver: 8-bit grey, RGB, or a Bayer mosaic
//! (demosaiced on the fly, only where the extractor looks). Row segments come out averaged over
//! a few rows and split into channels, so edge code is one loop over 1 or 3 channels.

/// How a frame's bytes hold its pixels.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Layout {
    Gray,
    /// 3 bytes a pixel, R G B.
    Rgb,
    /// One byte a pixel through a colour filter array: the colour (0 = R, 1 = G, 2 = B) of the
    /// top-left 2×2 cell, row-major (`[0, 1, 1, 2]` is RGGB).
    Bayer([u8; 4]),
}

impl Layout {
    pub fn bytes_per_pixel(self) -> usize {
        match self {
            Self::Rgb => 3,
            _ => 1,
        }
    }

    /// Channels the extractor sees: 1 for grey, 3 for colour.
    pub fn channels(self) -> usize {
        match self {
            Self::Gray => 1,
            _ => 3,
        }
    }
}

/// A borrowed image: `height` rows of `stride` bytes, `width` pixels of them used.
#[derive(Debug, Clone, Copy)]
pub struct ImageView<'a> {
    data: &'a [u8],
    width: usize,
    height: usize,
    stride: usize,
    layout: Layout,
    /// The frame's colours came at half resolution (4:2:0 JPEG, a video stream).
    subsampled_chroma: bool,
}

/// The weight of a 3×3 neighbour in the bilinear demosaic: centre 1, edges ½, corners ¼.
const BAYER_W: [[f32; 3]; 3] = [[0.25, 0.5, 0.25], [0.5, 1.0, 0.5], [0.25, 0.5, 0.25]];

impl<'a> ImageView<'a> {
    /// Wraps a buffer; `None` when it is too short for the stated size or the size is empty.
    pub fn new(data: &'a [u8], width: usize, height: usize, stride: usize, layout: Layout) -> Option<Self> {
        let row_bytes = width.checked_mul(layout.bytes_per_pixel())?;
        let needed = if height == 0 { 0 } else { stride.checked_mul(height - 1)?.checked_add(row_bytes)? };
        (width > 0 && height > 0 && stride >= row_bytes && data.len() >= needed).then_some(Self {
            data,
            width,
            height,
            stride,
            layout,
            subsampled_chroma: false,
        })
    }

    /// The same frame, marked as one whose colours were carried at half resolution (its
    /// source said so: a 4:2:0 JPEG file, a decoded video stream).
    pub fn with_subsampled_chroma(self, subsampled: bool) -> Self {
        Self { subsampled_chroma: subsampled, ..self }
    }

    /// Whether the frame's hue is coarser than its luma, and coded so: its source marked it
    /// (a 4:2:0 JPEG file, a video stream). A Bayer mosaic is not: its red and blue are sampled
    /// at half the pitch, but a step blurred over a pixel or more (σ ≥ 0.9 px) comes out of
    /// the bilinear demosaic within 0.01 px of where it is (worked in ARCHITECTURE.md), and
    /// nothing quantises its hue.
    pub fn coarse_chroma(&self) -> bool {
        self.subsampled_chroma
    }

    /// An 8-bit grey image.
    pub fn gray(data: &'a [u8], width: usize, height: usize, stride: usize) -> Option<Self> {
        Self::new(data, width, height, stride, Layout::Gray)
    }

    pub fn width(&self) -> usize {
        self.width
    }

    pub fn height(&self) -> usize {
        self.height
    }

    pub fn layout(&self) -> Layout {
        self.layout
    }

    pub fn channels(&self) -> usize {
        self.layout.channels()
    }

    /// Hints that pixels `lo..lo + n` of row `v` are read soon, so that the cache fetches them
    /// while the rows before are worked on: a frame that another process has just written is
    /// in no cache, and rows a stride apart are a pattern the hardware prefetcher does not
    /// follow. Rows and pixels outside the frame are ignored.
    pub fn prefetch(&self, v: usize, lo: usize, n: usize) {
        if v >= self.height || lo >= self.width {
            return;
        }
        let bpp = self.layout.bytes_per_pixel();
        let row = self.bytes(v);
        let (start, end) = (lo * bpp, ((lo + n) * bpp).min(row.len()));
        // One hint per cache line: the span's first byte, every 64th, and its last when that
        // lies on a line of its own (a grey edge's span is one line or two).
        if start >= end {
            return;
        }
        for at in (start..end).step_by(64) {
            prefetch_line(&row[at]);
        }
        let line = |at: usize| (row[at..].as_ptr() as usize) / 64;
        if line(end - 1) != line(start + (end - 1 - start) / 64 * 64) {
            prefetch_line(&row[end - 1]);
        }
    }

    /// The bytes of row `v` (`v < height`).
    fn bytes(&self, v: usize) -> &'a [u8] {
        let start = v * self.stride;
        &self.data[start..start + self.width * self.layout.bytes_per_pixel()]
    }

    /// Channel `c` at (u, v) of a Bayer frame, bilinear from the 3×3 neighbours of that colour
    /// (mirrored at the borders, which keeps the filter's parity).
    fn bayer_at(&self, cell: [u8; 4], u: usize, v: usize, c: u8) -> f32 {
        let mirror = |x: usize, d: usize, n: usize| -> usize {
            let x = (x + d) as isize - 1;
            let m = if x < 0 {
                -x
            } else if x >= n as isize {
                2 * n as isize - 2 - x
            } else {
                x
            };
            (m.max(0) as usize).min(n - 1)
        };
        let (mut sum, mut weight) = (0.0f32, 0.0f32);
        for (j, wrow) in BAYER_W.iter().enumerate() {
            let vv = mirror(v, j, self.height);
            let row = self.bytes(vv);
            for (i, w) in wrow.iter().enumerate() {
                let uu = mirror(u, i, self.width);
                if cell[(vv % 2) * 2 + uu % 2] == c {
                    sum += w * f32::from(row[uu]);
                    weight += w;
                }
            }
        }
        if weight > 0.0 {
            sum / weight
        } else {
            0.0
        }
    }

    /// Adds row `v`, columns `lo..lo + n`, into `acc` (channel-major: `acc[c·n + i]`).
    pub fn add_row(&self, v: usize, lo: usize, n: usize, acc: &mut [f32]) {
        let row = self.bytes(v);
        match self.layout {
            Layout::Gray => {
                for (a, &x) in acc[..n].iter_mut().zip(&row[lo..lo + n]) {
                    *a += f32::from(x);
                }
            }
            Layout::Rgb => {
                let px = &row[3 * lo..3 * (lo + n)];
                for (i, p) in px.chunks_exact(3).enumerate() {
                    acc[i] += f32::from(p[0]);
                    acc[n + i] += f32::from(p[1]);
                    acc[2 * n + i] += f32::from(p[2]);
                }
            }
            Layout::Bayer(cell) => {
                if v == 0 || v + 1 >= self.height {
                    for i in 0..n {
                        for c in 0..3u8 {
                            acc[c as usize * n + i] += self.bayer_at(cell, lo + i, v, c);
                        }
                    }
                    return;
                }
                // Inside: each pixel's own colour, and the others from its 4 (edges) or 4
                // (corners) or 2 (a row's or a column's) neighbours of that colour.
                let (up, mid, down) = (self.bytes(v - 1), row, self.bytes(v + 1));
                let px = |r: &[u8], u: usize| f32::from(r[u]);
                for i in 0..n {
                    let u = lo + i;
                    if u == 0 || u + 1 >= self.width {
                        for c in 0..3u8 {
                            acc[c as usize * n + i] += self.bayer_at(cell, u, v, c);
                        }
                        continue;
                    }
                    let own = cell[(v % 2) * 2 + u % 2] as usize;
                    let row_other = cell[(v % 2) * 2 + (u + 1) % 2] as usize;
                    let col_other = cell[((v + 1) % 2) * 2 + u % 2] as usize;
                    let cross = 0.25 * (px(up, u) + px(down, u) + px(mid, u - 1) + px(mid, u + 1));
                    let diag = 0.25 * (px(up, u - 1) + px(up, u + 1) + px(down, u - 1) + px(down, u + 1));
                    let horiz = 0.5 * (px(mid, u - 1) + px(mid, u + 1));
                    let vert = 0.5 * (px(up, u) + px(down, u));
                    let mut rgb = [0.0f32; 3];
                    rgb[own] = px(mid, u);
                    if own == 1 {
                        // A green site: R and B from its row and its column.
                        rgb[row_other] = horiz;
                        rgb[col_other] = vert;
                    } else {
                        // A red or blue site: green from the cross, the other from the corners.
                        rgb[1] = cross;
                        rgb[2 - own] = diag;
                    }
                    acc[i] += rgb[0];
                    acc[n + i] += rgb[1];
                    acc[2 * n + i] += rgb[2];
                }
            }
        }
    }

    /// The mean of rows `r0..=r1` over columns `lo..lo + n`, channel-major, into `out`.
    pub fn mean_rows(&self, r0: usize, r1: usize, lo: usize, n: usize, out: &mut Vec<f32>) {
        out.clear();
        if self.layout == Layout::Gray {
            // The hot path of grey frames: integer sums, one conversion.
            let rows = r0..=r1.min(self.height - 1);
            // A tracked edge's window is 37–59 px: a 64-sum array to zero, not 128.
            if n <= 64 {
                self.grey_means::<64>(rows, lo, n, out);
                return;
            }
            if n <= 128 {
                self.grey_means::<128>(rows, lo, n, out);
                return;
            }
        }
        out.resize(self.channels() * n, 0.0);
        for r in r0..=r1.min(self.height - 1) {
            self.add_row(r, lo, n, out);
        }
        let k = (r1.min(self.height - 1) + 1 - r0) as f32;
        out.iter_mut().for_each(|x| *x /= k.max(1.0));
    }

    /// The means over `rows` of a grey frame's pixels `lo..lo + n` (`n ≤ N`), into `out`.
    fn grey_means<const N: usize>(
        &self,
        rows: std::ops::RangeInclusive<usize>,
        lo: usize,
        n: usize,
        out: &mut Vec<f32>,
    ) {
        let k = rows.clone().count().max(1) as f32;
        let mut sums = [0u32; N];
        for r in rows {
            // Wrapping, so the sum vectorises (the release profile keeps overflow checks); it
            // cannot wrap: a u32 holds 16 million rows of 255.
            for (acc, &x) in sums[..n].iter_mut().zip(&self.bytes(r)[lo..lo + n]) {
                *acc = acc.wrapping_add(u32::from(x));
            }
        }
        out.extend(sums[..n].iter().map(|s| *s as f32 / k));
    }

    /// Luma (Rec. 601) of row `v` over its width, into `out`: what a grey tool sees.
    pub fn luma_row(&self, v: usize, out: &mut Vec<f32>) {
        let n = self.width;
        let mut acc = vec![0.0f32; self.channels() * n];
        self.add_row(v, 0, n, &mut acc);
        out.clear();
        if self.channels() == 1 {
            out.extend_from_slice(&acc);
        } else {
            out.extend((0..n).map(|i| 0.299 * acc[i] + 0.587 * acc[n + i] + 0.114 * acc[2 * n + i]));
        }
    }

    /// The frame as contiguous 8-bit grey (luma), for tools that only take grey (the baseline).
    pub fn to_gray(&self) -> Vec<u8> {
        let mut out = Vec::with_capacity(self.width * self.height);
        let mut row = Vec::new();
        for v in 0..self.height {
            self.luma_row(v, &mut row);
            out.extend(row.iter().map(|x| (x + 0.5) as u8));
        }
        out
    }
}

/// Asks the cache for the line holding `byte` (x86-64: `prefetcht0`; elsewhere nothing).
#[inline]
fn prefetch_line(byte: &u8) {
    #[cfg(target_arch = "x86_64")]
    // SAFETY: `prefetcht0` is a hint: it reads nothing into a register and cannot fault, and
    // the pointer comes from a live reference besides. The intrinsic is `unsafe` only because it
    // is a `target_feature` function (SSE, which every x86-64 has).
    #[allow(unsafe_code)]
    unsafe {
        use std::arch::x86_64::{_mm_prefetch, _MM_HINT_T0};
        _mm_prefetch::<_MM_HINT_T0>(std::ptr::from_ref(byte).cast());
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = byte;
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_layout_reads_the_same_colours() {
        // A 4×4 image: colour (u·10, v·10, 100) at each pixel.
        let (w, h) = (4usize, 4usize);
        let colour = |u: usize, v: usize, c: usize| [u as u8 * 10, v as u8 * 10, 100][c];
        let rgb: Vec<u8> =
            (0..h).flat_map(|v| (0..w).flat_map(move |u| (0..3).map(move |c| colour(u, v, c)))).collect();
        let view = ImageView::new(&rgb, w, h, 3 * w, Layout::Rgb).unwrap();
        let mut out = Vec::new();
        view.mean_rows(1, 2, 1, 2, &mut out);
        assert_eq!(out, vec![10.0, 20.0, 15.0, 15.0, 100.0, 100.0]);
        // RGGB mosaic of the same image: inside, the bilinear demosaic of a linear ramp is exact.
        let cell = [0u8, 1, 1, 2];
        let raw: Vec<u8> =
            (0..h).flat_map(|v| (0..w).map(move |u| colour(u, v, cell[(v % 2) * 2 + u % 2] as usize))).collect();
        let bayer = ImageView::new(&raw, w, h, w, Layout::Bayer(cell)).unwrap();
        bayer.mean_rows(1, 2, 1, 2, &mut out);
        assert_eq!(out, vec![10.0, 20.0, 15.0, 15.0, 100.0, 100.0]);
        assert!(ImageView::new(&rgb[..10], w, h, 3 * w, Layout::Rgb).is_none());
        assert!(ImageView::new(&rgb, w, h, w, Layout::Rgb).is_none(), "stride shorter than a row");
    }
}
