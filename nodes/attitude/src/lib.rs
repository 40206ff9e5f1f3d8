//! Attitude acquisition node: publishes `R_sg` samples on `plumb/attitude`, with the rig's
//! signs, mounting and reference attitude (paper Eq. 26–27) applied once, in
//! `AttitudeSetup::global_from_reading`, whatever the source.
//!
//! Sources: `sim` (the scene's simulated sensor, on its own grid), `dataset` (`attitude.csv` or
//! `attitude.log`), and live `udp`, `tcp` and `serial` streams of sentences. Readings without a
//! heading (TSS1, `$PHTRO`) take it, merged by time, from `$--HDT` lines on the same stream or
//! log, or from a second input (`heading = { source = "udp", listen = "…" }`); with none, the
//! sample is flagged `NO_HEADING` and the measurement's azimuth is relative to the hull.

use anyhow::{anyhow, bail, Context, Result};
use iceoryx2::prelude::*;
use nalgebra::{Rotation3, UnitQuaternion};
use plumb_model::attitude::EulerDeg;
use plumb_runtime::clock::{mono_ns, run_clock_ns};
use plumb_runtime::contract::{NodeContext, NodeContract, Port, Ports};
use plumb_runtime::rig::AttitudeSetup;
use plumb_runtime::viz::{rerun, Viz};
use plumb_runtime::{ports, NodeSpec, PipelineConfig};
use plumb_sensors::Sentence;
use plumb_shm_types::{attitude_flags, names, AttitudeSample, Stage, Trace, NO_CAMERA};
use serde::Deserialize;
use std::time::Duration;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Params {
    /// "sim" or "dataset".
    source: String,
    /// For `sim`: samples per second.
    #[serde(default = "default_rate")]
    rate_hz: f64,
    /// For `dataset`: the folder with `attitude.csv`.
    #[serde(default)]
    dataset: Option<std::path::PathBuf>,
    /// For `dataset`: playback speed (1 = real time, 0 = unpaced).
    #[serde(default = "default_speed")]
    speed: f64,
    /// For `udp`: where to listen: "PORT" (on 127.0.0.1) or "ADDRESS:PORT" (the address of the
    /// interface the sensor sends to; "0.0.0.0:PORT", every interface, only when written so).
    #[serde(default)]
    listen: Option<String>,
    /// For `tcp`: the sensor's address to connect to, e.g. "192.0.2.10:4001".
    #[serde(default)]
    connect: Option<String>,
    /// For `serial`: the device, e.g. "/dev/ttyUSB0" (set its baud rate with `stty` first).
    #[serde(default)]
    device: Option<std::path::PathBuf>,
    /// A second input that carries the heading (`$--HDT` from a gyro compass).
    #[serde(default)]
    heading: Option<HeadingInput>,
}

/// `heading = { source = "udp", listen = "127.0.0.1:5603" }` (or `tcp` + `connect`, `serial` +
/// `device`): a gyro compass beside a sensor that gives no heading.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct HeadingInput {
    source: String,
    #[serde(default)]
    listen: Option<String>,
    #[serde(default)]
    connect: Option<String>,
    #[serde(default)]
    device: Option<std::path::PathBuf>,
}

/// `HOST:PORT` with a port number (the host is not looked up here: that is the node's, at start).
fn host_port(addr: &str) -> bool {
    addr.rsplit_once(':').is_some_and(|(host, port)| !host.is_empty() && port.parse::<u16>().is_ok())
}

/// A `listen` value as the address to bind: "PORT" is 127.0.0.1:PORT (nothing off this host
/// reaches a port that was not opened to it on purpose), "ADDRESS:PORT" as written.
fn listen_addr(listen: &str) -> Result<std::net::SocketAddr, String> {
    let listen = listen.trim();
    if let Ok(port) = listen.parse::<u16>() {
        return Ok((std::net::Ipv4Addr::LOCALHOST, port).into());
    }
    listen
        .parse()
        .map_err(|_| format!("listen = {listen:?} is neither \"PORT\" nor \"ADDRESS:PORT\" (e.g. \"127.0.0.1:5602\")"))
}

