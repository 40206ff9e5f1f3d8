//! The renderer: one camera's 8-bit grey view of the scene.
//!
//! Geometry is exact where the truth depends on it: the pile's silhouette edges are the images
//! of the two planes through the camera that are tangent to the cylinder, solved on the
//! distorted image row by row, and each edge pixel is covered by exactly the fraction of its width
//! that lies inside the silhouette (area sampling). Everything else is made to look like the sea
//! and need not be exact: shaded paint, sky and textured sea with glints, occluders (a gripper
//! ring, the positioning platform), weld seams, optical blur, vignetting and sensor noise.
//!
//! The noise-free image depends only on the pose, so [`Renderer`] keeps it while the pose stays
//! and only adds fresh noise per frame.

use crate::scene::{Occluder, Scene};
use plumb_model::camera::CameraModel;
use plumb_model::{Mat3, Vec3};

/// A line `ℓ·(u, v, 1) = 0` in undistorted pixels.
type Line = Vec3;

/// The image line (undistorted pixels) of a hull-frame plane through the camera: `K⁻ᵀ·R·n`.
fn image_line_of_plane(cam: &CameraModel, normal_hull: &Vec3) -> Option<Line> {
    let k_inv_t = cam.intrinsics.k().try_inverse()?.transpose();
    Some(k_inv_t * (cam.cam_from_hull * normal_hull))
}

/// Normals of the two planes through `c` tangent to the cylinder through `p0` along unit `d`
/// with radius `r`; `None` when the camera is inside the cylinder.
pub fn tangent_plane_normals(c: &Vec3, p0: &Vec3, d: &Vec3, r: f64) -> Option<(Vec3, Vec3)> {
    let w = p0 - c;
    let w_perp = w - d * d.dot(&w);
    let rho = w_perp.norm();
    if rho <= r {
        return None;
    }
    let e1 = w_perp / rho;
    let e2 = d.cross(&e1);
    let sin_g = r / rho;
    let cos_g = (1.0 - sin_g * sin_g).sqrt();
    Some((d.cross(&(cos_g * e1 + sin_g * e2)), d.cross(&(cos_g * e1 - sin_g * e2))))
}

/// Value of the line at the undistorted position of distorted pixel (u, v).
fn line_at(cam: &CameraModel, line: &Line, u: f64, v: f64) -> Option<f64> {
    let (x, y) = cam.intrinsics.undistort_pixel(u, v)?;
    Some(line.x * x + line.y * y + line.z)
}

/// The column where a line crosses row v of the distorted image, if it does in [lo, hi].
fn crossing(cam: &CameraModel, line: &Line, v: f64, lo: f64, hi: f64) -> Option<f64> {
    if cam.intrinsics.is_pinhole() {
        if line.x.abs() < 1e-300 {
            return None;
        }
        let u = -(line.y * v + line.z) / line.x;
        return (u.is_finite() && u >= lo && u <= hi).then_some(u);
    }
    let (mut a, mut b) = (lo, hi);
    let (mut fa, fb) = (line_at(cam, line, a, v)?, line_at(cam, line, b, v)?);
    if fa.signum() == fb.signum() {
        return None;
    }
    // Bisection to 1e-9 px: the distortion map is smooth and monotonic along a row over the
    // calibrated field.
    for _ in 0..60 {
        let m = 0.5 * (a + b);
        let fm = line_at(cam, line, m, v)?;
        if fm.signum() == fa.signum() {
            a = m;
            fa = fm;
        } else {
            b = m;
        }
        if b - a < 1e-9 {
            break;
        }
    }
    Some(0.5 * (a + b))
}

/// A vertical cylinder-like band in the image: per row, its left and right edges.
struct Band {
    lines: (Line, Line),
    rows: (f64, f64),
}

