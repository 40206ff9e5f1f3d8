//! NMEA 0183 output node (`kind = "nmea"`): per measurement, `$--XDR` with the pile's tilt about
//! both axes and its inclination (as tilt sensors send them), then `$PPLMV`, plumb's proprietary
//! verticality sentence (`sentence.rs`, docs/OUTPUTS.md), over UDP or a serial port.

pub mod sentence;

use anyhow::{anyhow, Context, Result};
use plumb_runtime::contract::{NodeContext, NodeContract, Ports};
use plumb_runtime::{NodeSpec, PipelineConfig};
use serde::Deserialize;
use std::net::{SocketAddr, UdpSocket};
use std::path::PathBuf;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Params {
    /// Where the datagrams go, `HOST:PORT` (one sentence per datagram).
    #[serde(default)]
    udp: Option<String>,
    /// Allow a broadcast destination (`SO_BROADCAST`); off, a broadcast address is refused.
    #[serde(default)]
    broadcast: bool,
    /// Or a serial device, e.g. `/dev/ttyS0`, set to `baud`, 8N1, raw.
    #[serde(default)]
    serial: Option<PathBuf>,
    #[serde(default = "default_baud")]
    baud: u32,
    /// The talker ID of the XDR sentence: two letters (`YX`: transducer).
    #[serde(default = "default_talker")]
    talker: String,
}

/// 38,400 baud ("NMEA 0183 HS"): the two sentences of a measurement are ~130 characters, so
/// 4,800 baud carries under 4 measurements a second.
fn default_baud() -> u32 {
    38_400
}

fn default_talker() -> String {
    "YX".into()
}

const BAUDS: [u32; 8] = [4_800, 9_600, 19_200, 38_400, 57_600, 115_200, 230_400, 460_800];

impl Params {
    fn check(&self) -> Result<Destination, String> {
        if self.talker.len() != 2 || !self.talker.bytes().all(|b| b.is_ascii_uppercase()) {
            return Err(format!("talker {:?} must be two capital letters, e.g. \"YX\"", self.talker));
        }
        match (&self.udp, &self.serial) {
            (Some(udp), None) => {
                let addr: SocketAddr = udp
                    .parse()
                    .map_err(|_| format!("udp = {udp:?}: expected an address HOST:PORT, e.g. \"127.0.0.1:10110\""))?;
                let broadcast = matches!(addr, SocketAddr::V4(a) if a.ip().is_broadcast() || a.ip().octets()[3] == 255);
                if broadcast && !self.broadcast {
                    return Err(format!("udp = {udp:?} is a broadcast address: set broadcast = true to send to it"));
                }
                Ok(Destination::Udp(addr))
            }
            (None, Some(path)) => {
                if !BAUDS.contains(&self.baud) {
                    return Err(format!("baud {} is not one of {BAUDS:?}", self.baud));
                }
                Ok(Destination::Serial(path.clone()))
            }
            _ => Err("give exactly one of udp = \"HOST:PORT\" or serial = \"/dev/…\"".into()),
        }
    }
}

#[derive(Debug, Clone)]
enum Destination {
    Udp(SocketAddr),
    Serial(PathBuf),
}

/// `kind = "nmea"`.
#[derive(Debug)]
pub struct Nmea;

impl NodeContract for Nmea {
    fn kind(&self) -> &'static str {
        "nmea"
    }

    fn check(&self, _cfg: &PipelineConfig, spec: &NodeSpec) -> Result<Ports, String> {
        let params: Params = spec.params()?;
        params.check()?;
        Ok(Ports::measurement_sink())
    }

    fn run(&self, ctx: NodeContext<'_>) -> Result<()> {
        let p: Params = ctx.spec.params().map_err(|e| anyhow!(e))?;
        let destination = p.check().map_err(|e| anyhow!(e))?;
        let port = std::cell::RefCell::new(Link::open(&destination, &p)?);
        let node = ctx.spec.name.clone();
        tracing::info!(node = %node, "sending $XDR and $PPLMV to {}", port.borrow().name);
        let talker = p.talker.clone();
        // A serial port that could not take a whole sentence is written on at the next tick.
        let tick = matches!(destination, Destination::Serial(_)).then(|| core::time::Duration::from_millis(20));
        plumb_runtime::feed::serve_measurements(
            ctx.cfg,
            &plumb_runtime::ports::create_node::<iceoryx2::prelude::ipc::Service>(ctx.cfg, &node)?,
            &[],
            tick,
            |m| {
                port.borrow_mut().send(&[sentence::xdr(&talker, m), sentence::plmv(m)], &node);
                Ok(())
            },
            || {
                port.borrow_mut().flush(&node);
                Ok(())
            },
        )?;
        let mut port = port.into_inner();
        port.flush(&node);
        tracing::info!(node = %node, "stopped: {} sentences sent, {} not", port.sent.load(Ordering::Relaxed), port.failed);
        Ok(())
    }
}

