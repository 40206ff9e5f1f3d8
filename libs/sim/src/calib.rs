//! Calibration scenes: chessboard views and surveyed targets rendered through a camera's lens
//! (distortion and all), so the calibration tools are checked against a truth known exactly.
//!
//! Planes carry a pattern (a chessboard, or a bitmap such as an ArUco marker) and are ray-cast:
//! every pixel corner gets its undistorted ray once, a pixel whose four corners see the same
//! shade is flat, and only pixels an edge crosses are supersampled (4×4). That is exact enough
//! for sub-0.05 px corners and fast enough for 8 Mpx views.

use crate::render::{gaussian_blur, Gauss};
use plumb_model::camera::{CameraModel, Intrinsics};
use plumb_model::{Mat3, Vec3};

/// What is printed on a plane, in the plane's own coordinates (mm).
#[derive(Debug, Clone)]
pub enum Pattern {
    /// A chessboard with `cols × rows` inner corners at `(i·s, j·s)`, `(cols+1) × (rows+1)`
    /// squares and a white border of one square around them. The square at the origin's
    /// lower-left (−s..0, −s..0) is black.
    Checker { cols: u32, rows: u32, square_mm: f64 },
    /// A square bitmap (`side × side` pixels, row-major, top row first: +y of the plane is
    /// down the bitmap) centred on the origin, `size_mm` wide, with a white quiet zone of
    /// `margin_mm` around it.
    Bitmap { pixels: Vec<u8>, side: usize, size_mm: f64, margin_mm: f64 },
}

const BLACK: f32 = 25.0;
const WHITE: f32 = 225.0;

impl Pattern {
    /// The shade at plane coordinates `(a, b)` mm, or `None` off the plane's extent.
    fn shade(&self, a: f64, b: f64) -> Option<f32> {
        match self {
            Pattern::Checker { cols, rows, square_mm: s } => {
                let (i, j) = ((a / s).floor(), (b / s).floor());
                let (nc, nr) = (f64::from(*cols), f64::from(*rows));
                if i < -2.0 || j < -2.0 || i > nc || j > nr {
                    return None;
                }
                if i < -1.0 || j < -1.0 || i > nc - 1.0 || j > nr - 1.0 {
                    return Some(WHITE);
                }
                Some(if (i + j).rem_euclid(2.0) == 0.0 { BLACK } else { WHITE })
            }
            Pattern::Bitmap { pixels, side, size_mm, margin_mm } => {
                let half = size_mm / 2.0;
                if a.abs() > half + margin_mm || b.abs() > half + margin_mm {
                    return None;
                }
                if a.abs() >= half || b.abs() >= half {
                    return Some(WHITE);
                }
                let n = *side as f64;
                let col = (((a + half) / size_mm * n) as usize).min(side - 1);
                let row = (((b + half) / size_mm * n) as usize).min(side - 1);
                let p = f32::from(*pixels.get(row * side + col)?);
                Some(BLACK + (WHITE - BLACK) * p / 255.0)
            }
        }
    }
}

/// A patterned plane: `X_world = world_from_plane · (a, b, 0) + origin_mm`.
#[derive(Debug, Clone)]
pub struct Plane {
    pub world_from_plane: Mat3,
    pub origin_mm: Vec3,
    pub pattern: Pattern,
}

/// A plane as the camera sees it: its origin, normal and in-plane axes in the camera frame.
struct CamPlane<'a> {
    origin: Vec3,
    normal: Vec3,
    axis_a: Vec3,
    axis_b: Vec3,
    pattern: &'a Pattern,
}

/// Every pixel corner's undistorted ray `(x, y, 1)` of one lens, computed once and shared by all
/// the views through it.
#[derive(Debug)]
pub struct LensRays {
    intrinsics: Intrinsics,
    /// `(width + 1) × (height + 1)` corners at `(u − ½, v − ½)`; NaN where undistortion fails.
    xy: Vec<[f64; 2]>,
}

impl LensRays {
    pub fn new(intrinsics: Intrinsics) -> Self {
        let (w, h) = (intrinsics.width as usize, intrinsics.height as usize);
        let mut xy = Vec::with_capacity((w + 1) * (h + 1));
        for v in 0..=h {
            for u in 0..=w {
                let p = intrinsics.undistort_pixel_normalized(u as f64 - 0.5, v as f64 - 0.5);
                xy.push(p.map_or([f64::NAN; 2], |(x, y)| [x, y]));
            }
        }
        Self { intrinsics, xy }
    }

    pub fn intrinsics(&self) -> &Intrinsics {
        &self.intrinsics
    }
}

