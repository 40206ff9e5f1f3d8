//! Ports of the graph: the service factory of `plumb-sdk` (the one an integrator's node uses
//! too), and the node of a pipeline's process.

pub use plumb_sdk::ports::*;

use anyhow::Result;
use iceoryx2::prelude::*;

/// Creates this process's iceoryx2 node, named after the graph node, under the run's prefix.
pub fn create_node<S: Service>(config: &crate::PipelineConfig, name: &str) -> Result<Node<S>> {
    plumb_sdk::create_node(&config.iceoryx_prefix, name)
}