impl Band {
    /// The band of a cylinder (axis through `p0` along `d`, radius r) between heights along
    /// the axis `z0..z1` (the row range is that of the axis's end points: ends are not modelled).
    fn of_cylinder(cam: &CameraModel, p0: &Vec3, d: &Vec3, r: f64, z0: f64, z1: f64) -> Option<Self> {
        let (n1, n2) = tangent_plane_normals(&cam.centre_in_hull_mm(), p0, d, r)?;
        let lines = (image_line_of_plane(cam, &n1)?, image_line_of_plane(cam, &n2)?);
        let along = |z: f64| p0 + d * (z / d.z.max(1e-9));
        let rows = match (cam.project(&along(z0)), cam.project(&along(z1))) {
            (Some(a), Some(b)) => (a.y.min(b.y), a.y.max(b.y)),
            (None, Some(b)) => (f64::NEG_INFINITY, b.y),
            (Some(a), None) => (a.y, f64::INFINITY),
            (None, None) => return None,
        };
        Some(Self { lines, rows })
    }

    /// The band's extent in row v (distorted pixels), if the row is inside it.
    fn at(&self, cam: &CameraModel, v: f64, width: usize) -> Option<(f64, f64)> {
        if !(v > self.rows.0 && v < self.rows.1) {
            return None;
        }
        let hi = width as f64 - 0.5;
        let a = crossing(cam, &self.lines.0, v, -0.5, hi)?;
        let b = crossing(cam, &self.lines.1, v, -0.5, hi)?;
        Some((a.min(b), a.max(b)))
    }
}

/// The fraction of pixel i (covering [i − 0.5, i + 0.5]) inside [lo, hi].
fn cover(i: usize, lo: f64, hi: f64) -> f32 {
    let x = i as f64;
    ((x + 0.5).min(hi) - (x - 0.5).max(lo)).clamp(0.0, 1.0) as f32
}

/// Columns a span [lo, hi] touches, clamped to the row.
fn columns(lo: f64, hi: f64, width: usize) -> Option<(usize, usize)> {
    let first = (lo + 0.5).floor().max(0.0) as usize;
    let last = ((hi + 0.5).floor().max(0.0) as usize).min(width - 1);
    (first <= last && hi > -0.5).then_some((first, last))
}

/// A small deterministic generator (xorshift64*), for textures and noise.
#[derive(Debug, Clone)]
struct Rng(u64);

impl Rng {
    fn new(seed: u64) -> Self {
        Self(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1)
    }
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }
    fn unit(&mut self) -> f32 {
        (self.next() >> 40) as f32 / (1u64 << 24) as f32
    }
}

/// Gaussian noise for simulated sensors (deterministic for a seed).
#[derive(Debug, Clone)]
pub struct Gauss(Rng);

impl Gauss {
    pub fn new(seed: u64) -> Self {
        Self(Rng::new(seed))
    }

    /// A standard normal sample (Box–Muller).
    pub fn sample(&mut self) -> f64 {
        let a = f64::from(self.0.unit()).max(1e-9);
        let b = f64::from(self.0.unit());
        (-2.0 * a.ln()).sqrt() * (std::f64::consts::TAU * b).cos()
    }
}

/// A tileable value-noise texture in [0, 1], sampled bilinearly.
struct Tile {
    v: Vec<f32>,
}

impl Tile {
    const N: usize = 256;

    fn new(seed: u64) -> Self {
        let mut rng = Rng::new(seed);
        let raw: Vec<f32> = (0..Self::N * Self::N).map(|_| rng.unit()).collect();
        // Smooth once so neighbouring texels correlate (waves, not salt).
        let n = Self::N;
        let mut v = vec![0.0; n * n];
        for y in 0..n {
            for x in 0..n {
                let mut s = 0.0;
                for (dx, dy) in [(0, 0), (1, 0), (n - 1, 0), (0, 1), (0, n - 1)] {
                    s += raw[((y + dy) % n) * n + (x + dx) % n];
                }
                v[y * n + x] = s / 5.0;
            }
        }
        let (lo, hi) = v.iter().fold((f32::MAX, f32::MIN), |(a, b), &x| (a.min(x), b.max(x)));
        for x in &mut v {
            *x = (*x - lo) / (hi - lo).max(1e-6);
        }
        Self { v }
    }

