//! The node runtime: the pipeline config (parsed once into checked types), the rig, one factory
//! for every iceoryx2 service so that all processes agree on its QoS, clocks, and logging.
//!
//! Node crates build on this; it knows nothing of the nodes' algorithms.

pub mod clock;
pub mod config;
pub mod dataset;
pub mod ports;
pub mod rig;

pub use config::{NodeKind, NodeSpec, PipelineConfig, Qos};
pub use ports::{Inlet, Outlet};
pub use rig::{AttitudeSetup, Rig};

/// Sets up `tracing` to stderr for a node process, each line naming the node.
pub fn init_logging(node_name: &str) {
    let filter = tracing_subscriber::EnvFilter::try_from_env("PLUMB_LOG")
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info"));
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_target(false)
        .with_ansi(false)
        .try_init();
    tracing::debug!(node = node_name, "logging ready");
    // iceoryx2 logs through its own logger; keep it to warnings so node output stays readable.
    iceoryx2::prelude::set_log_level(iceoryx2::prelude::LogLevel::Warn);
}
