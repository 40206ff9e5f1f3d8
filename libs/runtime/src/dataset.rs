//! The dataset folder (INTERFACES.md §3): `rig.toml`, `frames.csv`, `attitude.csv`,
//! `truth.json`. Readers name the file and line at fault; a bad line is an error value, never a
//! panic.

use plumb_model::attitude::EulerDeg;
use plumb_model::{PileAngles, Vec3};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

#[derive(Debug, thiserror::Error)]
pub enum DatasetError {
    #[error("{path}: {source}")]
    Read { path: String, source: std::io::Error },
    #[error("{path}:{line}: {message}")]
    Line { path: String, line: usize, message: String },
    #[error("{path}: {message}")]
    Invalid { path: String, message: String },
}

/// One frame of `frames.csv`.
#[derive(Debug, Clone, PartialEq)]
pub struct FrameRow {
    pub t_ns: i64,
    pub camera: String,
    /// Absolute path of the image.
    pub file: PathBuf,
}

fn read(path: &Path) -> Result<String, DatasetError> {
    std::fs::read_to_string(path).map_err(|source| DatasetError::Read { path: path.display().to_string(), source })
}

/// The positions of the expected columns in a CSV header (extra columns are allowed and
/// ignored; a missing one is an error naming it).
fn columns(path: &Path, header: Option<&str>, expect: &[&str]) -> Result<Vec<usize>, DatasetError> {
    let got: Vec<&str> = header.unwrap_or("").split(',').map(str::trim).collect();
    expect
        .iter()
        .map(|name| {
            got.iter().position(|g| g == name).ok_or_else(|| DatasetError::Invalid {
                path: path.display().to_string(),
                message: format!("header {:?} has no column {name:?} (needs {})", got.join(","), expect.join(",")),
            })
        })
        .collect()
}

/// `frames.csv`, in time order (`t_ns,camera,file`; files relative to the dataset).
pub fn read_frames(dataset: &Path) -> Result<Vec<FrameRow>, DatasetError> {
    let path = dataset.join("frames.csv");
    let text = read(&path)?;
    let mut lines = text.lines();
    let col = columns(&path, lines.next(), &["t_ns", "camera", "file"])?;
    let mut rows = Vec::new();
    for (i, line) in lines.enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        let bad = |message: String| DatasetError::Line { path: path.display().to_string(), line: i + 2, message };
        let f: Vec<&str> = line.split(',').map(str::trim).collect();
        let (Some(t), Some(c), Some(file)) = (f.get(col[0]), f.get(col[1]), f.get(col[2])) else {
            return Err(bad(format!("expected t_ns,camera,file, got {line:?}")));
        };
        let t_ns = t.parse::<i64>().map_err(|e| bad(format!("t_ns {t:?}: {e}")))?;
        rows.push(FrameRow { t_ns, camera: c.to_string(), file: dataset.join(file) });
    }
    rows.sort_by_key(|r| r.t_ns);
    Ok(rows)
}

/// One attitude sample of `attitude.csv`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AttitudeRow {
    pub t_ns: i64,
    pub euler: EulerDeg,
}

/// `attitude.csv` (`t_ns,roll_deg,pitch_deg,yaw_deg`), in time order. Lines that do not parse
/// are returned as errors beside the good ones, so a reader can count and skip them.
pub fn read_attitude(dataset: &Path) -> Result<(Vec<AttitudeRow>, Vec<DatasetError>), DatasetError> {
    let path = dataset.join("attitude.csv");
    let text = read(&path)?;
    let mut lines = text.lines();
    let col = columns(&path, lines.next(), &["t_ns", "roll_deg", "pitch_deg", "yaw_deg"])?;
    let (mut rows, mut bad) = (Vec::new(), Vec::new());
    for (i, line) in lines.enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        let f: Vec<&str> = line.split(',').map(str::trim).collect();
        let num = |k: usize| f.get(col[k]).and_then(|x| x.parse::<f64>().ok());
        let parsed = f.get(col[0]).and_then(|t| t.parse::<i64>().ok()).and_then(|t| {
            let e = EulerDeg::new(num(1)?, num(2)?, num(3)?);
            e.is_finite().then_some(AttitudeRow { t_ns: t, euler: e })
        });
        match parsed {
            Some(r) => rows.push(r),
            None => bad.push(DatasetError::Line {
                path: path.display().to_string(),
                line: i + 2,
                message: format!("not t_ns,roll_deg,pitch_deg,yaw_deg with finite numbers: {line:?}"),
            }),
        }
    }
    rows.sort_by_key(|r| r.t_ns);
    Ok((rows, bad))
}

/// The earliest timestamp of the dataset's frames and attitude: replay sources pace against it,
/// so frames and samples keep their relative timing.
pub fn earliest_t_ns(dataset: &Path) -> Option<i64> {
    let frames = read_frames(dataset).ok().and_then(|f| f.first().map(|r| r.t_ns));
    let attitude = read_attitude(dataset).ok().and_then(|(a, _)| a.first().map(|r| r.t_ns));
    match (frames, attitude) {
        (Some(a), Some(b)) => Some(a.min(b)),
        (a, b) => a.or(b),
    }
}

