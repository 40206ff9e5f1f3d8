//! The calibration workflow's policy, apart from files and printing: which chessboard views a
//! camera's intrinsics are computed from (views that disagree with the rest are dropped and
//! named), and what an operator is warned about in the intrinsics and in a pose from surveyed
//! targets. `plumb calib` reads the files, calls these and prints their reports.

use crate::calib::{CalibError, PoseFit};
use crate::chessboard::{calibrate_intrinsics, coverage, IntrinsicsFit, LensModel};

/// Fewest usable views for a calibration (10–20 is usual).
pub const MIN_VIEWS: usize = 5;

/// `COLSxROWS` (inner corners, OpenCV's pattern size) as numbers.
pub fn parse_board(s: &str) -> Result<(u32, u32), CalibError> {
    let parsed = s
        .split_once(['x', 'X', '×'])
        .and_then(|(c, r)| Some((c.trim().parse::<u32>().ok()?, r.trim().parse::<u32>().ok()?)));
    match parsed {
        // A square board is fine for intrinsics: a view's corner order may turn by 90°, which
        // is only another pose of the same plane.
        Some((c, r)) if c >= 2 && r >= 2 => Ok((c, r)),
        _ => Err(CalibError::Input(format!("board {s:?}: expected COLSxROWS inner corners, e.g. 11x8"))),
    }
}

/// A chessboard view: its name (the file) and its corners, px.
pub type View = (String, Vec<(f64, f64)>);

/// Intrinsics from views, and what became of each view.
#[derive(Debug)]
pub struct IntrinsicsReport {
    pub fit: IntrinsicsFit,
    /// The views the fit used, in order (`fit.view_rms_px` is theirs).
    pub used: Vec<View>,
    /// Views dropped for reprojecting worse than `limit_px`, with their RMS, px.
    pub rejected: Vec<(String, f64)>,
    pub limit_px: f64,
    /// Share of the image (6×6 cells) that the corners cover.
    pub coverage: f64,
    pub warnings: Vec<String>,
}

/// Calibrates from `views` (the usable ones of `tried` images) of a `board` (inner corners) of
/// `square_mm` squares on an image of `size`; then drops the views that reproject worse than `max_view_rms_px` or 3× the median
/// view (a moved board, motion blur, a mis-ordered detection) and calibrates again on the rest.
pub fn intrinsics_from_views(
    (views, tried): (Vec<View>, usize),
    (board, square_mm): ((u32, u32), f64),
    size: (u32, u32),
    model: LensModel,
    max_view_rms_px: f64,
) -> Result<IntrinsicsReport, CalibError> {
    if views.len() < MIN_VIEWS {
        return Err(CalibError::Input(format!(
            "only {} of {tried} views are usable; a calibration needs at least {MIN_VIEWS} (10–20 is usual), the board tilted and moved over the whole image",
            views.len()
        )));
    }
    let corners = |v: &[View]| v.iter().map(|(_, c)| c.clone()).collect::<Vec<_>>();
    let mut fit = calibrate_intrinsics(&corners(&views), board, square_mm, size, model)?;
    let mut sorted = fit.view_rms_px.clone();
    sorted.sort_by(f64::total_cmp);
    let median = sorted[sorted.len() / 2];
    let limit_px = max_view_rms_px.min((3.0 * median).max(0.25));
    let mut rejected = Vec::new();
    let mut used = Vec::new();
    for (view, e) in views.into_iter().zip(fit.view_rms_px.clone()) {
        if e <= limit_px {
            used.push(view);
        } else {
            rejected.push((view.0, e));
        }
    }
    if !rejected.is_empty() {
        if used.len() < MIN_VIEWS {
            return Err(CalibError::Input(format!(
                "only {} views are left after rejecting {} outliers; a calibration needs at least {MIN_VIEWS}",
                used.len(),
                rejected.len()
            )));
        }
        fit = calibrate_intrinsics(&corners(&used), board, square_mm, size, model)?;
    }
    let coverage = coverage(&corners(&used), size.0, size.1);
    let mut warnings = Vec::new();
    if used.len() < 10 {
        warnings.push(format!("only {} views: 10–20 views give firmer intrinsics", used.len()));
    }
    if coverage < 0.5 {
        warnings.push(format!(
            "the corners cover only {:.0}% of the image (6×6 cells): the distortion near the edges is guessed; add views with the board near the edges and corners",
            100.0 * coverage
        ));
    }
    Ok(IntrinsicsReport { fit, used, rejected, limit_px, coverage, warnings })
}

/// What an operator is warned about in a pose from targets (named by `ids`, in the order of
/// `fit.residuals_px`).
pub fn pose_warnings(fit: &PoseFit, ids: &[&str]) -> Vec<String> {
    let mut warnings = Vec::new();
    if ids.len() < 6 {
        warnings.push(format!("only {} targets: the pose has little redundancy", ids.len()));
    }
    if fit.planarity < 0.05 {
        warnings
            .push(format!("the targets are nearly coplanar (off-plane spread {:.3} of their extent)", fit.planarity));
    }
    let off: Vec<String> = ids
        .iter()
        .zip(&fit.residuals_px)
        .filter(|(_, r)| **r > 2.0)
        .map(|(id, r)| format!("{id} ({r:.2} px)"))
        .collect();
    if !off.is_empty() {
        let one = off.len() == 1;
        warnings.push(format!(
            "target{} {} reproject{} more than 2 px off: check the survey and the pixel centre",
            if one { "" } else { "s" },
            off.join(", "),
            if one { "s" } else { "" }
        ));
    }
    warnings
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn boards_parse_or_say_what_is_expected() {
        assert_eq!(parse_board("11x8").unwrap(), (11, 8));
        assert_eq!(parse_board(" 9 × 6 ").unwrap(), (9, 6));
        for bad in ["11", "1x8", "axb", ""] {
            assert!(parse_board(bad).unwrap_err().to_string().contains("COLSxROWS"), "{bad}");
        }
    }

    #[test]
    fn too_few_views_are_refused_before_any_fit() {
        let views: Vec<View> = (0..3).map(|i| (format!("v{i}"), vec![])).collect();
        let e = intrinsics_from_views((views, 3), ((11, 8), 30.0), (2048, 4096), LensModel::default(), 1.0);
        assert!(e.unwrap_err().to_string().contains("only 3 of 3 views are usable"));
    }
}