/// A UDP socket bound to `listen` (see [`listen_addr`]), with one clear line when it cannot be:
/// a port that another program holds, an address that is not this host's.
fn bind_udp(node: &str, what: &str, listen: &str) -> Result<std::net::UdpSocket> {
    let addr = listen_addr(listen).map_err(|e| anyhow!("node {node}: {what}: {e}"))?;
    let socket = std::net::UdpSocket::bind(addr).map_err(|e| match e.kind() {
        std::io::ErrorKind::AddrInUse => {
            anyhow!("node {node}: {what}: udp port {} on {} is in use by another program", addr.port(), addr.ip())
        }
        std::io::ErrorKind::AddrNotAvailable => {
            anyhow!("node {node}: {what}: {} is not an address of this host", addr.ip())
        }
        _ => anyhow!("node {node}: {what}: cannot listen on udp {addr}: {e}"),
    })?;
    // Room for a second of datagrams while the node is not scheduled (a busy host, a flood of
    // garbage beside the good sentences); the kernel caps it at net.core.rmem_max.
    if let Err(e) = rustix::net::sockopt::set_socket_recv_buffer_size(&socket, UDP_RECEIVE_BUFFER) {
        tracing::debug!(node, "{what}: keeping the default receive buffer: {e}");
    }
    Ok(socket)
}

/// The UDP receive buffer asked for: a datagram of a few dozen bytes takes about a kilobyte of
/// it, so this holds a few thousand.
const UDP_RECEIVE_BUFFER: usize = 4 << 20;

/// The longest line a stream source reads as one: NMEA sentences are at most 82 characters and
/// the proprietary ones not much more. Anything longer is read in pieces of this size, each a bad
/// sentence, so a stream without newlines cannot grow the node's memory.
const MAX_LINE_BYTES: u64 = 4096;

impl Params {
    fn check(&self, cfg: &PipelineConfig) -> Result<(), String> {
        let need = |key: bool, what: &str| if key { Ok(()) } else { Err(what.to_string()) };
        match self.source.as_str() {
            "sim" => {
                scene(cfg)?;
                need(
                    self.rate_hz.is_finite() && self.rate_hz > 0.0 && self.rate_hz <= 1000.0,
                    &format!("rate_hz must be in (0, 1000], got {}", self.rate_hz),
                )?;
            }
            "dataset" => {
                need(self.dataset.is_some(), "source = \"dataset\" needs dataset = \"DIR\"")?;
                need(
                    self.dataset.as_deref().is_some_and(std::path::Path::is_dir),
                    &format!(
                        "dataset {:?} is not a folder",
                        self.dataset.as_deref().unwrap_or(std::path::Path::new(""))
                    ),
                )?;
                need(self.speed.is_finite() && self.speed >= 0.0, &format!("speed must be ≥ 0, got {}", self.speed))?;
            }
            "udp" => {
                let listen =
                    self.listen.as_deref().ok_or("source = \"udp\" needs listen = \"PORT\" or \"ADDRESS:PORT\"")?;
                listen_addr(listen)?;
            }
            "tcp" => {
                need(self.connect.as_deref().is_some_and(host_port), "source = \"tcp\" needs connect = \"HOST:PORT\"")?
            }
            "serial" => need(self.device.is_some(), "source = \"serial\" needs device = \"/dev/tty…\"")?,
            other => {
                return Err(format!(
                    "source {other:?} is not one of \"sim\", \"dataset\", \"udp\", \"tcp\", \"serial\""
                ))
            }
        }
        if let Some(h) = &self.heading {
            need(
                matches!(self.source.as_str(), "udp" | "tcp" | "serial"),
                "a heading input merges into a live stream (udp, tcp, serial)",
            )?;
            match h.source.as_str() {
                "udp" => {
                    let listen = h
                        .listen
                        .as_deref()
                        .ok_or("heading source \"udp\" needs listen = \"PORT\" or \"ADDRESS:PORT\"")?;
                    listen_addr(listen).map_err(|e| format!("heading: {e}"))?;
                }
                "tcp" => need(
                    h.connect.as_deref().is_some_and(host_port),
                    "heading source \"tcp\" needs connect = \"HOST:PORT\"",
                )?,
                "serial" => need(h.device.is_some(), "heading source \"serial\" needs device")?,
                other => return Err(format!("heading source {other:?} is not one of \"udp\", \"tcp\", \"serial\"")),
            }
        }
        Ok(())
    }
}

/// The pipeline's simulated scene: only the sources that simulate read `[scene]`.
fn scene(cfg: &PipelineConfig) -> Result<plumb_sim::Scene, String> {
    plumb_sim::Scene::of_pipeline(cfg.scene.as_ref())
}

/// `kind = "attitude"`: the vessel's attitude from the simulator, a dataset, or a live sensor.
#[derive(Debug)]
pub struct Attitude;

impl NodeContract for Attitude {
    fn kind(&self) -> &'static str {
        "attitude"
    }

    fn check(&self, cfg: &PipelineConfig, spec: &NodeSpec) -> Result<Ports, String> {
        let params: Params = spec.params()?;
        params.check(cfg)?;
        Ok(Ports { inputs: vec![], outputs: vec![Port::of::<AttitudeSample>(names::ATTITUDE)] })
    }

    fn run(&self, ctx: NodeContext<'_>) -> Result<()> {
        run(ctx.cfg, ctx.spec, ctx.viz)
    }
}

