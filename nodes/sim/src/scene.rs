//! Scene description (TOML `[scene]`), the full-scale camera layout of paper §3.5, and the truth.

use nalgebra::Rotation3;
use plumb_model::attitude::EulerDeg;
use plumb_model::camera::{CameraModel, Intrinsics};
use plumb_model::error_model::camera_spacing;
use plumb_model::{Mat3, PileAngles, Vec3};
use serde::Deserialize;

/// A scene that cannot be simulated, with the key at fault.
#[derive(Debug, thiserror::Error)]
pub enum SceneError {
    #[error("scene: {0}")]
    Invalid(String),
    #[error("scene camera: {0}")]
    Camera(#[from] plumb_model::ModelError),
}

/// Where the cameras stand: the layout of paper §3.5 (Eq. 18–19), in the hull frame.
///
/// The two cameras stand on the hull's X axis, `L = 2·S·tan(θ/2)` apart, at `camera_height_mm`
/// above the water line; the pile stands at `(0, S)` in the hull frame (on the water line of the
/// global frame) and both optical axes aim at its axis at `aim_height_mm`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Layout {
    pub distance_s_mm: f64,
    pub axis_angle_deg: f64,
    #[serde(default = "default_camera_height")]
    pub camera_height_mm: f64,
    #[serde(default = "default_aim_height")]
    pub aim_height_mm: f64,
    /// Roll of each camera about its optical axis (left, right), degrees.
    #[serde(default)]
    pub camera_roll_deg: [f64; 2],
}

fn default_camera_height() -> f64 {
    15_000.0
}
fn default_aim_height() -> f64 {
    13_000.0
}

/// How the scene looks (`[scene.look]`): paint, light, background, optics and sensor. Every
/// effect defaults to off, which gives the clean scene.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Look {
    /// "orange", "yellow", "grey", or a grey level 0–255 as a string ("140").
    pub paint: String,
    /// Share of the pile's brightness that does not depend on the light (0–1).
    pub ambient: f32,
    /// Where the light comes from, global frame, degrees.
    pub light_azimuth_deg: f64,
    pub light_elevation_deg: f64,
    /// Sky brightness at the horizon, and how much darker it gets towards the zenith.
    pub sky: f32,
    pub sky_gradient: f32,
    /// Sea brightness, and the amplitude of its wave texture.
    pub sea: f32,
    pub sea_texture: f32,
    /// Brightness of sun glints on the sea (0 = none) and how much of the sea glints (0–1).
    pub glare: f32,
    pub glare_share: f32,
    /// Sensor noise, grey levels (1σ).
    pub noise_sigma: f32,
    /// Optical blur, Gaussian σ in pixels.
    pub blur_sigma_px: f32,
    /// Brightness lost at the image corners (0–1), falling off with r².
    pub vignetting: f32,
    /// Circumferential weld seams every this many mm (0 = none).
    pub weld_spacing_mm: f64,
    /// Seed of the textures and of the noise.
    pub seed: u64,
}

impl Default for Look {
    fn default() -> Self {
        Self {
            paint: "140".into(),
            ambient: 1.0,
            light_azimuth_deg: 200.0,
            light_elevation_deg: 35.0,
            sky: 200.0,
            sky_gradient: 0.0,
            sea: 60.0,
            sea_texture: 0.0,
            glare: 0.0,
            glare_share: 0.02,
            noise_sigma: 0.0,
            blur_sigma_px: 0.0,
            vignetting: 0.0,
            weld_spacing_mm: 0.0,
            seed: 1,
        }
    }
}

impl Look {
    /// The paint's grey level.
    pub fn albedo(&self) -> Result<f32, SceneError> {
        let v = match self.paint.as_str() {
            // Luminance (Rec. 601) of typical monopile paints.
            "orange" => 147.0,
            "yellow" => 199.0,
            "grey" | "gray" => 128.0,
            other => other.parse::<f32>().map_err(|_| {
                SceneError::Invalid(format!("look.paint {other:?}: use orange, yellow, grey or a grey level"))
            })?,
        };
        if !(0.0..=255.0).contains(&v) {
            return Err(SceneError::Invalid(format!("look.paint grey level {v} is outside 0–255")));
        }
        Ok(v)
    }