/// `truth.json`: the axis in the global frame and its angles.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct TruthFile {
    pub axis_global: Option<[f64; 3]>,
    #[serde(flatten)]
    pub angles: Option<PileAngles>,
}

/// The truth of a dataset, if it has a `truth.json`: from `axis_global` when given (the angles
/// follow from it exactly), else from the angle fields.
pub fn read_truth(dataset: &Path) -> Result<Option<PileAngles>, DatasetError> {
    let path = dataset.join("truth.json");
    if !path.exists() {
        return Ok(None);
    }
    let text = read(&path)?;
    let invalid = |message: String| DatasetError::Invalid { path: path.display().to_string(), message };
    let t: serde_json::Value = serde_json::from_str(&text).map_err(|e| invalid(e.to_string()))?;
    if let Some(a) = t.get("axis_global").and_then(|v| v.as_array()) {
        let v: Vec<f64> = a.iter().filter_map(serde_json::Value::as_f64).collect();
        if v.len() == 3 {
            return PileAngles::from_axis_global(&Vec3::new(v[0], v[1], v[2]))
                .map(Some)
                .ok_or_else(|| invalid("axis_global is zero or not finite".into()));
        }
        return Err(invalid("axis_global needs 3 numbers".into()));
    }
    let angles: PileAngles = serde_json::from_value(t).map_err(|e| invalid(format!("no axis_global, and {e}")))?;
    Ok(Some(angles))
}

/// Writes `truth.json` for an axis.
pub fn write_truth(dataset: &Path, axis_global: &Vec3) -> Result<(), DatasetError> {
    let path = dataset.join("truth.json");
    let angles = PileAngles::from_axis_global(axis_global)
        .ok_or_else(|| DatasetError::Invalid { path: path.display().to_string(), message: "zero axis".into() })?;
    let mut v = serde_json::to_value(angles)
        .map_err(|e| DatasetError::Invalid { path: path.display().to_string(), message: e.to_string() })?;
    v["axis_global"] = serde_json::json!([axis_global.x, axis_global.y, axis_global.z]);
    let text = serde_json::to_string_pretty(&v).unwrap_or_default() + "\n";
    std::fs::write(&path, text).map_err(|source| DatasetError::Read { path: path.display().to_string(), source })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_frames_and_attitude_and_names_bad_lines() {
        let d = tempfile::tempdir().unwrap();
        std::fs::write(d.path().join("frames.csv"), "t_ns,camera,file\n200,left,a.png\n100,right,b.png\n").unwrap();
        let f = read_frames(d.path()).unwrap();
        assert_eq!(f[0].t_ns, 100);
        assert_eq!(f[1].file, d.path().join("a.png"));
        std::fs::write(d.path().join("frames.csv"), "t_ns,camera,file\nxx,left,a.png\n").unwrap();
        let e = read_frames(d.path()).unwrap_err().to_string();
        assert!(e.contains("frames.csv:2") && e.contains("t_ns"), "{e}");
        std::fs::write(
            d.path().join("attitude.csv"),
            "t_ns,roll_deg,pitch_deg,yaw_deg\n0,1,2,3\n5,nan,0,0\n10,1,2\n20,0,0,0\n",
        )
        .unwrap();
        let (rows, bad) = read_attitude(d.path()).unwrap();
        assert_eq!(rows.len(), 2);
        assert_eq!(bad.len(), 2);
        assert!(bad[0].to_string().contains("attitude.csv:3"));
        std::fs::write(d.path().join("attitude.csv"), "time,roll\n").unwrap();
        assert!(read_attitude(d.path()).unwrap_err().to_string().contains("no column \"t_ns\""));
        // Extra columns are fine.
        std::fs::write(d.path().join("attitude.csv"), "t_ns,heave_m,roll_deg,pitch_deg,yaw_deg\n0,0.5,1,2,3\n")
            .unwrap();
        assert_eq!(read_attitude(d.path()).unwrap().0[0].euler.pitch_deg, 2.0);
    }

    #[test]
    fn truth_from_the_axis_or_the_angles() {
        let d = tempfile::tempdir().unwrap();
        assert!(read_truth(d.path()).unwrap().is_none());
        write_truth(d.path(), &Vec3::new(0.01, 0.0, 1.0)).unwrap();
        let t = read_truth(d.path()).unwrap().unwrap();
        assert!((t.inclination_deg - 0.01f64.atan().to_degrees()).abs() < 1e-12);
        std::fs::write(d.path().join("truth.json"), "{\"verticality_deg\": 89.5}").unwrap();
        assert!(read_truth(d.path()).is_err(), "angles alone must be complete");
    }
}