/// How a view is imaged: the lens's blur and the sensor's noise.
#[derive(Debug, Clone, Copy)]
pub struct Imaging {
    /// Background grey level where no plane is seen.
    pub background: u8,
    /// Gaussian optical blur, px (σ); real lenses are never box-sharp, and corner finders are
    /// biased on edges that are.
    pub blur_px: f32,
    /// Gaussian sensor noise, grey levels (σ).
    pub noise: f64,
    pub seed: u64,
}

impl Default for Imaging {
    fn default() -> Self {
        Self { background: 90, blur_px: 0.8, noise: 2.0, seed: 1 }
    }
}

/// Renders `planes` (world frame) through `camera`. Returns the 8-bit image, row-major,
/// `width × height`.
pub fn render_planes(rays: &LensRays, camera: &CameraModel, planes: &[Plane], imaging: &Imaging) -> Vec<u8> {
    let r = &camera.cam_from_hull;
    let t = &camera.t_cam_from_hull_mm;
    let cam_planes: Vec<CamPlane> = planes
        .iter()
        .map(|p| CamPlane {
            origin: r * p.origin_mm + t,
            normal: r * p.world_from_plane.column(2),
            axis_a: r * p.world_from_plane.column(0),
            axis_b: r * p.world_from_plane.column(1),
            pattern: &p.pattern,
        })
        .collect();
    let bg = f32::from(imaging.background);
    let shade = |x: f64, y: f64| -> f32 {
        if !x.is_finite() {
            return bg;
        }
        let d = Vec3::new(x, y, 1.0);
        let mut best: Option<(f64, f32)> = None;
        for p in &cam_planes {
            let den = p.normal.dot(&d);
            if den.abs() < 1e-12 {
                continue;
            }
            let s = p.normal.dot(&p.origin) / den;
            if s <= 0.0 || best.is_some_and(|(b, _)| b <= s) {
                continue;
            }
            let q = d * s - p.origin;
            if let Some(v) = p.pattern.shade(q.dot(&p.axis_a), q.dot(&p.axis_b)) {
                best = Some((s, v));
            }
        }
        best.map_or(bg, |(_, v)| v)
    };
    let (w, h) = (rays.intrinsics.width as usize, rays.intrinsics.height as usize);
    let stride = w + 1;
    let mut corner_row: Vec<f32> = (0..=w).map(|u| shade(rays.xy[u][0], rays.xy[u][1])).collect();
    let mut next_row = vec![0f32; w + 1];
    let mut img = vec![0f32; w * h];
    const N: usize = 4;
    for v in 0..h {
        for (u, s) in next_row.iter_mut().enumerate() {
            let [x, y] = rays.xy[(v + 1) * stride + u];
            *s = shade(x, y);
        }
        for u in 0..w {
            let c = [corner_row[u], corner_row[u + 1], next_row[u], next_row[u + 1]];
            let value = if c.iter().all(|s| *s == c[0]) {
                c[0]
            } else {
                // An edge crosses the pixel: average N×N samples, rays interpolated between the
                // pixel's corners (the lens is smooth at that scale).
                let [x00, y00] = rays.xy[v * stride + u];
                let [x10, y10] = rays.xy[v * stride + u + 1];
                let [x01, y01] = rays.xy[(v + 1) * stride + u];
                let [x11, y11] = rays.xy[(v + 1) * stride + u + 1];
                let mut sum = 0.0;
                for j in 0..N {
                    let fy = (j as f64 + 0.5) / N as f64;
                    for i in 0..N {
                        let fx = (i as f64 + 0.5) / N as f64;
                        let lerp = |a: f64, b: f64, c: f64, d: f64| {
                            (a * (1.0 - fx) + b * fx) * (1.0 - fy) + (c * (1.0 - fx) + d * fx) * fy
                        };
                        sum += shade(lerp(x00, x10, x01, x11), lerp(y00, y10, y01, y11));
                    }
                }
                sum / (N * N) as f32
            };
            img[v * w + u] = value;
        }
        std::mem::swap(&mut corner_row, &mut next_row);
    }
    if imaging.blur_px > 0.0 {
        gaussian_blur(&mut img, w, h, imaging.blur_px);
    }
    let mut noise = Gauss::new(imaging.seed);
    img.iter().map(|v| (f64::from(*v) + imaging.noise * noise.sample()).round().clamp(0.0, 255.0) as u8).collect()
}

/// A rotation about the camera's x, then y, then z axes (degrees).
fn rotation_xyz_deg(rx: f64, ry: f64, rz: f64) -> Mat3 {
    let rot = |axis: Vec3, deg: f64| {
        *nalgebra::Rotation3::from_axis_angle(&nalgebra::Unit::new_normalize(axis), deg.to_radians()).matrix()
    };
    rot(Vec3::z(), rz) * rot(Vec3::y(), ry) * rot(Vec3::x(), rx)
}