    fn validate(&self) -> Result<(), SceneError> {
        let unit = [("ambient", self.ambient), ("glare_share", self.glare_share), ("vignetting", self.vignetting)];
        for (name, v) in unit {
            if !(v.is_finite() && (0.0..=1.0).contains(&v)) {
                return Err(SceneError::Invalid(format!("look.{name} must be in [0, 1], got {v}")));
            }
        }
        let levels = [
            ("sky", self.sky),
            ("sky_gradient", self.sky_gradient),
            ("sea", self.sea),
            ("sea_texture", self.sea_texture),
            ("glare", self.glare),
            ("noise_sigma", self.noise_sigma),
            ("blur_sigma_px", self.blur_sigma_px),
        ];
        for (name, v) in levels {
            if !(v.is_finite() && (0.0..=255.0).contains(&v)) {
                return Err(SceneError::Invalid(format!("look.{name} must be in [0, 255], got {v}")));
            }
        }
        if self.blur_sigma_px > 5.0 {
            return Err(SceneError::Invalid(format!("look.blur_sigma_px {} is more than 5 px", self.blur_sigma_px)));
        }
        if !(self.weld_spacing_mm.is_finite() && self.weld_spacing_mm >= 0.0) {
            return Err(SceneError::Invalid("look.weld_spacing_mm must be ≥ 0".into()));
        }
        self.albedo().map(|_| ())
    }
}

/// How the vessel moves (`[scene.motion]`): a swell of sinusoids about `vessel_deg`, and/or a
/// move from one attitude to another (the paper's θ0 → θ1, §4.4.2). Angles in degrees, periods
/// and times in seconds from the start of the run.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Motion {
    pub roll_amplitude_deg: f64,
    pub roll_period_s: f64,
    pub pitch_amplitude_deg: f64,
    pub pitch_period_s: f64,
    pub yaw_amplitude_deg: f64,
    pub yaw_period_s: f64,
    pub heave_amplitude_mm: f64,
    pub heave_period_s: f64,
    /// A smooth move to `vessel_deg + move_by_deg`, from `move_start_s` over `move_duration_s`.
    pub move_by_deg: [f64; 3],
    pub move_start_s: f64,
    pub move_duration_s: f64,
}

/// The attitude sensor the simulator feeds (`[scene.sensor]`).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SensorSim {
    pub rate_hz: f64,
    /// White noise on each angle, 1σ, degrees.
    pub noise_deg: f64,
    /// Constant offsets of roll, pitch, yaw, degrees.
    pub bias_deg: [f64; 3],
    /// Delay from the sample's time to its arrival, ms (what `[attitude] latency_ms` corrects).
    pub latency_ms: f64,
}

impl Default for SensorSim {
    fn default() -> Self {
        Self { rate_hz: 20.0, noise_deg: 0.0, bias_deg: [0.0; 3], latency_ms: 0.0 }
    }
}

/// Things in front of the pile (`[[scene.occluders]]`).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, tag = "kind", rename_all = "lowercase")]
pub enum Occluder {
    /// A gripper or frame ring around the pile: a short coaxial cylinder.
    Ring { height_mm: f64, thickness_mm: f64, radius_mm: f64, shade: f32 },
    /// The dark positioning platform at the pile's foot (paper §4 (a)), up to `height_mm`
    /// above the water line, `half_width_mm` to each side of the pile.
    Platform { height_mm: f64, half_width_mm: f64, shade: f32 },
}