/// A heading older than this (or a gap between two longer than twice this) is not used.
const HEADING_MAX_AGE_NS: i64 = 2_000_000_000;

type Headings = std::sync::Arc<std::sync::Mutex<plumb_sensors::HeadingTrack>>;

fn new_headings() -> Headings {
    std::sync::Arc::new(std::sync::Mutex::new(plumb_sensors::HeadingTrack::new(HEADING_MAX_AGE_NS)))
}
/// Turns sentences into published samples: stamping, heading merge, plausibility, counting
/// bad lines.
struct SentenceSink<'a> {
    cfg: &'a PipelineConfig,
    name: &'a str,
    outlet: &'a plumb_runtime::Outlet<ipc::Service, AttitudeSample>,
    viz: &'a Viz,
    reader: plumb_sensors::SentenceReader,
    headings: Headings,
    plausible: Plausible,
    latency_ns: i64,
    seq: u64,
    bad: u64,
    last_t: i64,
}

impl<'a> SentenceSink<'a> {
    fn new(
        cfg: &'a PipelineConfig,
        name: &'a str,
        outlet: &'a plumb_runtime::Outlet<ipc::Service, AttitudeSample>,
        viz: &'a Viz,
        headings: Headings,
    ) -> Result<Self> {
        let setup = &cfg.rig.attitude;
        let protocol = setup.protocol;
        Ok(Self {
            cfg,
            name,
            outlet,
            viz,
            reader: plumb_sensors::SentenceReader::new(protocol),
            headings,
            plausible: Plausible::default(),
            latency_ns: (setup.latency_ms * 1e6).round() as i64,
            seq: 0,
            bad: 0,
            last_t: i64::MIN,
        })
    }

    fn skip(&mut self, why: &dyn std::fmt::Display) {
        self.bad += 1;
        if self.bad.is_power_of_two() {
            tracing::warn!(node = %self.name, "skipping a bad sentence ({} so far): {why}", self.bad);
        }
    }

    /// One line that arrived at `arrival_ns` on the run clock.
    fn line(&mut self, line: &str, arrival_ns: i64) -> Result<()> {
        if line.trim().is_empty() {
            return Ok(());
        }
        let begin = mono_ns();
        match self.reader.feed(line) {
            Ok(Sentence::Heading(h)) => {
                lock(&self.headings).add(arrival_ns - self.latency_ns, h);
            }
            Ok(Sentence::Attitude(r)) => {
                let t_ns = stamp(arrival_ns, self.latency_ns, r.time_of_day_s);
                if t_ns <= self.last_t {
                    // A sensor's own clock that goes back is a fault to say; the sentences of one
                    // datagram share an arrival time, and the first of them stands.
                    if r.time_of_day_s.is_some() && t_ns < self.last_t {
                        let back_s = (self.last_t - t_ns) as f64 * 1e-9;
                        self.skip(&format!("the sensor's time went back {back_s:.3} s"));
                    }
                    return Ok(());
                }
                let timed = with_heading(t_ns, &r, &lock(&self.headings));
                if let Err(why) = self.plausible.check(t_ns, &timed.raw) {
                    self.skip(&why);
                    return Ok(());
                }
                self.last_t = t_ns;
                let mut sample = sample_for(&self.cfg.rig.attitude, self.seq, &timed);
                sample.trace.push(Stage::Attitude, NO_CAMERA, begin, mono_ns());
                self.outlet.send(sample)?;
                log_sample(self.viz, &sample);
                self.seq += 1;
            }
            Err(e) => self.skip(&e),
        }
        Ok(())
    }
}

/// The heading track, even if a reader thread panicked while holding it (it only adds samples).
fn lock(h: &Headings) -> std::sync::MutexGuard<'_, plumb_sensors::HeadingTrack> {
    h.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
}

/// A reading at `t_ns` with its heading: its own, or the one merged by time from `$--HDT`.
fn with_heading(t_ns: i64, r: &plumb_sensors::Reading, headings: &plumb_sensors::HeadingTrack) -> Timed {
    let mut raw = r.euler;
    let heading = if r.has_heading {
        true
    } else if let Some(h) = headings.at(t_ns) {
        raw.yaw_deg = h;
        true
    } else {
        raw.yaw_deg = 0.0;
        false
    };
    Timed { t_ns, raw, heading, heave_mm: r.heave_m.map_or(f64::NAN, |h| h * 1e3) }
}

