//! The rig file (INTERFACES.md §2): cameras with intrinsics and hull→camera poses, and the
//! attitude sensor's setup.

use plumb_model::attitude::EulerDeg;
use plumb_model::camera::{CameraModel, Intrinsics};
use plumb_model::{Mat3, Vec3};
pub use plumb_sensors::Protocol;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;

/// A rig that cannot be used, naming the key at fault.
#[derive(Debug, thiserror::Error)]
pub enum RigError {
    #[error("{path}: {source}")]
    Read { path: String, source: std::io::Error },
    #[error("{path}: {message}")]
    Parse { path: String, message: String },
    #[error("{path}: camera {camera}: {source}")]
    Camera { path: String, camera: String, source: plumb_model::ModelError },
    #[error("{path}: {message}")]
    Invalid { path: String, message: String },
}

#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
struct CameraToml {
    width: u32,
    height: u32,
    fx: f64,
    fy: f64,
    cx: f64,
    cy: f64,
    #[serde(default)]
    dist: Vec<f64>,
    #[serde(rename = "R_hull_cam")]
    r_hull_cam: Vec<f64>,
    t_hull_cam_mm: Vec<f64>,
    /// 1σ of the orientation, degrees (optional; `calib extrinsics` writes it).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    sigma_rotation_deg: Option<f64>,
    /// A rolling shutter's readout, first row to last, ms (optional; absent: a global shutter).
    /// The frames' `exposure_ns` is then the middle row's.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    readout_ms: Option<f64>,
    /// What the camera's frames hold when their files do not say (a raw Bayer PNG looks grey):
    /// "Mono8", "RGB8", "BayerRG8", "BayerBG8", "BayerGR8", "BayerGB8".
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pixel_format: Option<String>,
    /// The camera's tone curve, `linear = 255·(level/255)^gamma` (optional; 1, linear, when
    /// absent): its `Gamma` feature, about 2.2 for sRGB. The axis node models it in its edge fit.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    gamma: Option<f64>,
}

/// OpenCV's `[k1, k2, p1, p2, k3]` from the 0, 4 or 5 coefficients a file may give.
fn dist_array(d: &[f64]) -> Option<[f64; 5]> {
    match *d {
        [] => Some([0.0; 5]),
        [k1, k2, p1, p2] => Some([k1, k2, p1, p2, 0.0]),
        [k1, k2, p1, p2, k3] => Some([k1, k2, p1, p2, k3]),
        _ => None,
    }
}

/// The intrinsic keys of a camera's table; any other key (the pose) is left to the caller.
#[derive(Debug, Clone, Deserialize, Serialize)]
struct IntrinsicKeys {
    width: u32,
    height: u32,
    fx: f64,
    fy: f64,
    cx: f64,
    cy: f64,
    #[serde(default)]
    dist: Vec<f64>,
}

/// A camera's intrinsics from its table (the rig's `[cameras.NAME]` keys, or a file of one
/// camera's flat keys), checked; `origin` names it in errors.
pub fn intrinsics_from_table(table: &toml::Table, origin: &str) -> Result<Intrinsics, RigError> {
    let invalid = |message: String| RigError::Invalid { path: origin.into(), message };
    let k: IntrinsicKeys = toml::Value::Table(table.clone()).try_into().map_err(|e| invalid(e.to_string()))?;
    let dist = dist_array(&k.dist)
        .ok_or_else(|| invalid(format!("dist needs 4 or 5 coefficients [k1, k2, p1, p2, k3], got {}", k.dist.len())))?;
    let i = Intrinsics { width: k.width, height: k.height, fx: k.fx, fy: k.fy, cx: k.cx, cy: k.cy, dist };
    i.validate().map_err(|e| invalid(e.to_string()))?;
    Ok(i)
}

