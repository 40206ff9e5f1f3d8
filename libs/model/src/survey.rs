//! Total-station survey of a pile (paper §4.2–4.3): a geometric circle fit per horizontal
//! section (valid on the partial arc an instrument sees), and the axis through the centres.

use crate::Vec3;

/// A circle in a horizontal section: centre (x, y) at height z, radius, RMS residual, mm.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SectionFit {
    pub centre: Vec3,
    pub radius_mm: f64,
    pub rms_mm: f64,
    pub points: usize,
}

/// Why a survey gave no axis.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SurveyError {
    #[error("section {0}: needs at least 3 points, has {1}")]
    TooFewPoints(String, usize),
    #[error("section {0}: the points are collinear; no circle fits")]
    Collinear(String),
    #[error("needs at least 2 sections for an axis, has {0}")]
    TooFewSections(usize),
    #[error("the section centres coincide: no axis direction")]
    NoDirection,
}

/// The geometric least-squares circle through points (x, y): an algebraic (Kåsa) start, then
/// Gauss–Newton on the distances to the circle. A partial arc is fine; a straight line is not.
pub fn fit_circle(name: &str, pts: &[(f64, f64)]) -> Result<(f64, f64, f64, f64), SurveyError> {
    if pts.len() < 3 {
        return Err(SurveyError::TooFewPoints(name.into(), pts.len()));
    }
    let n = pts.len() as f64;
    let (mx, my) = pts.iter().fold((0.0, 0.0), |(a, b), p| (a + p.0, b + p.1));
    let (mx, my) = (mx / n, my / n);
    // Kåsa: x² + y² + D·x + E·y + F = 0, centred for conditioning.
    let mut a = nalgebra::Matrix3::<f64>::zeros();
    let mut b = nalgebra::Vector3::<f64>::zeros();
    for &(x, y) in pts {
        let (u, v) = (x - mx, y - my);
        let row = nalgebra::Vector3::new(u, v, 1.0);
        a += row * row.transpose();
        b -= row * (u * u + v * v);
    }
    let sol = a.try_inverse().ok_or_else(|| SurveyError::Collinear(name.into()))? * b;
    let (mut cx, mut cy) = (-sol[0] / 2.0, -sol[1] / 2.0);
    let r2 = cx * cx + cy * cy - sol[2];
    if !(r2.is_finite() && r2 > 0.0) {
        return Err(SurveyError::Collinear(name.into()));
    }
    let mut r = r2.sqrt();
    for _ in 0..50 {
        let (mut jtj, mut jtr) = (nalgebra::Matrix3::<f64>::zeros(), nalgebra::Vector3::<f64>::zeros());
        for &(x, y) in pts {
            let (dx, dy) = (x - mx - cx, y - my - cy);
            let d = dx.hypot(dy).max(1e-12);
            let j = nalgebra::Vector3::new(-dx / d, -dy / d, -1.0);
            let res = d - r;
            jtj += j * j.transpose();
            jtr += j * res;
        }
        let Some(step) = jtj.try_inverse().map(|m| m * jtr) else { break };
        cx -= step[0];
        cy -= step[1];
        r -= step[2];
        if step.norm() < 1e-10 {
            break;
        }
    }
    let rms = (pts.iter().map(|&(x, y)| ((x - mx - cx).hypot(y - my - cy) - r).powi(2)).sum::<f64>() / n).sqrt();
    if !(r.is_finite() && r > 0.0) {
        return Err(SurveyError::Collinear(name.into()));
    }
    Ok((cx + mx, cy + my, r, rms))
}

/// A point is an outlier (a weld bead, a shackle, a reflection) when it lies further from the
/// circle fitted to the others than this many times their RMS residual. The circle is fitted
/// without the point under test, because a free-radius fit on a short arc bends towards an
/// outlier and hides it from its own residual.
const OUTLIER_SIGMAS: f64 = 5.0;

/// Residuals below this are never outliers, however tight the rest: a total station's own noise
/// is about a millimetre at a pile's range.
const OUTLIER_FLOOR_MM: f64 = 1.0;

/// How many of the worst-fitting points are tested each round (each test is one fit).
const OUTLIER_CANDIDATES: usize = 16;

/// A section's circle after outliers are dropped: centre (x, y), radius and RMS residual (mm),
/// and the indices (into the points given) of the points dropped.
#[derive(Debug, Clone, PartialEq)]
pub struct CircleFit {
    pub x_mm: f64,
    pub y_mm: f64,
    pub radius_mm: f64,
    pub rms_mm: f64,
    pub dropped: Vec<usize>,
}

/// [`fit_circle`], dropping outliers one at a time, worst first, while more than 4 points remain.
pub fn fit_circle_robust(name: &str, pts: &[(f64, f64)]) -> Result<CircleFit, SurveyError> {
    let mut keep: Vec<usize> = (0..pts.len()).collect();
    let mut dropped = Vec::new();
    loop {
        let kept: Vec<(f64, f64)> = keep.iter().map(|&i| pts[i]).collect();
        let circle = fit_circle(name, &kept)?;
        match worst_outlier(name, &kept, circle) {
            Some(i) if kept.len() > 4 => dropped.push(keep.remove(i)),
            _ => {
                dropped.sort_unstable();
                let (x_mm, y_mm, radius_mm, rms_mm) = circle;
                return Ok(CircleFit { x_mm, y_mm, radius_mm, rms_mm, dropped });
            }
        }
    }
}