/// A second input of headings (`$--HDT` lines) from a gyro compass, read on its own thread into
/// the shared track, reconnecting by itself; bad lines are counted and logged at a falling rate.
fn spawn_heading_input(node: &str, input: &HeadingInput, latency_ns: i64, headings: Headings) -> Result<()> {
    let what = match input.source.as_str() {
        "udp" => format!("udp {}", input.listen.as_deref().context("heading source \"udp\" needs listen")?),
        "tcp" => format!("tcp {}", input.connect.as_deref().context("heading source \"tcp\" needs connect")?),
        "serial" => input.device.as_ref().context("heading source \"serial\" needs device")?.display().to_string(),
        other => bail!("node {node}: heading source {other:?} is not one of \"udp\", \"tcp\", \"serial\""),
    };
    let udp = match input.source.as_str() {
        "udp" => Some(bind_udp(node, "heading", input.listen.as_deref().unwrap_or_default())?),
        _ => None,
    };
    let (node, input) = (node.to_string(), input.clone());
    tracing::info!(node = %node, "headings ($--HDT) from {what}");
    std::thread::spawn(move || {
        let mut bad = 0u64;
        let mut take = |line: &str| {
            if line.trim().is_empty() {
                return;
            }
            match plumb_sensors::parse_hdt(line.trim()) {
                Ok(Some(h)) => {
                    lock(&headings).add(run_clock_ns() - latency_ns, h);
                }
                Ok(None) => {}
                Err(e) => {
                    bad += 1;
                    if bad.is_power_of_two() {
                        tracing::warn!(node = %node, "skipping a bad heading line ({bad} so far): {e}");
                    }
                }
            }
        };
        if let Some(socket) = udp {
            let mut buf = vec![0u8; 4096];
            loop {
                match socket.recv(&mut buf) {
                    Ok(n) => String::from_utf8_lossy(&buf[..n]).lines().for_each(&mut take),
                    Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                    Err(e) => {
                        tracing::warn!(node = %node, "heading udp: {e}");
                        std::thread::sleep(Duration::from_secs(1));
                    }
                }
            }
        }
        loop {
            use std::io::BufRead;
            let opened: std::io::Result<Box<dyn std::io::Read>> = match input.source.as_str() {
                "tcp" => std::net::TcpStream::connect(input.connect.as_deref().unwrap_or_default())
                    .map(|s| Box::new(s) as Box<dyn std::io::Read>),
                _ => open_device(input.device.as_deref().unwrap_or(std::path::Path::new("")))
                    .map(|f| Box::new(f) as Box<dyn std::io::Read>),
            };
            match opened {
                Ok(stream) => {
                    let mut lines = std::io::BufReader::new(stream);
                    let mut buf = Vec::new();
                    loop {
                        buf.clear();
                        match lines.read_until(b'\n', &mut buf) {
                            Ok(0) => break,
                            Ok(_) => take(&String::from_utf8_lossy(&buf)),
                            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                            Err(_) => break,
                        }
                    }
                    tracing::warn!(node = %node, "heading {what}: the stream ended; reconnecting");
                }
                Err(e) => tracing::warn!(node = %node, "heading {what}: {e}; retrying in 1 s"),
            }
            std::thread::sleep(Duration::from_secs(1));
        }
    });
    Ok(())
}

/// What a stream's reader thread hands over.
enum StreamEvent {
    /// A line and its arrival time on the run clock.
    Line(String, i64),
    /// The stream ended or failed; the source reconnects.
    Closed(String),
}

