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
    /// Roll of each camera about its optical axis (left, right), degrees: within
    /// [`MAX_ROLL_OFF_UPRIGHT_DEG`] of upright or of upside down, which the renderer draws.
    #[serde(default)]
    pub camera_roll_deg: [f64; 2],
    /// Each camera turned away from the pile (left, right): [right, down] degrees, so the pile
    /// sits off the image centre.
    #[serde(default)]
    pub look_offset_deg: [[f64; 2]; 2],
    /// More cameras beside left and right (`[[layout.extra_camera]]`), with `[camera]`'s
    /// intrinsics, each aimed at the pile like the two.
    #[serde(default)]
    pub extra_camera: Vec<ExtraCamera>,
}

/// A camera beyond the two of the layout, e.g. one that sees past the crane.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExtraCamera {
    pub name: String,
    /// Its optical centre, hull frame, mm (the pile stands at (0, S) on the water line).
    pub at_hull_mm: [f64; 3],
    /// Roll about its optical axis, degrees (as `camera_roll_deg`).
    #[serde(default)]
    pub roll_deg: f64,
}

fn default_camera_height() -> f64 {
    15_000.0
}
fn default_aim_height() -> f64 {
    13_000.0
}

/// How the scene looks (`[scene.look]`): paint, light, background, optics and sensor. Every
/// effect defaults to off, which gives the clean scene.
///
/// Brightness keys are grey levels of the linear image (before the tone curve). In colour
/// (`output = "rgb"` or a Bayer mosaic) each element's colour is its grey level times its tint,
/// scaled so that the tint's luma is 1: grey output is the same whatever the tints.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Look {
    /// "orange", "yellow", "grey", a grey level 0–255 as a string ("140"), or "#RRGGBB"
    /// (its luma is the grey level, its hue the tint).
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
    /// Sensor noise, grey levels of the linear image (1σ).
    pub noise_sigma: f32,
    /// Optical blur, Gaussian σ in pixels.
    pub blur_sigma_px: f32,
    /// Defocus: a uniform disc of this radius, px (0 = none).
    pub defocus_radius_px: f32,
    /// Motion blur: a line of this length, px, at `motion_angle_deg` from the image's +u axis.
    pub motion_px: f32,
    pub motion_angle_deg: f32,
    /// An asymmetric blur (coma, a smeared lens): a one-sided exponential tail of this length,
    /// px, towards `coma_angle_deg` from +u.
    pub coma_px: f32,
    pub coma_angle_deg: f32,
    /// Brightness lost at the image corners (0–1), falling off with r².
    pub vignetting: f32,
    /// Circumferential weld seams every this many mm (0 = none).
    pub weld_spacing_mm: f64,
    /// Painted bands along the pile (`[[scene.look.bands]] from_mm, to_mm, paint`).
    pub bands: Vec<PaintBand>,
    /// The camera's tone curve: out = 255·(in/255)^(1/gamma) (1 = linear).
    pub gamma: f32,
    /// Frames pass through JPEG at this quality, 1–100 (0 = not).
    pub jpeg_quality: u8,
    /// How that JPEG carries colour: "444" (chroma at full resolution) or "420" (at half the
    /// resolution each way, as most cameras, encoders and video streams send it).
    pub jpeg_chroma: String,
    /// "gray", "rgb", or a Bayer mosaic "bayer_rggb" | "bayer_bggr" | "bayer_grbg" | "bayer_gbrg".
    pub output: String,
    /// How pixels sample edges: "area" (each covered by the fraction inside) or "point" (its
    /// centre decides).
    pub sampling: String,
    /// Tints of the sky, the sea and the haze ("#RRGGBB"; used in colour output).
    pub sky_tint: String,
    pub sea_tint: String,
    /// Haze: the share of an object's light replaced by haze light at 1 km (0–1); nearer
    /// things less, by Beer–Lambert.
    pub haze: f32,
    pub haze_tint: String,
    /// Spray at the pile's foot: 0 (none) to 1 (dense).
    pub spray: f32,
    /// Exposure time, ms: a moving vessel blurs the frame over it (sub-frames averaged).
    pub exposure_ms: f64,
    /// A rolling shutter's readout, first row to last, ms (0: a global shutter): on a moving
    /// vessel each row sees the scene at its own time, the middle row's being the frame's.
    pub readout_ms: f64,
    /// Seed of the textures and of the noise.
    pub seed: u64,
}

