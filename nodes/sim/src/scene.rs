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
/// above the water line; the pile stands at `(0, S, 0)` in the global frame and both optical
/// axes aim at its axis at `aim_height_mm`.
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

/// Grey levels of the simple renderer.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Shades {
    #[serde(default = "default_sky")]
    pub sky: f32,
    #[serde(default = "default_sea")]
    pub sea: f32,
    #[serde(default = "default_pile")]
    pub pile: f32,
}

fn default_sky() -> f32 {
    200.0
}
fn default_sea() -> f32 {
    60.0
}
fn default_pile() -> f32 {
    140.0
}

impl Default for Shades {
    fn default() -> Self {
        Self { sky: default_sky(), sea: default_sea(), pile: default_pile() }
    }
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
    #[serde(default)]
    pub shades: Shades,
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
    pub shades: Shades,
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
        let vessel = match t.vessel_deg {
            Some([r, p, y]) => EulerDeg::new(r, p, y),
            None => EulerDeg::default(),
        };
        if !vessel.is_finite() {
            return Err(SceneError::Invalid("vessel_deg must be finite".into()));
        }
        let s = t.layout.distance_s_mm;
        let spacing = camera_spacing(s, t.layout.axis_angle_deg.to_radians());
        let base = Vec3::new(0.0, s, 0.0);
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
            let model = look_at(t.camera, centre, aim_hull, t.layout.camera_roll_deg[i])?;
            cameras.push(SimCamera { name: name.to_string(), model });
        }
        Ok(Self {
            pile_radius_mm: t.pile_diameter_mm / 2.0,
            pile_top_mm: t.pile_top_mm,
            pile_base_global_mm: base,
            axis_global: axis,
            cameras,
            vessel,
            shades: t.shades.clone(),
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