/// A stream source (TCP client or serial device): a reader thread does the blocking reads and
/// stamps each line on arrival; this loop publishes them, sees stop requests at least every
/// 200 ms, and reconnects by itself, once a second, after an error or the end of the stream.
fn run_stream(
    cfg: &PipelineConfig,
    spec: &NodeSpec,
    viz: &Viz,
    (what, headings): (&str, Headings),
    open: impl Fn() -> std::io::Result<Box<dyn std::io::Read + Send>>,
) -> Result<()> {
    use std::io::BufRead;
    let node = ports::create_node::<ipc::Service>(cfg, &spec.name)?;
    let outlet = ports::message_outlet::<ipc::Service, AttitudeSample>(&node, names::ATTITUDE, &cfg.qos)?;
    let mut sink = SentenceSink::new(cfg, &spec.name, &outlet, viz, headings)?;
    tracing::info!(node = %spec.name, "{} sentences from {what}", cfg.rig.attitude.protocol);
    let mut connections = 0u64;
    'connect: while plumb_runtime::serve::wait(&node, Duration::ZERO).is_ok() {
        let stream = match open() {
            Ok(s) => s,
            Err(e) => {
                tracing::warn!(node = %spec.name, "{what}: {e}; retrying in 1 s");
                if plumb_runtime::serve::wait(&node, Duration::from_secs(1)).is_err() {
                    break;
                }
                continue;
            }
        };
        connections += 1;
        tracing::info!(node = %spec.name, "connected to {what} (connection {connections})");
        let (tx, rx) = crossbeam::channel::bounded::<StreamEvent>(1024);
        std::thread::spawn(move || {
            let mut lines = std::io::BufReader::new(stream);
            let mut buf = Vec::new();
            loop {
                buf.clear();
                let event = match std::io::Read::take(&mut lines, MAX_LINE_BYTES).read_until(b'\n', &mut buf) {
                    Ok(0) => StreamEvent::Closed("the stream ended".into()),
                    Ok(_) => StreamEvent::Line(String::from_utf8_lossy(&buf).into_owned(), run_clock_ns()),
                    Err(e)
                        if matches!(
                            e.kind(),
                            std::io::ErrorKind::Interrupted
                                | std::io::ErrorKind::WouldBlock
                                | std::io::ErrorKind::TimedOut
                        ) =>
                    {
                        continue
                    }
                    Err(e) => StreamEvent::Closed(e.to_string()),
                };
                let closed = matches!(event, StreamEvent::Closed(_));
                if tx.send(event).is_err() || closed {
                    return;
                }
            }
        });
        loop {
            if plumb_runtime::serve::wait(&node, Duration::ZERO).is_err() {
                break 'connect;
            }
            match rx.recv_timeout(Duration::from_millis(200)) {
                Ok(StreamEvent::Line(line, arrival)) => sink.line(&line, arrival)?,
                Ok(StreamEvent::Closed(why)) => {
                    tracing::warn!(node = %spec.name, "{what}: {why}; reconnecting");
                    break;
                }
                Err(crossbeam::channel::RecvTimeoutError::Timeout) => {}
                Err(crossbeam::channel::RecvTimeoutError::Disconnected) => break,
            }
        }
        if plumb_runtime::serve::wait(&node, Duration::from_secs(1)).is_err() {
            break;
        }
    }
    tracing::info!(node = %spec.name, "stopped: {} samples, {} bad sentences, {connections} connections", sink.seq, sink.bad);
    Ok(())
}

/// Opens a serial device (or a FIFO) for reading without waiting for the other end (a stop
/// request must not hang in `open`), then makes reads block as usual.
fn open_device(path: &std::path::Path) -> std::io::Result<std::fs::File> {
    use std::os::unix::fs::OpenOptionsExt;
    let file = std::fs::OpenOptions::new()
        .read(true)
        .custom_flags((rustix::fs::OFlags::NONBLOCK | rustix::fs::OFlags::NOCTTY).bits() as i32)
        .open(path)?;
    let flags = rustix::fs::fcntl_getfl(&file)?;
    rustix::fs::fcntl_setfl(&file, flags - rustix::fs::OFlags::NONBLOCK)?;
    Ok(file)
}

/// Rejects readings that imply an impossible motion: a checksum can pass a corrupted sentence
/// (XOR misses an even number of equal flips), but no vessel turns 30°/s.
#[derive(Debug, Default)]
struct Plausible {
    last: Option<(i64, EulerDeg)>,
}

impl Plausible {
    const MAX_RATE_DEG_S: f64 = 30.0;

    fn check(&mut self, t_ns: i64, e: &EulerDeg) -> Result<(), String> {
        if let Some((t0, e0)) = self.last {
            let dt = ((t_ns - t0) as f64 / 1e9).max(1e-3);
            let d = plumb_model::angles::wrap_diff_deg(e.roll_deg, e0.roll_deg)
                .abs()
                .max(plumb_model::angles::wrap_diff_deg(e.pitch_deg, e0.pitch_deg).abs());
            // A long gap resets the check (after a dropout the vessel may have moved).
            if dt < 1.0 && d / dt > Self::MAX_RATE_DEG_S {
                return Err(format!("implausible: roll/pitch changed {d:.2}° in {:.0} ms", dt * 1e3));
            }
        }
        self.last = Some((t_ns, *e));
        Ok(())
    }
}