/// A painted band along the pile, by height above the water line along its axis.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PaintBand {
    pub from_mm: f64,
    pub to_mm: f64,
    pub paint: String,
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
            defocus_radius_px: 0.0,
            motion_px: 0.0,
            motion_angle_deg: 0.0,
            coma_px: 0.0,
            coma_angle_deg: 0.0,
            vignetting: 0.0,
            weld_spacing_mm: 0.0,
            bands: Vec::new(),
            gamma: 1.0,
            jpeg_quality: 0,
            jpeg_chroma: "444".into(),
            output: "gray".into(),
            sampling: "area".into(),
            sky_tint: "#c4d8ff".into(),
            sea_tint: "#4f7f8f".into(),
            haze: 0.0,
            haze_tint: "#d8dde4".into(),
            spray: 0.0,
            exposure_ms: 0.0,
            readout_ms: 0.0,
            seed: 1,
        }
    }
}

/// A colour: a grey level and a tint whose luma is 1 (Rec. 601).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Paint {
    pub level: f32,
    pub tint: [f32; 3],
}

impl Paint {
    /// Linear RGB.
    pub fn rgb(&self) -> [f32; 3] {
        self.tint.map(|t| t * self.level)
    }
}

/// Rec. 601 luma.
pub fn luma(c: [f32; 3]) -> f32 {
    0.299 * c[0] + 0.587 * c[1] + 0.114 * c[2]
}

/// A tint of unit luma from "#RRGGBB".
fn tint_of(hex: &str, key: &str) -> Result<[f32; 3], SceneError> {
    let bad = || SceneError::Invalid(format!("look.{key} {hex:?}: use \"#RRGGBB\""));
    let h = hex.strip_prefix('#').ok_or_else(bad)?;
    if h.len() != 6 || !h.is_ascii() {
        return Err(bad());
    }
    let c: Vec<f32> = (0..3)
        .map(|i| u8::from_str_radix(&h[2 * i..2 * i + 2], 16).map(f32::from))
        .collect::<Result<_, _>>()
        .map_err(|_| bad())?;
    let l = luma([c[0], c[1], c[2]]);
    if l <= 0.0 {
        return Err(bad());
    }
    Ok([c[0] / l, c[1] / l, c[2] / l])
}

/// A paint by name, grey level or hex colour.
pub fn paint_of(name: &str, key: &str) -> Result<Paint, SceneError> {
    let unit = |c: [f32; 3]| {
        let l = luma(c);
        c.map(|v| v / l)
    };
    Ok(match name {
        // Luma (Rec. 601) of typical monopile paints, and their hue.
        "orange" => Paint { level: 147.0, tint: unit([1.0, 0.42, 0.06]) },
        "yellow" => Paint { level: 199.0, tint: unit([1.0, 0.82, 0.08]) },
        "grey" | "gray" => Paint { level: 128.0, tint: [1.0; 3] },
        hex if hex.starts_with('#') => {
            let t = tint_of(hex, key)?;
            let h = &hex[1..];
            let c: Vec<f32> =
                (0..3).map(|i| u8::from_str_radix(&h[2 * i..2 * i + 2], 16).map_or(0.0, f32::from)).collect();
            Paint { level: luma([c[0], c[1], c[2]]), tint: t }
        }
        other => {
            let v = other.parse::<f32>().map_err(|_| {
                SceneError::Invalid(format!("look.{key} {other:?}: use orange, yellow, grey, a grey level or #RRGGBB"))
            })?;
            if !(0.0..=255.0).contains(&v) {
                return Err(SceneError::Invalid(format!("look.{key} grey level {v} is outside 0–255")));
            }
            Paint { level: v, tint: [1.0; 3] }
        }
    })
}

/// What a frame's bytes hold.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Output {
    Gray,
    Rgb,
    /// A Bayer mosaic: the colour of the top-left 2×2 cell, row-major (0 = R, 1 = G, 2 = B).
    Bayer([u8; 4]),
}

