//! The loop of an output node (NMEA, Modbus, Zenoh, and any integrator's sink built on the
//! runtime): every measurement of `plumb/measurement` once, in order, until the stream ends.

use crate::{ports, Flow, PipelineConfig};
use anyhow::Result;
use core::time::Duration;
use iceoryx2::port::listener::Listener;
use iceoryx2::prelude::*;
use plumb_shm_types::{measurement_status, names, PileMeasurement};

/// Reads `plumb/measurement` on `node` and hands each measurement to `each`, then
/// calls `after` on every wake-up (a measurement, a notification on one of `also`, the
/// listeners of the node's other inputs, or, when given, each `tick`). A `seq` it has
/// handed on already is not handed on again: the service's history gives a reader that is
/// started again the last ones sent. Returns at the end of the stream, when `each` or `after`
/// fails (that error), or when the process is asked to stop.
pub fn serve_measurements(
    cfg: &PipelineConfig,
    node: &Node<ipc::Service>,
    also: &[&Listener<ipc::Service>],
    tick: Option<Duration>,
    mut each: impl FnMut(&PileMeasurement) -> Result<()>,
    mut after: impl FnMut() -> Result<()>,
) -> Result<()> {
    let inlet = ports::message_inlet::<ipc::Service, PileMeasurement>(node, names::MEASUREMENT, &cfg.qos)?;
    let mut last_seq: Option<u64> = None;
    let mut ended = false;
    let mut failed: Option<anyhow::Error> = None;
    let mut listeners = vec![&inlet.listener];
    listeners.extend_from_slice(also);
    crate::serve(&listeners, tick, || {
        inlet.for_each(|m| {
            if ended || failed.is_some() {
                return;
            }
            if m.status == measurement_status::END_OF_STREAM {
                ended = true;
                return;
            }
            if last_seq.is_some_and(|s| m.seq <= s) {
                return;
            }
            last_seq = Some(m.seq);
            if let Err(e) = each(&m) {
                failed = Some(e);
            }
        })?;
        if let Some(e) = failed.take() {
            return Err(e);
        }
        after()?;
        Ok(if ended { Flow::Stop } else { Flow::Continue })
    })
}
