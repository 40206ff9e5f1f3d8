//! The renderer: one camera's view of the scene, grey, RGB or a Bayer mosaic.
//!
//! Geometry is exact where the truth depends on it: the pile's silhouette edges are the images
//! of the two planes through the camera that are tangent to the cylinder, solved on the
//! distorted image row by row, and each edge pixel is covered by exactly the fraction of its width
//! that lies inside the silhouette (area sampling; or its centre decides, with point sampling).
//! Everything else is made to look like the sea and need not be exact: shaded and banded paint,
//! sky and textured sea with glints, haze, gripper rings and a hammer's sleeve, the platform,
//! hanging wires, far turbines, spray, weld seams.
//!
//! Image formation follows a camera: linear light, a point-spread function (Gaussian, defocus
//! disc, motion line, a one-sided coma tail), vignetting, sensor noise, the tone curve (gamma),
//! 8-bit quantisation, then a Bayer mosaic or JPEG compression.
//!
//! The noise-free image depends only on the pose, so [`Renderer`] keeps it while the pose stays
//! and only adds fresh noise (and the steps after it) per frame.

use crate::scene::{luma, Occluder, Output, Paint, Scene};
use plumb_model::camera::CameraModel;
use plumb_model::{Mat3, Vec3};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};

/// A line `ℓ·(u, v, 1) = 0` in undistorted pixels.
type Line = Vec3;