    fn sample(&self, x: f64, y: f64) -> f32 {
        let n = Self::N as f64;
        let (fx, fy) = (x.rem_euclid(n), y.rem_euclid(n));
        let (x0, y0) = (fx as usize % Self::N, fy as usize % Self::N);
        let (x1, y1) = ((x0 + 1) % Self::N, (y0 + 1) % Self::N);
        let (tx, ty) = ((fx - fx.floor()) as f32, (fy - fy.floor()) as f32);
        let at = |x: usize, y: usize| self.v[y * Self::N + x];
        let top = at(x0, y0) + (at(x1, y0) - at(x0, y0)) * tx;
        let bottom = at(x0, y1) + (at(x1, y1) - at(x0, y1)) * tx;
        top + (bottom - top) * ty
    }
}

/// Renders the noise-free image of camera `cam` into `out` (row-major, `width` floats a row).
/// Returns `false` when the camera cannot see the pile.
pub fn render_clean(scene: &Scene, cam: &CameraModel, global_from_hull: &Mat3, out: &mut [f32]) -> bool {
    let (w, h) = (cam.intrinsics.width as usize, cam.intrinsics.height as usize);
    if w == 0 || out.len() < w * h {
        return false;
    }
    let look = &scene.look;
    let hull_from_global = global_from_hull.transpose();
    let base = hull_from_global * scene.pile_base_global_mm;
    let axis = hull_from_global * scene.axis_global;
    let r_gc = global_from_hull * cam.cam_from_hull.transpose();
    let centre_g = global_from_hull * cam.centre_in_hull_mm();
    let k = &cam.intrinsics;
    let tile = Tile::new(look.seed);
    let (sl, cl) = look.light_elevation_deg.to_radians().sin_cos();
    let (sa, ca) = look.light_azimuth_deg.to_radians().sin_cos();
    let light = Vec3::new(cl * ca, cl * sa, sl);
    // The horizontal directions that shade the cylinder: towards the camera and to its right.
    let to_cam = {
        let d = centre_g - scene.pile_base_global_mm;
        Vec3::new(d.x, d.y, 0.0).try_normalize(1e-9).unwrap_or_else(Vec3::x)
    };
    let right = Vec3::new(-to_cam.y, to_cam.x, 0.0) * -1.0;
    let shade_at = |s: f64| -> f32 {
        let s = s.clamp(-1.0, 1.0);
        let n = to_cam * (1.0 - s * s).sqrt() + right * s;
        let lam = n.dot(&light).max(0.0) as f32;
        scene.albedo * (look.ambient + (1.0 - look.ambient) * lam)
    };
    let pile = Band::of_cylinder(cam, &base, &axis, scene.pile_radius_mm, 0.0, scene.pile_top_mm);
    let rings: Vec<(Band, f32)> = scene
        .occluders
        .iter()
        .filter_map(|o| match *o {
            Occluder::Ring { height_mm, thickness_mm, radius_mm, shade } => {
                Band::of_cylinder(cam, &base, &axis, radius_mm, height_mm, height_mm + thickness_mm).map(|b| (b, shade))
            }
            Occluder::Platform { .. } => None,
        })
        .collect();
    let platforms: Vec<(f64, f64, f64, f32)> = scene
        .occluders
        .iter()
        .filter_map(|o| match *o {
            Occluder::Platform { height_mm, half_width_mm, shade } => {
                let top = cam.project(&(base + axis * (height_mm / axis.z.max(1e-9))))?;
                let dist = (base - cam.centre_in_hull_mm()).norm();
                Some((top.y, top.x, k.fx * half_width_mm / dist, shade))
            }
            Occluder::Ring { .. } => None,
        })
        .collect();
    // Height along the pile of a row, for weld seams (linear between the base and top rows).
    let base_row = cam.project(&base).map(|p| p.y);
    let top_row = cam.project(&(base + axis * (scene.pile_top_mm / axis.z.max(1e-9)))).map(|p| p.y);

    let du = r_gc * Vec3::new(1.0 / k.fx, 0.0, 0.0);
    let mut visible = false;
    for (v, row) in out.chunks_mut(w).take(h).enumerate() {
        let vf = v as f64;
        // Background: sky above the horizon, textured sea below (pinhole rays: texture only).
        let d0 = r_gc * Vec3::new(-k.cx / k.fx, (vf - k.cy) / k.fy, 1.0);
        for (u, px) in row.iter_mut().enumerate() {
            let d = d0 + du * u as f64;
            *px = if d.z > 0.0 {
                look.sky - look.sky_gradient * (d.z / d.norm()) as f32
            } else if centre_g.z > 0.0 {
                let t = -centre_g.z / d.z;
                let (x, y) = (centre_g.x + t * d.x, centre_g.y + t * d.y);
                let waves = tile.sample(x / 2500.0, y / 900.0);
                let mut val = look.sea + look.sea_texture * (waves - 0.5) * 2.0;
                if look.glare > 0.0 {
                    let g = tile.sample(x / 700.0 + 91.0, y / 300.0 + 37.0);
                    let threshold = 1.0 - look.glare_share;
                    if g > threshold {
                        val += look.glare * (g - threshold) / look.glare_share.max(1e-6);
                    }
                }
                val
            } else {
                look.sea
            };
        }
        if let Some((ul, ur)) = pile.as_ref().and_then(|b| b.at(cam, vf, w)) {
            if let Some((first, last)) = columns(ul, ur, w) {
                visible = true;
                let (uc, hw) = (0.5 * (ul + ur), 0.5 * (ur - ul));
                let weld = match (base_row, top_row) {
                    (Some(b), Some(t)) if look.weld_spacing_mm > 0.0 && (t - b).abs() > 1.0 => {
                        let z = (vf - b) / (t - b) * scene.pile_top_mm;
                        if z.rem_euclid(look.weld_spacing_mm) < 25.0 {
                            0.85
                        } else {
                            1.0
                        }
                    }
                    _ => 1.0,
                };
                for (i, px) in row.iter_mut().enumerate().take(last + 1).skip(first) {
                    let c = cover(i, ul, ur);
                    let val = shade_at((i as f64 - uc) / hw) * weld;
                    *px += (val - *px) * c;
                }
            }
        }
        for (ring, shade) in &rings {
            if let Some((first, last, lo, hi)) =
                ring.at(cam, vf, w).and_then(|(lo, hi)| columns(lo, hi, w).map(|c| (c.0, c.1, lo, hi)))
            {
                let uc = 0.5 * (lo + hi);
                for (i, px) in row.iter_mut().enumerate().take(last + 1).skip(first) {
                    let s = (i as f64 - uc) / (0.5 * (hi - lo));
                    let val = shade * (0.7 + 0.3 * shade_at(s) / scene.albedo.max(1.0));
                    *px += (val - *px) * cover(i, lo, hi);
                }
            }
        }
        for &(top, uc, half, shade) in &platforms {
            if vf > top {
                if let Some((first, last)) = columns(uc - half, uc + half, w) {
                    for (i, px) in row.iter_mut().enumerate().take(last + 1).skip(first) {
                        *px += (shade - *px) * cover(i, uc - half, uc + half);
                    }
                }
            }
        }
    }
    if look.blur_sigma_px > 0.0 {
        gaussian_blur(&mut out[..w * h], w, h, look.blur_sigma_px);
    }
    if look.vignetting > 0.0 {
        let (cx, cy) = (w as f32 / 2.0, h as f32 / 2.0);
        let r2max = cx * cx + cy * cy;
        for (v, row) in out.chunks_mut(w).take(h).enumerate() {
            let dy = v as f32 - cy;
            for (u, px) in row.iter_mut().enumerate() {
                let dx = u as f32 - cx;
                *px *= 1.0 - look.vignetting * (dx * dx + dy * dy) / r2max;
            }
        }
    }
    visible
}

