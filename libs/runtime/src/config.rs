//! `pipeline.toml`: the run's settings, the QoS of its services, the rig, the simulated scene and
//! the nodes. Parsed once into checked types; nothing downstream re-checks it.

use crate::rig::{Rig, RigError};
pub use plumb_model::tolerance::Tolerance;
pub use plumb_sdk::Qos;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// A pipeline file that cannot be run, naming the key at fault.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("{path}: {source}")]
    Read { path: String, source: std::io::Error },
    #[error("{path}: {message}")]
    Parse { path: String, message: String },
    #[error("{path}: {message}")]
    Invalid { path: String, message: String },
    #[error(transparent)]
    Rig(#[from] RigError),
}

/// The cameras of a simulated scene, as a rig: what `[rig] from_scene = true` stands for.
#[derive(Debug, Clone)]
pub struct SceneCameras {
    pub cameras: Vec<(String, plumb_model::camera::CameraModel)>,
    /// The wire pixel format the simulator renders.
    pub pixel_format: u32,
    /// The simulated cameras' tone curve exponent (1: linear).
    pub gamma: f32,
}

/// Reads the cameras of a `[scene]` table. The runtime does not parse scenes (only the sources
/// that simulate do); the program that loads a pipeline with `from_scene = true` passes this in.
pub type SceneRig<'a> = &'a dyn Fn(&toml::Table) -> Result<SceneCameras, String>;

/// What the stages log to Rerun (`[rerun]`), and where. Logging runs on a thread of its own
/// behind a bounded queue: when the queue is full, a log call is dropped and counted, never
/// waited for.
#[derive(Debug, Clone, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct RerunSettings {
    /// Log at all.
    pub enabled: bool,
    /// One `.rrd` per node under `OUT/rerun/`.
    pub files: bool,
    /// A live viewer, `rerun+http://HOST:PORT/proxy` (`plumb run --viewer` sets it too).
    pub viewer: Option<String>,
    /// Log every Nth frame's image (0 = no images).
    pub image_every: u64,
    /// Shrink logged images by this factor per side (1 = full size).
    pub image_scale: u32,
    /// JPEG-encode logged images at this quality (1–100) on the logging thread; 0 = raw grey.
    pub jpeg_quality: u8,
    /// Edge points logged per edge and frame, at most (spread over the edge).
    pub edge_points: usize,
    /// Log calls a node's queue holds before it drops them.
    pub queue: usize,
}

impl Default for RerunSettings {
    fn default() -> Self {
        Self {
            enabled: true,
            files: true,
            viewer: None,
            image_every: 5,
            image_scale: 4,
            jpeg_quality: 0,
            edge_points: 64,
            queue: 64,
        }
    }
}

#[derive(Debug, Clone, Deserialize, Serialize)]
struct NodeToml {
    name: String,
    kind: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    camera: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    exec: Option<PathBuf>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    restart: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    cpus: Option<Vec<usize>>,
    #[serde(flatten)]
    params: toml::Table,
}

/// What the launcher does when a node's process ends before the run does (`restart = …`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Restart {
    /// Start it again whatever its exit.
    Always,
    /// Start it again when it crashed, was killed or exited non-zero (a clean exit, such as a
    /// source at the end of its stream, ends it). The default of plumb's own nodes.
    OnFailure,
    /// Its end ends the run, as a failure unless it exited 0. The default of `exec` nodes, whose
    /// contract plumb does not know.
    Never,
}

/// One node of the graph.
#[derive(Debug, Clone)]
pub struct NodeSpec {
    pub name: String,
    /// The node's kind: a registered [`crate::contract::NodeContract`], or `exec`.
    pub kind: String,
    /// For per-camera nodes: the rig camera it serves.
    pub camera: Option<String>,
    /// For `kind = "exec"`: the executable.
    pub exec: Option<PathBuf>,
    /// Whether the launcher restarts it (`restart = "always" | "on-failure" | "never"`).
    pub restart: Restart,
    /// The CPUs its stage runs on (`cpus = [0]`; empty: any). See [`crate::affinity`].
    pub cpus: Vec<usize>,
    /// The node's own keys, parsed by its kind's contract ([`NodeSpec::params`]).
    pub params: toml::Table,
}

impl NodeSpec {
    /// The node's own keys as its parameter type (unknown keys are refused by that type).
    pub fn params<T: serde::de::DeserializeOwned>(&self) -> Result<T, String> {
        toml::Value::Table(self.params.clone()).try_into().map_err(|e: toml::de::Error| e.message().to_string())
    }
}

#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
struct RunToml {
    #[serde(default = "default_prefix")]
    iceoryx_prefix: String,
    frame_rate_hz: f64,
    #[serde(default = "default_out")]
    out: PathBuf,
    #[serde(default = "default_hung_after")]
    hung_after_s: f64,
}

/// Longer than any wait a node makes on purpose: a video stream's open times out after 10 s.
fn default_hung_after() -> f64 {
    12.0
}

