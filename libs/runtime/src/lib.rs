//! The node runtime: the pipeline config (parsed once into checked types), the rig, one factory
//! for every iceoryx2 service so that all processes agree on its QoS, clocks, logging (to stderr
//! and to Rerun, `viz`), and each node's live status (`status`).
//!
//! Node crates build on this; it knows nothing of the nodes' algorithms.

pub mod clock;
pub mod config;
pub mod contract;
pub mod csv_file;
pub mod dataset;
pub mod output;
pub mod ports;
pub mod rig;
pub mod status;
pub mod viz;

pub use config::{NodeSpec, PipelineConfig, Qos};
pub use contract::{NodeContext, NodeContract, Port, Ports};
pub use plumb_sdk::{env, serve, Flow};
pub use ports::{Inlet, Outlet};
pub use rig::{AttitudeSetup, Rig};

/// Sets up `tracing` to stderr for a node process, each line naming the node.
pub fn init_logging(node_name: &str) {
    let filter = tracing_subscriber::EnvFilter::try_from_env("PLUMB_LOG")
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info"));
    use tracing_subscriber::prelude::*;
    let lines = tracing_subscriber::fmt::layer()
        .with_writer(std::io::stderr)
        .with_target(false)
        .with_ansi(false)
        .with_filter(filter);
    // Warnings and errors also go to the node's status (`plumb status`).
    let _ = tracing_subscriber::registry().with(lines).with(status::ErrorCapture).try_init();
    tracing::debug!(node = node_name, "logging ready");
    // iceoryx2 logs through its own logger; keep it to warnings so node output stays readable.
    iceoryx2::prelude::set_log_level(iceoryx2::prelude::LogLevel::Warn);
}