/// A live UDP stream of sentences in the rig's protocol: each datagram holds one or more lines;
/// each reading is stamped on arrival (minus the rig's latency), or on the sensor's own time
/// where the protocol carries it. Bad lines are counted, logged at a falling rate, and skipped.
fn run_udp(cfg: &PipelineConfig, spec: &NodeSpec, viz: &Viz, listen: &str, headings: Headings) -> Result<()> {
    let setup = &cfg.rig.attitude;
    let socket = bind_udp(&spec.name, "attitude", listen)?;
    // A bounded wait, so stop requests are seen; not a sleep: the receive returns on data.
    socket.set_read_timeout(Some(Duration::from_millis(100)))?;
    let node = ports::create_node::<ipc::Service>(cfg, &spec.name)?;
    let outlet = ports::message_outlet::<ipc::Service, AttitudeSample>(&node, names::ATTITUDE, &cfg.qos)?;
    let mut sink = SentenceSink::new(cfg, &spec.name, &outlet, viz, headings)?;
    let bound = socket.local_addr().map_or_else(|_| listen.to_string(), |a| a.to_string());
    tracing::info!(node = %spec.name, "{} sentences on udp {bound}", setup.protocol);
    let mut buf = vec![0u8; 4096];
    while plumb_runtime::serve::wait(&node, Duration::ZERO).is_ok() {
        let n = match socket.recv(&mut buf) {
            Ok(n) => n,
            // Timeouts, and signals (a stop request is seen at the top of the loop).
            Err(e)
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut | std::io::ErrorKind::Interrupted
                ) =>
            {
                continue
            }
            Err(e) => return Err(anyhow!("udp {listen}: {e}")),
        };
        let arrival = run_clock_ns();
        for line in String::from_utf8_lossy(&buf[..n]).lines() {
            sink.line(line, arrival)?;
        }
    }
    let (seq, bad) = (sink.seq, sink.bad);
    tracing::info!(node = %spec.name, "stopped: {seq} samples, {bad} bad sentences");
    Ok(())
}

fn default_rate() -> f64 {
    20.0
}
fn default_speed() -> f64 {
    1.0
}

/// One reading to publish: its time on the run clock and the reading as the sensor gave it
/// (device signs; `sample_for` applies the rig's setup).
#[derive(Debug, Clone, Copy)]
struct Timed {
    t_ns: i64,
    raw: EulerDeg,
    /// Whether `raw.yaw_deg` is a heading (its own, or merged from `$--HDT`).
    heading: bool,
    heave_mm: f64,
}

/// The samples of a dataset: `attitude.csv` when there is one (the sensor's roll, pitch and
/// yaw, in its signs), else `attitude.log` read with the rig's protocol and latency, its
/// `$--HDT` lines merged by time into readings that have no heading. Lines that cannot be used
/// come back as messages beside the good samples.
fn read_samples(cfg: &PipelineConfig, dir: &std::path::Path) -> Result<(Vec<Timed>, Vec<String>)> {
    if dir.join("attitude.csv").exists() {
        let (rows, bad) = plumb_runtime::dataset::read_attitude(dir)?;
        let rows =
            rows.into_iter().map(|r| Timed { t_ns: r.t_ns, raw: r.euler, heading: true, heave_mm: f64::NAN }).collect();
        return Ok((rows, bad.into_iter().map(|e| e.to_string()).collect()));
    }
    let path = dir.join("attitude.log");
    let text = std::fs::read_to_string(&path).with_context(|| format!("{} (and no attitude.csv)", path.display()))?;
    let setup = &cfg.rig.attitude;
    let protocol = setup.protocol;
    let mut reader = plumb_sensors::SentenceReader::new(protocol);
    let latency_ns = (setup.latency_ms * 1e6).round() as i64;
    let (mut readings, mut bad) = (Vec::new(), Vec::new());
    let mut headings = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let Some((t, sentence)) = line.split_once('\t') else {
            bad.push(format!("{}:{}: not \"t_ns<TAB>sentence\"", path.display(), i + 1));
            continue;
        };
        let Ok(arrival_ns) = t.trim().parse::<i64>() else {
            bad.push(format!("{}:{}: t_ns {t:?} is not an integer", path.display(), i + 1));
            continue;
        };
        match reader.feed(sentence) {
            Ok(Sentence::Attitude(r)) => readings.push((i, stamp(arrival_ns, latency_ns, r.time_of_day_s), r)),
            Ok(Sentence::Heading(h)) => headings.push((arrival_ns - latency_ns, h)),
            Err(e) => bad.push(format!("{}:{}: {e}", path.display(), i + 1)),
        }
    }
    // A log is read whole: every reading's heading is interpolated between the HDT lines around it.
    headings.sort_by_key(|h| h.0);
    let mut track = plumb_sensors::HeadingTrack::new(HEADING_MAX_AGE_NS);
    for (t, h) in headings {
        track.add(t, h);
    }
    readings.sort_by_key(|r| r.1);
    let mut plausible = Plausible::default();
    let mut rows = Vec::new();
    for (i, t_ns, r) in readings {
        let timed = with_heading(t_ns, &r, &track);
        match plausible.check(t_ns, &timed.raw) {
            Ok(()) => rows.push(timed),
            Err(why) => bad.push(format!("{}:{}: {why}", path.display(), i + 1)),
        }
    }
    rows.dedup_by_key(|r| r.t_ns);
    Ok((rows, bad))
}

