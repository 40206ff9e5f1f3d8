//! `plumb calib`: a camera's intrinsics from chessboard views (`intrinsics`), its pose in the
//! hull frame from surveyed targets (`extrinsics`: EPnP, then Levenberg–Marquardt; pixel centres
//! picked or ArUco markers found), and two cameras merged into a rig (`rig`), all written in the
//! rig file's form (INTERFACES.md §2).

use anyhow::{bail, Context, Result};
use clap::Subcommand;
use plumb_model::camera::Intrinsics;
use plumb_model::Vec3;
use plumb_vision::calib::pose_from_targets;
use plumb_vision::chessboard::{find_chessboard, Detector, LensModel};
use plumb_vision::workflow::{intrinsics_from_views, parse_board, pose_warnings};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

#[derive(Debug, Subcommand)]
pub enum CalibCommand {
    /// A camera's intrinsics and distortion from chessboard views (image files, or folders of them).
    Intrinsics {
        /// Views (png, jpg, bmp, tif) of one chessboard through one camera: folders (every
        /// image in them) or files.
        #[arg(long, num_args = 1.., required = true)]
        images: Vec<PathBuf>,
        /// Inner corners, COLSxROWS (OpenCV's pattern size), e.g. 11x8.
        #[arg(long)]
        board: String,
        /// The side of one square, mm.
        #[arg(long)]
        square_mm: f64,
        /// Where the camera's keys go (flat keys of INTERFACES.md §2, the input of `extrinsics`).
        #[arg(long)]
        out: PathBuf,
        /// Views that reproject worse than this (px RMS), or than 3× the median view, are
        /// dropped and named.
        #[arg(long, default_value_t = 1.0)]
        max_view_rms_px: f64,
        /// Hold k3 at zero (narrow lenses constrain it poorly).
        #[arg(long)]
        fix_k3: bool,
        /// Hold p1, p2 at zero (on narrow lenses they trade off against the principal point).
        #[arg(long)]
        zero_tangent: bool,
        #[arg(long)]
        json: bool,
    },
    /// Merge two cameras' tables (from `calib extrinsics`) into a rig file for `plumb run` and
    /// `plumb replay`.
    Rig {
        /// The left camera's table (a file with one [cameras.NAME] table, or flat keys).
        #[arg(long)]
        left: PathBuf,
        #[arg(long)]
        right: PathBuf,
        /// An [attitude] table to include (protocol, signs, latency_ms, reference_deg, …).
        #[arg(long)]
        attitude: Option<PathBuf>,
        #[arg(long)]
        out: PathBuf,
    },
    /// Hull→camera pose from targets: `id,x_mm,y_mm,z_mm,u_px,v_px` (hull-frame centres, pixels).
    Extrinsics {
        /// One camera's intrinsics: flat keys (width, height, fx, fy, cx, cy, dist) or a single
        /// [cameras.NAME] table.
        #[arg(long)]
        intrinsics: PathBuf,
        /// `id,x_mm,y_mm,z_mm,u_px,v_px`; with --images, `id,x_mm,y_mm,z_mm` (the pixel centres
        /// come from the ArUco markers found, matched by id).
        #[arg(long)]
        points: PathBuf,
        /// Views through this camera, at the pose being calibrated, in which to find the targets'
        /// ArUco markers (their centres are averaged over the views).
        #[arg(long, num_args = 1..)]
        images: Vec<PathBuf>,
        /// The markers' dictionary: NxN_M for N in 4–7 and M in 50, 100, 250, 1000;
        /// aruco_original; apriltag_16h5, _25h9, _36h10, _36h11 (OpenCV's DICT_… names too).
        #[arg(long, default_value = "4x4_50")]
        dictionary: String,
        /// Where the camera's rig table goes.
        #[arg(long)]
        out: PathBuf,
        #[arg(long)]
        json: bool,
    },
}

/// One camera's intrinsics from a file (flat keys, or one `[cameras.NAME]` table) and its name.
pub fn read_intrinsics(path: &Path) -> Result<(String, Intrinsics)> {
    let (name, keys) = camera_keys(path)?;
    Ok((name, plumb_runtime::rig::intrinsics_from_table(&keys, &path.display().to_string())?))
}

/// A surveyed target: its id, hull-frame centre (mm) and pixel centre (when the CSV has one).
type Target = (String, Vec3, Option<(f64, f64)>);

/// A line of a targets CSV: `id,x_mm,y_mm,z_mm[,u_px,v_px]`.
#[derive(Debug, serde::Deserialize)]
struct TargetRecord {
    id: String,
    x_mm: f64,
    y_mm: f64,
    z_mm: f64,
    #[serde(default)]
    u_px: Option<f64>,
    #[serde(default)]
    v_px: Option<f64>,
}