/// `[attitude]` of the rig, as written.
#[derive(Debug, Clone, Deserialize, Serialize, Default)]
#[serde(deny_unknown_fields)]
pub struct AttitudeToml {
    #[serde(skip_serializing_if = "Option::is_none")]
    pub protocol: Option<String>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub signs: Option<[f64; 3]>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub latency_ms: Option<f64>,
    /// The sensor's noise, 1σ, degrees: one number for roll and pitch, or `[roll, pitch, yaw]`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub sigma_deg: Option<SigmaToml>,
    /// The sensor's bias, 1σ, degrees, in the same forms: an error common to all its samples
    /// (what its datasheet's accuracy adds to its noise), which averaging samples does not reduce.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub bias_deg: Option<SigmaToml>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub reference_deg: Option<[f64; 3]>,
    /// The sensor's attitude in the hull frame (Euler, degrees): a sensor not mounted square.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub mounting_deg: Option<[f64; 3]>,
}

/// `sigma_deg = 0.01` or `sigma_deg = [0.01, 0.01, 0.05]`.
#[derive(Debug, Clone, Copy, Deserialize, Serialize)]
#[serde(untagged)]
pub enum SigmaToml {
    One(f64),
    Three([f64; 3]),
}

#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct RigToml {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    attitude: Option<AttitudeToml>,
    cameras: BTreeMap<String, CameraToml>,
}

/// The attitude sensor's setup, checked.
#[derive(Debug, Clone, PartialEq)]
pub struct AttitudeSetup {
    /// The attitude at which the global frame was set up (paper Eq. 26–27).
    pub reference: Option<EulerDeg>,
    /// `hull_from_sensor` as Euler angles; `None` when the sensor is mounted square.
    pub mounting: Option<EulerDeg>,
    pub protocol: Protocol,
    pub signs: [f64; 3],
    pub latency_ms: f64,
    /// The sensor's noise per sample, 1σ, degrees (roll, pitch, yaw); zeros when not given.
    pub sigma_deg: [f64; 3],
    /// The sensor's bias, 1σ, degrees (roll, pitch, yaw): common to every sample; zeros when not given.
    pub bias_deg: [f64; 3],
}

impl Default for AttitudeSetup {
    fn default() -> Self {
        Self {
            reference: None,
            mounting: None,
            protocol: Protocol::Csv,
            signs: [1.0; 3],
            latency_ms: 0.0,
            sigma_deg: [0.0; 3],
            bias_deg: [0.0; 3],
        }
    }
}

impl AttitudeSetup {
    /// Checks an `[attitude]` table.
    pub fn from_toml(a: AttitudeToml, origin: &str) -> Result<Self, RigError> {
        let invalid = |message: String| RigError::Invalid { path: origin.into(), message };
        let reference = match a.reference_deg {
            Some([r, p, y]) => {
                let e = EulerDeg::new(r, p, y);
                if !e.is_finite() {
                    return Err(invalid("attitude.reference_deg must be finite".into()));
                }
                Some(e)
            }
            None => None,
        };
        let signs = a.signs.unwrap_or([1.0; 3]);
        if signs.iter().any(|s| s.abs() != 1.0) {
            return Err(invalid(format!("attitude.signs must be ±1, got {signs:?}")));
        }
        let latency_ms = a.latency_ms.unwrap_or(0.0);
        if !latency_ms.is_finite() {
            return Err(invalid("attitude.latency_ms must be finite".into()));
        }
        let protocol: Protocol =
            a.protocol.as_deref().unwrap_or("csv").parse().map_err(|e: String| invalid(format!("attitude.{e}")))?;
        let mounting = match a.mounting_deg {
            Some([r, p, y]) if [r, p, y].iter().all(|v| v.is_finite()) => Some(EulerDeg::new(r, p, y)),
            Some(_) => return Err(invalid("attitude.mounting_deg must be finite".into())),
            None => None,
        };
        let per_axis = |key: &str, v: Option<SigmaToml>| {
            let v = match v {
                None => [0.0; 3],
                Some(SigmaToml::One(v)) => [v, v, 0.0],
                Some(SigmaToml::Three(v)) => v,
            };
            if v.iter().any(|x| !(x.is_finite() && *x >= 0.0)) {
                return Err(invalid(format!("attitude.{key} must be finite and ≥ 0, got {v:?}")));
            }
            Ok(v)
        };
        let sigma_deg = per_axis("sigma_deg", a.sigma_deg)?;
        let bias_deg = per_axis("bias_deg", a.bias_deg)?;
        Ok(Self { reference, mounting, protocol, signs, latency_ms, sigma_deg, bias_deg })
    }