/// A sample's time on the run clock: the sensor's own time of day where the protocol carries it
/// (on the arrival's UTC day, or the day before when that is nearer), else the arrival time
/// minus the configured latency.
fn stamp(arrival_ns: i64, latency_ns: i64, time_of_day_s: Option<f64>) -> i64 {
    const DAY: i64 = 86_400_000_000_000;
    match time_of_day_s {
        Some(tod) => {
            let day = arrival_ns.div_euclid(DAY) * DAY;
            let t = day + (tod * 1e9).round() as i64;
            // A sample from just before midnight that arrives just after it.
            if t > arrival_ns + DAY / 2 {
                t - DAY
            } else {
                t
            }
        }
        None => arrival_ns - latency_ns,
    }
}

/// Replayed samples are sent this much ahead of their time, so fusion never waits for them.
const REPLAY_LEAD_NS: i64 = 200_000_000;

fn run_dataset(cfg: &PipelineConfig, spec: &NodeSpec, viz: &Viz, dir: &std::path::Path, speed: f64) -> Result<()> {
    if !(speed.is_finite() && speed >= 0.0) {
        bail!("node {}: speed must be ≥ 0, got {speed}", spec.name);
    }
    let (rows, bad) = read_samples(cfg, dir)?;
    for e in bad.iter().take(5) {
        tracing::warn!(node = %spec.name, "skipping: {e}");
    }
    if rows.is_empty() {
        bail!("{}: no usable attitude samples", dir.display());
    }
    let node = ports::create_node::<ipc::Service>(cfg, &spec.name)?;
    let outlet = ports::message_outlet::<ipc::Service, AttitudeSample>(&node, names::ATTITUDE, &cfg.qos)?;
    tracing::info!(node = %spec.name, "{} samples from {} ({} lines skipped)", rows.len(), dir.display(), bad.len());
    if !outlet.wait_for_readers(&node, 1, Duration::from_secs(30))? {
        return Ok(());
    }
    let (t0, start) = (plumb_runtime::dataset::earliest_t_ns(dir).unwrap_or(rows[0].t_ns), mono_ns());
    for (seq, r) in rows.iter().enumerate() {
        let r = *r;
        let pause = if speed > 0.0 {
            let due = start + ((r.t_ns - t0) as f64 / speed) as i64 - REPLAY_LEAD_NS;
            (due - mono_ns()).max(0)
        } else {
            0
        };
        if plumb_runtime::serve::wait(&node, Duration::from_nanos(pause as u64)).is_err() {
            return Ok(());
        }
        let begin = mono_ns();
        let mut sample = sample_for(&cfg.rig.attitude, seq as u64, &r);
        sample.trace.push(Stage::Attitude, NO_CAMERA, begin, mono_ns());
        outlet.send(sample)?;
        log_sample(viz, &sample);
    }
    tracing::info!(node = %spec.name, "end of {}", dir.join("attitude.csv").display());
    // Stay: the samples already sent stay valid while this node lives.
    while plumb_runtime::serve::wait(&node, Duration::from_millis(200)).is_ok() {}
    Ok(())
}

/// Logs a published sample: the angles and heave as series, the hull's pose in the global
/// frame (which moves the cameras and the axis in the 3-D view), and the stage's latency.
fn log_sample(viz: &Viz, s: &AttitudeSample) {
    if !viz.enabled() {
        return;
    }
    let (s, node) = (*s, viz.node().to_string());
    let busy_ms = s.trace.iter().last().map_or(0.0, |st| (st.end_mono_ns - st.start_mono_ns) as f64 / 1e6);
    viz.log(move |rec| {
        rec.set_timestamp_nanos_since_epoch("exposure", s.t_ns);
        rec.log("attitude/roll_deg", &rerun::Scalars::single(s.roll_deg))?;
        rec.log("attitude/pitch_deg", &rerun::Scalars::single(s.pitch_deg))?;
        rec.log("attitude/yaw_deg", &rerun::Scalars::single(s.yaw_deg))?;
        if s.heave_mm.is_finite() {
            rec.log("attitude/heave_m", &rerun::Scalars::single(s.heave_mm / 1e3))?;
        }
        let [w, x, y, z] = s.global_from_hull_wxyz;
        rec.log(
            "world/hull",
            &rerun::Transform3D::from_rotation(rerun::Quaternion::from_wxyz([w as f32, x as f32, y as f32, z as f32])),
        )?;
        rec.log(format!("latency/{node}_ms"), &rerun::Scalars::single(busy_ms))
    });
}