/// Targets from `id,x_mm,y_mm,z_mm[,u_px,v_px]`; the pixel columns are required when
/// `need_pixels`. Every number must be finite.
fn read_targets(path: &Path, need_pixels: bool) -> Result<Vec<Target>> {
    let names: &[&str] =
        if need_pixels { &["id", "x_mm", "y_mm", "z_mm", "u_px", "v_px"] } else { &["id", "x_mm", "y_mm", "z_mm"] };
    let rows = plumb_runtime::csv_file::read::<TargetRecord>(path, names)?.all()?;
    rows.into_iter()
        .map(|(line, r)| {
            let pixel = match (need_pixels, r.u_px, r.v_px) {
                (false, ..) => None,
                (true, Some(u), Some(v)) => Some((u, v)),
                _ => bail!("{}:{line}: target {} has no u_px,v_px", path.display(), r.id),
            };
            let p = Vec3::new(r.x_mm, r.y_mm, r.z_mm);
            if !p.iter().chain(pixel.iter().flat_map(|(u, v)| [u, v])).all(|v| v.is_finite()) {
                bail!("{}:{line}: target {}: every number must be finite", path.display(), r.id);
            }
            Ok((r.id, p, pixel))
        })
        .collect()
}

/// An image file as 8-bit gray, or why not.
fn read_gray(path: &Path) -> Result<image::GrayImage> {
    let img = image::ImageReader::open(path)
        .with_context(|| format!("{}", path.display()))?
        .with_guessed_format()
        .with_context(|| format!("{}", path.display()))?
        .decode()
        .with_context(|| format!("{}: unreadable image", path.display()))?;
    Ok(img.to_luma8())
}

/// The image files given: files as they are, folders as their image files in name order.
fn image_files(paths: &[PathBuf]) -> Result<Vec<PathBuf>> {
    let mut files = Vec::new();
    for path in paths {
        if !path.is_dir() {
            if !path.exists() {
                bail!("--images {}: no such file or folder", path.display());
            }
            files.push(path.clone());
            continue;
        }
        let mut found: Vec<PathBuf> = std::fs::read_dir(path)
            .with_context(|| format!("--images {}", path.display()))?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| {
                p.extension().and_then(|e| e.to_str()).is_some_and(|e| {
                    ["png", "jpg", "jpeg", "bmp", "tif", "tiff"].contains(&e.to_ascii_lowercase().as_str())
                })
            })
            .collect();
        found.sort();
        files.extend(found);
    }
    Ok(files)
}

/// What became of one chessboard view.
enum View {
    Corners { size: (u32, u32), corners: Vec<(f64, f64)> },
    NotFound,
    Unreadable(String),
}

