//! The renderer: one camera's 8-bit grey view of the scene, area-sampled along each row.
//!
//! The pile's silhouette edges are the images of the two planes through the camera that are
//! tangent to the cylinder; each row's pixels are covered exactly by the fraction of their width
//! that lies between the edges, so the edge positions that an extractor should find are known to
//! the precision of the arithmetic. Lens distortion bends the edges: each row's crossing is
//! solved on the distorted image.

use crate::scene::Scene;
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
    // Bisection, then it is exact to 1e-9 px: the distortion map is smooth and monotonic
    // along a row over the calibrated field.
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

/// Renders camera `cam`'s view of `scene` with the vessel at `global_from_hull` into `out`
/// (8-bit grey, `stride` bytes per row). Returns `false` when the camera cannot see the pile
/// (the image is then background only).
pub fn render_gray(scene: &Scene, cam: &CameraModel, global_from_hull: &Mat3, out: &mut [u8], stride: usize) -> bool {
    let w = cam.intrinsics.width as usize;
    let h = cam.intrinsics.height as usize;
    if stride < w || out.len() < stride * h.saturating_sub(1) + w {
        return false;
    }
    let hull_from_global = global_from_hull.transpose();
    let base = hull_from_global * scene.pile_base_global_mm;
    let axis = hull_from_global * scene.axis_global;
    let centre = cam.centre_in_hull_mm();
    let shades = &scene.shades;

    // Horizon: the plane through the camera with the global vertical as normal; sky where
    // ℓ_h·p > 0 (the ray points up).
    let up_hull = hull_from_global * Vec3::z();
    let horizon = image_line_of_plane(cam, &up_hull);

    let edges = tangent_plane_normals(&centre, &base, &axis, scene.pile_radius_mm)
        .and_then(|(n1, n2)| Some((image_line_of_plane(cam, &n1)?, image_line_of_plane(cam, &n2)?)));
    // Rows the pile spans: between the images of its top and its water line (ends are not
    // modelled exactly; extractors must not rely on them).
    let top = base + axis * (scene.pile_top_mm / axis.z.max(1e-9));
    let rows = match (cam.project(&top), cam.project(&base)) {
        (Some(a), Some(b)) => (a.y.min(b.y), a.y.max(b.y)),
        (None, Some(b)) => (f64::NEG_INFINITY, b.y),
        (Some(a), None) => (a.y, f64::INFINITY),
        (None, None) => (0.0, -1.0),
    };
    let last = (w - 1) as f64;
    let mut visible = false;
    for (v, row) in out.chunks_mut(stride).take(h).enumerate() {
        let row = &mut row[..w];
        let vf = v as f64;
        // Background: sky on one side of the horizon crossing, sea on the other.
        let (sky_left, split) = match horizon {
            Some(l) => {
                let left_up = line_at(cam, &l, 0.0, vf).is_some_and(|f| f > 0.0);
                (left_up, crossing(cam, &l, vf, 0.0, last))
            }
            None => (false, None),
        };
        let (left_bg, right_bg) = if sky_left { (shades.sky, shades.sea) } else { (shades.sea, shades.sky) };
        let split_col = split.map_or(w, |u| (u + 0.5).floor().clamp(0.0, w as f64) as usize);
        row[..split_col].fill(left_bg.round() as u8);
        row[split_col..].fill(right_bg.round() as u8);

        if !(vf > rows.0 && vf < rows.1) {
            continue;
        }
        let Some((l1, l2)) = edges else { continue };
        let (Some(a), Some(b)) = (crossing(cam, &l1, vf, -0.5, last + 0.5), crossing(cam, &l2, vf, -0.5, last + 0.5))
        else {
            continue;
        };
        visible = true;
        let (ul, ur) = (a.min(b), a.max(b));
        // Pixel i covers [i − 0.5, i + 0.5]; cover it by the part inside [ul, ur]. Only the
        // pixels the edges pass through are mixed; the inside is filled.
        let first = (ul + 0.5).floor().max(0.0) as usize;
        let end = ((ur + 0.5).floor().max(0.0) as usize).min(w - 1);
        if first > end {
            continue;
        }
        let pile = shades.pile.round().clamp(0.0, 255.0) as u8;
        if end > first + 1 {
            row[first + 1..end].fill(pile);
        }
        for i in [first, end] {
            let x = i as f64;
            let cover = ((x + 0.5).min(ur) - (x - 0.5).max(ul)).clamp(0.0, 1.0) as f32;
            let bg = if i < split_col { left_bg } else { right_bg };
            row[i] = (bg + (shades.pile - bg) * cover).round().clamp(0.0, 255.0) as u8;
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
}
