//! Cameras mounted on their side or upside down: the frame turned by quarter turns so that the
//! pile stands upright in it, and the camera model turned with it.
//!
//! The extractor looks for near-vertical edges along rows, with the sky above and a sleeve
//! over the pile's top. A tall pile fills a landscape sensor better on its side, and a camera
//! hung under a deck is upside down; the rig says so (its rotation), so the extractor works on
//! the frame turned until the hull's up is the image's up. A quarter turn moves pixels whole, so
//! nothing is resampled, and the view reads the turned frame's rows down the buffer's columns,
//! so nothing is copied either ([`crate::ImageView::turned`]); the turned camera is the same camera with its axes renamed, and the
//! tangent planes, the axis plane and its covariance come out in the hull frame unchanged. Only
//! image quantities (edge points, lines, the operator's region) are mapped between the two.

use crate::search::Roi;
use plumb_model::camera::{CameraModel, Intrinsics};
use plumb_model::plane::ImageLine;
use plumb_model::{Mat3, Vec3};

/// How far the frame is turned clockwise before the extractor sees it, in quarter turns.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Turn {
    /// As it comes: the hull's up is within 45° of the image's up.
    #[default]
    Upright,
    Quarter,
    Half,
    ThreeQuarters,
}

impl Turn {
    /// Quarter turns clockwise.
    fn quarters(self) -> u8 {
        match self {
            Self::Upright => 0,
            Self::Quarter => 1,
            Self::Half => 2,
            Self::ThreeQuarters => 3,
        }
    }

    /// The turn that brings the hull's up nearest the image's up at the image centre (the
    /// direction in which a point moves in the image as it rises, `(fx·dx, fy·dy)` for the
    /// hull's up `d` in camera coordinates, turned).
    pub fn for_camera(cam: &CameraModel) -> Self {
        let up: Vec3 = cam.cam_from_hull * Vec3::new(0.0, 0.0, 1.0);
        let (du, dv) = (cam.intrinsics.fx * up.x, cam.intrinsics.fy * up.y);
        // Image up is −v; each clockwise quarter turn takes (du, dv) to (−dv, du).
        [(Self::Upright, -dv), (Self::Quarter, -du), (Self::Half, dv), (Self::ThreeQuarters, du)]
            .into_iter()
            .fold(
                (Self::Upright, f64::NEG_INFINITY),
                |best, (turn, upness)| if upness > best.1 { (turn, upness) } else { best },
            )
            .0
    }

    /// The frame's size once turned.
    pub fn size(self, width: usize, height: usize) -> (usize, usize) {
        if self.quarters() % 2 == 1 {
            (height, width)
        } else {
            (width, height)
        }
    }

    /// The turned frame's pixel of pixel `(u, v)` of a `width × height` frame (continuous
    /// coordinates, pixel centres on integers, as the camera model's).
    pub fn forward(self, (u, v): (f64, f64), width: usize, height: usize) -> (f64, f64) {
        let (w1, h1) = ((width as f64) - 1.0, (height as f64) - 1.0);
        match self {
            Self::Upright => (u, v),
            Self::Quarter => (h1 - v, u),
            Self::Half => (w1 - u, h1 - v),
            Self::ThreeQuarters => (v, w1 - u),
        }
    }

    /// The original frame's pixel of the turned frame's pixel `(u, v)`; `width × height` is the
    /// original's size.
    pub fn back(self, (u, v): (f64, f64), width: usize, height: usize) -> (f64, f64) {
        let (w1, h1) = ((width as f64) - 1.0, (height as f64) - 1.0);
        match self {
            Self::Upright => (u, v),
            Self::Quarter => (v, h1 - u),
            Self::Half => (w1 - u, h1 - v),
            Self::ThreeQuarters => (w1 - v, u),
        }
    }

    /// An edge's bow response (`AxisFit::edge_bows`: `[x0, Δ at x0, Δ per px]`, x down the turned
    /// frame's rows) in the original frame, x along the coordinate the turned rows run along
    /// there. A bow `x²` is the same either way along; its slope turns with the direction.
    pub fn bow_back(self, [x0, at, per_px]: [f64; 3], width: usize, height: usize) -> [f64; 3] {
        let (p, q) = (self.back((0.0, x0), width, height), self.back((0.0, x0 + 1.0), width, height));
        let (from, step) = if (q.0 - p.0).abs() > (q.1 - p.1).abs() { (p.0, q.0 - p.0) } else { (p.1, q.1 - p.1) };
        [from, at, per_px * step.signum()]
    }