fn intrinsics(
    images: &[PathBuf],
    board: &str,
    square_mm: f64,
    out: &Path,
    (max_view_rms_px, model): (f64, LensModel),
    json: bool,
) -> Result<ExitCode> {
    let (cols, rows) = parse_board(board).map_err(|e| anyhow::anyhow!("--board: {e}"))?;
    if !(square_mm.is_finite() && square_mm > 0.0) {
        bail!("--square-mm must be a positive length, got {square_mm}");
    }
    let files = image_files(images)?;
    let label = match images {
        [one] => one.display().to_string(),
        _ => format!("{} paths given with --images", images.len()),
    };
    if files.is_empty() {
        bail!("{label}: no images (png, jpg, bmp, tif)");
    }
    // The sector-based detector on every view; then, once it has shown the board's size to be
    // right, the classic one on the views it missed (steeply tilted boards), where it is safe.
    let bar = crate::progress(files.len() as u64, "finding corners");
    let all: Vec<usize> = (0..files.len()).collect();
    let mut results = detect_views(&files, &all, (cols, rows), Detector::SectorBased, &bar);
    bar.finish_and_clear();
    let missed: Vec<usize> = all.into_iter().filter(|i| matches!(results[*i], Some(View::NotFound))).collect();
    if results.iter().any(|v| matches!(v, Some(View::Corners { .. }))) && !missed.is_empty() {
        let bar = crate::progress(missed.len() as u64, "views missed, with the classic detector");
        for (i, view) in missed.iter().zip(detect_views(&files, &missed, (cols, rows), Detector::Classic, &bar)) {
            if matches!(view, Some(View::Corners { .. })) {
                results[*i] = view;
            }
        }
        bar.finish_and_clear();
    }
    let mut skipped: Vec<(String, String)> = Vec::new();
    let mut found: Vec<(String, Vec<(f64, f64)>)> = Vec::new();
    let mut size: Option<(u32, u32)> = None;
    for (file, view) in files.iter().zip(results) {
        let name = file.file_name().map_or_else(|| file.display().to_string(), |n| n.to_string_lossy().into_owned());
        match view {
            Some(View::Corners { size: s, corners }) => match size {
                Some(first) if first != s => {
                    skipped.push((name, format!("{}×{}, unlike the first view's {}×{}", s.0, s.1, first.0, first.1)))
                }
                _ => {
                    size = Some(s);
                    found.push((name, corners));
                }
            },
            Some(View::NotFound) => skipped.push((name, format!("no {cols}x{rows} chessboard found"))),
            Some(View::Unreadable(why)) => skipped.push((name, why)),
            None => skipped.push((name, "not processed".into())),
        }
    }
    for (name, why) in &skipped {
        eprintln!("skipped {name}: {why}");
    }
    let Some((width, height)) = size else {
        let hint = board_hint(&files, (cols, rows)).unwrap_or_default();
        bail!("{label}: no view shows the {cols}x{rows} chessboard whole ({} images){hint}", files.len());
    };
    let report =
        intrinsics_from_views((found, files.len()), ((cols, rows), square_mm), (width, height), model, max_view_rms_px)
            .with_context(|| label.clone())?;
    for (name, e) in &report.rejected {
        eprintln!("rejected {name}: reprojects {e:.3} px RMS (limit {:.3} px)", report.limit_px);
    }
    let (fit, found, rejected, coverage, warnings) =
        (&report.fit, &report.used, &report.rejected, report.coverage, report.warnings.clone());
    let k = fit.intrinsics;
    let text = format!(
        "# plumb calib intrinsics: {} views of {cols}x{rows} corners, {square_mm} mm squares, from {label}; RMS {:.4} px\n{}",
        found.len(),
        fit.rms_px,
        plumb_runtime::rig::intrinsics_toml(&k)?
    );
    std::fs::write(out, text).with_context(|| format!("writing {}", out.display()))?;
    if json {
        let v = serde_json::json!({
            "width": k.width, "height": k.height, "fx": k.fx, "fy": k.fy, "cx": k.cx, "cy": k.cy, "dist": k.dist,
            "rms_px": fit.rms_px,
            "coverage": coverage,
            "views": found.iter().zip(&fit.view_rms_px).map(|((n, _), e)| serde_json::json!({ "file": n, "rms_px": e })).collect::<Vec<_>>(),
            "rejected": rejected.iter().map(|(n, e)| serde_json::json!({ "file": n, "rms_px": e })).collect::<Vec<_>>(),
            "skipped": skipped.iter().map(|(n, why)| serde_json::json!({ "file": n, "why": why })).collect::<Vec<_>>(),
            "warnings": warnings,
        });
        plumb_runtime::outln!("{}", serde_json::to_string_pretty(&v)?);
    } else {
        for ((name, _), e) in found.iter().zip(&fit.view_rms_px) {
            plumb_runtime::outln!("view {name}: {e:.4} px RMS");
        }
        plumb_runtime::outln!(
            "fx {:.3} fy {:.3} cx {:.3} cy {:.3} dist [{:.5}, {:.5}, {:.6}, {:.6}, {:.5}]",
            k.fx,
            k.fy,
            k.cx,
            k.cy,
            k.dist[0],
            k.dist[1],
            k.dist[2],
            k.dist[3],
            k.dist[4]
        );
        plumb_runtime::outln!(
            "RMS {:.4} px over {} views ({} skipped, {} rejected); corners cover {:.0}% of the image",
            fit.rms_px,
            found.len(),
            skipped.len(),
            rejected.len(),
            100.0 * coverage
        );
        for w in &warnings {
            eprintln!("warning: {w}");
        }
        plumb_runtime::outln!("wrote {}", out.display());
    }
    Ok(ExitCode::SUCCESS)
}

/// The corners of `which` of `files`, searched on every core (a view is a few hundred ms), in
/// the order of `which`.
fn detect_views(
    files: &[PathBuf],
    which: &[usize],
    board: (u32, u32),
    detector: Detector,
    bar: &indicatif::ProgressBar,
) -> Vec<Option<View>> {
    use rayon::prelude::*;
    which
        .par_iter()
        .map(|&i| {
            let file = files.get(i)?;
            let view = match read_gray(file) {
                Err(e) => View::Unreadable(crate::error_chain(&e)),
                Ok(img) => match find_chessboard(img.as_raw(), img.width(), img.height(), board, detector) {
                    Ok(Some(corners)) => View::Corners { size: img.dimensions(), corners },
                    Ok(None) => View::NotFound,
                    Err(e) => View::Unreadable(format!("{}: {e}", file.display())),
                },
            };
            bar.inc(1);
            Some(view)
        })
        .collect()
}