/// The index of the point furthest from the circle through the others, in units of their RMS,
/// if it is an outlier; only the points furthest from `circle` are tested.
fn worst_outlier(name: &str, pts: &[(f64, f64)], (x, y, r, _): (f64, f64, f64, f64)) -> Option<usize> {
    let mut order: Vec<(usize, f64)> =
        pts.iter().enumerate().map(|(i, p)| (i, ((p.0 - x).hypot(p.1 - y) - r).abs())).collect();
    order.sort_by(|a, b| b.1.total_cmp(&a.1));
    let mut worst: Option<(usize, f64)> = None;
    for &(i, _) in order.iter().take(OUTLIER_CANDIDATES) {
        let others: Vec<(f64, f64)> = pts.iter().enumerate().filter(|(j, _)| *j != i).map(|(_, p)| *p).collect();
        let Ok((ox, oy, or, orms)) = fit_circle(name, &others) else { continue };
        let off = ((pts[i].0 - ox).hypot(pts[i].1 - oy) - or).abs();
        if off > (OUTLIER_SIGMAS * orms).max(OUTLIER_FLOOR_MM) && worst.is_none_or(|(_, w)| off > w) {
            worst = Some((i, off));
        }
    }
    worst.map(|(i, _)| i)
}

/// The pile axis through section centres: the least-squares 3-D line (its direction is the
/// principal axis of the centres), oriented upward. Returns the direction and a point on it.
pub fn axis_through(centres: &[Vec3]) -> Result<(Vec3, Vec3), SurveyError> {
    if centres.len() < 2 {
        return Err(SurveyError::TooFewSections(centres.len()));
    }
    let mean = centres.iter().fold(Vec3::zeros(), |a, c| a + c) / centres.len() as f64;
    let mut cov = nalgebra::Matrix3::<f64>::zeros();
    for c in centres {
        let d = c - mean;
        cov += d * d.transpose();
    }
    let eig = cov.symmetric_eigen();
    let (i, _) = eig
        .eigenvalues
        .iter()
        .enumerate()
        .fold((0, f64::MIN), |(bi, bv), (i, &v)| if v > bv { (i, v) } else { (bi, bv) });
    let d = eig.eigenvectors.column(i).into_owned();
    let d = d.try_normalize(1e-12).ok_or(SurveyError::NoDirection)?;
    Ok((if d.z < 0.0 { -d } else { d }, mean))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::PileAngles;

    #[test]
    fn partial_arcs_with_noise_give_the_axis() {
        let axis = PileAngles::axis_from_inclination(0.7, 40.0);
        let (r, base) = (2500.0, Vec3::new(4000.0, 5000.0, 0.0));
        let mut seed = 7u64;
        let mut noise = || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            ((seed % 20001) as f64 / 10000.0 - 1.0) * 0.1
        };
        let mut centres = Vec::new();
        for k in 0..5 {
            let z = 1000.0 + k as f64 * 3000.0;
            let c = base + axis * (z / axis.z);
            // A 100° arc, the side an instrument sees.
            let pts: Vec<(f64, f64)> = (0..12)
                .map(|i| {
                    let a = f64::to_radians(200.0 + 100.0 * i as f64 / 11.0);
                    (c.x + r * a.cos() + noise(), c.y + r * a.sin() + noise())
                })
                .collect();
            let (cx, cy, rr, rms) = fit_circle(&format!("{k}"), &pts).unwrap();
            assert!((rr - r).abs() < 1.0 && rms < 0.2, "r {rr} rms {rms}");
            centres.push(Vec3::new(cx, cy, z));
        }
        let (d, _) = axis_through(&centres).unwrap();
        let got = PileAngles::from_axis_global(&d).unwrap();
        assert!((got.inclination_deg - 0.7).abs() < 0.05, "{got:?}");
        assert!(fit_circle("flat", &[(0.0, 0.0), (1.0, 1.0), (2.0, 2.0)]).is_err());
        assert!(fit_circle_robust("flat", &[(0.0, 0.0), (1.0, 1.0), (2.0, 2.0), (3.0, 3.0), (4.0, 4.0)]).is_err());
        assert!(fit_circle("two", &[(0.0, 0.0), (1.0, 1.0)]).is_err());
    }

    #[test]
    fn an_outlier_on_the_arc_is_dropped_and_the_centre_kept() {
        let (cx, cy, r) = (1000.0, -2000.0, 2500.0);
        let mut pts: Vec<(f64, f64)> = (0..12)
            .map(|i| {
                let a = f64::to_radians(30.0 + 8.0 * i as f64);
                // ±0.1 mm of deterministic ripple, as an instrument's noise.
                let e = 0.1 * (i as f64 * 2.3).sin();
                (cx + (r + e) * a.cos(), cy + (r + e) * a.sin())
            })
            .collect();
        let clean = fit_circle_robust("clean", &pts).unwrap();
        assert!(clean.dropped.is_empty(), "{clean:?}");
        // A weld bead 8 mm proud of the surface.
        let a = f64::to_radians(30.0 + 8.0 * 5.0);
        pts[5] = (cx + (r + 8.0) * a.cos(), cy + (r + 8.0) * a.sin());
        let naive = fit_circle("bead", &pts).unwrap();
        let fit = fit_circle_robust("bead", &pts).unwrap();
        assert_eq!(fit.dropped, vec![5]);
        let off = |x: f64, y: f64| (x - cx).hypot(y - cy);
        assert!(off(fit.x_mm, fit.y_mm) < 0.5, "{fit:?}");
        assert!(off(naive.0, naive.1) > off(fit.x_mm, fit.y_mm));
    }
}