impl Output {
    /// The wire pixel format of these bytes (`plumb_shm_types::pixel_format`).
    pub fn pixel_format(self) -> u32 {
        use plumb_shm_types::pixel_format::*;
        match self {
            Self::Gray => GRAY8,
            Self::Rgb => RGB8,
            Self::Bayer([0, ..]) => BAYER_RG8,
            Self::Bayer([2, ..]) => BAYER_BG8,
            Self::Bayer([1, 0, ..]) => BAYER_GR8,
            Self::Bayer(_) => BAYER_GB8,
        }
    }

    pub fn parse(s: &str) -> Result<Self, SceneError> {
        Ok(match s {
            "gray" | "grey" => Self::Gray,
            "rgb" => Self::Rgb,
            "bayer_rggb" => Self::Bayer([0, 1, 1, 2]),
            "bayer_bggr" => Self::Bayer([2, 1, 1, 0]),
            "bayer_grbg" => Self::Bayer([1, 0, 2, 1]),
            "bayer_gbrg" => Self::Bayer([1, 2, 0, 1]),
            other => {
                return Err(SceneError::Invalid(format!(
                    "look.output {other:?}: use gray, rgb, bayer_rggb, bayer_bggr, bayer_grbg or bayer_gbrg"
                )))
            }
        })
    }

    /// Bytes per pixel.
    pub fn bytes_per_pixel(self) -> usize {
        match self {
            Self::Rgb => 3,
            _ => 1,
        }
    }
}

/// The look, checked and turned into what the renderer uses.
#[derive(Debug, Clone)]
pub struct Optics {
    pub paint: Paint,
    pub bands: Vec<(f64, f64, Paint)>,
    pub sky_tint: [f32; 3],
    pub sea_tint: [f32; 3],
    pub haze_tint: [f32; 3],
    pub output: Output,
    pub point_sampling: bool,
    /// The frames' JPEG carries chroma at half resolution (4:2:0); colour output only.
    pub subsampled_chroma: bool,
}

impl Look {
    /// The paint's grey level.
    pub fn albedo(&self) -> Result<f32, SceneError> {
        Ok(paint_of(&self.paint, "paint")?.level)
    }