    /// `R_sg` for a reading as the sensor gives it, in the device's own signs. The one place
    /// where `signs`, the reference attitude (Eq. 26–27) and the sensor's mounting are applied,
    /// for every source: with s = the reading times `signs` and M = hull_from_sensor,
    /// `R_sg = M · R(ref)ᵀ · R(s) · Mᵀ` (the global frame is the hull at the reference), or
    /// `R(s) · Mᵀ` without a reference.
    pub fn global_from_reading(&self, raw: &EulerDeg) -> Mat3 {
        let s = EulerDeg::new(raw.roll_deg * self.signs[0], raw.pitch_deg * self.signs[1], raw.yaw_deg * self.signs[2]);
        let m = self.mounting.map_or_else(Mat3::identity, |e| e.global_from_hull());
        match &self.reference {
            Some(r) => m * plumb_model::global_from_hull_relative(r, &s) * m.transpose(),
            None => s.global_from_hull() * m.transpose(),
        }
    }
}

/// A checked rig: cameras in name order (their index is their position here).
#[derive(Debug, Clone)]
pub struct Rig {
    pub cameras: Vec<(String, CameraModel)>,
    pub attitude: AttitudeSetup,
    /// Cameras whose pixel format the rig states (`plumb_shm_types::pixel_format`), by name.
    pub pixel_formats: BTreeMap<String, u32>,
    /// Cameras whose tone curve the rig states (`gamma`), by name; the others are linear.
    pub gammas: BTreeMap<String, f32>,
}