/// When no view shows the board asked for: the size a few views do show, as a hint (the usual
/// slip is counting squares, one more than the inner corners each way).
fn board_hint(files: &[PathBuf], (cols, rows): (u32, u32)) -> Option<String> {
    let mut sizes = vec![(cols.checked_sub(1)?, rows.checked_sub(1)?), (cols + 1, rows + 1)];
    sizes.retain(|(c, r)| *c >= 2 && *r >= 2);
    for file in files.iter().take(3) {
        let Ok(img) = read_gray(file) else { continue };
        for &(c, r) in &sizes {
            if let Ok(Some(_)) = find_chessboard(img.as_raw(), img.width(), img.height(), (c, r), Detector::SectorBased)
            {
                return Some(format!(
                    "; {} shows {c}x{r} inner corners: --board counts the inner corners (where four squares meet), not the squares",
                    file.display()
                ));
            }
        }
    }
    None
}

/// Pixel centres of the targets from ArUco markers in `images`, averaged over the views;
/// targets not seen are dropped (and named), markers not surveyed are named.
fn targets_from_markers(
    targets: Vec<Target>,
    images: &[PathBuf],
    dictionary: &str,
    k: &Intrinsics,
) -> Result<Vec<Target>> {
    let mut seen: std::collections::BTreeMap<String, Vec<(f64, f64)>> = Default::default();
    let mut views = 0;
    for path in images {
        let img = match read_gray(path) {
            Ok(img) => img,
            Err(e) => {
                eprintln!("skipped {}", crate::error_chain(&e));
                continue;
            }
        };
        if img.dimensions() != (k.width, k.height) {
            eprintln!(
                "skipped {}: {}×{}, but the camera is {}×{}",
                path.display(),
                img.width(),
                img.height(),
                k.width,
                k.height
            );
            continue;
        }
        views += 1;
        for m in plumb_vision::aruco::detect_markers(img.as_raw(), img.width(), img.height(), dictionary, Some(k))? {
            seen.entry(m.id.to_string()).or_default().push(m.centre_px);
        }
    }
    if views == 0 {
        bail!("none of the {} images given with --images could be read", images.len());
    }
    let surveyed: std::collections::BTreeSet<&str> = targets.iter().map(|(id, _, _)| id.as_str()).collect();
    let strays: Vec<&str> = seen.keys().map(String::as_str).filter(|id| !surveyed.contains(id)).collect();
    if !strays.is_empty() {
        eprintln!("note: markers {} were found but are not in the survey", strays.join(", "));
    }
    let mut out = Vec::new();
    let mut unseen = Vec::new();
    for (id, p, _) in targets {
        match seen.get(&id) {
            Some(c) => {
                let n = c.len() as f64;
                let centre = c.iter().fold((0.0, 0.0), |a, q| (a.0 + q.0 / n, a.1 + q.1 / n));
                out.push((id, p, Some(centre)));
            }
            None => unseen.push(id),
        }
    }
    if !unseen.is_empty() {
        eprintln!("note: surveyed targets {} were not found in the images", unseen.join(", "));
    }
    Ok(out)
}

/// One camera's name and keys from a file: the single `[cameras.NAME]` table, or flat keys
/// (named "camera").
fn camera_keys(path: &Path) -> Result<(String, toml::Table)> {
    let text = std::fs::read_to_string(path).with_context(|| format!("{}", path.display()))?;
    let table: toml::Table = toml::from_str(&text).with_context(|| format!("{}", path.display()))?;
    match table.get("cameras").and_then(|c| c.as_table()) {
        Some(cams) if cams.len() == 1 => {
            let (name, v) = cams.iter().next().context("empty [cameras]")?;
            Ok((
                name.clone(),
                v.as_table().cloned().with_context(|| format!("{}: cameras.{name} is not a table", path.display()))?,
            ))
        }
        Some(cams) => bail!("{}: {} cameras; give a file with one", path.display(), cams.len()),
        None => Ok(("camera".into(), table)),
    }
}