enum Wire {
    Udp(UdpSocket, SocketAddr),
    Serial(std::fs::File),
}

/// Where the sentences go. Sending never stops the node: a failure is said once, counted, and
/// the next measurement is tried again.
struct Link {
    wire: Wire,
    name: String,
    sent: Arc<AtomicU64>,
    failed: u64,
    /// What a serial port has not taken yet (sentences are written whole or not begun).
    pending: Vec<u8>,
}

impl Link {
    fn open(destination: &Destination, p: &Params) -> Result<Self> {
        let (wire, name) = match destination {
            Destination::Udp(addr) => {
                let local: SocketAddr = if addr.is_ipv4() { "0.0.0.0:0" } else { "[::]:0" }.parse()?;
                let socket = UdpSocket::bind(local).context("nmea: binding a UDP socket")?;
                socket.set_broadcast(p.broadcast).context("nmea: SO_BROADCAST")?;
                (Wire::Udp(socket, *addr), format!("udp://{addr}"))
            }
            Destination::Serial(path) => {
                (Wire::Serial(open_serial(path, p.baud)?), format!("{} at {} baud", path.display(), p.baud))
            }
        };
        let sent = plumb_runtime::ports::counter(&format!("nmea {name}"));
        Ok(Self { wire, name, sent, failed: 0, pending: Vec::new() })
    }

    fn send(&mut self, sentences: &[String], node: &str) {
        match &mut self.wire {
            Wire::Udp(socket, addr) => {
                for s in sentences {
                    match socket.send_to(s.as_bytes(), *addr) {
                        Ok(_) => {
                            self.sent.fetch_add(1, Ordering::Relaxed);
                        }
                        Err(e) => {
                            self.failed += 1;
                            if self.failed.is_power_of_two() {
                                tracing::warn!(node = %node, "sending to {}: {e} ({} sentences not sent)", self.name, self.failed);
                            }
                        }
                    }
                }
            }
            Wire::Serial(_) => {
                self.flush(node);
                if self.pending.is_empty() {
                    self.pending = sentences.concat().into_bytes();
                    self.sent.fetch_add(sentences.len() as u64, Ordering::Relaxed);
                    self.flush(node);
                } else {
                    // The port is still busy with the last measurement: this one is skipped
                    // whole rather than cut into the line.
                    self.failed += sentences.len() as u64;
                    if self.failed.is_power_of_two() {
                        tracing::warn!(node = %node, "{} cannot keep up: {} sentences skipped (raise baud)", self.name, self.failed);
                    }
                }
            }
        }
    }

    /// Writes what a serial port will take now, without waiting.
    fn flush(&mut self, node: &str) {
        let Wire::Serial(file) = &mut self.wire else { return };
        use std::io::Write;
        while !self.pending.is_empty() {
            match file.write(&self.pending) {
                Ok(0) => break,
                Ok(n) => {
                    self.pending.drain(..n);
                }
                Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => break,
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                Err(e) => {
                    self.failed += 1;
                    if self.failed.is_power_of_two() {
                        tracing::warn!(node = %node, "writing to {}: {e}", self.name);
                    }
                    self.pending.clear();
                    break;
                }
            }
        }
    }
}

/// Opens a serial device for writing, without waiting on it: raw 8N1 at `baud`.
fn open_serial(path: &std::path::Path, baud: u32) -> Result<std::fs::File> {
    use rustix::fs::{Mode, OFlags};
    use rustix::termios::{tcgetattr, tcsetattr, OptionalActions};
    let fd =
        rustix::fs::open(path, OFlags::WRONLY | OFlags::NOCTTY | OFlags::NONBLOCK | OFlags::CLOEXEC, Mode::empty())
            .with_context(|| format!("nmea: opening serial port {}", path.display()))?;
    let mut t = tcgetattr(&fd).with_context(|| format!("nmea: {} is not a serial port", path.display()))?;
    t.make_raw();
    t.set_speed(baud).with_context(|| format!("nmea: {} does not take {baud} baud", path.display()))?;
    tcsetattr(&fd, OptionalActions::Now, &t).with_context(|| format!("nmea: setting up {}", path.display()))?;
    Ok(std::fs::File::from(fd))
}