/// The image line (undistorted pixels) of a hull-frame plane through the camera: `K⁻ᵀ·R·n`.
pub fn image_line_of_plane(cam: &CameraModel, normal_hull: &Vec3) -> Option<Line> {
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

/// The true silhouette edge lines of the pile in camera `cam` (undistorted pixels, as
/// `a·u + b·v + c = 0`), left then right by their column at the image's middle row.
pub fn true_edge_lines(scene: &Scene, cam: &CameraModel, global_from_hull: &Mat3) -> Option<[Line; 2]> {
    let hull_from_global = global_from_hull.transpose();
    let base = hull_from_global * scene.pile_base_global_mm;
    let axis = hull_from_global * scene.axis_global;
    let (n1, n2) = tangent_plane_normals(&cam.centre_in_hull_mm(), &base, &axis, scene.pile_radius_mm)?;
    let (a, b) = (image_line_of_plane(cam, &n1)?, image_line_of_plane(cam, &n2)?);
    let v = f64::from(cam.intrinsics.height) / 2.0;
    let u_at = |l: &Line| -(l.y * v + l.z) / l.x;
    Some(if u_at(&a) <= u_at(&b) { [a, b] } else { [b, a] })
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

/// The fraction of pixel i (covering [i − 0.5, i + 0.5]) inside [lo, hi]; with point sampling,
/// 1 when its centre is inside.
fn cover(i: usize, lo: f64, hi: f64, point: bool) -> f32 {
    let x = i as f64;
    if point {
        return f32::from(u8::from(x >= lo && x < hi));
    }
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

/// A linear RGB image, row-major.
type Rgb = [f32; 3];

fn mix(px: &mut Rgb, to: Rgb, c: f32) {
    for k in 0..3 {
        px[k] += (to[k] - px[k]) * c;
    }
}

/// Haze: the share of light replaced at distance `d_mm` for `haze` at 1 km.
fn haze_at(haze: f32, d_mm: f64) -> f32 {
    if haze <= 0.0 {
        return 0.0;
    }
    1.0 - (1.0 - haze).powf((d_mm / 1e6) as f32)
}

/// A vertical cylinder-like band in the image, per row, of a tapered tower (not exact: far
/// away, a row's cross-section is taken where the axis crosses it).
struct Tower {
    base: Vec3,
    top: Vec3,
    r0: f64,
    r1: f64,
    rows: (f64, f64),
}

impl Tower {
    fn new(cam: &CameraModel, base: Vec3, top: Vec3, r0: f64, r1: f64) -> Option<Self> {
        let (a, b) = (cam.project(&base)?, cam.project(&top)?);
        Some(Self { base, top, r0, r1, rows: (a.y.min(b.y), a.y.max(b.y)) })
    }

    /// Centre column and half-width in row v.
    fn at(&self, cam: &CameraModel, v: f64) -> Option<(f64, f64)> {
        if !(v > self.rows.0 && v < self.rows.1) {
            return None;
        }
        let (mut lo, mut hi) = (0.0f64, 1.0f64);
        let row = |s: f64| cam.project(&(self.base + (self.top - self.base) * s)).map(|p| p.y);
        let down = row(0.0)? > row(1.0)?;
        for _ in 0..30 {
            let m = 0.5 * (lo + hi);
            if (row(m)? > v) == down {
                lo = m;
            } else {
                hi = m;
            }
        }
        let s = 0.5 * (lo + hi);
        let p = self.base + (self.top - self.base) * s;
        let px = cam.project(&p)?;
        let depth = (cam.cam_from_hull * p + cam.t_cam_from_hull_mm).z;
        let r = self.r0 + (self.r1 - self.r0) * s;
        Some((px.x, cam.intrinsics.fx * r / depth.max(1.0)))
    }
}

/// A straight segment in the image with a width (a blade): per row, its span.
struct Stroke {
    a: (f64, f64),
    b: (f64, f64),
    half_width_px: (f64, f64),
}

impl Stroke {
    fn at(&self, v: f64) -> Option<(f64, f64)> {
        let ((ua, va), (ub, vb)) = (self.a, self.b);
        let (lo, hi) = (va.min(vb), va.max(vb));
        let pad = self.half_width_px.0.max(self.half_width_px.1);
        if v < lo - pad || v > hi + pad || (vb - va).abs() < 1e-9 {
            return None;
        }
        let t = ((v - va) / (vb - va)).clamp(0.0, 1.0);
        let u = ua + (ub - ua) * t;
        let w = self.half_width_px.0 + (self.half_width_px.1 - self.half_width_px.0) * t;
        // A slanted stroke covers more of a row; capped for nearly horizontal ones.
        let len = ((ub - ua).powi(2) + (vb - va).powi(2)).sqrt();
        let spread = (len / (vb - va).abs()).min(20.0);
        Some((u - w * spread, u + w * spread))
    }
}

/// Renders the scene's light as it reaches camera `cam` into `out` (row-major, `width` pixels a
/// row, linear RGB), before the optics (see [`optics`], which is linear: it is applied to the
/// planes the output needs). Returns `false` when the camera cannot see the pile.
pub fn render_clean(scene: &Scene, cam: &CameraModel, global_from_hull: &Mat3, out: &mut [Rgb]) -> bool {
    let h = cam.intrinsics.height as usize;
    render_clean_rows(scene, cam, global_from_hull, out, 0..h)
}

/// [`render_clean`] of the rows `rows` only (the others are left as they are): a rolling
/// shutter's band of rows, seen at its own time.
fn render_clean_rows(
    scene: &Scene,
    cam: &CameraModel,
    global_from_hull: &Mat3,
    out: &mut [Rgb],
    rows: std::ops::Range<usize>,
) -> bool {
    let (w, h) = (cam.intrinsics.width as usize, cam.intrinsics.height as usize);
    if w == 0 || out.len() < w * h {
        return false;
    }
    let look = &scene.look;
    let optics = &scene.optics;
    let point = optics.point_sampling;
    let hull_from_global = global_from_hull.transpose();
    let base = hull_from_global * scene.pile_base_global_mm;
    let axis = hull_from_global * scene.axis_global;
    let r_gc = global_from_hull * cam.cam_from_hull.transpose();
    let centre_g = global_from_hull * cam.centre_in_hull_mm();
    let centre_h = cam.centre_in_hull_mm();
    let k = &cam.intrinsics;
    let tile = Tile::new(look.seed);
    let (sl, cl) = look.light_elevation_deg.to_radians().sin_cos();
    let (sa, ca) = look.light_azimuth_deg.to_radians().sin_cos();
    let light = Vec3::new(cl * ca, cl * sa, sl);
    // The horizontal directions that shade the cylinder: towards the camera, and the image's
    // right as the camera sees it (looking along −to_cam with z up: −to_cam × z), so a limb
    // that faces the light is the lit one.
    let to_cam = {
        let d = centre_g - scene.pile_base_global_mm;
        Vec3::new(d.x, d.y, 0.0).try_normalize(1e-9).unwrap_or_else(Vec3::x)
    };
    let right = Vec3::new(-to_cam.y, to_cam.x, 0.0);
    let lambert = |s: f64| -> f32 {
        let s = s.clamp(-1.0, 1.0);
        let n = to_cam * (1.0 - s * s).sqrt() + right * s;
        let lam = n.dot(&light).max(0.0) as f32;
        look.ambient + (1.0 - look.ambient) * lam
    };
    let pile_dist = (base - centre_h).norm();
    let haze_tint = optics.haze_tint;
    let hazed = |c: Rgb, d_mm: f64| -> Rgb {
        let f = haze_at(look.haze, d_mm);
        if f <= 0.0 {
            return c;
        }
        let hz = haze_tint.map(|t| t * look.sky);
        [c[0] + (hz[0] - c[0]) * f, c[1] + (hz[1] - c[1]) * f, c[2] + (hz[2] - c[2]) * f]
    };
    let pile = Band::of_cylinder(cam, &base, &axis, scene.pile_radius_mm, 0.0, scene.pile_top_mm);
    // Rings and sleeves: coaxial cylinders (tilted off the axis when not seated square).
    let rings: Vec<(Band, Paint)> = scene
        .occluders
        .iter()
        .filter_map(|o| match o {
            Occluder::Ring { height_mm, thickness_mm, radius_mm, shade, tint, tilt_deg, tilt_azimuth_deg } => {
                let tint =
                    tint.as_deref().and_then(|t| crate::scene::paint_of(t, "tint").ok()).map_or([1.0; 3], |p| p.tint);
                let (mid, dir) = if *tilt_deg != 0.0 {
                    let tilt_g = plumb_model::PileAngles::axis_from_inclination(*tilt_deg, *tilt_azimuth_deg);
                    let pile_tilt = crate::scene::rotation(
                        Vec3::z().cross(&scene.axis_global).try_normalize(1e-12).unwrap_or_else(Vec3::x),
                        scene.axis_global.z.clamp(-1.0, 1.0).acos(),
                    );
                    (height_mm + thickness_mm / 2.0, hull_from_global * (pile_tilt * tilt_g))
                } else {
                    (height_mm + thickness_mm / 2.0, axis)
                };
                // The ring's centre on the pile's axis; its own axis through it.
                let centre = base + axis * (mid / axis.z.max(1e-9));
                let p0 = centre - dir * (mid / dir.z.max(1e-9));
                Band::of_cylinder(cam, &p0, &dir, *radius_mm, *height_mm, height_mm + thickness_mm)
                    .map(|b| (b, Paint { level: *shade, tint }))
            }
            _ => None,
        })
        .collect();
    let platforms: Vec<(f64, f64, f64, f32)> = scene
        .occluders
        .iter()
        .filter_map(|o| match *o {
            Occluder::Platform { height_mm, half_width_mm, shade } => {
                let top = cam.project(&(base + axis * (height_mm / axis.z.max(1e-9))))?;
                Some((top.y, top.x, k.fx * half_width_mm / pile_dist, shade))
            }
            _ => None,
        })
        .collect();
    // Wires hang plumb: in front of the pile or behind it, as the camera sees them.
    let up = hull_from_global * Vec3::z();
    let mut wires_front: Vec<(Band, f32, f64)> = Vec::new();
    let mut wires_behind: Vec<(Band, f32, f64)> = Vec::new();
    for o in &scene.occluders {
        if let Occluder::Wire { offset_mm, diameter_mm, bottom_mm, top_mm, shade } = *o {
            let at = hull_from_global * (scene.pile_base_global_mm + Vec3::new(offset_mm[0], offset_mm[1], 0.0));
            if let Some(b) = Band::of_cylinder(cam, &at, &up, diameter_mm / 2.0, bottom_mm, top_mm) {
                let d = (at - centre_h).norm();
                if d < pile_dist { &mut wires_front } else { &mut wires_behind }.push((b, shade, d));
            }
        }
    }
    // Far turbines: tapered towers, nacelles and blades (drawn behind everything else).
    let mut towers: Vec<(Tower, Rgb)> = Vec::new();
    let mut strokes: Vec<(Stroke, Rgb)> = Vec::new();
    for o in &scene.occluders {
        if let Occluder::Turbine { offset_mm, height_mm, base_radius_mm, top_radius_mm, shade, blade_mm, rotor_deg } =
            *o
        {
            let foot_g = scene.pile_base_global_mm + Vec3::new(offset_mm[0], offset_mm[1], 0.0);
            let (foot, top) = (hull_from_global * foot_g, hull_from_global * (foot_g + Vec3::z() * height_mm));
            let d = (foot - centre_h).norm();
            let c = hazed([shade; 3], d);
            if let Some(t) = Tower::new(cam, foot, top, base_radius_mm, top_radius_mm) {
                towers.push((t, c));
            }
            if blade_mm > 0.0 {
                // The rotor faces the camera: blades in the plane of "up" and the horizontal
                // across the line of sight.
                let los = (foot_g - centre_g).try_normalize(1e-9).unwrap_or_else(Vec3::y);
                let across = Vec3::z().cross(&los).try_normalize(1e-9).unwrap_or_else(Vec3::x);
                let hub_g = foot_g + Vec3::z() * height_mm - los * (2.0 * top_radius_mm);
                let hub = cam.project(&(hull_from_global * hub_g));
                for i in 0..3 {
                    let ang = (rotor_deg + 120.0 * f64::from(i)).to_radians();
                    let tip_g = hub_g + (Vec3::z() * ang.cos() + across * ang.sin()) * blade_mm;
                    let (Some(a), Some(b)) = (hub, cam.project(&(hull_from_global * tip_g))) else { continue };
                    let px_per_mm = k.fx / d.max(1.0);
                    strokes.push((
                        Stroke { a: (a.x, a.y), b: (b.x, b.y), half_width_px: (1500.0 * px_per_mm, 400.0 * px_per_mm) },
                        c,
                    ));
                }
                if let Some(a) = hub {
                    let half = 5000.0 * k.fx / d.max(1.0);
                    strokes.push((
                        Stroke {
                            a: (a.x - half, a.y),
                            b: (a.x + half, a.y + 1e-3),
                            half_width_px: (half * 0.35, half * 0.35),
                        },
                        c,
                    ));
                }
            }
        }
    }
    // Spray at the pile's foot: soft white blobs in front of it.
    let mut spray: Vec<(f64, f64, f64, f32)> = Vec::new();
    if look.spray > 0.0 {
        let mut rng = Rng::new(look.seed ^ 0x5B4A);
        let n = (look.spray * 120.0).ceil() as usize;
        for _ in 0..n {
            let along = (f64::from(rng.unit()) - 0.5) * 4.0 * scene.pile_radius_mm;
            let up_mm = f64::from(rng.unit()).powi(2) * 4000.0;
            let radius = 200.0 + 600.0 * f64::from(rng.unit());
            let toward = (centre_g - scene.pile_base_global_mm).try_normalize(1e-9).unwrap_or_else(Vec3::y);
            let side = Vec3::z().cross(&toward).try_normalize(1e-9).unwrap_or_else(Vec3::x);
            let p_g =
                scene.pile_base_global_mm + toward * (scene.pile_radius_mm * 1.3) + side * along + Vec3::z() * up_mm;
            let p = hull_from_global * p_g;
            if let Some(px) = cam.project(&p) {
                let d = (p - centre_h).norm();
                spray.push((px.x, px.y, k.fx * radius / d.max(1.0), 0.25 + 0.45 * rng.unit()));
            }
        }
    }
    // Height along the pile of a row, for weld seams and bands (linear between the base and
    // top rows).
    let base_row = cam.project(&base).map(|p| p.y);
    let top_row = cam.project(&(base + axis * (scene.pile_top_mm / axis.z.max(1e-9)))).map(|p| p.y);
    let sky_tint = optics.sky_tint;
    let sea_tint = optics.sea_tint;

    let du = r_gc * Vec3::new(1.0 / k.fx, 0.0, 0.0);
    let mut visible = false;
    let draw = |row: &mut [Rgb], lo: f64, hi: f64, colour: &dyn Fn(usize) -> Rgb| {
        if let Some((first, last)) = columns(lo, hi, w) {
            for (i, px) in row.iter_mut().enumerate().take(last + 1).skip(first) {
                let c = cover(i, lo, hi, point);
                if c > 0.0 {
                    mix(px, colour(i), c);
                }
            }
        }
    };
    for (v, row) in out.chunks_mut(w).take(h).enumerate().take(rows.end).skip(rows.start) {
        let vf = v as f64;
        // Background: sky above the horizon, textured sea below (pinhole rays: texture only).
        let d0 = r_gc * Vec3::new(-k.cx / k.fx, (vf - k.cy) / k.fy, 1.0);
        for (u, px) in row.iter_mut().enumerate() {
            let d = d0 + du * u as f64;
            *px = if d.z > 0.0 {
                let level = look.sky - look.sky_gradient * (d.z / d.norm()) as f32;
                sky_tint.map(|t| t * level)
            } else if centre_g.z > 0.0 {
                let t = -centre_g.z / d.z;
                let (x, y) = (centre_g.x + t * d.x, centre_g.y + t * d.y);
                let waves = tile.sample(x / 2500.0, y / 900.0);
                let level = look.sea + look.sea_texture * (waves - 0.5) * 2.0;
                let mut c = sea_tint.map(|t| t * level);
                if look.glare > 0.0 {
                    let g = tile.sample(x / 700.0 + 91.0, y / 300.0 + 37.0);
                    let threshold = 1.0 - look.glare_share;
                    if g > threshold {
                        let add = look.glare * (g - threshold) / look.glare_share.max(1e-6);
                        c = c.map(|x| x + add);
                    }
                }
                hazed(c, t * d.norm())
            } else {
                sea_tint.map(|t| t * look.sea)
            };
        }
        for (tower, c) in &towers {
            if let Some((uc, hw)) = tower.at(cam, vf) {
                draw(row, uc - hw, uc + hw, &|_| *c);
            }
        }
        for (stroke, c) in &strokes {
            if let Some((lo, hi)) = stroke.at(vf) {
                draw(row, lo, hi, &|_| *c);
            }
        }
        for (wire, shade, d) in &wires_behind {
            if let Some((lo, hi)) = wire.at(cam, vf, w) {
                let c = hazed([*shade; 3], *d);
                draw(row, lo, hi, &|_| c);
            }
        }
        if let Some((ul, ur)) = pile.as_ref().and_then(|b| b.at(cam, vf, w)) {
            if columns(ul, ur, w).is_some() {
                visible = true;
                let (uc, hw) = (0.5 * (ul + ur), 0.5 * (ur - ul));
                let z = match (base_row, top_row) {
                    (Some(b), Some(t)) if (t - b).abs() > 1.0 => Some((vf - b) / (t - b) * scene.pile_top_mm),
                    _ => None,
                };
                let weld = match z {
                    Some(z) if look.weld_spacing_mm > 0.0 && z.rem_euclid(look.weld_spacing_mm) < 25.0 => 0.85,
                    _ => 1.0,
                };
                let paint = z
                    .and_then(|z| optics.bands.iter().find(|(a, b, _)| z >= *a && z < *b).map(|(_, _, p)| *p))
                    .unwrap_or(optics.paint);
                let rgb = paint.rgb();
                draw(row, ul, ur, &|i| {
                    let f = lambert((i as f64 - uc) / hw) * weld;
                    hazed(rgb.map(|c| c * f), pile_dist)
                });
            }
        }
        for (ring, paint) in &rings {
            if let Some((lo, hi)) = ring.at(cam, vf, w) {
                let uc = 0.5 * (lo + hi);
                let rgb = paint.rgb();
                draw(row, lo, hi, &|i| {
                    let f = 0.7 + 0.3 * lambert((i as f64 - uc) / (0.5 * (hi - lo)));
                    hazed(rgb.map(|c| c * f), pile_dist)
                });
            }
        }
        for &(top, uc, half, shade) in &platforms {
            if vf > top {
                draw(row, uc - half, uc + half, &|_| [shade; 3]);
            }
        }
        for (wire, shade, d) in &wires_front {
            if let Some((lo, hi)) = wire.at(cam, vf, w) {
                let c = hazed([*shade; 3], *d);
                draw(row, lo, hi, &|_| c);
            }
        }
        for &(su, sv, r, alpha) in &spray {
            let dy = vf - sv;
            if dy.abs() < r {
                let half = (r * r - dy * dy).sqrt();
                if let Some((first, last)) = columns(su - half, su + half, w) {
                    for (i, px) in row.iter_mut().enumerate().take(last + 1).skip(first) {
                        let q = (((i as f64 - su).powi(2) + dy * dy).sqrt() / r) as f32;
                        mix(px, [235.0; 3], alpha * (1.0 - q * q).max(0.0));
                    }
                }
            }
        }
    }
    visible
}

/// The point-spread function of the look as a small kernel (defocus disc, motion line, coma
/// tail, convolved together), or `None` when there is none beyond the Gaussian.
fn psf_kernel(scene: &Scene) -> Option<(Vec<f32>, usize)> {
    let look = &scene.look;
    let parts = [look.defocus_radius_px, look.motion_px, look.coma_px];
    if parts.iter().all(|p| *p <= 0.0) {
        return None;
    }
    let radius = (look.defocus_radius_px + look.motion_px / 2.0 + 4.0 * look.coma_px).ceil() as usize + 1;
    let n = 2 * radius + 1;
    let mut k = vec![0.0f32; n * n];
    k[radius * n + radius] = 1.0;
    let conv = |k: &[f32], part: &[(f32, f32, f32)]| -> Vec<f32> {
        // `part`: weighted sub-pixel offsets, splatted bilinearly.
        let mut out = vec![0.0f32; n * n];
        for y in 0..n {
            for x in 0..n {
                let v = k[y * n + x];
                if v == 0.0 {
                    continue;
                }
                for &(dx, dy, wgt) in part {
                    let (fx, fy) = (x as f32 + dx, y as f32 + dy);
                    let (x0, y0) = (fx.floor(), fy.floor());
                    let (tx, ty) = (fx - x0, fy - y0);
                    for (ox, oy, ww) in [
                        (0, 0, (1.0 - tx) * (1.0 - ty)),
                        (1, 0, tx * (1.0 - ty)),
                        (0, 1, (1.0 - tx) * ty),
                        (1, 1, tx * ty),
                    ] {
                        let (xx, yy) = (x0 as i64 + ox, y0 as i64 + oy);
                        if xx >= 0 && yy >= 0 && (xx as usize) < n && (yy as usize) < n {
                            out[yy as usize * n + xx as usize] += v * wgt * ww;
                        }
                    }
                }
            }
        }
        out
    };
    if look.defocus_radius_px > 0.0 {
        let r = look.defocus_radius_px;
        let mut part = Vec::new();
        let steps = 8;
        let span = r.ceil() as i32;
        for y in -span * steps..=span * steps {
            for x in -span * steps..=span * steps {
                let (fx, fy) = (x as f32 / steps as f32, y as f32 / steps as f32);
                if fx * fx + fy * fy <= r * r {
                    part.push((fx, fy, 1.0));
                }
            }
        }
        let total = part.len() as f32;
        part.iter_mut().for_each(|p| p.2 /= total);
        k = conv(&k, &part);
    }
    if look.motion_px > 0.0 {
        let (s, c) = look.motion_angle_deg.to_radians().sin_cos();
        let m = (look.motion_px * 8.0).ceil() as i32;
        let part: Vec<(f32, f32, f32)> = (0..=m)
            .map(|i| {
                let t = look.motion_px * (i as f32 / m as f32 - 0.5);
                (t * c, t * s, 1.0 / (m + 1) as f32)
            })
            .collect();
        k = conv(&k, &part);
    }
    if look.coma_px > 0.0 {
        let (s, c) = look.coma_angle_deg.to_radians().sin_cos();
        let m = (look.coma_px * 4.0 * 8.0).ceil() as i32;
        let mut part: Vec<(f32, f32, f32)> = (0..=m)
            .map(|i| {
                let t = 4.0 * look.coma_px * i as f32 / m as f32;
                (t * c, t * s, (-t / look.coma_px).exp())
            })
            .collect();
        let total: f32 = part.iter().map(|p| p.2).sum();
        part.iter_mut().for_each(|p| p.2 /= total);
        k = conv(&k, &part);
    }
    Some((k, n))
}

/// The optics after the scene's light: the look's point-spread function (its kernel, 2-D on
/// two threads, then the Gaussian, separable) and vignetting, on one linear plane.
fn optics(scene: &Scene, plane: &mut [f32], w: usize, h: usize) {
    if let Some((kernel, n)) = psf_kernel(scene) {
        let src = plane.to_vec();
        let r = n / 2;
        let taps: Vec<(i64, i64, f32)> = kernel
            .iter()
            .enumerate()
            .filter(|(_, k)| **k > 1e-5)
            .map(|(i, k)| ((i % n) as i64 - r as i64, (i / n) as i64 - r as i64, *k))
            .collect();
        let half = h / 2 * w;
        let (top, bottom) = plane.split_at_mut(half.min(plane.len()));
        let work = |rows: &mut [f32], first_row: usize| {
            for (j, row) in rows.chunks_mut(w).enumerate() {
                let v = (first_row + j) as i64;
                row.fill(0.0);
                for &(dx, dy, k) in &taps {
                    // out(u, v) += k · in(u − dx, v − dy), clamped at the borders.
                    let sv = (v - dy).clamp(0, h as i64 - 1) as usize;
                    let srow = &src[sv * w..(sv + 1) * w];
                    for (u, px) in row.iter_mut().enumerate() {
                        let su = (u as i64 - dx).clamp(0, w as i64 - 1) as usize;
                        *px += k * srow[su];
                    }
                }
            }
        };
        std::thread::scope(|sc| {
            sc.spawn(|| work(top, 0));
            work(bottom, h / 2);
        });
    }
    if scene.look.blur_sigma_px > 0.0 {
        gaussian_blur(plane, w, h, scene.look.blur_sigma_px);
    }
    let vignetting = scene.look.vignetting;
    if vignetting > 0.0 {
        let (cx, cy) = (w as f32 / 2.0, h as f32 / 2.0);
        let r2max = cx * cx + cy * cy;
        for (v, row) in plane.chunks_mut(w).take(h).enumerate() {
            let dy = v as f32 - cy;
            for (u, px) in row.iter_mut().enumerate() {
                let dx = u as f32 - cx;
                *px *= 1.0 - vignetting * (dx * dx + dy * dy) / r2max;
            }
        }
    }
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

/// The tone curve as a table over linear levels in quarter grey levels (0–255 → 0–1020, and
/// beyond saturates): `out = 255·(in/255)^(1/gamma)`, rounded to 8 bits.
fn tone_table(gamma: f32) -> Vec<u8> {
    (0..=1024)
        .map(|i| {
            let x = (i as f32 / 4.0 / 255.0).clamp(0.0, 1.0);
            (255.0 * x.powf(1.0 / gamma) + 0.5) as u8
        })
        .collect()
}

/// Renders frames of one camera: keeps the noise-free image while the pose is unchanged and
/// adds fresh sensor noise to every frame, then the tone curve, quantisation, and a Bayer
/// mosaic or JPEG.
pub struct Renderer {
    /// The noise-free linear image after the optics: its luma for grey output, else R, G, B.
    planes: Vec<Vec<f32>>,
    key: Option<(usize, Vec<u64>)>,
    visible: bool,
    noise: NoiseTable,
    tone: Vec<u8>,
    /// The last frame's JPEG file, when the look compresses (empty otherwise).
    jpeg: Vec<u8>,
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

/// Sub-frames averaged over an exposure (a moving vessel blurs the frame).
const EXPOSURE_SAMPLES: usize = 5;

impl Renderer {
    pub fn new() -> Self {
        Self {
            planes: Vec::new(),
            key: None,
            visible: false,
            noise: NoiseTable::new(),
            tone: Vec::new(),
            jpeg: Vec::new(),
        }
    }

    /// The JPEG file of the last frame rendered, when the look compresses: what a camera or
    /// recorder that compresses would have written (`plumb sim record` writes it as it is).
    pub fn last_jpeg(&self) -> Option<&[u8]> {
        (!self.jpeg.is_empty()).then_some(&self.jpeg[..])
    }

    /// Renders frame `frame_seq` of camera `camera` (its index, for the noise stream) at `t_s`
    /// seconds into the scene's motion (its exposure mid-time) into `out`, in the look's output
    /// format (`stride` bytes per row). Returns `false` when the pile is not in view or `out`
    /// is too small.
    #[allow(clippy::too_many_arguments)] // each is a distinct input of one frame; a struct would only rename them
    pub fn render(
        &mut self,
        scene: &Scene,
        cam: &CameraModel,
        camera: usize,
        t_s: f64,
        frame_seq: u64,
        out: &mut [u8],
        stride: usize,
    ) -> bool {
        let (w, h) = (cam.intrinsics.width as usize, cam.intrinsics.height as usize);
        let output = scene.optics.output;
        let bpp = output.bytes_per_pixel();
        if stride < w * bpp || h == 0 || out.len() < stride * (h - 1) + w * bpp {
            return false;
        }
        // The poses over the exposure (one when the vessel is still or the exposure is short),
        // per band of rows of a rolling shutter (one band for a global shutter): band k's rows
        // are exposed `((k + ½)/bands − ½)·readout` from the frame's time.
        let moving = scene.moves();
        let bands = if scene.look.readout_ms > 0.0 && moving { SHUTTER_BANDS.min(h.max(1)) } else { 1 };
        let band_poses: Vec<Vec<Mat3>> = (0..bands)
            .map(|b| {
                let t = t_s + scene.look.readout_ms / 1e3 * ((b as f64 + 0.5) / bands as f64 - 0.5);
                let times: Vec<f64> = if scene.look.exposure_ms > 0.0 && moving {
                    let e = scene.look.exposure_ms / 1e3;
                    (0..EXPOSURE_SAMPLES).map(|i| t + e * ((i as f64 + 0.5) / EXPOSURE_SAMPLES as f64 - 0.5)).collect()
                } else {
                    vec![t]
                };
                times.iter().map(|t| scene.vessel_at(*t).global_from_hull()).collect()
            })
            .collect();
        let bits: Vec<u64> =
            band_poses.iter().flatten().flat_map(|p| p.as_slice().iter().map(|v| v.to_bits())).collect();
        if self.key.as_ref() != Some(&(camera, bits.clone())) || self.planes.first().is_none_or(|p| p.len() != w * h) {
            let mut light = vec![[0.0f32; 3]; w * h];
            let mut sub = vec![[0.0f32; 3]; w * h];
            self.visible = false;
            for (b, poses) in band_poses.iter().enumerate() {
                let rows = b * h / bands..(b + 1) * h / bands;
                for (i, p) in poses.iter().enumerate() {
                    let target = if i == 0 { &mut light } else { &mut sub };
                    self.visible |= render_clean_rows(scene, cam, p, target, rows.clone());
                    if i > 0 {
                        for (a, s) in
                            light[rows.start * w..rows.end * w].iter_mut().zip(&sub[rows.start * w..rows.end * w])
                        {
                            for k in 0..3 {
                                a[k] += s[k];
                            }
                        }
                    }
                }
                let n = poses.len() as f32;
                if n > 1.0 {
                    light[rows.start * w..rows.end * w].iter_mut().for_each(|a| *a = a.map(|x| x / n));
                }
            }
            // The optics are linear: a grey frame needs them on its luma only.
            self.planes = if output == Output::Gray {
                vec![light.iter().map(|c| luma(*c)).collect()]
            } else {
                (0..3).map(|c| light.iter().map(|x| x[c]).collect()).collect()
            };
            for plane in &mut self.planes {
                optics(scene, plane, w, h);
            }
            self.key = Some((camera, bits));
            self.tone = tone_table(scene.look.gamma);
        }
        let sigma = scene.look.noise_sigma;
        let mut rng = Rng::new(scene.look.seed ^ (frame_seq.wrapping_mul(0x1000_0001)) ^ ((camera as u64) << 56));
        let tone = &self.tone;
        let noise = &self.noise.0;
        // Linear level (+ noise) → 8 bits through the tone curve; `as` saturates (and, with a
        // linear curve, rounds: the table is only needed for a real curve).
        let linear = scene.look.gamma == 1.0;
        let mut level = |x: f32| -> u8 {
            let n = if sigma > 0.0 { sigma * noise[(rng.next() >> 48) as usize] } else { 0.0 };
            if linear {
                (x + n + 0.5) as u8
            } else {
                tone[((x + n) * 4.0 + 0.5).clamp(0.0, 1024.0) as usize]
            }
        };
        let planes = &self.planes;
        match output {
            Output::Gray => {
                for (v, dst) in out.chunks_mut(stride).take(h).enumerate() {
                    for (d, s) in dst.iter_mut().zip(&planes[0][v * w..(v + 1) * w]) {
                        *d = level(*s);
                    }
                }
            }
            Output::Rgb => {
                for (v, dst) in out.chunks_mut(stride).take(h).enumerate() {
                    let row = v * w..(v + 1) * w;
                    let (r, g, b) = (&planes[0][row.clone()], &planes[1][row.clone()], &planes[2][row]);
                    for (u, d) in dst.chunks_exact_mut(3).take(w).enumerate() {
                        d[0] = level(r[u]);
                        d[1] = level(g[u]);
                        d[2] = level(b[u]);
                    }
                }
            }
            Output::Bayer(cell) => {
                for (v, dst) in out.chunks_mut(stride).take(h).enumerate() {
                    for (u, d) in dst.iter_mut().take(w).enumerate() {
                        *d = level(planes[cell[(v % 2) * 2 + u % 2] as usize][v * w + u]);
                    }
                }
            }
        }
        self.jpeg.clear();
        if scene.look.jpeg_quality > 0 && !matches!(output, Output::Bayer(_)) {
            let chroma = if scene.subsampled_chroma() { Chroma::Half } else { Chroma::Full };
            jpeg_round_trip(out, w, h, stride, bpp, scene.look.jpeg_quality, chroma, &mut self.jpeg);
        }
        self.visible
    }
}

/// Bands of rows a rolling shutter is drawn in, each at its own time: at a 3°/s roll over a
/// 30 ms readout, neighbouring bands differ by 0.00035°, 0.045 px at a focal length of 7360 px
/// (each band costs a setup of the frame's geometry and textures, ~0.5 ms).
const SHUTTER_BANDS: usize = 256;

/// A still scene's frames, rendered once and then sent in turn, so that a live source keeps up
/// with the camera rate (a frame is a copy, not a render).
///
/// Why: rendering a frame's noise, tone curve and JPEG takes ~20 ms for 8 Mpx on a fast host and
/// ~100 ms on a slow one, which leaves no room for two cameras at 30 fps on two cores. A still
/// scene's frames differ only by their noise, so a pool of them, repeating every `len` frames,
/// is what a performance run needs. The first frame is rendered when it is first asked for; the
/// others by a thread of their own at a low priority, and until a slot is filled its frames
/// are copies of the first. So every frame is on time from the first slot on, on any host. A
/// moving scene is rendered frame by frame.
#[derive(Debug)]
pub struct FramePool {
    renderer: Renderer,
    len: usize,
    /// Per slot: the frame's bytes and whether the pile was in view (slot 0 first, the rest as
    /// the filler renders them).
    frames: Arc<Mutex<Vec<Option<Kept>>>>,
    /// Which filler may write into `frames`: bumped when the pool restarts or is dropped, so
    /// an older filler stops (and never stores a frame of the old size).
    generation: Arc<AtomicU64>,
    filler: Option<std::thread::JoinHandle<()>>,
}

type Kept = (Arc<Vec<u8>>, bool);

/// The nice value of the thread that fills a pool (the node's own threads run at 0).
const FILLER_NICE: i32 = 10;

impl FramePool {
    /// A pool of `len` frames (0: every frame rendered).
    pub fn new(len: usize) -> Self {
        Self {
            renderer: Renderer::new(),
            len,
            frames: Arc::new(Mutex::new(vec![None; len])),
            generation: Arc::new(AtomicU64::new(0)),
            filler: None,
        }
    }

    /// Frame `seq` at time `t_s` into `out` (rows `stride` bytes apart): for a still scene, a
    /// copy of pool slot `seq mod len` (or of the first slot while that one is not yet
    /// rendered), else rendered. Whether the pile is in view, as [`Renderer::render`] says.
    #[allow(clippy::too_many_arguments)] // as `Renderer::render`'s: each is a distinct input of one frame
    pub fn frame(
        &mut self,
        scene: &Scene,
        cam: &CameraModel,
        camera: usize,
        t_s: f64,
        seq: u64,
        out: &mut [u8],
        stride: usize,
    ) -> bool {
        if self.len == 0 || scene.moves() {
            return self.renderer.render(scene, cam, camera, t_s, seq, out, stride);
        }
        let kept = {
            let frames = self.frames.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
            frames[(seq % self.len as u64) as usize].clone().or_else(|| frames[0].clone())
        };
        match kept {
            Some((bytes, visible)) if bytes.len() == out.len() => {
                out.copy_from_slice(&bytes);
                visible
            }
            _ => {
                // The first frame (or a frame of another size): rendered here, kept as slot 0,
                // and the filler started on the rest.
                let visible = self.renderer.render(scene, cam, camera, t_s, 0, out, stride);
                let mut frames = self.frames.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
                // Under the lock, so no older filler stores a frame once the slots are cleared.
                let generation = self.generation.fetch_add(1, Ordering::Relaxed) + 1;
                frames.iter_mut().for_each(|f| *f = None);
                frames[0] = Some((Arc::new(out.to_vec()), visible));
                drop(frames);
                self.start_filler(generation, scene, cam, camera, t_s, (out.len(), stride));
                visible
            }
        }
    }

    /// Renders slots 1.. of the pool on a thread of its own (each with its own noise: the slot
    /// is the frame number), until the pool is dropped or restarted.
    #[allow(clippy::too_many_arguments)] // the generation, then `frame`'s own inputs
    fn start_filler(
        &mut self,
        generation: u64,
        scene: &Scene,
        cam: &CameraModel,
        camera: usize,
        t_s: f64,
        (len, stride): (usize, usize),
    ) {
        let (scene, cam, frames, current, n) =
            (scene.clone(), *cam, self.frames.clone(), self.generation.clone(), self.len);
        let filler = std::thread::Builder::new().name("frame-pool".into()).spawn(move || {
            let _ = rustix::process::setpriority_process(None, FILLER_NICE);
            let mut renderer = Renderer::new();
            for slot in 1..n {
                if current.load(Ordering::Relaxed) != generation {
                    return;
                }
                let mut out = vec![0u8; len];
                let visible = renderer.render(&scene, &cam, camera, t_s, slot as u64, &mut out, stride);
                let mut frames = frames.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
                // A frame rendered for a pool since restarted is not kept.
                if current.load(Ordering::Relaxed) != generation {
                    return;
                }
                frames[slot] = Some((Arc::new(out), visible));
            }
        });
        // Without a thread the pool stays at its first frame, which is still a valid frame.
        self.filler = filler.ok();
    }

    /// Waits until every slot is rendered (for tests and benchmarks that want the whole pool).
    pub fn wait_filled(&mut self) {
        if let Some(f) = self.filler.take() {
            let _ = f.join();
        }
    }
}

impl Drop for FramePool {
    /// Tells the filler to stop but does not wait for it: a render on a loaded host at nice 10
    /// can take seconds, and a camera node must stop at once when asked. The thread ends after
    /// its current frame, or with the process.
    fn drop(&mut self) {
        self.generation.fetch_add(1, Ordering::Relaxed);
    }
}

/// How a JPEG carries colour.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Chroma {
    /// 4:4:4: chroma at full resolution (the `image` crate's encoder).
    Full,
    /// 4:2:0: chroma averaged over 2×2 pixels (libjpeg's and most cameras' default; here
    /// through the `jpeg-encoder` crate), upsampled again by the decoder.
    Half,
}

/// Passes an 8-bit frame through JPEG at `quality` and back, in place (a camera or a
/// recorder that compresses); `encoded` keeps the JPEG file's bytes (a recorder writes them).
#[allow(clippy::too_many_arguments)]
fn jpeg_round_trip(
    out: &mut [u8],
    w: usize,
    h: usize,
    stride: usize,
    bpp: usize,
    quality: u8,
    chroma: Chroma,
    encoded: &mut Vec<u8>,
) {
    use image::ImageDecoder;
    let mut packed = Vec::with_capacity(w * h * bpp);
    for row in out.chunks(stride).take(h) {
        packed.extend_from_slice(&row[..w * bpp]);
    }
    encoded.clear();
    let ok = match chroma {
        Chroma::Half if bpp == 3 && w <= usize::from(u16::MAX) && h <= usize::from(u16::MAX) => {
            let mut encoder = jpeg_encoder::Encoder::new(&mut *encoded, quality);
            encoder.set_sampling_factor(jpeg_encoder::SamplingFactor::R_4_2_0);
            // Each 2×2 block's mean, as libjpeg (Pillow, OpenCV) takes it; the crate's default
            // takes its top-left pixel.
            encoder.set_chroma_subsampling_method(jpeg_encoder::ChromaSubsamplingMethod::Average);
            encoder.encode(&packed, w as u16, h as u16, jpeg_encoder::ColorType::Rgb).is_ok()
        }
        _ => {
            let colour = if bpp == 3 { image::ExtendedColorType::Rgb8 } else { image::ExtendedColorType::L8 };
            image::codecs::jpeg::JpegEncoder::new_with_quality(&mut *encoded, quality)
                .encode(&packed, w as u32, h as u32, colour)
                .is_ok()
        }
    };
    if !ok {
        encoded.clear();
        return;
    }
    let Ok(decoder) = image::codecs::jpeg::JpegDecoder::new(std::io::Cursor::new(&*encoded)) else { return };
    if decoder.total_bytes() != packed.len() as u64 || decoder.read_image(&mut packed).is_err() {
        return;
    }
    for (row, src) in out.chunks_mut(stride).take(h).zip(packed.chunks(w * bpp)) {
        row[..w * bpp].copy_from_slice(src);
    }
}

/// One noise-free 8-bit frame in the look's output format (tests and simple uses; nodes keep
/// a [`Renderer`]).
pub fn render_frame(scene: &Scene, cam: &CameraModel, t_s: f64, out: &mut [u8], stride: usize) -> bool {
    let mut quiet = scene.clone();
    quiet.look.noise_sigma = 0.0;
    Renderer::new().render(&quiet, cam, 0, t_s, 0, out, stride)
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
    fn a_pool_hands_out_its_noisy_frames_in_turn() {
        let mut scene = default_scene();
        scene.look.noise_sigma = 2.0;
        let cam = scene.cameras[0].model;
        let (w, h) = (cam.intrinsics.width as usize, cam.intrinsics.height as usize);
        let direct = |scene: &Scene, seq: u64| {
            let mut out = vec![0u8; w * h];
            Renderer::new().render(scene, &cam, 0, 0.0, seq, &mut out, w);
            out
        };
        let mut pool = FramePool::new(3);
        let mut frames = Vec::new();
        for seq in 0..5 {
            let mut out = vec![0u8; w * h];
            assert!(pool.frame(&scene, &cam, 0, 0.0, seq, &mut out, w));
            frames.push(out);
            // The first frame is rendered at once; the rest of the pool by its filler.
            pool.wait_filled();
        }
        // Three frames with fresh noise each, the pool's slots; then the pool repeats.
        assert!(frames[0] == direct(&scene, 0) && frames[1] == direct(&scene, 1) && frames[0] != frames[1]);
        assert!(frames[2] == direct(&scene, 2) && frames[3] == frames[0] && frames[4] == frames[1]);
        // Until the filler has rendered a slot, its frames are the first frame.
        let mut fresh = FramePool::new(3);
        let mut first = vec![0u8; w * h];
        fresh.frame(&scene, &cam, 0, 0.0, 0, &mut first, w);
        fresh.generation.fetch_add(1, Ordering::Relaxed); // what a drop does: the filler stops
        let mut out = vec![0u8; w * h];
        fresh.frame(&scene, &cam, 0, 0.0, 2, &mut out, w);
        assert!(out == first || out == direct(&scene, 2));
        // A moving scene is rendered frame by frame.
        scene.motion.roll_amplitude_deg = 1.0;
        let mut out = vec![0u8; w * h];
        pool.frame(&scene, &cam, 0, 0.0, 4, &mut out, w);
        assert!(out == direct(&scene, 4));
    }

    #[test]
    fn renders_a_pile_band_with_the_expected_width() {
        let scene = default_scene();
        let cam = &scene.cameras[0].model;
        let (w, h) = (cam.intrinsics.width as usize, cam.intrinsics.height as usize);
        let mut img = vec![0u8; w * h];
        assert!(render_frame(&scene, cam, 0.0, &mut img, w));
        // Mid row: count pile-coloured pixels. 5 m at ~42.4 m with f = 7360 px: ~868 px.
        let row = &img[2000 * w..2001 * w];
        let pile = row.iter().filter(|&&p| p == 140).count();
        assert!((850..890).contains(&pile), "pile width {pile} px");
    }

    #[test]
    fn the_limb_that_faces_the_light_is_the_lit_one() {
        let mut scene = default_scene();
        let cam = scene.cameras[0].model;
        // Light level with the camera, from its right: the image's right is the view direction
        // × up (the vessel is level, so hull = global here).
        let view = scene.pile_base_global_mm - cam.centre_in_hull_mm();
        let right = Vec3::new(view.x, view.y, 0.0).cross(&Vec3::z());
        scene.look.light_azimuth_deg = right.y.atan2(right.x).to_degrees();
        scene.look.light_elevation_deg = 0.0;
        scene.look.ambient = 0.1;
        let (w, h) = (cam.intrinsics.width as usize, cam.intrinsics.height as usize);
        let mut img = vec![0u8; w * h];
        assert!(render_frame(&scene, &cam, 0.0, &mut img, w));
        let row = &img[2000 * w..2001 * w];
        let background = row[5];
        let (l, r) =
            (row.iter().position(|&p| p != background).unwrap(), row.iter().rposition(|&p| p != background).unwrap());
        let (near_left, near_right) = (row[l + (r - l) / 8], row[r - (r - l) / 8]);
        assert!(near_right > near_left + 20, "left limb {near_left}, right limb {near_right}");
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