fn default_prefix() -> String {
    "plumb_".into()
}
fn default_out() -> PathBuf {
    PathBuf::from("out")
}

#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
struct RigRefToml {
    /// A rig file, relative to the pipeline file.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    file: Option<PathBuf>,
    /// Use the simulated scene's own cameras (a perfectly calibrated rig).
    #[serde(default)]
    from_scene: bool,
}

#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
struct PipelineToml {
    pipeline: RunToml,
    #[serde(default)]
    services: Qos,
    rig: RigRefToml,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    scene: Option<toml::Table>,
    /// `[attitude]` of a rig that comes from the scene.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    attitude: Option<crate::rig::AttitudeToml>,
    #[serde(default)]
    rerun: RerunSettings,
    #[serde(default)]
    tolerance: Tolerance,
    node: Vec<NodeToml>,
}

/// A checked pipeline.
#[derive(Debug, Clone)]
pub struct PipelineConfig {
    /// The file it was read from (nodes are handed this path).
    pub path: PathBuf,
    pub iceoryx_prefix: String,
    pub frame_rate_hz: f64,
    pub out: PathBuf,
    /// A live node whose status or main loop has been silent this long is hung: the launcher
    /// kills it, and its `restart` policy starts it again (`[pipeline] hung_after_s`).
    pub hung_after_s: f64,
    pub qos: Qos,
    pub rig: Rig,
    /// `[scene]`, unparsed: the simulated scene, for the sources that simulate (they parse it,
    /// with `plumb-sim`, in their contract's check).
    pub scene: Option<toml::Table>,
    pub rerun: RerunSettings,
    /// `[tolerance]`: the inclination thresholds of the band and the alarm every output carries.
    pub tolerance: Tolerance,
    pub nodes: Vec<NodeSpec>,
}

/// The environment variable that overrides `[pipeline] iceoryx_prefix` (tests isolate runs).
pub const PREFIX_ENV: &str = plumb_sdk::env::IOX_PREFIX;

impl PipelineConfig {
    /// A pipeline whose rig does not come from its scene.
    pub fn from_file(path: &Path) -> Result<Self, ConfigError> {
        Self::from_file_with(path, None)
    }

