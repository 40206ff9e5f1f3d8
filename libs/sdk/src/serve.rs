//! The loop every reading node runs (plumb's axis, fusion and publish, and an integrator's
//! sink): sleep on a WaitSet until an input is notified or a tick is due, then take one step;
//! end when the step says so, when it fails, or when the process is asked to stop.

use anyhow::{anyhow, Result};
use core::time::Duration;
use iceoryx2::port::listener::Listener;
use iceoryx2::prelude::*;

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
    let mut failed = None;
    let waited = waitset.wait_and_process(|_| match step() {
        Ok(Flow::Continue) => CallbackProgression::Continue,
        Ok(Flow::Stop) => CallbackProgression::Stop,
        Err(e) => {
            failed = Some(e);
            CallbackProgression::Stop
        }
    });
    if let Some(e) = failed {
        return Err(e);
    }
    waited.map(|_| ()).map_err(|e| anyhow!("waitset: {e:?}"))
}
