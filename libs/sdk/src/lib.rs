//! The integrator's way in: what an outside program needs to join a plumb pipeline as an
//! `exec` node, and nothing more. The service names and wire types (`wire`, from
//! `plumb-shm-types`), the environment the launcher hands an exec node (`env`), the QoS every
//! service is created with (`Qos`, from the pipeline's `[services]`), and the service factory
//! that plumb's own nodes use (`ports`). It links none of Rerun, OpenCV or the simulator.
//!
//! ```no_run
//! let joined = plumb_sdk::Joined::from_env()?;
//! let node = joined.create_node::<iceoryx2::prelude::ipc::Service>()?;
//! let inlet = plumb_sdk::ports::message_inlet::<_, plumb_sdk::wire::PileMeasurement>(
//!     &node, plumb_sdk::wire::names::MEASUREMENT, &joined.qos)?;
//! # let _ = inlet;
//! # Ok::<(), anyhow::Error>(())
//! ```

pub mod clock;
pub mod ports;
pub mod serve;

pub use plumb_shm_types as wire;
pub use ports::{Inlet, Outlet};
pub use serve::{serve, Flow};

use anyhow::{anyhow, Context, Result};
use iceoryx2::prelude::*;
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

/// The environment the launcher gives every node it starts.
pub mod env {
    /// The pipeline file of the run.
    pub const PIPELINE: &str = "PLUMB_PIPELINE";
    /// The node's name (its `[[node]] name`), which is also its iceoryx2 node name.
    pub const NODE: &str = "PLUMB_NODE";
    /// The run's output folder.
    pub const OUT: &str = "PLUMB_OUT";
    /// The run's iceoryx2 prefix; it overrides `[pipeline] iceoryx_prefix`.
    pub const IOX_PREFIX: &str = "PLUMB_IOX_PREFIX";
    /// The run clock's start (UNIX ns), for sources that begin on the run's first slot.
    pub const RUN_START: &str = "PLUMB_RUN_START_NS";
    /// How many times the launcher has started this node again in this run (absent: never).
    /// A sink that writes files appends to them when it is set.
    pub const RESTARTS: &str = "PLUMB_RESTARTS";

    /// This process's restarts within the run, from [`RESTARTS`]: 0 for a node's first start.
    pub fn restarts() -> u32 {
        std::env::var(RESTARTS).ok().and_then(|v| v.parse().ok()).unwrap_or(0)
    }
}

/// QoS of the graph's services. Every process creates or opens its services from these numbers
/// (iceoryx2 refuses an opener that asks for more than the creator configured).
#[derive(Debug, Clone, Copy, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct Qos {
    /// Frames a subscriber buffers; when full, the oldest is overwritten (a slow extractor
    /// sees the newest frames, never a growing queue).
    pub frames_buffer: usize,
    pub frames_max_subscribers: usize,
    /// Small messages (attitude, axis, measurements) a subscriber buffers.
    pub messages_buffer: usize,
    pub messages_max_subscribers: usize,
    pub max_publishers: usize,
    pub max_nodes: usize,
    /// Lossless delivery (replay): no sample is overwritten; a publisher waits until its
    /// readers have room (backpressure), and extractors process every frame in order.
    /// Live runs keep it off: a slow reader then sees the newest data, never a backlog.
    pub lossless: bool,
}

impl Default for Qos {
    fn default() -> Self {
        Self {
            frames_buffer: 2,
            frames_max_subscribers: 4,
            messages_buffer: 64,
            messages_max_subscribers: 8,
            max_publishers: 2,
            max_nodes: 16,
            lossless: false,
        }
    }
}

#[derive(Debug, Deserialize)]
struct PipelineHead {
    pipeline: RunHead,
    #[serde(default)]
    services: Qos,
}

#[derive(Debug, Deserialize)]
struct RunHead {
    #[serde(default = "default_prefix")]
    iceoryx_prefix: String,
}

fn default_prefix() -> String {
    "plumb_".into()
}

/// An exec node's place in its run: who it is, where the run writes, and how to reach its
/// services.
#[derive(Debug, Clone)]
pub struct Joined {
    pub node: String,
    pub pipeline: PathBuf,
    pub out: PathBuf,
    pub iceoryx_prefix: String,
    pub qos: Qos,
}

impl Joined {
    /// From the environment the launcher set (`env`) and the pipeline's `[pipeline]` and
    /// `[services]` tables.
    pub fn from_env() -> Result<Self> {
        let var = |k: &str| {
            std::env::var(k).with_context(|| format!("{k} is not set: run this as an exec node of `plumb run`"))
        };
        let pipeline = PathBuf::from(var(env::PIPELINE)?);
        let text = std::fs::read_to_string(&pipeline).with_context(|| format!("{}", pipeline.display()))?;
        let head: PipelineHead = toml::from_str::<toml::Table>(&text)
            .map_err(anyhow::Error::from)
            .and_then(|t| {
                let keep: toml::Table = t.into_iter().filter(|(k, _)| k == "pipeline" || k == "services").collect();
                toml::Value::Table(keep).try_into().map_err(anyhow::Error::from)
            })
            .with_context(|| format!("{}", pipeline.display()))?;
        let prefix = std::env::var(env::IOX_PREFIX).unwrap_or(head.pipeline.iceoryx_prefix);
        Ok(Self {
            node: var(env::NODE)?,
            out: PathBuf::from(var(env::OUT)?),
            pipeline,
            iceoryx_prefix: prefix,
            qos: head.services,
        })
    }

    /// This process's iceoryx2 node, named after the graph node, under the run's prefix.
    pub fn create_node<S: Service>(&self) -> Result<Node<S>> {
        create_node(&self.iceoryx_prefix, &self.node)
    }
}

/// An iceoryx2 node named `name` under `prefix`.
pub fn create_node<S: Service>(prefix: &str, name: &str) -> Result<Node<S>> {
    let mut cfg = iceoryx2::config::Config::default();
    cfg.global.prefix = prefix.try_into().map_err(|e| anyhow!("iceoryx prefix {prefix:?}: {e:?}"))?;
    let node_name: NodeName = name.try_into().map_err(|e| anyhow!("node name {name:?}: {e:?}"))?;
    NodeBuilder::new()
        .name(&node_name)
        .config(&cfg)
        .create::<S>()
        .map_err(|e| anyhow!("{e:?}"))
        .with_context(|| format!("creating iceoryx2 node {name} (prefix {prefix})"))
}