    fn validate(&self) -> Result<Optics, SceneError> {
        let unit = [
            ("ambient", self.ambient),
            ("glare_share", self.glare_share),
            ("vignetting", self.vignetting),
            ("haze", self.haze),
            ("spray", self.spray),
        ];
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
        let blur = [
            ("blur_sigma_px", self.blur_sigma_px),
            ("defocus_radius_px", self.defocus_radius_px),
            ("motion_px", self.motion_px),
            ("coma_px", self.coma_px),
        ];
        for (name, v) in blur {
            if !(v.is_finite() && (0.0..=8.0).contains(&v)) {
                return Err(SceneError::Invalid(format!("look.{name} must be in [0, 8] px, got {v}")));
            }
        }
        if !(self.motion_angle_deg.is_finite() && self.coma_angle_deg.is_finite()) {
            return Err(SceneError::Invalid("look.motion_angle_deg and coma_angle_deg must be finite".into()));
        }
        if !(self.gamma.is_finite() && (0.2..=5.0).contains(&self.gamma)) {
            return Err(SceneError::Invalid(format!("look.gamma must be in [0.2, 5], got {}", self.gamma)));
        }
        if self.jpeg_quality > 100 {
            return Err(SceneError::Invalid("look.jpeg_quality must be 0 (none) or 1–100".into()));
        }
        if !(self.weld_spacing_mm.is_finite() && self.weld_spacing_mm >= 0.0) {
            return Err(SceneError::Invalid("look.weld_spacing_mm must be ≥ 0".into()));
        }
        if !(self.exposure_ms.is_finite() && (0.0..=1000.0).contains(&self.exposure_ms)) {
            return Err(SceneError::Invalid("look.exposure_ms must be in [0, 1000]".into()));
        }
        if !(self.readout_ms.is_finite() && (0.0..1000.0).contains(&self.readout_ms)) {
            return Err(SceneError::Invalid("look.readout_ms must be in [0, 1000)".into()));
        }
        let subsampled_chroma = match self.jpeg_chroma.as_str() {
            "444" => false,
            "420" => true,
            other => return Err(SceneError::Invalid(format!("look.jpeg_chroma {other:?}: use 444 or 420"))),
        };
        if subsampled_chroma && self.jpeg_quality == 0 {
            return Err(SceneError::Invalid("look.jpeg_chroma = \"420\" needs a jpeg_quality".into()));
        }
        let point_sampling = match self.sampling.as_str() {
            "area" => false,
            "point" => true,
            other => return Err(SceneError::Invalid(format!("look.sampling {other:?}: use area or point"))),
        };
        let mut bands = Vec::new();
        for b in &self.bands {
            if !(b.from_mm.is_finite() && b.to_mm.is_finite() && b.to_mm > b.from_mm) {
                return Err(SceneError::Invalid("look.bands: from_mm < to_mm, finite".into()));
            }
            bands.push((b.from_mm, b.to_mm, paint_of(&b.paint, "bands.paint")?));
        }
        Ok(Optics {
            paint: paint_of(&self.paint, "paint")?,
            bands,
            sky_tint: tint_of(&self.sky_tint, "sky_tint")?,
            sea_tint: tint_of(&self.sea_tint, "sea_tint")?,
            haze_tint: tint_of(&self.haze_tint, "haze_tint")?,
            output: Output::parse(&self.output)?,
            point_sampling,
            subsampled_chroma,
        })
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
    /// The device's sign conventions: it reports roll, pitch and yaw times these (what the rig's
    /// `[attitude] signs` undo; `plumb sim record` writes them into its rig).
    pub signs: [f64; 3],
}

impl Default for SensorSim {
    fn default() -> Self {
        Self { rate_hz: 20.0, noise_deg: 0.0, bias_deg: [0.0; 3], latency_ms: 0.0, signs: [1.0; 3] }
    }
}

/// Things around the pile (`[[scene.occluders]]`).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, tag = "kind", rename_all = "lowercase")]
pub enum Occluder {
    /// A gripper or frame ring around the pile, or a driving hammer's sleeve over its top (a
    /// long ring): a coaxial cylinder from `height_mm` up `thickness_mm` along the axis, tilted
    /// off the pile's axis by `tilt_deg` towards `tilt_azimuth_deg` when it is not seated square.
    Ring {
        height_mm: f64,
        thickness_mm: f64,
        radius_mm: f64,
        shade: f32,
        #[serde(default)]
        tint: Option<String>,
        #[serde(default)]
        tilt_deg: f64,
        #[serde(default)]
        tilt_azimuth_deg: f64,
    },
    /// The dark positioning platform at the pile's foot (paper §4 (a)), up to `height_mm`
    /// above the water line, `half_width_mm` to each side of the pile.
    Platform { height_mm: f64, half_width_mm: f64, shade: f32 },
    /// A crane or tugger wire hanging plumb, `offset_mm` = [x, y] from the pile's axis at the
    /// water line (global frame), from `bottom_mm` to `top_mm` above the water.
    Wire {
        offset_mm: [f64; 2],
        diameter_mm: f64,
        #[serde(default)]
        bottom_mm: f64,
        top_mm: f64,
        shade: f32,
    },
    /// An installed turbine far behind: a tapered tower at `offset_mm` = [x, y] from the pile's
    /// base (global frame), with a nacelle and three blades (`rotor_deg`: the first blade's
    /// angle from straight up) when `blade_mm` > 0.
    Turbine {
        offset_mm: [f64; 2],
        height_mm: f64,
        base_radius_mm: f64,
        top_radius_mm: f64,
        shade: f32,
        #[serde(default)]
        blade_mm: f64,
        #[serde(default)]
        rotor_deg: f64,
    },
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
    /// The look, checked: paints, tints, output.
    pub optics: Optics,
    pub occluders: Vec<Occluder>,
    pub motion: Motion,
    pub sensor: SensorSim,
}

/// How far a camera may be rolled off upright (or off upside down) and its frames still be drawn
/// right: the renderer draws the pile's band row by row where both limbs cross the row, so a
/// limb that leaves the frame by its side cuts the band off there (at 30° a 2048×4096 frame of
/// full_clean shows a truncated parallelogram).
pub const MAX_ROLL_OFF_UPRIGHT_DEG: f64 = 20.0;

/// Whether a camera rolled by `roll_deg` about its optical axis is one the renderer draws right.
fn drawable_roll(roll_deg: f64) -> bool {
    let r = roll_deg.rem_euclid(180.0);
    roll_deg.is_finite() && r.min(180.0 - r) <= MAX_ROLL_OFF_UPRIGHT_DEG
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
        let optics = t.look.validate()?;
        if t.layout.look_offset_deg.iter().flatten().any(|v| !(v.is_finite() && v.abs() < 60.0)) {
            return Err(SceneError::Invalid("layout.look_offset_deg: finite, within ±60°".into()));
        }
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
            || ss.signs.iter().any(|s| s.abs() != 1.0)
        {
            return Err(SceneError::Invalid(
                "sensor: rate_hz > 0, noise_deg ≥ 0, latency_ms ≥ 0, finite bias, signs ±1".into(),
            ));
        }
        for o in &t.occluders {
            let ok = match o {
                Occluder::Ring { height_mm, thickness_mm, radius_mm, shade, tint, tilt_deg, tilt_azimuth_deg } => {
                    if let Some(t) = tint {
                        tint_of(t, "occluders.tint")?;
                    }
                    height_mm.is_finite()
                        && *thickness_mm > 0.0
                        && *radius_mm > t.pile_diameter_mm / 2.0
                        && (0.0..=255.0).contains(shade)
                        && tilt_deg.is_finite()
                        && tilt_deg.abs() < 10.0
                        && tilt_azimuth_deg.is_finite()
                }
                Occluder::Platform { height_mm, half_width_mm, shade } => {
                    *height_mm > 0.0 && *half_width_mm > 0.0 && (0.0..=255.0).contains(shade)
                }
                Occluder::Wire { offset_mm, diameter_mm, bottom_mm, top_mm, shade } => {
                    offset_mm.iter().all(|v| v.is_finite())
                        && offset_mm[0].hypot(offset_mm[1]) > t.pile_diameter_mm / 2.0 + diameter_mm
                        && *diameter_mm > 0.0
                        && top_mm > bottom_mm
                        && (0.0..=255.0).contains(shade)
                }
                Occluder::Turbine {
                    offset_mm,
                    height_mm,
                    base_radius_mm,
                    top_radius_mm,
                    shade,
                    blade_mm,
                    rotor_deg,
                } => {
                    offset_mm.iter().all(|v| v.is_finite())
                        && offset_mm[0].hypot(offset_mm[1]) > 10.0 * t.pile_diameter_mm
                        && *height_mm > 0.0
                        && *base_radius_mm > 0.0
                        && *top_radius_mm > 0.0
                        && *blade_mm >= 0.0
                        && rotor_deg.is_finite()
                        && (0.0..=255.0).contains(shade)
                }
            };
            if !ok {
                return Err(SceneError::Invalid(format!(
                    "occluder {o:?}: sizes must be positive (a ring wider than the pile, a wire clear of it, a turbine far away), shade in 0–255"
                )));
            }
        }
        let rolls = t.layout.camera_roll_deg.iter().chain(t.layout.extra_camera.iter().map(|e| &e.roll_deg));
        if let Some(r) = rolls.copied().find(|r| !drawable_roll(*r)) {
            return Err(SceneError::Invalid(format!(
                "a camera's roll of {r}°: the simulator draws the pile row by row, between limbs that both cross \
                 the row, so a camera must stand within {MAX_ROLL_OFF_UPRIGHT_DEG}° of upright or of upside down \
                 (plumb measures a camera on its side; tools/independent-render.py renders one)"
            )));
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
            let mut model = look_at(intrinsics, centre, aim_hull, t.layout.camera_roll_deg[i])?;
            let [right_deg, down_deg] = t.layout.look_offset_deg[i];
            if right_deg != 0.0 || down_deg != 0.0 {
                // Turn the camera about its own axes: the pile moves left (up) in the image.
                let turn = rotation(Vec3::y(), right_deg.to_radians()) * rotation(Vec3::x(), -down_deg.to_radians());
                let cam_from_hull = turn.transpose() * model.cam_from_hull;
                model = CameraModel::new(intrinsics, cam_from_hull, -(cam_from_hull * centre))?;
            }
            model.readout_s = t.look.readout_ms / 1e3;
            cameras.push(SimCamera { name: name.to_string(), model });
        }
        for extra in &t.layout.extra_camera {
            let centre = Vec3::from(extra.at_hull_mm);
            let taken = cameras.iter().any(|c| c.name == extra.name);
            if taken || extra.name.is_empty() || !centre.iter().all(|v| v.is_finite()) || !extra.roll_deg.is_finite() {
                return Err(SceneError::Invalid(format!(
                    "layout.extra_camera {:?}: needs a new name and a finite at_hull_mm and roll_deg",
                    extra.name
                )));
            }
            let mut model = look_at(t.camera, centre, aim_hull, extra.roll_deg)?;
            model.readout_s = t.look.readout_ms / 1e3;
            cameras.push(SimCamera { name: extra.name.clone(), model });
        }
        // In name order, as a rig file lists them: a camera's index is the same either way.
        cameras.sort_by(|a, b| a.name.cmp(&b.name));
        Ok(Self {
            pile_radius_mm: t.pile_diameter_mm / 2.0,
            pile_top_mm: t.pile_top_mm,
            pile_base_global_mm: base,
            axis_global: axis,
            cameras,
            vessel,
            albedo: optics.paint.level,
            optics,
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
        Self::from_table(&inner).map_err(|e| SceneError::Invalid(format!("{}: {e}", path.display())))
    }

    /// The scene of a pipeline's `[scene]`, for a source with `source = "sim"`.
    pub fn of_pipeline(table: Option<&toml::Table>) -> Result<Self, String> {
        let table = table.ok_or("source = \"sim\" needs a [scene] in the pipeline")?;
        Self::from_table(table).map_err(|e| format!("[scene]: {e}"))
    }

    /// A scene from its table (a scene file's, or a pipeline's `[scene]`).
    pub fn from_table(table: &toml::Table) -> Result<Self, SceneError> {
        let raw: SceneToml = toml::Value::Table(table.clone())
            .try_into()
            .map_err(|e: toml::de::Error| SceneError::Invalid(e.message().to_string()))?;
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

    /// Whether the frames' colours reach the extractor at half resolution (4:2:0 JPEG): the
    /// camera node flags such frames, as it does a dataset's 4:2:0 JPEG files.
    pub fn subsampled_chroma(&self) -> bool {
        self.optics.subsampled_chroma && matches!(self.optics.output, Output::Rgb)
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

#[cfg(test)]
mod tests {
    use super::*;

    fn with_rolls(rolls: &str) -> Result<Scene, SceneError> {
        let text = format!(
            "pile_diameter_mm = 5000.0\npile_top_mm = 25000.0\ninclination_deg = 0.5\nazimuth_deg = 30.0\n\
             [layout]\ndistance_s_mm = 30000.0\naxis_angle_deg = 90.0\ncamera_roll_deg = {rolls}\n\
             [camera]\nwidth = 2048\nheight = 4096\nfx = 7360.0\nfy = 7360.0\ncx = 1024.0\ncy = 2048.0\n"
        );
        Scene::from_toml(&toml::from_str(&text).map_err(|e| SceneError::Invalid(e.to_string()))?)
    }

    #[test]
    fn a_camera_rolled_past_what_the_renderer_draws_is_refused_by_name() {
        for ok in ["[0.0, 0.0]", "[15.0, -20.0]", "[180.0, -175.0]", "[200.0, 0.0]"] {
            assert!(with_rolls(ok).is_ok(), "{ok}");
        }
        for bad in ["[90.0, 0.0]", "[0.0, -30.0]", "[135.0, 0.0]", "[0.0, inf]"] {
            let err = with_rolls(bad).err().map(|e| e.to_string()).unwrap_or_default();
            assert!(err.contains("roll") && err.contains("upright"), "{bad}: {err}");
        }
    }
}
