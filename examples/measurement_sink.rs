//! An integrator's sink, joined as an exec node: every measurement of the run, as one CSV line
//! in `OUT/<node>.csv` (what a bridge to a PLC or a survey computer starts from). It reads
//! `plumb/measurement` in place from shared memory and ends with the stream.
//!
//! ```toml
//! [[node]]
//! name = "my-sink"
//! kind = "exec"
//! exec = "target/release/examples/measurement_sink"
//! inputs = ["plumb/measurement"]
//! ```

use iceoryx2::prelude::ipc;
use plumb_sdk::wire::{measurement_status, names, PileMeasurement};
use std::io::Write;

fn main() -> anyhow::Result<()> {
    let joined = plumb_sdk::Joined::from_env()?;
    let node = joined.create_node::<ipc::Service>()?;
    let inlet =
        plumb_sdk::ports::message_inlet::<ipc::Service, PileMeasurement>(&node, names::MEASUREMENT, &joined.qos)?;
    let path = joined.out.join(format!("{}.csv", joined.node));
    let mut csv = std::io::BufWriter::new(std::fs::File::create(&path)?);
    writeln!(csv, "seq,t_ns,status,verticality_deg,inclination_deg,azimuth_deg,sigma_deg")?;
    let mut lines = 0u64;
    // One step per notification; SIGTERM (the launcher's stop) ends the loop too.
    let result = plumb_sdk::serve(&[&inlet.listener], None, || {
        let mut ended = false;
        let mut failed = None;
        inlet.for_each(|m| {
            if m.status == measurement_status::END_OF_STREAM {
                ended = true;
                return;
            }
            let line = format!(
                "{},{},{},{},{},{},{}",
                m.seq,
                m.t_ns,
                measurement_status::name(m.status, None),
                m.verticality_deg,
                m.inclination_deg,
                m.azimuth_deg,
                m.sigma_deg
            );
            match writeln!(csv, "{line}") {
                Ok(()) => lines += 1,
                Err(e) => failed = Some(e),
            }
        })?;
        match failed {
            Some(e) => Err(anyhow::anyhow!("writing {}: {e}", path.display())),
            None if ended => Ok(plumb_sdk::Flow::Stop),
            None => Ok(plumb_sdk::Flow::Continue),
        }
    });
    csv.flush()?;
    result?;
    eprintln!("{}: {lines} measurements into {}", joined.node, path.display());
    Ok(())
}