    /// A line of the turned frame as a line of the original (`width × height`): the same
    /// points, mapped by [`Self::forward`]'s inverse.
    pub fn line_back(self, l: &ImageLine, width: usize, height: usize) -> ImageLine {
        // forward is affine: u' = α·u + β·v + γ, v' = δ·u + ε·v + ζ; a·u' + b·v' + c = 0.
        let (gamma, zeta) = self.forward((0.0, 0.0), width, height);
        let (du, dv) = self.forward((1.0, 0.0), width, height);
        let (eu, ev) = self.forward((0.0, 1.0), width, height);
        let (alpha, delta) = (du - gamma, dv - zeta);
        let (beta, epsilon) = (eu - gamma, ev - zeta);
        ImageLine { a: l.a * alpha + l.b * delta, b: l.a * beta + l.b * epsilon, c: l.a * gamma + l.b * zeta + l.c }
    }

    /// The operator's region (in the original frame) in the turned frame.
    pub fn roi(self, r: Roi, width: usize, height: usize) -> Roi {
        // The corners' pixels (the last column and row are u1 − 1 and v1 − 1) map to corners.
        let a = self.forward((r.u0 as f64, r.v0 as f64), width, height);
        let b = self.forward((r.u1.saturating_sub(1) as f64, r.v1.saturating_sub(1) as f64), width, height);
        let (u0, u1) = (a.0.min(b.0).max(0.0) as usize, a.0.max(b.0).max(0.0) as usize + 1);
        let (v0, v1) = (a.1.min(b.1).max(0.0) as usize, a.1.max(b.1).max(0.0) as usize + 1);
        Roi { u0, v0, u1, v1 }
    }

    /// The camera that sees the turned frame: the same centre, its x and y axes turned about
    /// its optical axis, K and the tangential distortion terms renamed to match (radial terms
    /// do not change under a turn). One clockwise quarter turn of the frame is `x' = −y`,
    /// `y' = x`: `fx' = fy`, `cx' = h − 1 − cy`, `cy' = cx`, `p1' = p2`, `p2' = −p1`.
    pub fn camera(self, cam: &CameraModel) -> CameraModel {
        let mut out = *cam;
        for _ in 0..self.quarters() {
            let k = out.intrinsics;
            let [k1, k2, p1, p2, k3] = k.dist;
            out.intrinsics = Intrinsics {
                width: k.height,
                height: k.width,
                fx: k.fy,
                fy: k.fx,
                cx: f64::from(k.height) - 1.0 - k.cy,
                cy: k.cx,
                dist: [k1, k2, p2, -p1, k3],
            };
            let quarter = Mat3::new(0.0, -1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0);
            out.cam_from_hull = quarter * out.cam_from_hull;
            out.t_cam_from_hull_mm = quarter * out.t_cam_from_hull_mm;
        }
        out
    }

    /// This turn, then `next`.
    pub fn then(self, next: Self) -> Self {
        match (self.quarters() + next.quarters()) % 4 {
            0 => Self::Upright,
            1 => Self::Quarter,
            2 => Self::Half,
            _ => Self::ThreeQuarters,
        }
    }

