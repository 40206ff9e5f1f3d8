//! A borrowed frame in any of the layouts cameras deliver: 8-bit grey, RGB, or a Bayer mosaic
//! (demosaiced on the fly, only where the extractor looks). Row segments come out averaged over
//! a few rows and split into channels, so edge code is one loop over 1 or 3 channels. A view
//! may present its buffer turned by quarter turns (a camera on its side), with no copy.

use crate::turn::Turn;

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
    /// How the view presents the buffer: turned clockwise by quarter turns (a camera on its
    /// side or upside down, `crate::turn`); its pixels, sizes and rows are the turned frame's.
    turn: Turn,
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
            turn: Turn::Upright,
        })
    }

    /// The same frame, marked as one whose colours were carried at half resolution (its
    /// source said so: a 4:2:0 JPEG file, a decoded video stream).
    pub fn with_subsampled_chroma(self, subsampled: bool) -> Self {
        Self { subsampled_chroma: subsampled, ..self }
    }

    /// The same buffer seen turned clockwise by `turn` (on top of any turn it has): nothing is
    /// copied; rows of the turned frame are read down the buffer's columns.
    pub fn turned(self, turn: Turn) -> Self {
        Self { turn: self.turn.then(turn), ..self }
    }

    /// Whether the frame's hue is coarser than its luma, and coded so: its source marked it
    /// (a 4:2:0 JPEG file, a video stream). A Bayer mosaic is not: its red and blue are sampled
    /// at half the pitch, but a step blurred over a pixel or more (σ ≥ 0.9 px) comes out of
    /// the bilinear demosaic within 0.01 px of where it is (worked in ARCHITECTURE.md), and
    /// nothing quantises its hue.
    pub fn coarse_chroma(&self) -> bool {
        self.subsampled_chroma
    }

    /// Where the coded blocks of a frame with coarse chroma begin along its rows: block
    /// boundaries fall just before the columns `u` with `u % block == phase`. JPEG and video
    /// codecs tile the frame as it was sent from its top-left pixel, so an upright view's
    /// phase is 0; a view turned so that its columns run back along the buffer takes the
    /// buffer's size modulo the block.
    pub fn block_phase(&self, block: usize) -> usize {
        match self.turn {
            Turn::Upright | Turn::ThreeQuarters => 0,
            Turn::Quarter => self.height % block.max(1),
            Turn::Half => self.width % block.max(1),
        }
    }

    /// An 8-bit grey image.
    pub fn gray(data: &'a [u8], width: usize, height: usize, stride: usize) -> Option<Self> {
        Self::new(data, width, height, stride, Layout::Gray)
    }

    pub fn width(&self) -> usize {
        self.turn.size(self.width, self.height).0
    }

    pub fn height(&self) -> usize {
        self.turn.size(self.width, self.height).1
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
        if v >= self.height() || lo >= self.width() {
            return;
        }
        if self.turn == Turn::Upright {
            return self.prefetch_span(v, lo, n);
        }
        let (w, h, bpp) = (self.width, self.height, self.layout.bytes_per_pixel());
        let (a, b) = (self.turn.back_px(lo, v, w, h), self.turn.back_px((lo + n).min(self.width()) - 1, v, w, h));
        if a.1 == b.1 {
            // Half a turn: the turned row is a buffer row, reversed.
            return self.prefetch_span(a.1, a.0.min(b.0), a.0.abs_diff(b.0) + 1);
        }
        // A quarter turn: the turned row runs down a column of the buffer, one line a pixel, and
        // the next turned rows run down the next columns, on the same lines. Hinted once, from
        // the row on the lines' first column; the rows before it were hinted with their own.
        if (std::ptr::from_ref(&self.bytes(a.1)[a.0 * bpp]) as usize) % 64 < bpp {
            for vb in a.1.min(b.1)..=a.1.max(b.1) {
                prefetch_line(&self.bytes(vb)[a.0 * bpp]);
            }
        }
    }

    /// [`Self::prefetch`] of pixels `lo..lo + n` of the buffer's row `v` (all inside it).
    fn prefetch_span(&self, v: usize, lo: usize, n: usize) {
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
        if self.turn != Turn::Upright {
            self.add_turned_row(v, lo, n, acc);
            return;
        }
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
                let rows = [self.bytes(v - 1), row, self.bytes(v + 1)];
                for i in 0..n {
                    let u = lo + i;
                    let rgb = if u == 0 || u + 1 >= self.width {
                        [0, 1, 2].map(|c| self.bayer_at(cell, u, v, c))
                    } else {
                        bayer_inside(cell, rows, u, v)
                    };
                    acc[i] += rgb[0];
                    acc[n + i] += rgb[1];
                    acc[2 * n + i] += rgb[2];
                }
            }
        }
    }

    /// [`Self::add_row`] of a turned view: each pixel from where the turn takes it in the
    /// buffer. A Bayer pixel is demosaiced there, in the buffer's own rows and columns: the
    /// bilinear demosaic treats rows and columns alike, so that is the turned mosaic's.
    fn add_turned_row(&self, v: usize, lo: usize, n: usize, acc: &mut [f32]) {
        let (w, h) = (self.width, self.height);
        if n == 0 {
            return;
        }
        if self.layout != Layout::Gray && !matches!(self.layout, Layout::Rgb) {
            return self.add_turned_bayer_row(v, lo, n, acc);
        }
        // The row's pixels lie evenly spaced in the buffer: down a column (a stride apart) or
        // along a row, reversed. One address and one step, not a turn per pixel.
        let bpp = self.layout.bytes_per_pixel();
        let at = |i: usize| {
            let (u, vb) = self.turn.back_px(lo + i, v, w, h);
            (vb * self.stride + u * bpp) as isize
        };
        let (first, step) = (at(0), if n > 1 { at(1) - at(0) } else { 0 });
        let last = first + step * (n as isize - 1);
        if first.min(last) < 0 || first.max(last) as usize + bpp > self.data.len() {
            return;
        }
        for i in 0..n {
            let o = (first + step * i as isize) as usize;
            if bpp == 1 {
                acc[i] += f32::from(self.data[o]);
            } else {
                for c in 0..3 {
                    acc[c * n + i] += f32::from(self.data[o + c]);
                }
            }
        }
    }

    /// [`Self::add_turned_row`] of a Bayer frame, pixel by pixel.
    fn add_turned_bayer_row(&self, v: usize, lo: usize, n: usize, acc: &mut [f32]) {
        let (w, h) = (self.width, self.height);
        for i in 0..n {
            let (u, vb) = self.turn.back_px(lo + i, v, w, h);
            if let Layout::Bayer(cell) = self.layout {
                let rgb = if u == 0 || u + 1 >= w || vb == 0 || vb + 1 >= h {
                    [0, 1, 2].map(|c| self.bayer_at(cell, u, vb, c))
                } else {
                    bayer_inside(cell, [self.bytes(vb - 1), self.bytes(vb), self.bytes(vb + 1)], u, vb)
                };
                for (c, x) in rgb.into_iter().enumerate() {
                    acc[c * n + i] += x;
                }
            }
        }
    }

    /// The mean of rows `r0..=r1` over columns `lo..lo + n`, channel-major, into `out`.
    pub fn mean_rows(&self, r0: usize, r1: usize, lo: usize, n: usize, out: &mut Vec<f32>) {
        out.clear();
        if self.layout == Layout::Gray && self.turn == Turn::Upright {
            // The hot path of grey frames: integer sums, one conversion.
            let rows = r0..=r1.min(self.height() - 1);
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
        let quarter = matches!(self.turn, Turn::Quarter | Turn::ThreeQuarters);
        if quarter && matches!(self.layout, Layout::Gray | Layout::Rgb) && r0 <= r1 && n > 0 {
            return self.turned_means(r0, r1.min(self.height() - 1), lo, n, out);
        }
        out.resize(self.channels() * n, 0.0);
        for r in r0..=r1.min(self.height() - 1) {
            self.add_row(r, lo, n, out);
        }
        let k = (r1.min(self.height() - 1) + 1 - r0) as f32;
        out.iter_mut().for_each(|x| *x /= k.max(1.0));
    }

    /// [`Self::mean_rows`] of a grey or RGB view turned a quarter: the turned rows `r0..=r1`
    /// are neighbouring columns of the buffer, so each turned pixel's mean is of a run of
    /// bytes of one buffer row.
    fn turned_means(&self, r0: usize, r1: usize, lo: usize, n: usize, out: &mut Vec<f32>) {
        let (w, h, nc) = (self.width, self.height, self.channels());
        out.resize(nc * n, 0.0);
        let k = (r1 + 1 - r0) as f32;
        // The runs are the same columns of every buffer row; the rows step by one.
        let ((ua, first), (ub, _)) = (self.turn.back_px(lo, r0, w, h), self.turn.back_px(lo, r1, w, h));
        let last = self.turn.back_px(lo + n - 1, r0, w, h).1;
        let cols = ua.min(ub) * nc..(ua.max(ub) + 1) * nc;
        for i in 0..n {
            let vb = if last >= first { first + i } else { first - i };
            let run = &self.bytes(vb)[cols.clone()];
            if nc == 1 {
                out[i] = run.iter().map(|&x| u32::from(x)).sum::<u32>() as f32 / k;
            } else {
                let mut sum = [0u32; 3];
                for px in run.chunks_exact(3) {
                    for c in 0..3 {
                        sum[c] += u32::from(px[c]);
                    }
                }
                for c in 0..3 {
                    out[c * n + i] = sum[c] as f32 / k;
                }
            }
        }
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
        let n = self.width();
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
        let mut out = Vec::with_capacity(self.width() * self.height());
        let mut row = Vec::new();
        for v in 0..self.height() {
            self.luma_row(v, &mut row);
            out.extend(row.iter().map(|x| (x + 0.5) as u8));
        }
        out
    }
}

