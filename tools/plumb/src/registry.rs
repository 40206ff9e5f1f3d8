//! The node kinds this build knows: one line per kind. Adding a kind is its crate and a line
//! here; the launcher checks every `[[node]]` against its kind's contract before starting any.

use anyhow::{bail, Result};
use plumb_runtime::contract::{self, stages, NodeContract, Ports};
use plumb_runtime::PipelineConfig;

/// Every built-in node kind.
pub const KINDS: &[&dyn NodeContract] = &[
    &plumb_camera::Camera,
    &plumb_attitude::Attitude,
    &plumb_axis::Axis,
    &plumb_fusion::Fusion,
    &plumb_publish::Publish,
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