fn rig(left: &Path, right: &Path, attitude: Option<&Path>, out: &Path) -> Result<ExitCode> {
    let mut cameras = toml::Table::new();
    cameras.insert("left".into(), toml::Value::Table(camera_keys(left)?.1));
    cameras.insert("right".into(), toml::Value::Table(camera_keys(right)?.1));
    let mut rig = toml::Table::new();
    if let Some(a) = attitude {
        let text = std::fs::read_to_string(a).with_context(|| format!("{}", a.display()))?;
        let mut t: toml::Table = toml::from_str(&text).with_context(|| format!("{}", a.display()))?;
        let table = match t.remove("attitude") {
            Some(toml::Value::Table(inner)) => inner,
            _ => t,
        };
        rig.insert("attitude".into(), toml::Value::Table(table));
    }
    rig.insert("cameras".into(), toml::Value::Table(cameras));
    let text = toml::to_string(&rig)?;
    // What is written must be a rig plumb accepts: check it with the rig reader.
    plumb_runtime::Rig::from_toml_str(&text, &out.display().to_string())?;
    std::fs::write(out, text).with_context(|| format!("writing {}", out.display()))?;
    plumb_runtime::outln!("wrote {} (cameras left = {}, right = {})", out.display(), left.display(), right.display());
    Ok(ExitCode::SUCCESS)
}

pub fn run(cmd: CalibCommand) -> Result<ExitCode> {
    let (intrinsics, points, images, dictionary, out, json) = match cmd {
        CalibCommand::Rig { left, right, attitude, out } => return rig(&left, &right, attitude.as_deref(), &out),
        CalibCommand::Intrinsics { images, board, square_mm, out, max_view_rms_px, fix_k3, zero_tangent, json } => {
            let model = LensModel { k3: !fix_k3, tangential: !zero_tangent };
            return self::intrinsics(&images, &board, square_mm, &out, (max_view_rms_px, model), json);
        }
        CalibCommand::Extrinsics { intrinsics, points, images, dictionary, out, json } => {
            (intrinsics, points, images, dictionary, out, json)
        }
    };
    let (name, k) = read_intrinsics(&intrinsics)?;
    let mut targets = read_targets(&points, images.is_empty())?;
    if !images.is_empty() {
        targets = targets_from_markers(targets, &images, &dictionary, &k)?;
    }
    if targets.len() < 4 {
        bail!(
            "{}: {} targets{}; a pose needs at least 4 (6 or more, spread in depth, for a firm one)",
            points.display(),
            targets.len(),
            if images.is_empty() { "" } else { " found in the images" }
        );
    }
    let pairs: Vec<(Vec3, (f64, f64))> = targets.iter().filter_map(|(_, p, q)| q.map(|q| (*p, q))).collect();
    let fit = pose_from_targets(&k, &pairs)?;
    let cam = &fit.camera;
    let ids: Vec<&str> = targets.iter().map(|(id, _, _)| id.as_str()).collect();
    let warnings = pose_warnings(&fit, &ids);
    let t = &cam.t_cam_from_hull_mm;
    let sigma_deg = fit.rotation_sigma_rad.to_degrees();
    let mut with_sigma = *cam;
    with_sigma.rotation_sigma_rad = fit.rotation_sigma_rad;
    // sigma_rotation_deg is the orientation's 1σ from the targets' residuals: it goes into every
    // measurement's σ.
    let table = format!(
        "# plumb calib extrinsics: {} targets, orientation 1σ {sigma_deg:.6}°\n{}",
        targets.len(),
        plumb_runtime::rig::camera_table_toml(&name, &with_sigma)?
    );
    std::fs::write(&out, &table).with_context(|| format!("writing {}", out.display()))?;
    if json {
        let v = serde_json::json!({
            "camera": name,
            "R_hull_cam": (0..9).map(|i| cam.cam_from_hull[(i / 3, i % 3)]).collect::<Vec<_>>(),
            "t_hull_cam_mm": [t.x, t.y, t.z],
            "sigma_rotation_deg": sigma_deg,
            "residuals_px": targets.iter().zip(&fit.residuals_px).map(|((id, _, _), r)| serde_json::json!({ "id": id, "px": r })).collect::<Vec<_>>(),
            "warnings": warnings,
        });
        plumb_runtime::outln!("{}", serde_json::to_string_pretty(&v)?);
    } else {
        for ((id, _, _), r) in targets.iter().zip(&fit.residuals_px) {
            plumb_runtime::outln!("target {id:>6}: {r:.3} px");
        }
        for w in &warnings {
            eprintln!("warning: {w}");
        }
        plumb_runtime::outln!("orientation 1σ {sigma_deg:.4}° (sigma_rotation_deg, from the residuals)");
        plumb_runtime::outln!("wrote {} ({name})", out.display());
    }
    Ok(ExitCode::SUCCESS)
}