/// The bilinear demosaic at (u, v) of a Bayer frame, inside it (its rows `v − 1`, `v`, `v + 1`
/// in `rows`, and `0 < u < width − 1`): each pixel's own colour, and the others from its 4
/// (edges) or 4 (corners) or 2 (a row's or a column's) neighbours of that colour.
fn bayer_inside(cell: [u8; 4], [up, mid, down]: [&[u8]; 3], u: usize, v: usize) -> [f32; 3] {
    let px = |r: &[u8], u: usize| f32::from(r[u]);
    let own = cell[(v % 2) * 2 + u % 2] as usize;
    let row_other = cell[(v % 2) * 2 + (u + 1) % 2] as usize;
    let col_other = cell[((v + 1) % 2) * 2 + u % 2] as usize;
    let mut rgb = [0.0f32; 3];
    rgb[own] = px(mid, u);
    if own == 1 {
        // A green site: R and B from its row and its column.
        rgb[row_other] = 0.5 * (px(mid, u - 1) + px(mid, u + 1));
        rgb[col_other] = 0.5 * (px(up, u) + px(down, u));
    } else {
        // A red or blue site: green from the cross, the other from the corners.
        rgb[1] = 0.25 * (px(up, u) + px(down, u) + px(mid, u - 1) + px(mid, u + 1));
        rgb[2 - own] = 0.25 * (px(up, u - 1) + px(up, u + 1) + px(down, u - 1) + px(down, u + 1));
    }
    rgb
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

/// Test frames: a `w × h` ramp, colour (u·10, v·10, 100) at each pixel, as RGB and as its RGGB
/// mosaic (`[0, 1, 1, 2]`), on which the bilinear demosaic is exact inside.
#[cfg(test)]
pub(crate) fn ramp_frames(w: usize, h: usize) -> (Vec<u8>, Vec<u8>, [u8; 4]) {
    let colour = |u: usize, v: usize, c: usize| [u as u8 * 10, v as u8 * 10, 100][c];
    let rgb = (0..h).flat_map(|v| (0..w).flat_map(move |u| (0..3).map(move |c| colour(u, v, c)))).collect();
    let cell = [0u8, 1, 1, 2];
    let raw = (0..h).flat_map(|v| (0..w).map(move |u| colour(u, v, cell[(v % 2) * 2 + u % 2] as usize))).collect();
    (rgb, raw, cell)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_layout_reads_the_same_colours() {
        let (w, h) = (4usize, 4usize);
        let (rgb, raw, cell) = ramp_frames(w, h);
        let view = ImageView::new(&rgb, w, h, 3 * w, Layout::Rgb).unwrap();
        let mut out = Vec::new();
        view.mean_rows(1, 2, 1, 2, &mut out);
        assert_eq!(out, vec![10.0, 20.0, 15.0, 15.0, 100.0, 100.0]);
        // The mosaic of the same image: inside, the bilinear demosaic of a linear ramp is exact.
        let bayer = ImageView::new(&raw, w, h, w, Layout::Bayer(cell)).unwrap();
        bayer.mean_rows(1, 2, 1, 2, &mut out);
        assert_eq!(out, vec![10.0, 20.0, 15.0, 15.0, 100.0, 100.0]);
        assert!(ImageView::new(&rgb[..10], w, h, 3 * w, Layout::Rgb).is_none());
        assert!(ImageView::new(&rgb, w, h, w, Layout::Rgb).is_none(), "stride shorter than a row");
    }

    #[test]
    fn coded_blocks_begin_where_the_buffers_do_in_every_turn() {
        // A 37 × 21 frame: neither side a multiple of the block.
        let (w, h, block) = (37usize, 21usize, 16usize);
        let data = vec![0u8; w * h];
        for turn in [Turn::Upright, Turn::Quarter, Turn::Half, Turn::ThreeQuarters] {
            let view = ImageView::gray(&data, w, h, w).unwrap().turned(turn);
            let phase = view.block_phase(block);
            for u in 1..view.width() {
                // A block begins at u when u and the column before it lie in different blocks
                // of the buffer (along whichever of its axes the view's rows run).
                let (a, b) = (turn.back_px(u - 1, 0, w, h), turn.back_px(u, 0, w, h));
                let (a, b) = if a.0 != b.0 { (a.0, b.0) } else { (a.1, b.1) };
                assert_eq!(u % block == phase, a / block != b / block, "{turn:?} at u {u}");
            }
        }
    }
}