/// The `[scene]` table as written in TOML.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SceneToml {
    pub pile_diameter_mm: f64,
    /// Height of the pile's top above the water line, mm.
    pub pile_top_mm: f64,
    pub inclination_deg: f64,
    pub azimuth_deg: f64,
    pub layout: Layout,
    /// Intrinsics of both cameras.
    pub camera: Intrinsics,
    /// The vessel's attitude (static in this scene), degrees.
    #[serde(default)]
    pub vessel_deg: Option<[f64; 3]>,
    /// The right camera's intrinsics, when they differ from `camera`.
    #[serde(default)]
    pub camera_right: Option<Intrinsics>,
    #[serde(default)]
    pub look: Look,
    #[serde(default)]
    pub occluders: Vec<Occluder>,
    #[serde(default)]
    pub motion: Motion,
    #[serde(default)]
    pub sensor: SensorSim,
}

/// One simulated camera: its name and its true model.
#[derive(Debug, Clone)]
pub struct SimCamera {
    pub name: String,
    pub model: CameraModel,
}

/// A validated scene.
#[derive(Debug, Clone)]
pub struct Scene {
    pub pile_radius_mm: f64,
    pub pile_top_mm: f64,
    /// Where the axis meets the water line, global frame, mm.
    pub pile_base_global_mm: Vec3,
    /// Unit axis, upward, global frame.
    pub axis_global: Vec3,
    pub cameras: Vec<SimCamera>,
    pub vessel: EulerDeg,
    pub look: Look,
    /// The paint's grey level.
    pub albedo: f32,
    pub occluders: Vec<Occluder>,
    pub motion: Motion,
    pub sensor: SensorSim,
}

/// A camera at `centre` (hull frame) whose optical axis points at `target`, rolled about it.
pub fn look_at(intrinsics: Intrinsics, centre: Vec3, target: Vec3, roll_deg: f64) -> Result<CameraModel, SceneError> {
    let z = (target - centre)
        .try_normalize(1e-9)
        .ok_or_else(|| SceneError::Invalid("camera and aim point coincide".into()))?;
    let x = z
        .cross(&Vec3::z())
        .try_normalize(1e-9)
        .ok_or_else(|| SceneError::Invalid("camera looks straight up or down".into()))?;
    let y = z.cross(&x);
    let (s, c) = roll_deg.to_radians().sin_cos();
    let (x, y) = (c * x + s * y, -s * x + c * y);
    let cam_from_hull = Mat3::from_rows(&[x.transpose(), y.transpose(), z.transpose()]);
    Ok(CameraModel::new(intrinsics, cam_from_hull, -(cam_from_hull * centre))?)
}

