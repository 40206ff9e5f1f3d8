//! `plumb node KIND`: one node of the graph in this process.

use anyhow::{bail, Context, Result};
use plumb_runtime::viz::Viz;
use plumb_runtime::{NodeKind, PipelineConfig};
use std::path::Path;
use std::process::ExitCode;

pub fn run(kind: &str, pipeline: &Path, name: &str, out: &Path) -> Result<ExitCode> {
    // A node must not outlive its launcher: if the launcher dies, the kernel stops the node.
    let _ = rustix::process::set_parent_process_death_signal(Some(rustix::process::Signal::TERM));
    plumb_runtime::init_logging(name);
    let cfg = PipelineConfig::from_file(pipeline)?;
    let spec = cfg.node(name).with_context(|| format!("{}: no node named {name:?}", pipeline.display()))?;
    if spec.kind.as_str() != kind {
        bail!("node {name} is a {} node, not {kind}", spec.kind.as_str());
    }
    if spec.kind == NodeKind::Exec {
        bail!("node {name}: exec nodes are started by the launcher, not by plumb node");
    }
    // The node's Rerun logger: its own thread, so logging never waits on the stage.
    let viz = Viz::start(&cfg, spec, out);
    let _status = plumb_runtime::status::Reporter::start(&cfg, name);
    let result = match spec.kind {
        NodeKind::Camera => plumb_camera::run(&cfg, spec, &viz),
        NodeKind::Attitude => plumb_attitude::run(&cfg, spec, &viz),
        NodeKind::Axis => plumb_axis::run(&cfg, spec, &viz),
        NodeKind::Fusion => plumb_fusion::run(&cfg, spec, &viz),
        NodeKind::Publish => plumb_publish::run(&cfg, spec, out, &viz),
        NodeKind::Exec => Ok(()),
    };
    viz.finish();
    result.with_context(|| format!("node {name}"))?;
    Ok(ExitCode::SUCCESS)
}