impl Rig {
    /// Reads and checks a rig file.
    pub fn from_file(path: &Path) -> Result<Self, RigError> {
        let name = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| RigError::Read { path: name.clone(), source })?;
        Self::from_toml_str(&text, &name)
    }

    /// Parses and checks a rig from TOML text; `origin` names it in errors.
    pub fn from_toml_str(text: &str, origin: &str) -> Result<Self, RigError> {
        let raw: RigToml =
            toml::from_str(text).map_err(|e| RigError::Parse { path: origin.into(), message: e.to_string() })?;
        Self::from_raw(raw, origin)
    }

    pub fn from_raw(raw: RigToml, origin: &str) -> Result<Self, RigError> {
        let invalid = |message: String| RigError::Invalid { path: origin.into(), message };
        if !(2..=plumb_shm_types::MAX_CAMERAS).contains(&raw.cameras.len()) {
            return Err(invalid(format!(
                "a rig needs 2 to {} [cameras.NAME] tables, found {}",
                plumb_shm_types::MAX_CAMERAS,
                raw.cameras.len()
            )));
        }
        let mut cameras = Vec::new();
        let mut pixel_formats = BTreeMap::new();
        let mut gammas = BTreeMap::new();
        for (name, c) in raw.cameras {
            match c.gamma {
                Some(g) if g.is_finite() && (0.2..=5.0).contains(&g) => {
                    gammas.insert(name.clone(), g as f32);
                }
                Some(g) => return Err(invalid(format!("cameras.{name}.gamma must be in [0.2, 5], got {g}"))),
                None => {}
            }
            if let Some(f) = &c.pixel_format {
                let code = plumb_shm_types::pixel_format::from_name(f).ok_or_else(|| {
                    invalid(format!(
                        "cameras.{name}.pixel_format {f:?}: use Mono8, RGB8, BayerRG8, BayerBG8, BayerGR8 or BayerGB8"
                    ))
                })?;
                pixel_formats.insert(name.clone(), code);
            }
            let dist = dist_array(&c.dist).ok_or_else(|| {
                invalid(format!(
                    "cameras.{name}.dist needs 4 or 5 coefficients [k1, k2, p1, p2, k3], got {}",
                    c.dist.len()
                ))
            })?;
            if c.r_hull_cam.len() != 9 {
                return Err(invalid(format!(
                    "cameras.{name}.R_hull_cam needs 9 numbers (row-major), got {}",
                    c.r_hull_cam.len()
                )));
            }
            if c.t_hull_cam_mm.len() != 3 {
                return Err(invalid(format!(
                    "cameras.{name}.t_hull_cam_mm needs 3 numbers, got {}",
                    c.t_hull_cam_mm.len()
                )));
            }
            let intrinsics =
                Intrinsics { width: c.width, height: c.height, fx: c.fx, fy: c.fy, cx: c.cx, cy: c.cy, dist };
            let r = Mat3::from_row_slice(&c.r_hull_cam);
            let t = Vec3::from_column_slice(&c.t_hull_cam_mm);
            let mut model = CameraModel::new(intrinsics, r, t).map_err(|source| RigError::Camera {
                path: origin.into(),
                camera: name.clone(),
                source,
            })?;
            match c.sigma_rotation_deg {
                Some(v) if v.is_finite() && (0.0..10.0).contains(&v) => model.rotation_sigma_rad = v.to_radians(),
                Some(v) => {
                    return Err(invalid(format!("cameras.{name}.sigma_rotation_deg must be in [0, 10), got {v}")))
                }
                None => {}
            }
            match c.readout_ms {
                Some(v) if v.is_finite() && (0.0..1000.0).contains(&v) => model.readout_s = v / 1e3,
                Some(v) => return Err(invalid(format!("cameras.{name}.readout_ms must be in [0, 1000), got {v}"))),
                None => {}
            }
            cameras.push((name, model));
        }
        let attitude = AttitudeSetup::from_toml(raw.attitude.unwrap_or_default(), origin)?;
        Ok(Self { cameras, attitude, pixel_formats, gammas })
    }

    /// A camera's tone curve exponent: the rig's `gamma`, or 1 (linear) when it states none.
    pub fn gamma(&self, name: &str) -> f32 {
        self.gammas.get(name).copied().unwrap_or(1.0)
    }

    /// The index and model of a camera by name.
    pub fn camera(&self, name: &str) -> Option<(usize, &CameraModel)> {
        self.cameras.iter().enumerate().find(|(_, (n, _))| n == name).map(|(i, (_, m))| (i, m))
    }

    /// Writes the rig in the rig-file form (INTERFACES.md §2), through the same serde types
    /// that read it, every number at full precision (it reads back to the same rig).
    pub fn to_toml(&self) -> Result<String, toml::ser::Error> {
        toml::to_string(&self.to_raw())
    }

    fn to_raw(&self) -> RigToml {
        let a = &self.attitude;
        let euler = |e: &EulerDeg| [e.roll_deg, e.pitch_deg, e.yaw_deg];
        let attitude = AttitudeToml {
            protocol: Some(a.protocol.to_string()),
            signs: Some(a.signs),
            latency_ms: Some(a.latency_ms),
            sigma_deg: a.sigma_deg.iter().any(|v| *v > 0.0).then_some(SigmaToml::Three(a.sigma_deg)),
            bias_deg: a.bias_deg.iter().any(|v| *v > 0.0).then_some(SigmaToml::Three(a.bias_deg)),
            reference_deg: a.reference.as_ref().map(euler),
            mounting_deg: a.mounting.as_ref().map(euler),
        };
        let cameras = self
            .cameras
            .iter()
            .map(|(name, m)| {
                (name.clone(), CameraToml::of(m, self.pixel_formats.get(name).copied(), self.gammas.get(name).copied()))
            })
            .collect();
        RigToml { attitude: Some(attitude), cameras }
    }
}

