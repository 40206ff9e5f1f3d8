//! A node's live status for `plumb status`: what each of its outlets has sent (counted by the
//! outlets themselves), its rate over the last second, and the last warning or error it logged
//! (caught by a `tracing` layer). A thread of the node publishes it on `plumb/status` once a
//! second, from an iceoryx2 node of its own (`<node>.status`), so no stage's loop is touched.

use crate::config::PipelineConfig;
use iceoryx2::prelude::*;
use plumb_shm_types::{fixed_text, names, NodeStatus, ServiceRate, STATUS_SERVICES};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

static ERRORS: AtomicU64 = AtomicU64::new(0);
static LAST_ERROR: Mutex<String> = Mutex::new(String::new());

/// Notes a warning or error for the status.
pub fn record_error(message: String) {
    ERRORS.fetch_add(1, Ordering::Relaxed);
    if let Ok(mut last) = LAST_ERROR.lock() {
        *last = message;
    }
}

/// A `tracing` layer that records every warning and error of the process.
#[derive(Debug, Default)]
pub struct ErrorCapture;

struct Message(String);

impl tracing::field::Visit for Message {
    fn record_debug(&mut self, field: &tracing::field::Field, value: &dyn std::fmt::Debug) {
        if field.name() == "message" {
            self.0 = format!("{value:?}");
        }
    }
    fn record_str(&mut self, field: &tracing::field::Field, value: &str) {
        if field.name() == "message" {
            self.0 = value.to_string();
        }
    }
}

impl<S: tracing::Subscriber> tracing_subscriber::Layer<S> for ErrorCapture {
    fn on_event(&self, event: &tracing::Event<'_>, _ctx: tracing_subscriber::layer::Context<'_, S>) {
        if *event.metadata().level() <= tracing::Level::WARN {
            let mut m = Message(String::new());
            event.record(&mut m);
            record_error(m.0);
        }
    }
}

/// The status publisher of a node process; stops with it.
#[derive(Debug)]
pub struct Reporter {
    stop: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
}

/// The status service: every node of a run publishes on it, so it allows as many publishers as
/// the run has nodes.
pub fn status_service(
    node: &Node<ipc::Service>,
    cfg: &PipelineConfig,
) -> Result<iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, NodeStatus, ()>, String> {
    let name: ServiceName = names::STATUS.try_into().map_err(|e| format!("{e:?}"))?;
    node.service_builder(&name)
        .publish_subscribe::<NodeStatus>()
        .max_publishers(cfg.qos.max_nodes)
        .max_subscribers(4)
        .max_nodes(cfg.qos.max_nodes)
        .subscriber_max_buffer_size(cfg.qos.max_nodes)
        .history_size(0)
        .enable_safe_overflow(true)
        .open_or_create()
        .map_err(|e| format!("service {}: {e:?}", names::STATUS))
}

impl Reporter {
    /// Starts the status thread of `node`. Status is an aid: when it cannot start, a warning
    /// says why and the node runs on.
    pub fn start(cfg: &PipelineConfig, node: &str) -> Option<Self> {
        let stop = Arc::new(AtomicBool::new(false));
        let (cfg, name, flag) = (cfg.clone(), node.to_string(), stop.clone());
        let thread = std::thread::Builder::new().name(format!("{node}-status")).spawn(move || {
            if let Err(e) = publish_loop(&cfg, &name, &flag) {
                tracing::debug!(node = %name, "no status: {e}");
            }
        });
        match thread {
            Ok(t) => Some(Self { stop, thread: Some(t) }),
            Err(e) => {
                tracing::warn!(node, "no status thread: {e}");
                None
            }
        }
    }
}

impl Drop for Reporter {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

fn publish_loop(cfg: &PipelineConfig, name: &str, stop: &AtomicBool) -> Result<(), String> {
    let iox = cfg.iceoryx_config()?;
    let node_name: NodeName = format!("{name}.status").as_str().try_into().map_err(|e| format!("{e:?}"))?;
    let node =
        NodeBuilder::new().name(&node_name).config(&iox).create::<ipc::Service>().map_err(|e| format!("{e:?}"))?;
    let publisher = status_service(&node, cfg)?.publisher_builder().create().map_err(|e| format!("{e:?}"))?;
    let mut last: Vec<(String, u64, i64)> = Vec::new();
    let restarts = plumb_sdk::env::restarts();
    while !stop.load(Ordering::Relaxed) {
        let now = crate::clock::run_clock_ns();
        let mut status = NodeStatus {
            t_ns: now,
            pid: std::process::id(),
            node: fixed_text(name),
            errors: ERRORS.load(Ordering::Relaxed),
            beat_ns: plumb_sdk::serve::last_beat_ns(),
            restarts,
            ..NodeStatus::default()
        };
        if let Ok(last_error) = LAST_ERROR.lock() {
            status.last_error = fixed_text(&last_error);
        }
        let counters = plumb_sdk::ports::sent_counts();
        for (slot, (service, sent)) in status.services.iter_mut().zip(&counters).take(STATUS_SERVICES) {
            let rate_hz = match last.iter().find(|(n, _, _)| n == service) {
                Some((_, before, t)) if now > *t => (sent - before.min(sent)) as f64 * 1e9 / (now - t) as f64,
                _ => 0.0,
            };
            *slot = ServiceRate { name: fixed_text(service), sent: *sent, rate_hz };
        }
        status.services_len = counters.len().min(STATUS_SERVICES) as u32;
        last = counters.into_iter().map(|(n, v)| (n, v, now)).collect();
        let _ = publisher.send_copy(status);
        // Sleep a second, but see a stop within 100 ms. Never `node.wait` here: iceoryx2 hands a
        // SIGTERM to the first thread that asks, and it belongs to the node's main loop.
        for _ in 0..10 {
            if stop.load(Ordering::Relaxed) {
                return Ok(());
            }
            std::thread::sleep(Duration::from_millis(100));
        }
    }
    Ok(())
}