impl Scene {
    /// Checks a scene as written and builds its cameras.
    pub fn from_toml(t: &SceneToml) -> Result<Self, SceneError> {
        let positive = |name: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(v)
            } else {
                Err(SceneError::Invalid(format!("{name} must be finite and positive, got {v}")))
            }
        };
        positive("pile_diameter_mm", t.pile_diameter_mm)?;
        positive("pile_top_mm", t.pile_top_mm)?;
        positive("layout.distance_s_mm", t.layout.distance_s_mm)?;
        if !(t.inclination_deg.is_finite() && (0.0..45.0).contains(&t.inclination_deg)) {
            return Err(SceneError::Invalid(format!("inclination_deg must be in [0, 45), got {}", t.inclination_deg)));
        }
        if !t.azimuth_deg.is_finite() {
            return Err(SceneError::Invalid("azimuth_deg must be finite".into()));
        }
        if !(t.layout.axis_angle_deg.is_finite() && (10.0..170.0).contains(&t.layout.axis_angle_deg)) {
            return Err(SceneError::Invalid(format!(
                "layout.axis_angle_deg must be in [10, 170], got {}",
                t.layout.axis_angle_deg
            )));
        }
        t.camera.validate()?;
        if let Some(c) = &t.camera_right {
            c.validate()?;
        }
        t.look.validate()?;
        let m = &t.motion;
        let swell = [
            ("roll", m.roll_amplitude_deg, m.roll_period_s),
            ("pitch", m.pitch_amplitude_deg, m.pitch_period_s),
            ("yaw", m.yaw_amplitude_deg, m.yaw_period_s),
            ("heave", m.heave_amplitude_mm, m.heave_period_s),
        ];
        for (name, amplitude, period) in swell {
            if !(amplitude.is_finite() && period.is_finite() && period >= 0.0) || (amplitude != 0.0 && period <= 0.0) {
                return Err(SceneError::Invalid(format!(
                    "motion.{name}: a swell needs a finite amplitude and a positive period"
                )));
            }
        }
        if m.move_by_deg.iter().any(|v| !v.is_finite())
            || !(m.move_start_s.is_finite() && m.move_duration_s.is_finite() && m.move_duration_s >= 0.0)
        {
            return Err(SceneError::Invalid("motion.move_*: finite numbers, duration ≥ 0".into()));
        }
        let ss = &t.sensor;
        if !(ss.rate_hz.is_finite()
            && ss.rate_hz > 0.0
            && ss.noise_deg.is_finite()
            && ss.noise_deg >= 0.0
            && ss.latency_ms.is_finite()
            && ss.latency_ms >= 0.0)
            || ss.bias_deg.iter().any(|b| !b.is_finite())
        {
            return Err(SceneError::Invalid("sensor: rate_hz > 0, noise_deg ≥ 0, latency_ms ≥ 0, finite bias".into()));
        }
        for o in &t.occluders {
            let ok = match *o {
                Occluder::Ring { height_mm, thickness_mm, radius_mm, shade } => {
                    height_mm.is_finite()
                        && thickness_mm > 0.0
                        && radius_mm > t.pile_diameter_mm / 2.0
                        && (0.0..=255.0).contains(&shade)
                }
                Occluder::Platform { height_mm, half_width_mm, shade } => {
                    height_mm > 0.0 && half_width_mm > 0.0 && (0.0..=255.0).contains(&shade)
                }
            };
            if !ok {
                return Err(SceneError::Invalid(format!(
                    "occluder {o:?}: sizes must be positive (a ring wider than the pile), shade in 0–255"
                )));
            }
        }
        let vessel = match t.vessel_deg {
            Some([r, p, y]) => EulerDeg::new(r, p, y),
            None => EulerDeg::default(),
        };
        if !vessel.is_finite() {
            return Err(SceneError::Invalid("vessel_deg must be finite".into()));
        }
        let s = t.layout.distance_s_mm;
        let spacing = camera_spacing(s, t.layout.axis_angle_deg.to_radians());
        // The pile stands in front of the cameras' baseline as the hull is set up (yaw and all):
        // at (0, S) in the hull frame, on the water line.
        let ahead = vessel.global_from_hull() * Vec3::new(0.0, s, 0.0);
        let base = Vec3::new(ahead.x, ahead.y, 0.0);
        let axis = PileAngles::axis_from_inclination(t.inclination_deg, t.azimuth_deg);
        // The layout is set up with the vessel at its given attitude: aim at the pile as the
        // hull sees it, so the pile is centred whatever the attitude.
        let hull_from_global = vessel.global_from_hull().transpose();
        let aim_global = base + axis * (t.layout.aim_height_mm / axis.z);
        let aim_hull = hull_from_global * aim_global;
        let h = t.layout.camera_height_mm;
        let mut cameras = Vec::new();
        for (i, (name, x)) in [("left", -spacing / 2.0), ("right", spacing / 2.0)].into_iter().enumerate() {
            let centre = Vec3::new(x, 0.0, h);
            let intrinsics = if i == 1 { t.camera_right.unwrap_or(t.camera) } else { t.camera };
            let model = look_at(intrinsics, centre, aim_hull, t.layout.camera_roll_deg[i])?;
            cameras.push(SimCamera { name: name.to_string(), model });
        }
        Ok(Self {
            pile_radius_mm: t.pile_diameter_mm / 2.0,
            pile_top_mm: t.pile_top_mm,
            pile_base_global_mm: base,
            axis_global: axis,
            cameras,
            vessel,
            albedo: t.look.albedo()?,
            look: t.look.clone(),
            occluders: t.occluders.clone(),
            motion: t.motion.clone(),
            sensor: t.sensor.clone(),
        })
    }

    /// The truth: the pile's angles in the global frame.
    pub fn truth(&self) -> PileAngles {
        PileAngles::from_axis_global(&self.axis_global).unwrap_or(PileAngles {
            verticality_deg: 90.0,
            roll_deg: 90.0,
            pitch_deg: 90.0,
            inclination_deg: 0.0,
            azimuth_deg: 0.0,
        })
    }

    /// Reads a scene file: a `[scene]` table, or the scene's keys at the top level.
    pub fn from_file(path: &std::path::Path) -> Result<Self, SceneError> {
        let text =
            std::fs::read_to_string(path).map_err(|e| SceneError::Invalid(format!("{}: {e}", path.display())))?;
        let table: toml::Table =
            toml::from_str(&text).map_err(|e| SceneError::Invalid(format!("{}: {e}", path.display())))?;
        let inner = match table.get("scene") {
            Some(toml::Value::Table(t)) => t.clone(),
            _ => table,
        };
        let raw: SceneToml = toml::Value::Table(inner)
            .try_into()
            .map_err(|e| SceneError::Invalid(format!("{}: {e}", path.display())))?;
        Self::from_toml(&raw)
    }

    /// The vessel's true attitude `t_s` seconds into the run.
    pub fn vessel_at(&self, t_s: f64) -> EulerDeg {
        let m = &self.motion;
        let wave = |a: f64, period: f64, phase: f64| {
            if a == 0.0 || period <= 0.0 {
                0.0
            } else {
                a * (std::f64::consts::TAU * t_s / period + phase).sin()
            }
        };
        // A smooth step (raised cosine) for the move.
        let f = if m.move_duration_s > 0.0 {
            let x = ((t_s - m.move_start_s) / m.move_duration_s).clamp(0.0, 1.0);
            0.5 - 0.5 * (std::f64::consts::PI * x).cos()
        } else if t_s >= m.move_start_s {
            1.0
        } else {
            0.0
        };
        EulerDeg::new(
            self.vessel.roll_deg + wave(m.roll_amplitude_deg, m.roll_period_s, 0.0) + f * m.move_by_deg[0],
            self.vessel.pitch_deg + wave(m.pitch_amplitude_deg, m.pitch_period_s, 1.1) + f * m.move_by_deg[1],
            self.vessel.yaw_deg + wave(m.yaw_amplitude_deg, m.yaw_period_s, 2.3) + f * m.move_by_deg[2],
        )
    }

    /// Heave at `t_s`, mm, positive up.
    pub fn heave_at(&self, t_s: f64) -> f64 {
        let m = &self.motion;
        if m.heave_amplitude_mm == 0.0 || m.heave_period_s <= 0.0 {
            0.0
        } else {
            m.heave_amplitude_mm * (std::f64::consts::TAU * t_s / m.heave_period_s + 0.4).sin()
        }
    }

    /// Whether the vessel moves at all.
    pub fn moves(&self) -> bool {
        let m = &self.motion;
        [m.roll_amplitude_deg, m.pitch_amplitude_deg, m.yaw_amplitude_deg].iter().any(|a| *a != 0.0)
            || m.move_by_deg.iter().any(|a| *a != 0.0)
    }

    /// `R_sg` of the vessel in this scene.
    pub fn global_from_hull(&self) -> Mat3 {
        self.vessel.global_from_hull()
    }

    pub fn camera(&self, name: &str) -> Option<&SimCamera> {
        self.cameras.iter().find(|c| c.name == name)
    }
}

/// A rotation about an axis by an angle, for tests and layouts.
pub fn rotation(axis: Vec3, angle_rad: f64) -> Mat3 {
    *Rotation3::from_axis_angle(&nalgebra::Unit::new_normalize(axis), angle_rad).matrix()
}