/// `views` chessboard poses in the camera frame that a careful operator would take: the board
/// filling about half the short side of the image, moved over a 3×3 grid of the field and
/// tilted up to ±30° in turn, always wholly in view.
pub fn chessboard_views(intrinsics: &Intrinsics, cols: u32, rows: u32, square_mm: f64, views: usize) -> Vec<Plane> {
    let (w, h) = (f64::from(intrinsics.width), f64::from(intrinsics.height));
    let board_w = f64::from(cols + 1) * square_mm;
    let board_h = f64::from(rows + 1) * square_mm;
    let centre_b = Vec3::new(f64::from(cols - 1) * square_mm / 2.0, f64::from(rows - 1) * square_mm / 2.0, 0.0);
    let span = board_w.max(board_h) + 2.0 * square_mm;
    let distance = intrinsics.fx * span / (0.6 * w.min(h));
    let tilts = [
        (0.0, 0.0, 0.0),
        (45.0, 0.0, 5.0),
        (0.0, 40.0, -5.0),
        (-45.0, 25.0, 10.0),
        (30.0, -40.0, -10.0),
        (-40.0, -30.0, 3.0),
    ];
    let identity = CameraModel::new(*intrinsics, Mat3::identity(), Vec3::zeros()).ok();
    let mut out = Vec::with_capacity(views);
    for k in 0..views {
        let (gx, gy) = ((k % 3) as f64, ((k / 3) % 3) as f64);
        let (rx, ry, rz) = tilts[(k * 5 + k / 9) % tilts.len()];
        let rot = rotation_xyz_deg(rx, ry, rz);
        let depth = distance * (1.0 + 0.15 * ((k % 4) as f64 - 1.5) / 1.5);
        // Shrink the offset from the image centre until the whole board (with its border) is in
        // view with a margin.
        let mut reach = 1.0;
        let plane = loop {
            let fu = 0.5 + reach * 0.38 * (gx - 1.0);
            let fv = 0.5 + reach * 0.38 * (gy - 1.0);
            let centre_c = Vec3::new(
                (fu * w - intrinsics.cx) / intrinsics.fx * depth,
                (fv * h - intrinsics.cy) / intrinsics.fy * depth,
                depth,
            );
            let origin = centre_c - rot * centre_b;
            let plane =
                Plane { world_from_plane: rot, origin_mm: origin, pattern: Pattern::Checker { cols, rows, square_mm } };
            let corners = [
                (-2.0, -2.0),
                (f64::from(cols) + 1.0, -2.0),
                (-2.0, f64::from(rows) + 1.0),
                (f64::from(cols) + 1.0, f64::from(rows) + 1.0),
            ];
            let inside = identity.as_ref().is_some_and(|cam| {
                corners.iter().all(|(a, b)| {
                    cam.project(&(rot * Vec3::new(a * square_mm, b * square_mm, 0.0) + origin))
                        .is_some_and(|p| p.x > 0.03 * w && p.x < 0.97 * w && p.y > 0.03 * h && p.y < 0.97 * h)
                })
            });
            if inside || reach < 0.05 {
                break plane;
            }
            reach *= 0.8;
        };
        out.push(plane);
    }
    out
}

/// A surveyed target: its id, the plane of its marker, and the marker's centre (hull, mm).
#[derive(Debug, Clone)]
pub struct Target {
    pub id: u32,
    pub centre_hull_mm: Vec3,
    /// The marker facing the camera, `size_mm` wide, its +a axis along the camera's x.
    pub world_from_plane: Mat3,
}

