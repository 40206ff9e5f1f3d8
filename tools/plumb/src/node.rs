//! `plumb node KIND`: one node of the graph in this process.

use anyhow::{bail, Context, Result};
use plumb_runtime::contract::NodeContext;
use plumb_runtime::viz::{rerun, Viz};
use std::path::Path;
use std::process::ExitCode;

pub fn run(kind: &str, pipeline: &Path, name: &str, out: &Path) -> Result<ExitCode> {
    // A node must not outlive its launcher: if the launcher dies, the kernel stops the node.
    let _ = rustix::process::set_parent_process_death_signal(Some(rustix::process::Signal::TERM));
    plumb_runtime::init_logging(name);
    let cfg = crate::registry::load(pipeline)?;
    let spec = cfg.node(name).with_context(|| format!("{}: no node named {name:?}", pipeline.display()))?;
    if spec.kind != kind {
        bail!("node {name} is a {} node, not {kind}", spec.kind);
    }
    let Some(contract) = crate::registry::find(kind) else {
        bail!("node {name}: kind {kind:?} is not a built-in node (exec nodes are started by the launcher)");
    };
    // The node's Rerun logger: its own thread, so logging never waits on the stage.
    let viz = Viz::start(&cfg, spec, out);
    // A restart shows on the timeline where it happened, and as the node's count.
    let restarts = plumb_runtime::env::restarts();
    if restarts > 0 {
        let (node, now) = (name.to_string(), plumb_runtime::clock::run_clock_ns());
        viz.log(move |rec| {
            rec.set_timestamp_nanos_since_epoch("exposure", now);
            let text = format!("node {node} started again by the launcher (restart {restarts})");
            rec.log("log/supervision", &rerun::TextLog::new(text).with_level("WARN"))?;
            rec.log(format!("supervision/restarts/{node}"), &rerun::Scalars::single(f64::from(restarts)))
        });
    }
    let _status = plumb_runtime::status::Reporter::start(&cfg, name);
    // The stage's own thread, after the logging and status threads have started elsewhere.
    let pinned =
        plumb_runtime::affinity::pin_current_thread(&spec.cpus).map_err(|e| anyhow::anyhow!("node {name}: {e}"))?;
    if let Some(warning) = pinned.warning() {
        tracing::warn!(node = %name, "{warning}");
    } else if !pinned.on.is_empty() {
        tracing::info!(node = %name, "stage pinned to CPUs {:?}", pinned.on);
    }
    let result = contract.run(NodeContext { cfg: &cfg, spec, out, viz: &viz });
    viz.finish();
    result.with_context(|| format!("node {name}"))?;
    Ok(ExitCode::SUCCESS)
}
