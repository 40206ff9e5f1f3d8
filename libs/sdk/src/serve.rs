//! The loop every reading node runs (plumb's axis, fusion and publish, and an integrator's
//! sink): sleep on a WaitSet until an input is notified or a tick is due, then take one step;
//! end when the step says so, when it fails, or when the process is asked to stop.

use anyhow::{anyhow, Result};
use core::time::Duration;
use iceoryx2::port::listener::Listener;
use iceoryx2::prelude::*;

/// The run-clock time of this process's last main-loop turn; 0 before the first.
static LAST_BEAT_NS: std::sync::atomic::AtomicI64 = std::sync::atomic::AtomicI64::new(0);

/// How often a waiting loop turns when nothing arrives, to show that it is alive.
pub const BEAT: Duration = Duration::from_millis(500);

/// Notes a turn of the main loop. [`serve`] calls it on every wake-up and at least every
/// [`BEAT`]; a source's own loop calls it once per turn. The node's status carries it, and the
/// launcher restarts a live node whose loop has stopped turning (hung), not only a dead one.
pub fn beat() {
    LAST_BEAT_NS.store(crate::clock::run_clock_ns(), std::sync::atomic::Ordering::Relaxed);
}

/// A source's wait in its main loop: notes the turn ([`beat`]), then `node.wait(timeout)`
/// (an error is SIGINT/SIGTERM: the node is asked to stop).
pub fn wait(node: &Node<ipc::Service>, timeout: Duration) -> Result<(), iceoryx2::node::NodeWaitFailure> {
    beat();
    node.wait(timeout)
}

/// When the main loop last turned (run clock, ns; 0 before the first).
pub fn last_beat_ns() -> i64 {
    LAST_BEAT_NS.load(std::sync::atomic::Ordering::Relaxed)
}

/// What a step asks of the loop.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Flow {
    Continue,
    Stop,
}

/// Runs `step` on every wake-up: a notification on any of `inputs`, or every `tick` when given
/// (a node that releases work on time, not only on data). Returns after a step returns
/// [`Flow::Stop`] or an error (that error), or on SIGINT/SIGTERM: iceoryx2 hands the signal to
/// this wait, the only one in the process (a helper thread that waited would swallow it).
pub fn serve(
    inputs: &[&Listener<ipc::Service>],
    tick: Option<Duration>,
    mut step: impl FnMut() -> Result<Flow>,
) -> Result<()> {
    let waitset = WaitSetBuilder::new().create::<ipc::Service>().map_err(|e| anyhow!("waitset: {e:?}"))?;
    let mut _inputs = Vec::with_capacity(inputs.len());
    for l in inputs {
        _inputs.push(waitset.attach_notification(*l).map_err(|e| anyhow!("waitset attach: {e:?}"))?);
    }
    let _tick = match tick {
        Some(t) => Some(waitset.attach_interval(t).map_err(|e| anyhow!("waitset interval: {e:?}"))?),
        None => None,
    };
    // The beat wakes the loop when nothing else does; it takes no step.
    let heartbeat = waitset.attach_interval(BEAT).map_err(|e| anyhow!("waitset interval: {e:?}"))?;
    beat();
    let mut failed = None;
    let waited = waitset.wait_and_process(|id| {
        beat();
        if id.has_event_from(&heartbeat) {
            return CallbackProgression::Continue;
        }
        match step() {
            Ok(Flow::Continue) => CallbackProgression::Continue,
            Ok(Flow::Stop) => CallbackProgression::Stop,
            Err(e) => {
                failed = Some(e);
                CallbackProgression::Stop
            }
        }
    });
    if let Some(e) = failed {
        return Err(e);
    }
    waited.map(|_| ()).map_err(|e| anyhow!("waitset: {e:?}"))
}
