//! ArUco targets (OpenCV 4.6 contrib `aruco`): marker images to print, and marker centres found
//! in a view, for the camera's pose from surveyed targets.

use crate::calib::CalibError;
use opencv::core::{Mat, Point2f, Vector};
use opencv::prelude::*;
use plumb_model::camera::Intrinsics;

/// The dictionaries a user can name (`--dictionary`), as OpenCV names them without `DICT_`.
pub const DICTIONARIES: [(&str, i32); 21] = [
    ("4x4_50", opencv::aruco::DICT_4X4_50),
    ("4x4_100", opencv::aruco::DICT_4X4_100),
    ("4x4_250", opencv::aruco::DICT_4X4_250),
    ("4x4_1000", opencv::aruco::DICT_4X4_1000),
    ("5x5_50", opencv::aruco::DICT_5X5_50),
    ("5x5_100", opencv::aruco::DICT_5X5_100),
    ("5x5_250", opencv::aruco::DICT_5X5_250),
    ("5x5_1000", opencv::aruco::DICT_5X5_1000),
    ("6x6_50", opencv::aruco::DICT_6X6_50),
    ("6x6_100", opencv::aruco::DICT_6X6_100),
    ("6x6_250", opencv::aruco::DICT_6X6_250),
    ("6x6_1000", opencv::aruco::DICT_6X6_1000),
    ("7x7_50", opencv::aruco::DICT_7X7_50),
    ("7x7_100", opencv::aruco::DICT_7X7_100),
    ("7x7_250", opencv::aruco::DICT_7X7_250),
    ("7x7_1000", opencv::aruco::DICT_7X7_1000),
    ("aruco_original", opencv::aruco::DICT_ARUCO_ORIGINAL),
    ("apriltag_16h5", opencv::aruco::DICT_APRILTAG_16h5),
    ("apriltag_25h9", opencv::aruco::DICT_APRILTAG_25h9),
    ("apriltag_36h10", opencv::aruco::DICT_APRILTAG_36h10),
    ("apriltag_36h11", opencv::aruco::DICT_APRILTAG_36h11),
];

fn dictionary(name: &str) -> Result<opencv::core::Ptr<opencv::aruco::Dictionary>, CalibError> {
    // OpenCV's own spelling (`DICT_4X4_50`) is accepted too.
    let short = name.get(..5).filter(|p| p.eq_ignore_ascii_case("dict_")).map_or(name, |_| &name[5..]);
    let id = DICTIONARIES.iter().find(|(n, _)| n.eq_ignore_ascii_case(short)).map(|(_, id)| *id).ok_or_else(|| {
        let names: Vec<&str> = DICTIONARIES.iter().map(|(n, _)| *n).collect();
        CalibError::Input(format!("unknown ArUco dictionary {name:?} (one of {})", names.join(", ")))
    })?;
    Ok(opencv::aruco::get_predefined_dictionary_i32(id)?)
}

/// Marker `id` of `dict` as a `side_px × side_px` 8-bit image (black border of one cell).
pub fn marker_image(dict: &str, id: u32, side_px: u32) -> Result<Vec<u8>, CalibError> {
    let d = dictionary(dict)?;
    let size = d.bytes_list().rows();
    if id as i64 >= i64::from(size) {
        return Err(CalibError::Input(format!("marker id {id} is not in dictionary {dict} (ids 0–{})", size - 1)));
    }
    let mut img = Mat::default();
    opencv::aruco::draw_marker(&d, id as i32, side_px as i32, &mut img, 1)?;
    Ok(img.data_bytes()?.to_vec())
}

/// A marker found in a view: its id, its four corners (OpenCV's order: clockwise from the
/// marker's top-left) and its centre.
#[derive(Debug, Clone, PartialEq)]
pub struct Marker {
    pub id: u32,
    pub corners_px: [(f64, f64); 4],
    pub centre_px: (f64, f64),
}

/// Every marker of `dict` in an 8-bit gray view. With the camera's `lens`, the centres are
/// found in the undistorted image and distorted back, so they are exact on any lens.
pub fn detect_markers(
    gray: &[u8],
    width: u32,
    height: u32,
    dict: &str,
    lens: Option<&Intrinsics>,
) -> Result<Vec<Marker>, CalibError> {
    let n = (width as usize) * (height as usize);
    if gray.len() < n {
        return Err(CalibError::Input(format!("image buffer of {} bytes for {width}×{height}", gray.len())));
    }
    let img = Mat::new_rows_cols_with_data(height as i32, width as i32, &gray[..n])?;
    let d = dictionary(dict)?;
    let mut params = opencv::aruco::DetectorParameters::create()?;
    params.set_corner_refinement_method(opencv::aruco::CORNER_REFINE_SUBPIX);
    let mut corners: Vector<Vector<Point2f>> = Vector::new();
    let mut ids: Vector<i32> = Vector::new();
    let mut rejected: Vector<Vector<Point2f>> = Vector::new();
    opencv::aruco::detect_markers(&img, &d, &mut corners, &mut ids, &params, &mut rejected)?;
    let mut out = Vec::new();
    for (id, quad) in ids.iter().zip(corners.iter()) {
        let q: Vec<(f64, f64)> = quad.iter().map(|p| (f64::from(p.x), f64::from(p.y))).collect();
        let (Ok(id), [a, b, c, e]) = (u32::try_from(id), q.as_slice()) else { continue };
        let corners_px = [*a, *b, *c, *e];
        // The centre is where the diagonals cross: the exact image of the square's centre under
        // perspective (where the corners' mean is not), once the lens's distortion is removed.
        let centre_px = match lens.filter(|k| !k.is_pinhole()) {
            None => intersect(*a, *c, *b, *e),
            Some(k) => {
                let und = |p: (f64, f64)| k.undistort_pixel_normalized(p.0, p.1);
                match (und(*a), und(*b), und(*c), und(*e)) {
                    (Some(a), Some(b), Some(c), Some(e)) => intersect(a, c, b, e).map(|(x, y)| {
                        let (xd, yd) = k.distort_normalized(x, y);
                        (k.fx * xd + k.cx, k.fy * yd + k.cy)
                    }),
                    _ => None,
                }
            }
        };
        let Some(centre_px) = centre_px else { continue };
        out.push(Marker { id, corners_px, centre_px });
    }
    out.sort_by_key(|m| m.id);
    Ok(out)
}

/// Where segment p0–p1 crosses q0–q1 (as lines), if they are not parallel.
fn intersect(p0: (f64, f64), p1: (f64, f64), q0: (f64, f64), q1: (f64, f64)) -> Option<(f64, f64)> {
    let (dx1, dy1) = (p1.0 - p0.0, p1.1 - p0.1);
    let (dx2, dy2) = (q1.0 - q0.0, q1.1 - q0.1);
    let den = dx1 * dy2 - dy1 * dx2;
    if den.abs() < 1e-12 {
        return None;
    }
    let s = ((q0.0 - p0.0) * dy2 - (q0.1 - p0.1) * dx2) / den;
    Some((p0.0 + s * dx1, p0.1 + s * dy1))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dictionaries_by_our_name_or_opencvs() {
        for name in ["4x4_50", "DICT_6X6_250", "dict_apriltag_36h11", "ARUCO_ORIGINAL"] {
            assert!(dictionary(name).is_ok(), "{name}");
        }
        let e = dictionary("4x4_51").err().unwrap().to_string();
        assert!(e.contains("4x4_51") && e.contains("apriltag_36h11"), "{e}");
    }
}
