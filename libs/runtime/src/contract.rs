//! The node contract: every node kind declares its typed parameters, the services it reads and
//! writes, and how it runs. The launcher checks every node of a pipeline against its contract
//! before any process starts, and derives the start and stop order from the declared edges.

use crate::config::{NodeSpec, PipelineConfig};
use crate::viz::Viz;
use serde::Deserialize;
use std::path::Path;

/// One service a node reads or writes: its iceoryx2 name and the payload type on it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Port {
    pub service: String,
    pub payload: &'static str,
}

impl Port {
    pub fn new(service: impl Into<String>, payload: &'static str) -> Self {
        Self { service: service.into(), payload }
    }

    /// A service carrying `T` (its type's path, e.g. `plumb_shm_types::AxisObservation`).
    pub fn of<T: ?Sized>(service: impl Into<String>) -> Self {
        Self::new(service, std::any::type_name::<T>())
    }
}

/// What a node reads and writes.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Ports {
    pub inputs: Vec<Port>,
    pub outputs: Vec<Port>,
}

impl Ports {
    /// The ports of a sink of the measurements (publish and the outputs): it reads
    /// `plumb/measurement` and writes nothing the graph sees.
    pub fn measurement_sink() -> Self {
        use plumb_shm_types::{names, PileMeasurement};
        Self { inputs: vec![Port::of::<PileMeasurement>(names::MEASUREMENT)], outputs: vec![] }
    }
}

/// What a node process is handed to run.
#[derive(Debug, Clone, Copy)]
pub struct NodeContext<'a> {
    pub cfg: &'a PipelineConfig,
    pub spec: &'a NodeSpec,
    /// The run's output folder.
    pub out: &'a Path,
    /// The node's Rerun logger.
    pub viz: &'a Viz,
}

/// A node kind: `kind = "…"` in a `[[node]]` table.
pub trait NodeContract: Sync {
    /// The `kind` it answers to.
    fn kind(&self) -> &'static str;
    /// Parses the node's table as its parameters (unknown keys refused), checks them against
    /// the pipeline (the rig's cameras, the scene), and returns the services it reads and
    /// writes. Runs in the launcher, before any process starts.
    fn check(&self, cfg: &PipelineConfig, spec: &NodeSpec) -> Result<Ports, String>;
    /// Runs the node in this process until it is stopped or its stream ends.
    fn run(&self, ctx: NodeContext<'_>) -> anyhow::Result<()>;
}

/// The node's rig camera, for per-camera kinds (`camera = "…"` in its table).
pub fn rig_camera<'a>(cfg: &PipelineConfig, spec: &'a NodeSpec) -> Result<&'a str, String> {
    let camera = spec.camera.as_deref().ok_or_else(|| format!("a {} node needs camera = \"…\"", spec.kind))?;
    if cfg.rig.camera(camera).is_none() {
        return Err(format!("camera {camera:?} is not in the rig"));
    }
    Ok(camera)
}

/// The keys of `kind = "exec"`: the integrator's executable, and the services it reads and
/// writes (its edges in the graph, for the start and stop order).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExecParams {
    #[serde(default)]
    pub inputs: Vec<String>,
    #[serde(default)]
    pub outputs: Vec<String>,
}

/// The kind of an integrator's own executable, started by the launcher directly.
pub const EXEC: &str = "exec";

/// The ports an exec node declares.
pub fn exec_ports(spec: &NodeSpec) -> Result<Ports, String> {
    if spec.exec.is_none() {
        return Err("kind = \"exec\" needs exec = \"path\"".into());
    }
    let p: ExecParams = spec.params()?;
    let port = |s: &String| Port::new(s.clone(), "declared by the executable");
    Ok(Ports { inputs: p.inputs.iter().map(port).collect(), outputs: p.outputs.iter().map(port).collect() })
}

/// Each node's stage in the graph: 0 for a source (no inputs), else one more than the latest
/// stage that feeds it. Sinks start first and stop last; sources start last and stop first.
/// `Err` names an input that nothing writes, or a cycle.
pub fn stages(nodes: &[(&str, &Ports)]) -> Result<Vec<usize>, String> {
    for (name, ports) in nodes {
        for input in &ports.inputs {
            if !nodes.iter().any(|(_, p)| p.outputs.iter().any(|o| o.service == input.service)) {
                return Err(format!("node {name}: no node writes its input {}", input.service));
            }
        }
    }
    let mut stage: Vec<Option<usize>> = vec![None; nodes.len()];
    // At most one pass per node: a stage can only be assigned once all its producers have one.
    for _ in 0..=nodes.len() {
        let mut changed = false;
        for (i, (_, ports)) in nodes.iter().enumerate() {
            if stage[i].is_some() {
                continue;
            }
            let mut latest = Some(0usize);
            for input in &ports.inputs {
                for (j, (_, p)) in nodes.iter().enumerate() {
                    if p.outputs.iter().any(|o| o.service == input.service) {
                        latest = match (latest, stage[j]) {
                            (Some(a), Some(b)) => Some(a.max(b + 1)),
                            _ => None,
                        };
                    }
                }
            }
            if latest.is_some() {
                stage[i] = latest;
                changed = true;
            }
        }
        if !changed {
            break;
        }
    }
    let in_cycle: Vec<&str> = nodes.iter().zip(&stage).filter(|(_, s)| s.is_none()).map(|((n, _), _)| *n).collect();
    if !in_cycle.is_empty() {
        return Err(format!("the nodes {} feed each other in a cycle", in_cycle.join(", ")));
    }
    Ok(stage.into_iter().flatten().collect())
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)] // test code: a failed unwrap is a failed test
    use super::*;

    fn ports(inputs: &[&str], outputs: &[&str]) -> Ports {
        Ports {
            inputs: inputs.iter().map(|s| Port::new(*s, "t")).collect(),
            outputs: outputs.iter().map(|s| Port::new(*s, "t")).collect(),
        }
    }

    #[test]
    fn stages_follow_the_edges() {
        let (cam, axis, att, fusion, publish) = (
            ports(&[], &["f"]),
            ports(&["f"], &["a"]),
            ports(&[], &["att"]),
            ports(&["a", "att"], &["m"]),
            ports(&["m"], &[]),
        );
        let nodes = [("publish", &publish), ("fusion", &fusion), ("cam", &cam), ("axis", &axis), ("att", &att)];
        assert_eq!(stages(&nodes).unwrap(), vec![3, 2, 0, 1, 0]);
    }

    #[test]
    fn a_cycle_and_a_missing_input_are_named() {
        let (a, b) = (ports(&["y"], &["x"]), ports(&["x"], &["y"]));
        let e = stages(&[("a", &a), ("b", &b)]).unwrap_err();
        assert!(e.contains("cycle") && e.contains("a, b"), "{e}");
        let lone = ports(&["nowhere"], &[]);
        let e = stages(&[("sink", &lone)]).unwrap_err();
        assert!(e.contains("sink") && e.contains("nowhere"), "{e}");
    }
}
