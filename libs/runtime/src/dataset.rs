//! The dataset folder (INTERFACES.md §3): `rig.toml`, `frames.csv`, `attitude.csv`,
//! `truth.json`. Readers name the file and line at fault; a bad line is an error value, never a
//! panic.

use crate::csv_file::{self, CsvError};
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

impl From<CsvError> for DatasetError {
    fn from(e: CsvError) -> Self {
        match e {
            CsvError::Io { path, source } => Self::Read { path, source },
            CsvError::Line { path, line, message } => Self::Line { path, line: line as usize, message },
            CsvError::Column { path, header, column, needs } => {
                Self::Invalid { path, message: format!("header {header:?} has no column {column:?} (needs {needs})") }
            }
        }
    }
}

/// A line of `frames.csv` as written (`file` relative to the dataset).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FrameRecord {
    pub t_ns: i64,
    pub camera: String,
    pub file: String,
}

/// `frames.csv`, in time order (`t_ns,camera,file`; files relative to the dataset).
pub fn read_frames(dataset: &Path) -> Result<Vec<FrameRow>, DatasetError> {
    let path = dataset.join("frames.csv");
    let records = csv_file::read::<FrameRecord>(&path, &["t_ns", "camera", "file"])?.all()?;
    let mut rows: Vec<FrameRow> = records
        .into_iter()
        .map(|(_, r)| FrameRow { t_ns: r.t_ns, camera: r.camera, file: dataset.join(r.file) })
        .collect();
    rows.sort_by_key(|r| r.t_ns);
    Ok(rows)
}

/// One attitude sample of `attitude.csv`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AttitudeRow {
    pub t_ns: i64,
    pub euler: EulerDeg,
}

/// A line of `attitude.csv`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct AttitudeRecord {
    pub t_ns: i64,
    pub roll_deg: f64,
    pub pitch_deg: f64,
    pub yaw_deg: f64,
}

/// `attitude.csv` (`t_ns,roll_deg,pitch_deg,yaw_deg`), in time order. Lines that do not parse
/// are returned as errors beside the good ones, so a reader can count and skip them.
pub fn read_attitude(dataset: &Path) -> Result<(Vec<AttitudeRow>, Vec<DatasetError>), DatasetError> {
    let path = dataset.join("attitude.csv");
    let records = csv_file::read::<AttitudeRecord>(&path, &["t_ns", "roll_deg", "pitch_deg", "yaw_deg"])?;
    let mut bad: Vec<DatasetError> = records.bad.into_iter().map(DatasetError::from).collect();
    let mut rows = Vec::new();
    for (line, r) in records.rows {
        let euler = EulerDeg::new(r.roll_deg, r.pitch_deg, r.yaw_deg);
        if euler.is_finite() {
            rows.push(AttitudeRow { t_ns: r.t_ns, euler });
        } else {
            bad.push(DatasetError::Line {
                path: path.display().to_string(),
                line: line as usize,
                message: format!("angles must be finite: {r:?}"),
            });
        }
    }
    bad.sort_by_key(|e| match e {
        DatasetError::Line { line, .. } => *line,
        _ => 0,
    });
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
    fn frames_and_attitude_round_trip() {
        let d = tempfile::tempdir().unwrap();
        let frames = vec![FrameRecord { t_ns: 5, camera: "left".into(), file: "frames/left_000000.png".into() }];
        csv_file::write(&d.path().join("frames.csv"), &frames).unwrap();
        let back = read_frames(d.path()).unwrap();
        assert_eq!((back[0].t_ns, back[0].camera.as_str()), (5, "left"));
        assert_eq!(back[0].file, d.path().join("frames/left_000000.png"));
        let samples = [AttitudeRecord { t_ns: -7, roll_deg: 0.1 + 0.2, pitch_deg: -1e-9, yaw_deg: 359.999_999_999 }];
        csv_file::write(&d.path().join("attitude.csv"), samples).unwrap();
        let (rows, bad) = read_attitude(d.path()).unwrap();
        assert!(bad.is_empty());
        let e = rows[0].euler;
        assert_eq!(
            [e.roll_deg, e.pitch_deg, e.yaw_deg],
            [samples[0].roll_deg, samples[0].pitch_deg, samples[0].yaw_deg]
        );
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