    /// A pipeline, with what reads a scene's cameras when `[rig] from_scene = true`.
    pub fn from_file_with(path: &Path, scene_rig: Option<SceneRig<'_>>) -> Result<Self, ConfigError> {
        let name = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read { path: name.clone(), source })?;
        Self::from_toml_str_with(&text, path, scene_rig)
    }

    pub fn from_toml_str(text: &str, path: &Path) -> Result<Self, ConfigError> {
        Self::from_toml_str_with(text, path, None)
    }

    pub fn from_toml_str_with(text: &str, path: &Path, scene_rig: Option<SceneRig<'_>>) -> Result<Self, ConfigError> {
        let name = path.display().to_string();
        let invalid = |message: String| ConfigError::Invalid { path: name.clone(), message };
        let raw: PipelineToml =
            toml::from_str(text).map_err(|e| ConfigError::Parse { path: name.clone(), message: e.to_string() })?;
        let p = &raw.pipeline;
        if !(p.frame_rate_hz.is_finite() && p.frame_rate_hz > 0.0 && p.frame_rate_hz <= 1000.0) {
            return Err(invalid(format!("pipeline.frame_rate_hz must be in (0, 1000], got {}", p.frame_rate_hz)));
        }
        if !(p.hung_after_s.is_finite() && p.hung_after_s >= 2.0) {
            return Err(invalid(format!(
                "pipeline.hung_after_s must be at least 2 (status comes once a second), got {}",
                p.hung_after_s
            )));
        }
        let prefix = std::env::var(PREFIX_ENV).unwrap_or_else(|_| p.iceoryx_prefix.clone());
        if prefix.is_empty() || !prefix.chars().all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-' || c == '.') {
            return Err(invalid(format!(
                "iceoryx prefix {prefix:?} must be non-empty ASCII letters, digits, '_', '-' or '.'"
            )));
        }
        let q = &raw.services;
        if q.frames_buffer == 0 || q.messages_buffer == 0 || q.max_publishers == 0 || q.max_nodes < 2 {
            return Err(invalid("services: buffers and publishers must be ≥ 1, max_nodes ≥ 2".into()));
        }
        let r = &raw.rerun;
        if r.image_scale == 0 || r.jpeg_quality > 100 || r.queue == 0 {
            return Err(invalid("rerun: image_scale and queue must be ≥ 1, jpeg_quality 0–100".into()));
        }
        raw.tolerance.check().map_err(invalid)?;
        if let Some(v) = &r.viewer {
            if !(v.starts_with("rerun+http://") || v.starts_with("rerun+https://") || v.starts_with("rerun://")) {
                return Err(invalid(format!("rerun.viewer {v:?}: expected rerun+http://HOST:PORT/proxy")));
            }
        }
        let scene = raw.scene.clone();
        let rig = match (&raw.rig.file, raw.rig.from_scene, &scene) {
            (Some(file), false, _) => {
                let base = path.parent().unwrap_or(Path::new("."));
                let mut rig = Rig::from_file(&base.join(file))?;
                if raw.attitude.is_some() {
                    return Err(invalid("[attitude] belongs in the rig file when [rig] file is used".into()));
                }
                rig.cameras.sort_by(|a, b| a.0.cmp(&b.0));
                rig
            }
            (None, true, Some(s)) => {
                let read = scene_rig.ok_or_else(|| {
                    invalid("[rig] from_scene = true: this program does not read scenes; use `plumb`".into())
                })?;
                let cams = read(s).map_err(|e| invalid(format!("[scene]: {e}")))?;
                let attitude = crate::rig::AttitudeSetup::from_toml(raw.attitude.clone().unwrap_or_default(), &name)?;
                Rig {
                    pixel_formats: cams.cameras.iter().map(|(n, _)| (n.clone(), cams.pixel_format)).collect(),
                    gammas: cams.cameras.iter().map(|(n, _)| (n.clone(), cams.gamma)).collect(),
                    cameras: cams.cameras,
                    attitude,
                }
            }
            (None, true, None) => return Err(invalid("[rig] from_scene = true needs a [scene]".into())),
            _ => return Err(invalid("[rig] needs exactly one of file = \"…\" or from_scene = true".into())),
        };
        let mut nodes = Vec::new();
        for n in raw.node {
            if nodes.iter().any(|m: &NodeSpec| m.name == n.name) {
                return Err(invalid(format!("two nodes are named {:?}", n.name)));
            }
            if n.name.is_empty() || !n.name.chars().all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_') {
                return Err(invalid(format!("node name {:?}: use letters, digits, '-' and '_'", n.name)));
            }
            let restart = match n.restart.as_deref() {
                Some("always") => Restart::Always,
                Some("on-failure") => Restart::OnFailure,
                Some("never") => Restart::Never,
                None if n.kind == crate::contract::EXEC => Restart::Never,
                None => Restart::OnFailure,
                Some(other) => {
                    return Err(invalid(format!(
                        "node {}: restart = {other:?} is not one of \"always\", \"on-failure\", \"never\"",
                        n.name
                    )))
                }
            };
            let cpus = n.cpus.unwrap_or_default();
            if let Some(c) = cpus.iter().find(|c| **c >= crate::affinity::MAX_CPUS) {
                return Err(invalid(format!("node {}: cpus = [{c}]: CPUs are numbered from 0", n.name)));
            }
            nodes.push(NodeSpec {
                name: n.name,
                kind: n.kind,
                camera: n.camera,
                exec: n.exec,
                restart,
                cpus,
                params: n.params,
            });
        }
        if nodes.is_empty() {
            return Err(invalid("no [[node]] tables".into()));
        }
        Ok(Self {
            path: path.to_path_buf(),
            iceoryx_prefix: prefix,
            frame_rate_hz: p.frame_rate_hz,
            out: p.out.clone(),
            hung_after_s: p.hung_after_s,
            qos: raw.services,
            rig,
            scene,
            rerun: raw.rerun,
            tolerance: raw.tolerance,
            nodes,
        })
    }

    pub fn node(&self, name: &str) -> Option<&NodeSpec> {
        self.nodes.iter().find(|n| n.name == name)
    }

    /// The frame period in ns.
    pub fn frame_period_ns(&self) -> i64 {
        (1e9 / self.frame_rate_hz).round() as i64
    }

    /// The iceoryx2 config of this run: the default with this run's prefix.
    pub fn iceoryx_config(&self) -> Result<iceoryx2::config::Config, String> {
        let mut cfg = iceoryx2::config::Config::default();
        cfg.global.prefix = self
            .iceoryx_prefix
            .as_str()
            .try_into()
            .map_err(|e| format!("iceoryx prefix {:?}: {e:?}", self.iceoryx_prefix))?;
        Ok(cfg)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_pipeline_file_round_trips_through_its_serde_types() {
        let text = include_str!("../../../pipeline.toml");
        let first: PipelineToml = toml::from_str(text).unwrap();
        let written = toml::to_string(&first).unwrap();
        let again: PipelineToml = toml::from_str(&written).unwrap();
        assert_eq!(toml::to_string(&again).unwrap(), written);
        // Every node and its own keys, the QoS and the scene survive.
        assert_eq!(again.node.len(), first.node.len());
        let fusion = again.node.iter().find(|n| n.name == "fusion").unwrap();
        assert_eq!(fusion.params.get("pair_tolerance_ms").and_then(toml::Value::as_float), Some(20.0));
        assert_eq!(again.services, first.services);
        assert_eq!(again.scene, first.scene);
        assert_eq!(again.rerun, first.rerun);
    }
}
