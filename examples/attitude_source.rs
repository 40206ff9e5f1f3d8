//! An integrator's source, joined as an exec node: a vessel attitude from the integrator's own
//! sensor driver, published on `plumb/attitude` in place of plumb's attitude node. Here the
//! "sensor" is a level, still vessel at 20 Hz (what a motion reference unit on a jack-up barge
//! would give), so the example needs no hardware.
//!
//! ```toml
//! [[node]]
//! name = "my-attitude"
//! kind = "exec"
//! exec = "target/release/examples/attitude_source"
//! outputs = ["plumb/attitude"]
//! ```

use iceoryx2::prelude::*;
use plumb_sdk::clock::{mono_ns, run_clock_ns};
use plumb_sdk::wire::{names, AttitudeSample, Stage, NO_CAMERA};
use std::time::Duration;

const RATE_HZ: i64 = 20;

fn main() -> anyhow::Result<()> {
    let joined = plumb_sdk::Joined::from_env()?;
    let node = joined.create_node::<ipc::Service>()?;
    let outlet = plumb_sdk::ports::message_outlet::<ipc::Service, AttitudeSample>(&node, names::ATTITUDE, &joined.qos)?;
    let period_ns = 1_000_000_000 / RATE_HZ;
    let mut seq = 0u64;
    loop {
        // Sleep to the next slot of the run clock; iceoryx2's wait returns an error on SIGTERM,
        // which is how the launcher stops a node.
        let next = (run_clock_ns() / period_ns + 1) * period_ns;
        if node.wait(Duration::from_nanos((next - run_clock_ns()).max(0) as u64)).is_err() {
            break;
        }
        let start = mono_ns();
        let mut sample = AttitudeSample {
            seq,
            t_ns: next,
            global_from_hull_wxyz: [1.0, 0.0, 0.0, 0.0],
            heave_mm: f64::NAN,
            ..AttitudeSample::default()
        };
        sample.trace.push(Stage::Attitude, NO_CAMERA, start, mono_ns());
        outlet.send(sample)?;
        seq += 1;
    }
    eprintln!("{}: stopped after {seq} samples", joined.node);
    Ok(())
}