/// The sample of a reading: `R_sg` through the rig's setup (signs, mounting and reference,
/// applied there and only there), its Euler angles for display, and `NO_HEADING` when the
/// reading has no heading.
fn sample_for(setup: &AttitudeSetup, seq: u64, r: &Timed) -> AttitudeSample {
    let rot = setup.global_from_reading(&r.raw);
    let q = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(rot));
    let e = EulerDeg::from_global_from_hull(&rot);
    AttitudeSample {
        seq,
        t_ns: r.t_ns,
        global_from_hull_wxyz: [q.w, q.i, q.j, q.k],
        roll_deg: e.roll_deg,
        pitch_deg: e.pitch_deg,
        yaw_deg: e.yaw_deg,
        heave_mm: r.heave_mm,
        flags: if r.heading { 0 } else { attitude_flags::NO_HEADING },
        _pad: 0,
        trace: Trace::default(),
    }
}

pub fn run(cfg: &PipelineConfig, spec: &NodeSpec, viz: &Viz) -> Result<()> {
    let params: Params = spec.params().map_err(|e| anyhow!(e))?;
    let headings = new_headings();
    if let Some(input) = &params.heading {
        if !matches!(params.source.as_str(), "udp" | "tcp" | "serial") {
            bail!(
                "node {}: a heading input merges into a live stream (udp, tcp, serial), not {:?}",
                spec.name,
                params.source
            );
        }
        spawn_heading_input(&spec.name, input, (cfg.rig.attitude.latency_ms * 1e6).round() as i64, headings.clone())?;
    }
    match params.source.as_str() {
        "sim" => {}
        "dataset" => {
            let dir = params.dataset.as_deref().context("source = \"dataset\" needs dataset = \"DIR\"")?;
            return run_dataset(cfg, spec, viz, dir, params.speed);
        }
        "udp" => {
            let listen = params.listen.as_deref().context("source = \"udp\" needs listen = \"HOST:PORT\"")?;
            return run_udp(cfg, spec, viz, listen, headings);
        }
        "tcp" => {
            let addr = params.connect.clone().context("source = \"tcp\" needs connect = \"HOST:PORT\"")?;
            return run_stream(cfg, spec, viz, (&format!("tcp {addr}"), headings), || {
                Ok(Box::new(std::net::TcpStream::connect(&addr)?))
            });
        }
        "serial" => {
            let dev = params.device.clone().context("source = \"serial\" needs device = \"/dev/tty…\"")?;
            return run_stream(cfg, spec, viz, (&dev.display().to_string(), headings), || {
                Ok(Box::new(open_device(&dev)?))
            });
        }
        other => bail!(
            "node {}: source {other:?} is not one of \"sim\", \"dataset\", \"udp\", \"tcp\", \"serial\"",
            spec.name
        ),
    }
    if !(params.rate_hz.is_finite() && params.rate_hz > 0.0 && params.rate_hz <= 1000.0) {
        bail!("node {}: rate_hz must be in (0, 1000], got {}", spec.name, params.rate_hz);
    }
    let scene = &scene(cfg).map_err(|e| anyhow!(e))?;
    let node = ports::create_node::<ipc::Service>(cfg, &spec.name)?;
    let outlet = ports::message_outlet::<ipc::Service, AttitudeSample>(&node, names::ATTITUDE, &cfg.qos)?;
    let period_ns = (1e9 / params.rate_hz).round() as i64;
    tracing::info!(node = %spec.name, service = names::ATTITUDE, "simulated vessel at {} Hz", params.rate_hz);
    let mut last_slot = run_clock_ns() / period_ns;
    let mut seq = 0u64;
    let mut noise = plumb_sim::Gauss::new(scene.look.seed ^ 0xA771);
    loop {
        // As in the camera: wait every turn, so a stop request is never missed.
        let now = run_clock_ns();
        let next = (last_slot + 1) * period_ns;
        if plumb_runtime::serve::wait(&node, Duration::from_nanos((next - now).max(0) as u64)).is_err() {
            break;
        }
        let now = run_clock_ns();
        if now < next {
            continue;
        }
        let start = mono_ns();
        last_slot = now / period_ns;
        let t_ns = last_slot * period_ns;
        // The simulated sensor: the vessel's motion at the sample's time, with its noise and bias.
        let t_s = plumb_sim::live_time_s(t_ns);
        let raw = plumb_sim::sensor_reading(scene, t_s, &mut noise);
        let timed = Timed { t_ns, raw, heading: true, heave_mm: scene.heave_at(t_s) };
        let mut sample = sample_for(&cfg.rig.attitude, seq, &timed);
        sample.trace.push(Stage::Attitude, NO_CAMERA, start, mono_ns());
        outlet.send(sample)?;
        log_sample(viz, &sample);
        seq += 1;
    }
    tracing::info!(node = %spec.name, "stopped after {seq} samples");
    Ok(())
}