/// Separable Gaussian blur in place (edges clamp).
pub fn gaussian_blur(img: &mut [f32], w: usize, h: usize, sigma: f32) {
    let radius = (3.0 * sigma).ceil() as usize;
    let mut kernel: Vec<f32> = (0..=2 * radius)
        .map(|i| {
            let x = i as f32 - radius as f32;
            (-0.5 * x * x / (sigma * sigma)).exp()
        })
        .collect();
    let sum: f32 = kernel.iter().sum();
    kernel.iter_mut().for_each(|k| *k /= sum);
    let mut line = vec![0.0f32; w.max(h) + 2 * radius];
    // Rows.
    for row in img.chunks_mut(w).take(h) {
        for (i, x) in line.iter_mut().enumerate().take(w + 2 * radius) {
            *x = row[i.saturating_sub(radius).min(w - 1)];
        }
        for (u, px) in row.iter_mut().enumerate() {
            *px = kernel.iter().zip(&line[u..]).map(|(k, x)| k * x).sum();
        }
    }
    // Columns, a row at a time so memory is read in order.
    let src = img.to_vec();
    for v in 0..h {
        let dst = &mut img[v * w..(v + 1) * w];
        dst.fill(0.0);
        for (j, k) in kernel.iter().enumerate() {
            let sv = (v + j).saturating_sub(radius).min(h - 1);
            for (d, s) in dst.iter_mut().zip(&src[sv * w..(sv + 1) * w]) {
                *d += k * s;
            }
        }
    }
}