impl CameraToml {
    fn of(m: &CameraModel, pixel_format: Option<u32>, gamma: Option<f32>) -> Self {
        let k = &m.intrinsics;
        Self {
            width: k.width,
            height: k.height,
            fx: k.fx,
            fy: k.fy,
            cx: k.cx,
            cy: k.cy,
            dist: k.dist.to_vec(),
            r_hull_cam: (0..9).map(|i| m.cam_from_hull[(i / 3, i % 3)]).collect(),
            t_hull_cam_mm: m.t_cam_from_hull_mm.iter().copied().collect(),
            sigma_rotation_deg: (m.rotation_sigma_rad > 0.0).then(|| m.rotation_sigma_rad.to_degrees()),
            readout_ms: (m.readout_s > 0.0).then_some(m.readout_s * 1e3),
            pixel_format: pixel_format.map(|f| plumb_shm_types::pixel_format::name(f).to_string()),
            // The shortest decimal of the f32 (2.2, not 2.200000047683716), as a person writes it.
            gamma: gamma.map(|g| g.to_string().parse().unwrap_or(f64::from(g))),
        }
    }
}

/// One camera's `[cameras.NAME]` table as the rig file has it (the output of
/// `calib extrinsics`), through the serde type that reads it, at full precision.
pub fn camera_table_toml(name: &str, model: &CameraModel) -> Result<String, toml::ser::Error> {
    let raw =
        RigToml { attitude: None, cameras: BTreeMap::from([(name.to_string(), CameraToml::of(model, None, None))]) };
    toml::to_string(&raw)
}