    /// [`Self::back`] on whole pixels.
    pub(crate) fn back_px(self, u: usize, v: usize, w: usize, h: usize) -> (usize, usize) {
        match self {
            Self::Upright => (u, v),
            Self::Quarter => (v, h - 1 - u),
            Self::Half => (w - 1 - u, h - 1 - v),
            Self::ThreeQuarters => (w - 1 - v, u),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn camera(roll_deg: f64) -> CameraModel {
        // Looking along the hull's +y, level, then rolled about the optical axis.
        let level = Mat3::new(1.0, 0.0, 0.0, 0.0, 0.0, -1.0, 0.0, 1.0, 0.0);
        let (s, c) = roll_deg.to_radians().sin_cos();
        let roll = Mat3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0);
        let k = Intrinsics {
            width: 640,
            height: 480,
            fx: 800.0,
            fy: 810.0,
            cx: 300.5,
            cy: 250.25,
            dist: [-0.2, 0.05, 0.003, -0.002, 0.01],
        };
        CameraModel::new(k, roll * level, Vec3::new(10.0, -20.0, 5000.0)).unwrap()
    }

    #[test]
    fn the_turn_brings_the_hulls_up_to_the_images_up() {
        for (roll, turn) in [
            (0.0, Turn::Upright),
            (30.0, Turn::Upright),
            (-40.0, Turn::Upright),
            (90.0, Turn::ThreeQuarters),
            (-90.0, Turn::Quarter),
            (180.0, Turn::Half),
            (-135.5, Turn::Half),
            (100.0, Turn::ThreeQuarters),
        ] {
            let cam = camera(roll);
            assert_eq!(Turn::for_camera(&cam), turn, "roll {roll}°");
            assert_eq!(Turn::for_camera(&turn.camera(&cam)), Turn::Upright, "roll {roll}° turned");
        }
    }

    #[test]
    fn the_turned_camera_sees_each_point_where_the_turned_frame_has_it() {
        let cam = camera(90.0);
        let (w, h) = (640, 480);
        for turn in [Turn::Upright, Turn::Quarter, Turn::Half, Turn::ThreeQuarters] {
            let turned = turn.camera(&cam);
            assert_eq!((turned.intrinsics.width as usize, turned.intrinsics.height as usize), turn.size(w, h));
            for p in [
                Vec3::new(0.0, 30_000.0, 0.0),
                Vec3::new(4000.0, 25_000.0, 9000.0),
                Vec3::new(-3000.0, 40_000.0, -6000.0),
            ] {
                let a = cam.project(&p).unwrap();
                let b = turned.project(&p).unwrap();
                let (u, v) = turn.forward((a.x, a.y), w, h);
                assert!((u - b.x).abs() < 1e-9 && (v - b.y).abs() < 1e-9, "{turn:?}: {a:?} → ({u}, {v}) vs {b:?}");
                let back = turn.back((b.x, b.y), w, h);
                assert!((back.0 - a.x).abs() < 1e-9 && (back.1 - a.y).abs() < 1e-9);
                // The same point's ray, and so every tangent plane, is the same in the hull.
                let ra = cam.ray_in_hull(a.x, a.y).unwrap();
                let rb = turned.ray_in_hull(b.x, b.y).unwrap();
                assert!((ra - rb).norm() < 1e-9, "{turn:?}: rays {ra:?} vs {rb:?}");
            }
        }
    }

    #[test]
    fn a_line_and_a_region_map_back_to_the_same_pixels() {
        let (w, h) = (7, 5);
        for turn in [Turn::Upright, Turn::Quarter, Turn::Half, Turn::ThreeQuarters] {
            let (p, q) = (turn.forward((1.5, 2.0), w, h), turn.forward((4.0, 0.25), w, h));
            let turned = ImageLine::through(p, q);
            let l = turn.line_back(&turned, w, h);
            for (u, v) in [(1.5, 2.0), (4.0, 0.25)] {
                assert!((l.a * u + l.b * v + l.c).abs() < 1e-9, "{turn:?}");
            }
            let r = turn.roi(Roi { u0: 1, v0: 2, u1: 4, v1: 5 }, w, h);
            let (tw, th) = turn.size(w, h);
            let pixels = |r: Roi| (r.u1 - r.u0) * (r.v1 - r.v0);
            assert_eq!(pixels(r), 9, "{turn:?}: {r:?}");
            assert!(r.u1 <= tw && r.v1 <= th);
        }
    }

    #[test]
    fn a_turned_view_reads_the_turned_frames_pixels_and_demosaics_as_the_turned_mosaic() {
        use crate::image::{ramp_frames, ImageView, Layout};
        // An RGB frame and its RGGB mosaic (a ramp: inside, the bilinear demosaic is exact).
        let (w, h) = (6usize, 4usize);
        let (rgb, raw, cell) = ramp_frames(w, h);
        let colour = |u: usize, v: usize, c: usize| [u as u8 * 10, v as u8 * 10, 100][c];
        let rgb_view = ImageView::new(&rgb, w, h, 3 * w, Layout::Rgb).unwrap();
        let raw_view = ImageView::new(&raw, w, h, w, Layout::Bayer(cell)).unwrap();
        // Where each turn puts pixel (u, v), worked by hand: a quarter clockwise takes the
        // top-left corner to the top-right.
        let by_hand = |turn: Turn, u: usize, v: usize| match turn {
            Turn::Upright => (u, v),
            Turn::Quarter => (h - 1 - v, u),
            Turn::Half => (w - 1 - u, h - 1 - v),
            Turn::ThreeQuarters => (v, w - 1 - u),
        };
        for turn in [Turn::Upright, Turn::Quarter, Turn::Half, Turn::ThreeQuarters] {
            let (t_rgb, t_raw) = (rgb_view.turned(turn), raw_view.turned(turn));
            let (tw, th) = turn.size(w, h);
            assert_eq!((t_rgb.width(), t_rgb.height()), (tw, th));
            let mut px = Vec::new();
            for v in 0..h {
                for u in 0..w {
                    let (tu, tv) = by_hand(turn, u, v);
                    t_rgb.mean_rows(tv, tv, tu, 1, &mut px);
                    assert_eq!(px, (0..3).map(|c| f32::from(colour(u, v, c))).collect::<Vec<_>>(), "{turn:?}");
                    assert_eq!(turn.forward((u as f64, v as f64), w, h), (tu as f64, tv as f64));
                }
            }
            // The mosaic read turned is the turned colours, on every inside row and column.
            let (mut x, mut y) = (Vec::new(), Vec::new());
            for tv in 1..th - 1 {
                t_rgb.mean_rows(tv, tv, 1, tw - 2, &mut x);
                t_raw.mean_rows(tv, tv, 1, tw - 2, &mut y);
                assert_eq!(x, y, "{turn:?} row {tv}");
            }
            // Turns add up: three more of the same take it round to the frame as it came.
            let back = t_rgb.turned(turn.then(turn).then(turn));
            back.mean_rows(1, 2, 1, 3, &mut x);
            rgb_view.mean_rows(1, 2, 1, 3, &mut y);
            assert_eq!((back.width(), x.clone()), (w, y.clone()), "{turn:?}");
        }
    }
}
