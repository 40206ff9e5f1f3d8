//! `plumb status`: the live graph of a run. Nodes and services come from iceoryx2's own
//! listing under the run's prefix; each node's rate per service and its last warning come from
//! the status every node publishes once a second on `plumb/status`.

use anyhow::{anyhow, Result};
use iceoryx2::node::NodeView;
use iceoryx2::prelude::*;
use iceoryx2::service::static_config::messaging_pattern::MessagingPattern;
use plumb_shm_types::{text_of, NodeStatus};
use serde_json::json;
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::{Duration, Instant};

/// What a node sends per second over all its services (`None` for a node that sends nothing,
/// such as publish, whose output is files).
fn node_rate(s: &NodeStatus) -> Option<f64> {
    let rates = s.services.iter().take(s.services_len as usize).map(|r| r.rate_hz);
    (s.services_len > 0).then(|| rates.fold(0.0, |a, r| a + r))
}

/// A node as iceoryx2 lists it.
struct NodeRow {
    name: String,
    pid: u32,
    alive: bool,
}

pub fn run(pipeline: Option<PathBuf>, listen_s: f64, json_out: bool) -> Result<ExitCode> {
    let path = pipeline.unwrap_or_else(|| PathBuf::from("pipeline.toml"));
    let cfg = if path.is_file() {
        crate::registry::load(&path)?
    } else {
        crate::registry::load_str(crate::DEFAULT_PIPELINE, std::path::Path::new("pipeline.toml (built in)"))?
    };
    let iox = cfg.iceoryx_config().map_err(|e| anyhow!(e))?;
    let mut nodes = Vec::new();
    Node::<ipc::Service>::list(&iox, |state| {
        match state {
            NodeState::Alive(view) => {
                if let Some(d) = view.details() {
                    nodes.push(NodeRow {
                        name: d.name().as_str().into(),
                        pid: d.process_id().value() as u32,
                        alive: true,
                    });
                }
            }
            NodeState::Dead(view) => {
                if let Some(d) = view.details() {
                    nodes.push(NodeRow {
                        name: d.name().as_str().into(),
                        pid: d.process_id().value() as u32,
                        alive: false,
                    });
                }
            }
            _ => {}
        }
        CallbackProgression::Continue
    })
    .map_err(|e| anyhow!("listing iceoryx2 nodes: {e:?}"))?;
    if !nodes.iter().any(|n| n.alive) {
        plumb_runtime::outln!("no run is going under iceoryx2 prefix {:?} ({})", cfg.iceoryx_prefix, path.display());
        return Ok(ExitCode::FAILURE);
    }
    let mut services: BTreeMap<String, (&'static str, usize)> = BTreeMap::new();
    ipc::Service::list(&iox, |s| {
        let pattern = match s.static_details.messaging_pattern() {
            MessagingPattern::PublishSubscribe(_) => "publish-subscribe",
            MessagingPattern::Event(_) => "event",
            MessagingPattern::RequestResponse(_) => "request-response",
            _ => "other",
        };
        let attached = s.dynamic_details.as_ref().map_or(0, |d| d.nodes.len());
        let entry = services.entry(s.static_details.name().as_str().to_string()).or_insert((pattern, 0));
        if pattern == "publish-subscribe" {
            *entry = (pattern, attached);
        }
        CallbackProgression::Continue
    })
    .map_err(|e| anyhow!("listing iceoryx2 services: {e:?}"))?;

    // Listen to the nodes' status for a moment: each sends one a second.
    let me = NodeBuilder::new()
        .name(&"plumb-status".try_into().map_err(|e| anyhow!("{e:?}"))?)
        .config(&iox)
        .create::<ipc::Service>()
        .map_err(|e| anyhow!("{e:?}"))?;
    let subscriber = plumb_runtime::status::status_service(&me, &cfg)
        .map_err(|e| anyhow!(e))?
        .subscriber_builder()
        .create()
        .map_err(|e| anyhow!("{e:?}"))?;
    let mut latest: BTreeMap<String, NodeStatus> = BTreeMap::new();
    let until = Instant::now() + Duration::from_secs_f64(listen_s.clamp(0.2, 30.0));
    while Instant::now() < until {
        while let Some(s) = subscriber.receive().map_err(|e| anyhow!("{e:?}"))? {
            let st = *s.payload();
            latest.insert(text_of(&st.node), st);
        }
        if me.wait(Duration::from_millis(50)).is_err() {
            break;
        }
    }
    // A service's rate is what its publishers report.
    let mut rates: BTreeMap<String, f64> = BTreeMap::new();
    for st in latest.values() {
        for r in st.services.iter().take(st.services_len as usize) {
            *rates.entry(text_of(&r.name)).or_default() += r.rate_hz;
        }
    }
    let graph: Vec<&NodeRow> =
        nodes.iter().filter(|n| !n.name.ends_with(".status") && n.name != "plumb-status").collect();
    if json_out {
        let nodes_json: Vec<_> = graph
            .iter()
            .map(|n| {
                let st = latest.get(&n.name);
                json!({
                    "name": n.name, "pid": n.pid, "alive": n.alive,
                    "rate_hz": st.and_then(node_rate),
                    "errors": st.map(|s| s.errors),
                    "restarts": st.map(|s| s.restarts),
                    "last_error": st.map(|s| text_of(&s.last_error)).filter(|e| !e.is_empty()),
                })
            })
            .collect();
        let services_json: Vec<_> = services
            .iter()
            .filter(|(_, (p, _))| *p == "publish-subscribe")
            .map(|(name, (_, attached))| json!({ "name": name, "nodes": attached, "rate_hz": rates.get(name) }))
            .collect();
        plumb_runtime::outln!(
            "{}",
            serde_json::to_string_pretty(
                &json!({ "prefix": cfg.iceoryx_prefix, "nodes": nodes_json, "services": services_json })
            )?
        );
        return Ok(ExitCode::SUCCESS);
    }
    plumb_runtime::outln!("run under iceoryx2 prefix {:?}", cfg.iceoryx_prefix);
    plumb_runtime::outln!(
        "{:<20} {:>8} {:>6} {:>9} {:>7} {:>8}  last error",
        "node",
        "pid",
        "state",
        "rate Hz",
        "errors",
        "restarts"
    );
    for n in &graph {
        let st = latest.get(&n.name);
        let rate = st.and_then(node_rate);
        plumb_runtime::outln!(
            "{:<20} {:>8} {:>6} {:>9} {:>7} {:>8}  {}",
            n.name,
            n.pid,
            if n.alive { "alive" } else { "dead" },
            rate.map_or("-".into(), |r| format!("{r:.1}")),
            st.map_or("-".into(), |s| s.errors.to_string()),
            st.map_or("-".into(), |s| s.restarts.to_string()),
            st.map(|s| text_of(&s.last_error)).filter(|e| !e.is_empty()).unwrap_or_else(|| "-".into())
        );
    }
    plumb_runtime::outln!("\n{:<28} {:>6} {:>9}", "service", "nodes", "rate Hz");
    for (name, (pattern, attached)) in &services {
        if *pattern == "publish-subscribe" {
            plumb_runtime::outln!(
                "{name:<28} {attached:>6} {:>9}",
                rates.get(name).map_or("-".into(), |r| format!("{r:.1}"))
            );
        }
    }
    Ok(ExitCode::SUCCESS)
}