/// A camera's intrinsic keys, flat (the output of `calib intrinsics`; [`intrinsics_from_table`]
/// reads it back).
pub fn intrinsics_toml(k: &Intrinsics) -> Result<String, toml::ser::Error> {
    toml::to_string(&IntrinsicKeys {
        width: k.width,
        height: k.height,
        fx: k.fx,
        fy: k.fy,
        cx: k.cx,
        cy: k.cy,
        dist: k.dist.to_vec(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    const RIG: &str = r#"
        [attitude]
        reference_deg = [0.82, -0.69, 84.31]
        protocol = "tss1"
        [cameras.left]
        width = 2048
        height = 4096
        fx = 7360.27
        fy = 7359.57
        cx = 1043.91
        cy = 2071.70
        dist = [0.0, 0.0, 0.0, 0.0, 0.0]
        R_hull_cam = [1, 0, 0, 0, 1, 0, 0, 0, 1]
        t_hull_cam_mm = [0, 0, 0]
        [cameras.right]
        width = 2048
        height = 4096
        fx = 7360.27
        fy = 7359.57
        cx = 1043.91
        cy = 2071.70
        R_hull_cam = [0, 0, 1, 0, 1, 0, -1, 0, 0]
        t_hull_cam_mm = [0, 0, 3000]
    "#;

    #[test]
    fn reads_the_contract_form_and_round_trips() {
        let rig = Rig::from_toml_str(RIG, "rig.toml").unwrap();
        assert_eq!(rig.cameras[0].0, "left");
        assert_eq!(rig.attitude.protocol, Protocol::Tss1);
        let again = Rig::from_toml_str(&rig.to_toml().unwrap(), "again").unwrap();
        assert_eq!(again.cameras[1].1.cam_from_hull, rig.cameras[1].1.cam_from_hull);
        // Every key, every digit: what is written reads back to the same rig.
        let mut full = rig.clone();
        full.attitude.sigma_deg = [0.01, 0.01, 0.05];
        full.attitude.bias_deg = [0.02, 0.01, 0.0];
        full.attitude.mounting = Some(EulerDeg::new(0.1, -0.2, 90.0));
        full.cameras[0].1.rotation_sigma_rad = 0.003_f64.to_radians();
        full.pixel_formats.insert("left".into(), plumb_shm_types::pixel_format::BAYER_RG8);
        full.gammas.insert("right".into(), 2.2);
        full.cameras[1].1.readout_s = 0.025;
        let back = Rig::from_toml_str(&full.to_toml().unwrap(), "back").unwrap();
        assert_eq!(back.attitude, full.attitude);
        assert_eq!(back.pixel_formats, full.pixel_formats);
        assert_eq!((back.gamma("left"), back.gamma("right")), (1.0, 2.2));
        // A tone curve out of range is an error that names its key.
        let text = full.to_toml().unwrap();
        assert!(text.contains("gamma = 2.2\n"), "{text}");
        let bad = text.replace("gamma = 2.2", "gamma = 9.0");
        let err = Rig::from_toml_str(&bad, "bad").unwrap_err().to_string();
        assert!(err.contains("cameras.right.gamma"), "{err}");
        assert!(text.contains("readout_ms = 25.0\n"), "{text}");
        let bad = text.replace("readout_ms = 25.0", "readout_ms = -1.0");
        let err = Rig::from_toml_str(&bad, "bad").unwrap_err().to_string();
        assert!(err.contains("cameras.right.readout_ms"), "{err}");
        for ((n, a), (m, b)) in back.cameras.iter().zip(&full.cameras) {
            assert_eq!(n, m);
            assert_eq!(a.intrinsics, b.intrinsics);
            assert_eq!((a.cam_from_hull, a.t_cam_from_hull_mm), (b.cam_from_hull, b.t_cam_from_hull_mm));
            assert!((a.rotation_sigma_rad - b.rotation_sigma_rad).abs() < 1e-15);
            assert!((a.readout_s - b.readout_s).abs() < 1e-15);
        }
    }

    #[test]
    fn one_camera_tables_round_trip() {
        let rig = Rig::from_toml_str(RIG, "t").unwrap();
        let (name, cam) = &rig.cameras[1];
        let k: toml::Table = toml::from_str(&intrinsics_toml(&cam.intrinsics).unwrap()).unwrap();
        assert_eq!(intrinsics_from_table(&k, "t").unwrap(), cam.intrinsics);
        let left = camera_table_toml(&rig.cameras[0].0, &rig.cameras[0].1).unwrap();
        let right = camera_table_toml(name, cam).unwrap();
        let again = Rig::from_toml_str(&format!("{left}\n{right}"), "t").unwrap();
        for ((n, a), (m, b)) in again.cameras.iter().zip(&rig.cameras) {
            assert_eq!(
                (n, a.intrinsics, a.cam_from_hull, a.t_cam_from_hull_mm),
                (m, b.intrinsics, b.cam_from_hull, b.t_cam_from_hull_mm)
            );
        }
    }

    #[test]
    fn signs_apply_once_on_each_axis() {
        let truth = EulerDeg::new(2.4, -1.7, 33.0);
        let reference = EulerDeg::new(0.5, 0.2, 10.0);
        for axis in 0..3 {
            let mut signs = [1.0; 3];
            signs[axis] = -1.0;
            let raw = EulerDeg::new(truth.roll_deg * signs[0], truth.pitch_deg * signs[1], truth.yaw_deg * signs[2]);
            for reference in [None, Some(reference)] {
                let flipped = AttitudeSetup { signs, reference, ..AttitudeSetup::default() };
                let straight = AttitudeSetup { reference, ..AttitudeSetup::default() };
                let d = (flipped.global_from_reading(&raw) - straight.global_from_reading(&truth)).norm();
                assert!(d < 1e-12, "axis {axis}, reference {reference:?}: {d}");
                // Applied twice, or not at all, it would be this far off.
                assert!((straight.global_from_reading(&raw) - straight.global_from_reading(&truth)).norm() > 1e-3);
            }
        }
    }

    #[test]
    fn a_missing_key_is_named() {
        let broken = RIG.replacen("fx = 7360.27\n", "", 1);
        let e = Rig::from_toml_str(&broken, "rig.toml").unwrap_err().to_string();
        assert!(e.contains("rig.toml") && e.contains("fx"), "{e}");
        let bad_r =
            RIG.replace("R_hull_cam = [0, 0, 1, 0, 1, 0, -1, 0, 0]", "R_hull_cam = [2, 0, 1, 0, 1, 0, -1, 0, 0]");
        let e = Rig::from_toml_str(&bad_r, "rig.toml").unwrap_err().to_string();
        assert!(e.contains("right") && e.contains("rotation"), "{e}");
    }
}