/// `count` targets in `camera`'s view: spread over the field (a 4-wide grid) and in depth
/// (`near_mm` to `far_mm`), each facing the camera with a tilt, as they would stand on a
/// vessel's deck and structure.
pub fn targets_in_view(camera: &CameraModel, count: usize, near_mm: f64, far_mm: f64, first_id: u32) -> Vec<Target> {
    let k = &camera.intrinsics;
    let (w, h) = (f64::from(k.width), f64::from(k.height));
    let hull_from_cam = camera.cam_from_hull.transpose();
    let centre = camera.centre_in_hull_mm();
    let rows = count.div_ceil(4).max(1);
    (0..count)
        .map(|i| {
            let (gx, gy) = ((i % 4) as f64, (i / 4) as f64);
            let fu = 0.12 + 0.76 * gx / 3.0;
            let fv = 0.1 + 0.8 * if rows > 1 { gy / (rows - 1) as f64 } else { 0.5 };
            // Depths alternate so that the targets are far from coplanar.
            let depth = near_mm + (far_mm - near_mm) * (((i * 7) % count) as f64 / (count.max(2) - 1) as f64);
            let ray_c = Vec3::new((fu * w - k.cx) / k.fx, (fv * h - k.cy) / k.fy, 1.0);
            let p_c = ray_c * depth;
            // The marker faces the camera (its normal along −z_cam), tilted by up to 20°.
            let tilt = rotation_xyz_deg(15.0 * ((i % 3) as f64 - 1.0), 20.0 * ((i % 2) as f64 - 0.5), 0.0);
            let plane_in_cam = tilt;
            Target {
                id: first_id + i as u32,
                centre_hull_mm: hull_from_cam * p_c + centre,
                world_from_plane: hull_from_cam * plane_in_cam,
            }
        })
        .collect()
}
/// A calibration campaign of a scene's rig, as a surveyor and an operator would produce it:
/// targets placed in every camera's view and surveyed with noise; per camera, the image of the
/// targets and the pixel centres an operator would pick (with noise). The true rig is the
/// scene's.
#[derive(Debug)]
pub struct Campaign {
    /// Each target's id and its surveyed centre, hull frame, mm.
    pub survey: Vec<(u32, Vec3)>,
    pub cameras: Vec<CampaignCamera>,
}

/// One camera's part of a [`Campaign`].
#[derive(Debug)]
pub struct CampaignCamera {
    pub name: String,
    /// The targets' image through the camera (8-bit grey, `width × height`).
    pub targets_image: Vec<u8>,
    /// The targets the camera sees: id, surveyed centre (mm) and picked pixel centre.
    pub picks: Vec<(u32, Vec3, (f64, f64))>,
}

/// Renders a campaign: `count` targets per camera between 12 and 45 m, each a 700 mm marker
/// whose `side × side` bitmap `marker(id)` gives (the simulator draws no markers itself: the
/// dictionary is the vision library's).
pub fn campaign<E>(
    scene: &crate::Scene,
    count: usize,
    (survey_noise_mm, pixel_noise_px): (f64, f64),
    side: u32,
    marker: impl Fn(u32) -> Result<Vec<u8>, E>,
) -> Result<Campaign, E> {
    let mut gauss = Gauss::new(7);
    let mut targets = Vec::new();
    for (i, cam) in scene.cameras.iter().enumerate() {
        targets.extend(targets_in_view(&cam.model, count, 12_000.0, 45_000.0, (i * count) as u32));
    }
    // Markers of 700 mm: about 110 px wide at 45 m through the default lens.
    let size_mm = 700.0;
    let planes: Vec<Plane> = targets
        .iter()
        .map(|t| {
            Ok(Plane {
                world_from_plane: t.world_from_plane,
                origin_mm: t.centre_hull_mm,
                pattern: Pattern::Bitmap {
                    pixels: marker(t.id)?,
                    side: side as usize,
                    size_mm,
                    margin_mm: size_mm / 6.0,
                },
            })
        })
        .collect::<Result<_, E>>()?;
    let survey: Vec<(u32, Vec3)> = targets
        .iter()
        .map(|t| {
            let n = Vec3::new(gauss.sample(), gauss.sample(), gauss.sample()) * survey_noise_mm;
            // Reported to 0.01 mm, as a survey file has them.
            (t.id, (t.centre_hull_mm + n).map(|v| (v * 100.0).round() / 100.0))
        })
        .collect();
    let mut cameras = Vec::new();
    for cam in &scene.cameras {
        let k = cam.model.intrinsics;
        let targets_image =
            render_planes(&LensRays::new(k), &cam.model, &planes, &Imaging { seed: 99, ..Imaging::default() });
        let mut picks = Vec::new();
        for (t, (id, surveyed)) in targets.iter().zip(&survey) {
            let Some(q) = cam.model.project(&t.centre_hull_mm) else { continue };
            if q.x < 0.0 || q.y < 0.0 || q.x > f64::from(k.width) - 1.0 || q.y > f64::from(k.height) - 1.0 {
                continue;
            }
            // Picked to 0.001 px.
            let pick = |v: f64, g: f64| ((v + pixel_noise_px * g) * 1000.0).round() / 1000.0;
            let (gu, gv) = (gauss.sample(), gauss.sample());
            picks.push((*id, *surveyed, (pick(q.x, gu), pick(q.y, gv))));
        }
        cameras.push(CampaignCamera { name: cam.name.clone(), targets_image, picks });
    }
    Ok(Campaign { survey, cameras })
}
