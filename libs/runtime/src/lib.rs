//! The node runtime: the pipeline config (parsed once into checked types), the rig, one factory
//! for every iceoryx2 service so that all processes agree on its QoS, clocks, logging (to stderr
//! and to Rerun, `viz`), and each node's live status (`status`).
//!
//! Node crates build on this; it knows nothing of the nodes' algorithms.

pub mod affinity;
pub mod clock;
pub mod config;
pub mod contract;
pub mod csv_file;
pub mod dataset;
pub mod feed;
pub mod glyphs;
pub mod output;
pub mod ports;
pub mod rig;
pub mod status;
pub mod stdout;
pub mod viz;

pub use config::{NodeSpec, PipelineConfig, Qos};
pub use contract::{NodeContext, NodeContract, Port, Ports};
pub use plumb_sdk::{env, serve, Flow};
pub use ports::{Inlet, Outlet};
pub use rig::{AttitudeSetup, Rig};

/// The Rerun SDK warns, for every file it opens without a footer, that the file has none;
/// plumb's files have none on purpose (`viz.rs`), so the warning is neither shown nor counted.
const RERUN_FILE_SINK: &str = "re_log_encoding::rrd::file_sink";

/// Sets up `tracing` to stderr for a node process, each line naming the node.
pub fn init_logging(node_name: &str) {
    use tracing_subscriber::filter::{LevelFilter, Targets};
    use tracing_subscriber::prelude::*;
    let filter = tracing_subscriber::EnvFilter::try_from_env("PLUMB_LOG")
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info"));
    let filter = match format!("{RERUN_FILE_SINK}=error").parse() {
        Ok(d) => filter.add_directive(d),
        Err(_) => filter,
    };
    let lines = tracing_subscriber::fmt::layer()
        .with_writer(std::io::stderr)
        .with_target(false)
        .with_ansi(false)
        .with_filter(filter);
    // Warnings and errors also go to the node's status (`plumb status`).
    let quiet = Targets::new().with_default(LevelFilter::TRACE).with_target(RERUN_FILE_SINK, LevelFilter::ERROR);
    let _ = tracing_subscriber::registry().with(lines).with(status::ErrorCapture.with_filter(quiet)).try_init();
    tracing::debug!(node = node_name, "logging ready");
    // iceoryx2 logs through its own logger; keep it to warnings so node output stays readable.
    iceoryx2::prelude::set_log_level(iceoryx2::prelude::LogLevel::Warn);
}