/// Standard normal samples, looked up by random index: fast enough for 8 Mpx per frame.
struct NoiseTable(Vec<f32>);

impl NoiseTable {
    fn new() -> Self {
        let mut rng = Rng::new(0x5EED);
        let mut v = Vec::with_capacity(1 << 16);
        while v.len() < 1 << 16 {
            // Box–Muller.
            let (a, b) = (rng.unit().max(1e-7), rng.unit());
            let r = (-2.0 * a.ln()).sqrt();
            let t = std::f32::consts::TAU * b;
            v.push(r * t.cos());
            v.push(r * t.sin());
        }
        Self(v)
    }
}

/// Renders frames of one camera: keeps the noise-free image while the pose is unchanged and
/// adds fresh sensor noise to every frame.
pub struct Renderer {
    clean: Vec<f32>,
    /// `clean` quantised, for scenes without noise (a frame is then one copy).
    clean_u8: Vec<u8>,
    key: Option<(usize, [u64; 9])>,
    visible: bool,
    noise: NoiseTable,
}

impl Default for Renderer {
    fn default() -> Self {
        Self::new()
    }
}

impl std::fmt::Debug for Renderer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Renderer").field("cached", &self.key.is_some()).finish()
    }
}

impl Renderer {
    pub fn new() -> Self {
        Self { clean: Vec::new(), clean_u8: Vec::new(), key: None, visible: false, noise: NoiseTable::new() }
    }

    /// Renders frame `frame_seq` of camera `camera` (its index, for the noise stream) into `out`
    /// (8-bit grey, `stride` bytes per row). Returns `false` when the pile is not in view or
    /// `out` is too small.
    #[allow(clippy::too_many_arguments)] // each is a distinct input of one frame; a struct would only rename them
    pub fn render(
        &mut self,
        scene: &Scene,
        cam: &CameraModel,
        camera: usize,
        global_from_hull: &Mat3,
        frame_seq: u64,
        out: &mut [u8],
        stride: usize,
    ) -> bool {
        let (w, h) = (cam.intrinsics.width as usize, cam.intrinsics.height as usize);
        if stride < w || h == 0 || out.len() < stride * (h - 1) + w {
            return false;
        }
        let mut bits = [0u64; 9];
        for (b, v) in bits.iter_mut().zip(global_from_hull.transpose().as_slice()) {
            *b = v.to_bits();
        }
        if self.key != Some((camera, bits)) || self.clean.len() != w * h {
            self.clean.resize(w * h, 0.0);
            self.visible = render_clean(scene, cam, global_from_hull, &mut self.clean);
            self.key = Some((camera, bits));
            // `as u8` saturates: with + 0.5 it rounds and clamps, and vectorises.
            self.clean_u8 = self.clean.iter().map(|&x| (x + 0.5) as u8).collect();
        }
        let sigma = scene.look.noise_sigma;
        let mut rng = Rng::new(scene.look.seed ^ (frame_seq.wrapping_mul(0x1000_0001)) ^ ((camera as u64) << 56));
        for (v, dst) in out.chunks_mut(stride).take(h).enumerate() {
            let row = v * w..(v + 1) * w;
            if sigma > 0.0 {
                for (d, s) in dst.iter_mut().zip(&self.clean[row]) {
                    let n = self.noise.0[(rng.next() >> 48) as usize];
                    *d = (s + sigma * n + 0.5) as u8;
                }
            } else {
                dst[..w].copy_from_slice(&self.clean_u8[row]);
            }
        }
        self.visible
    }
}

