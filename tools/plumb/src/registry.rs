//! The node kinds this build knows: one line per kind. Adding a kind is its crate and a line
//! here; the launcher checks every `[[node]]` against its kind's contract before starting any.

use anyhow::{bail, Result};
use plumb_runtime::config::{ConfigError, SceneCameras};
use plumb_runtime::contract::{self, stages, NodeContract, Ports};
use plumb_runtime::PipelineConfig;
use std::path::Path;

/// Every built-in node kind.
pub const KINDS: &[&dyn NodeContract] = &[
    &plumb_camera::Camera,
    &plumb_attitude::Attitude,
    &plumb_axis::Axis,
    &plumb_fusion::Fusion,
    &plumb_publish::Publish,
    &plumb_nmea::Nmea,
    &plumb_modbus::Modbus,
    &plumb_zenoh::Zenoh,
];

/// The contract of a built-in kind.
pub fn find(kind: &str) -> Option<&'static dyn NodeContract> {
    KINDS.iter().copied().find(|k| k.kind() == kind)
}

/// One checked node: its declared ports and its stage in the graph (0 = source).
#[derive(Debug, Clone)]
pub struct Checked {
    pub ports: Ports,
    pub stage: usize,
}

/// Checks every node of the pipeline against its kind's contract, and the graph they make.
/// The error names the file, the node and what is wrong with it.
pub fn check(cfg: &PipelineConfig) -> Result<Vec<Checked>> {
    let file = cfg.path.display();
    let mut ports = Vec::with_capacity(cfg.nodes.len());
    for spec in &cfg.nodes {
        let checked = match find(&spec.kind) {
            Some(k) => k.check(cfg, spec),
            None if spec.kind == contract::EXEC => contract::exec_ports(spec),
            None => Err(format!(
                "unknown kind {:?}; the kinds are {}, {:?}",
                spec.kind,
                KINDS.iter().map(|k| format!("{:?}", k.kind())).collect::<Vec<_>>().join(", "),
                contract::EXEC
            )),
        };
        match checked {
            Ok(p) => ports.push(p),
            Err(e) => bail!("{file}: node {}: {e}", spec.name),
        }
    }
    let named: Vec<(&str, &Ports)> = cfg.nodes.iter().map(|n| n.name.as_str()).zip(&ports).collect();
    let stage = match stages(&named) {
        Ok(s) => s,
        Err(e) => bail!("{file}: {e}"),
    };
    Ok(ports.into_iter().zip(stage).map(|(ports, stage)| Checked { ports, stage }).collect())
}

/// The cameras of a `[scene]` table, for `[rig] from_scene = true`.
pub fn scene_rig(table: &toml::Table) -> Result<SceneCameras, String> {
    let scene = plumb_sim::Scene::from_table(table).map_err(|e| e.to_string())?;
    Ok(SceneCameras {
        cameras: scene.cameras.iter().map(|c| (c.name.clone(), c.model)).collect(),
        pixel_format: scene.optics.output.pixel_format(),
        gamma: scene.look.gamma,
    })
}

/// A pipeline file, its rig read from its scene when it says so.
pub fn load(path: &Path) -> Result<PipelineConfig, ConfigError> {
    PipelineConfig::from_file_with(path, Some(&scene_rig))
}

/// A pipeline's text, as [`load`].
pub fn load_str(text: &str, path: &Path) -> Result<PipelineConfig, ConfigError> {
    PipelineConfig::from_toml_str_with(text, path, Some(&scene_rig))
}

/// The truth of a run whose every camera renders the simulator's scene, into `OUT/truth.json`
/// (publish measures its errors against it); any other run has none, and an old one is removed.
pub fn write_run_truth(cfg: &PipelineConfig, out: &Path) -> Result<()> {
    let cameras = cfg.nodes.iter().filter(|n| n.kind == "camera");
    let all_sim = cameras.clone().count() > 0
        && cameras.into_iter().all(|n| n.params.get("source").and_then(|v| v.as_str()) == Some("sim"));
    let path = out.join("truth.json");
    match cfg.scene.as_ref().filter(|_| all_sim) {
        Some(table) => {
            let scene = plumb_sim::Scene::from_table(table)?;
            plumb_runtime::dataset::write_truth(out, &scene.axis_global)?;
        }
        None if path.exists() => std::fs::remove_file(&path)?,
        None => {}
    }
    Ok(())
}