/// One noise-free 8-bit frame (tests and simple uses; nodes keep a [`Renderer`]).
pub fn render_gray(scene: &Scene, cam: &CameraModel, global_from_hull: &Mat3, out: &mut [u8], stride: usize) -> bool {
    let mut clean = vec![0.0f32; cam.intrinsics.width as usize * cam.intrinsics.height as usize];
    let visible = render_clean(scene, cam, global_from_hull, &mut clean);
    let w = cam.intrinsics.width as usize;
    for (dst, src) in out.chunks_mut(stride).zip(clean.chunks(w)) {
        for (d, s) in dst.iter_mut().zip(src) {
            *d = s.round().clamp(0.0, 255.0) as u8;
        }
    }
    visible
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::SceneToml;

    pub(crate) fn default_scene() -> Scene {
        let t: SceneToml = toml::from_str(
            r#"
            pile_diameter_mm = 5000.0
            pile_top_mm = 25000.0
            inclination_deg = 0.5
            azimuth_deg = 30.0
            [layout]
            distance_s_mm = 30000.0
            axis_angle_deg = 90.0
            [camera]
            width = 2048
            height = 4096
            fx = 7360.27
            fy = 7359.57
            cx = 1043.91
            cy = 2071.70
            "#,
        )
        .unwrap();
        Scene::from_toml(&t).unwrap()
    }

    #[test]
    fn renders_a_pile_band_with_the_expected_width() {
        let scene = default_scene();
        let cam = &scene.cameras[0].model;
        let (w, h) = (cam.intrinsics.width as usize, cam.intrinsics.height as usize);
        let mut img = vec![0u8; w * h];
        assert!(render_gray(&scene, cam, &scene.global_from_hull(), &mut img, w));
        // Mid row: count pile-coloured pixels. 5 m at ~42.4 m with f = 7360 px: ~868 px.
        let row = &img[2000 * w..2001 * w];
        let pile = row.iter().filter(|&&p| p == 140).count();
        assert!((850..890).contains(&pile), "pile width {pile} px");
    }

    #[test]
    fn blur_keeps_the_mean_and_noise_has_its_sigma() {
        let (w, h) = (64, 32);
        let mut img: Vec<f32> = (0..w * h).map(|i| if i % w < 30 { 50.0 } else { 200.0 }).collect();
        let before: f32 = img.iter().sum();
        gaussian_blur(&mut img, w, h, 1.5);
        let after: f32 = img.iter().sum();
        assert!((before - after).abs() / before < 1e-3);
        // The step's half-level stays where it was: blur is symmetric.
        let row = &img[10 * w..11 * w];
        assert!((row[29] + row[30]) / 2.0 - 125.0 < 1.0);
        let t = NoiseTable::new();
        let n = t.0.len() as f32;
        let mean = t.0.iter().sum::<f32>() / n;
        let var = t.0.iter().map(|x| (x - mean).powi(2)).sum::<f32>() / n;
        assert!(mean.abs() < 0.02 && (var.sqrt() - 1.0).abs() < 0.02, "mean {mean}, sd {}", var.sqrt());
    }
}
