//! Zenoh bridge node (`kind = "zenoh"`), through the `zenoh` crate (TCP links, multicast
//! scouting off). Towards other hosts: each measurement, as the JSON object of its
//! `measurements.jsonl` line, every node's status, and, when asked, the attitude samples. From
//! another host: the attitude samples of a remote sensor, into this pipeline's `plumb/attitude`.
//! Images stay on their host.

use anyhow::{anyhow, Result};
use iceoryx2::prelude::*;
use plumb_runtime::contract::{NodeContext, NodeContract, Port, Ports};
use plumb_runtime::{ports, NodeSpec, PipelineConfig};
use plumb_shm_types::{attitude_flags, names, text_of, AttitudeSample, NodeStatus, Stage, NO_CAMERA};
use serde::{Deserialize, Serialize};
use std::cell::Cell;
use std::sync::atomic::Ordering;
use zenoh::Wait;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Params {
    /// Endpoints to connect to, e.g. `["tcp/10.0.0.2:7447"]` (retried until they answer).
    #[serde(default)]
    connect: Vec<String>,
    /// Endpoints to listen on, e.g. `["tcp/127.0.0.1:7447"]`; none by default.
    #[serde(default)]
    listen: Vec<String>,
    /// The key of the measurements (default `plumb/measurement`).
    #[serde(default)]
    key: Option<String>,
    /// The key of the nodes' status, one JSON object per node and second (default
    /// `plumb/status`; `""`: not sent).
    #[serde(default)]
    status_key: Option<String>,
    /// Put this pipeline's attitude samples on this key too.
    #[serde(default)]
    attitude_out: Option<String>,
    /// Take a remote sensor's attitude samples from this key into `plumb/attitude` (in place of
    /// an attitude node). Such a node reads nothing of the graph: it is a source.
    #[serde(default)]
    attitude_in: Option<String>,
    /// Multicast scouting (224.0.0.224:7446): off unless asked for.
    #[serde(default)]
    multicast_scouting: bool,
}

/// One attitude sample as it crosses hosts: `plumb/attitude`'s sample, its angles in degrees,
/// its time on the run clock (UNIX epoch ns: the hosts' clocks must agree, by PTP or NTP).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AttitudeJson {
    pub t_ns: i64,
    pub seq: u64,
    /// `R_sg` as a unit quaternion `[w, x, y, z]`.
    pub global_from_hull_wxyz: [f64; 4],
    pub roll_deg: f64,
    pub pitch_deg: f64,
    pub yaw_deg: f64,
    #[serde(default)]
    pub heave_mm: Option<f64>,
    /// The sensor gave no heading: yaw is the hull's, not geographic.
    #[serde(default)]
    pub no_heading: bool,
}

impl AttitudeJson {
    pub fn of(s: &AttitudeSample) -> Self {
        Self {
            t_ns: s.t_ns,
            seq: s.seq,
            global_from_hull_wxyz: s.global_from_hull_wxyz,
            roll_deg: s.roll_deg,
            pitch_deg: s.pitch_deg,
            yaw_deg: s.yaw_deg,
            heave_mm: s.heave_mm.is_finite().then_some(s.heave_mm),
            no_heading: s.flags & attitude_flags::NO_HEADING != 0,
        }
    }

    /// The sample, or what is wrong with it: a rotation must be a finite unit quaternion.
    pub fn sample(&self) -> Result<AttitudeSample, String> {
        let q = self.global_from_hull_wxyz;
        let norm = q.iter().map(|v| v * v).sum::<f64>().sqrt();
        if !(norm.is_finite() && (norm - 1.0).abs() < 1e-6) {
            return Err(format!("global_from_hull_wxyz {q:?} is not a unit quaternion"));
        }
        if ![self.roll_deg, self.pitch_deg, self.yaw_deg].iter().all(|v| v.is_finite()) {
            return Err("an angle is not a number".into());
        }
        let mut s = AttitudeSample {
            seq: self.seq,
            t_ns: self.t_ns,
            global_from_hull_wxyz: q.map(|v| v / norm),
            roll_deg: self.roll_deg,
            pitch_deg: self.pitch_deg,
            yaw_deg: self.yaw_deg,
            heave_mm: self.heave_mm.unwrap_or(f64::NAN),
            flags: if self.no_heading { attitude_flags::NO_HEADING } else { 0 },
            _pad: 0,
            trace: Default::default(),
        };
        // The sending host's monotonic stamps mean nothing here: the stage is stamped on
        // arrival.
        let now = plumb_runtime::clock::mono_ns();
        s.trace.push(Stage::Attitude, NO_CAMERA, now, now);
        Ok(s)
    }
}

/// The keys this node puts on, or the one it takes attitude from.
#[derive(Debug, Clone, PartialEq)]
enum Mode {
    Out { key: String, status_key: Option<String>, attitude_key: Option<String> },
    AttitudeIn { key: String },
}

fn check_key(key: &str) -> Result<(), String> {
    zenoh::key_expr::KeyExpr::try_from(key).map_err(|e| format!("key {key:?}: {e}"))?;
    if key.contains('*') || key.contains('$') {
        return Err(format!("key {key:?}: a key to put on or take from needs no wildcards"));
    }
    Ok(())
}

impl Params {
    fn check(&self) -> Result<Mode, String> {
        if self.connect.is_empty() && self.listen.is_empty() && !self.multicast_scouting {
            return Err("give connect = [\"tcp/HOST:PORT\"] and/or listen = [\"tcp/HOST:PORT\"]: with scouting off, a session with neither reaches no one".into());
        }
        for e in self.connect.iter().chain(&self.listen) {
            if !e.starts_with("tcp/") {
                return Err(format!("endpoint {e:?}: this build links TCP only, e.g. \"tcp/127.0.0.1:7447\""));
            }
        }
        if let Some(key) = &self.attitude_in {
            if self.key.is_some() || self.status_key.is_some() || self.attitude_out.is_some() {
                return Err("a zenoh node with attitude_in is a source: it sends nothing; put the measurements on another zenoh node".into());
            }
            check_key(key)?;
            return Ok(Mode::AttitudeIn { key: key.clone() });
        }
        let key = self.key.clone().unwrap_or_else(|| "plumb/measurement".into());
        check_key(&key)?;
        let status_key = match self.status_key.as_deref() {
            None => Some("plumb/status".to_string()),
            Some("") => None,
            Some(k) => Some(k.to_string()),
        };
        for k in status_key.iter().chain(&self.attitude_out) {
            check_key(k)?;
        }
        Ok(Mode::Out { key, status_key, attitude_key: self.attitude_out.clone() })
    }

    fn config(&self) -> Result<zenoh::Config> {
        let mut c = zenoh::Config::default();
        let json = |v: &Vec<String>| serde_json::to_string(v);
        let set = |c: &mut zenoh::Config, k: &str, v: &str| {
            c.insert_json5(k, v).map_err(|e| anyhow!("zenoh config {k}: {e}"))
        };
        set(&mut c, "mode", "\"peer\"")?;
        set(&mut c, "connect/endpoints", &json(&self.connect)?)?;
        // A peer listens on every interface by default; here only where the table says.
        set(&mut c, "listen/endpoints", &json(&self.listen)?)?;
        set(&mut c, "scouting/multicast/enabled", if self.multicast_scouting { "true" } else { "false" })?;
        Ok(c)
    }
}

/// `kind = "zenoh"`.
#[derive(Debug)]
pub struct Zenoh;

impl NodeContract for Zenoh {
    fn kind(&self) -> &'static str {
        "zenoh"
    }

    fn check(&self, _cfg: &PipelineConfig, spec: &NodeSpec) -> Result<Ports, String> {
        let params: Params = spec.params()?;
        // `plumb/status` is every node's side channel, not an edge of the graph.
        Ok(match params.check()? {
            Mode::AttitudeIn { .. } => {
                Ports { inputs: vec![], outputs: vec![Port::of::<AttitudeSample>(names::ATTITUDE)] }
            }
            Mode::Out { attitude_key, .. } => {
                let mut ports = Ports::measurement_sink();
                if attitude_key.is_some() {
                    ports.inputs.push(Port::of::<AttitudeSample>(names::ATTITUDE));
                }
                ports
            }
        })
    }

    fn run(&self, ctx: NodeContext<'_>) -> Result<()> {
        let p: Params = ctx.spec.params().map_err(|e| anyhow!(e))?;
        let mode = p.check().map_err(|e| anyhow!(e))?;
        let session = zenoh::open(p.config()?).wait().map_err(|e| anyhow!("zenoh: opening a session: {e}"))?;
        tracing::info!(node = %ctx.spec.name, "zenoh peer: {mode:?} (connect {:?}, listen {:?}, multicast scouting {})", p.connect, p.listen, p.multicast_scouting);
        let result = match mode {
            Mode::AttitudeIn { key } => attitude_in(&ctx, &session, &key),
            Mode::Out { key, status_key, attitude_key } => {
                put_out(&ctx, &session, &key, status_key.as_deref(), attitude_key.as_deref())
            }
        };
        if let Err(e) = session.close().wait() {
            tracing::debug!(node = %ctx.spec.name, "zenoh: closing: {e}");
        }
        result
    }
}

fn publisher<'a>(session: &zenoh::Session, key: &str) -> Result<zenoh::pubsub::Publisher<'a>> {
    session.declare_publisher(key.to_string()).wait().map_err(|e| anyhow!("zenoh: publisher on {key}: {e}"))
}

/// Says a failure the 1st, 2nd, 4th, … time, and counts it; never fatal.
fn count_failure(failed: &Cell<u64>, node: &str, what: &dyn std::fmt::Display) {
    failed.set(failed.get() + 1);
    if failed.get().is_power_of_two() {
        tracing::warn!(node = %node, "zenoh: {what} ({} so far)", failed.get());
    }
}

/// Puts one JSON object.
fn put(publisher: &zenoh::pubsub::Publisher<'_>, json: String, failed: &Cell<u64>, node: &str) -> bool {
    match publisher.put(json).wait() {
        Ok(()) => true,
        Err(e) => {
            count_failure(failed, node, &format!("a put on {} failed: {e}", publisher.key_expr()));
            false
        }
    }
}

/// The measurements, the status and (when asked) the attitude, out to other hosts.
fn put_out(
    ctx: &NodeContext<'_>,
    session: &zenoh::Session,
    key: &str,
    status_key: Option<&str>,
    attitude_key: Option<&str>,
) -> Result<()> {
    let name = ctx.spec.name.as_str();
    let measurements = publisher(session, key)?;
    let statuses = status_key.map(|k| publisher(session, k)).transpose()?;
    let attitudes = attitude_key.map(|k| publisher(session, k)).transpose()?;
    let node = ports::create_node::<ipc::Service>(ctx.cfg, name)?;
    let status_in = match &statuses {
        Some(_) => Some(
            plumb_runtime::status::status_service(&node, ctx.cfg)
                .map_err(|e| anyhow!(e))?
                .subscriber_builder()
                .create()
                .map_err(|e| anyhow!("subscriber on {}: {e:?}", names::STATUS))?,
        ),
        None => None,
    };
    let attitude_in = match &attitudes {
        Some(_) => Some(ports::message_inlet::<ipc::Service, AttitudeSample>(&node, names::ATTITUDE, &ctx.cfg.qos)?),
        None => None,
    };
    let cameras: Vec<String> = ctx.cfg.rig.cameras.iter().map(|(n, _)| n.clone()).collect();
    let sent = ports::counter(&format!("zenoh {key}"));
    let failed = Cell::new(0u64);
    let also: Vec<_> = attitude_in.iter().map(|i| &i.listener).collect();
    plumb_runtime::feed::serve_measurements(
        ctx.cfg,
        &node,
        &also,
        Some(core::time::Duration::from_millis(250)),
        |m| {
            let json = serde_json::to_string(&plumb_runtime::output::measurement_line(m, &cameras))?;
            if put(&measurements, json, &failed, name) {
                sent.fetch_add(1, Ordering::Relaxed);
            }
            Ok(())
        },
        || {
            if let (Some(inlet), Some(publisher)) = (&attitude_in, &attitudes) {
                inlet.for_each(|s| {
                    if let Ok(json) = serde_json::to_string(&AttitudeJson::of(&s)) {
                        put(publisher, json, &failed, name);
                    }
                })?;
            }
            if let (Some(sub), Some(publisher)) = (&status_in, &statuses) {
                while let Ok(Some(s)) = sub.receive() {
                    put(publisher, status_json(s.payload()).to_string(), &failed, name);
                }
            }
            Ok(())
        },
    )
}

/// A remote sensor's samples into `plumb/attitude`: the node is a source, its loop a short
/// wait (the attitude must not lag: fusion waits for the sample after each exposure).
fn attitude_in(ctx: &NodeContext<'_>, session: &zenoh::Session, key: &str) -> Result<()> {
    let name = ctx.spec.name.as_str();
    let subscriber =
        session.declare_subscriber(key.to_string()).wait().map_err(|e| anyhow!("zenoh: subscriber on {key}: {e}"))?;
    let node = ports::create_node::<ipc::Service>(ctx.cfg, name)?;
    let outlet = ports::message_outlet::<ipc::Service, AttitudeSample>(&node, names::ATTITUDE, &ctx.cfg.qos)?;
    let failed = Cell::new(0u64);
    let mut taken = 0u64;
    while plumb_runtime::serve::wait(&node, core::time::Duration::from_millis(2)).is_ok() {
        while let Ok(Some(sample)) = subscriber.try_recv() {
            let parsed = sample
                .payload()
                .try_to_string()
                .map_err(|e| format!("not UTF-8: {e}"))
                .and_then(|text| serde_json::from_str::<AttitudeJson>(&text).map_err(|e| e.to_string()))
                .and_then(|a| a.sample());
            match parsed {
                Ok(s) => {
                    outlet.send(s)?;
                    taken += 1;
                }
                Err(e) => count_failure(&failed, name, &format!("an attitude sample on {key} is refused: {e}")),
            }
        }
    }
    tracing::info!(node = %name, "stopped: {taken} attitude samples taken from {key}, {} refused", failed.get());
    Ok(())
}

/// A node's status as JSON: the same fields as `plumb status --json`.
fn status_json(s: &NodeStatus) -> serde_json::Value {
    let services: Vec<_> = s
        .services
        .iter()
        .take(s.services_len as usize)
        .map(|r| serde_json::json!({ "name": text_of(&r.name), "sent": r.sent, "rate_hz": r.rate_hz }))
        .collect();
    serde_json::json!({
        "node": text_of(&s.node),
        "t_ns": s.t_ns,
        "pid": s.pid,
        "beat_ns": s.beat_ns,
        "restarts": s.restarts,
        "errors": s.errors,
        "last_error": text_of(&s.last_error),
        "services": services,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_attitude_sample_crosses_as_json_and_back() {
        let s = AttitudeSample {
            seq: 9,
            t_ns: 1_700_000_000_000_000_000,
            global_from_hull_wxyz: [1.0, 0.0, 0.0, 0.0],
            roll_deg: 0.0,
            pitch_deg: 0.0,
            yaw_deg: 0.0,
            heave_mm: f64::NAN,
            flags: attitude_flags::NO_HEADING,
            _pad: 0,
            trace: Default::default(),
        };
        let json = serde_json::to_string(&AttitudeJson::of(&s)).unwrap();
        let back: AttitudeJson = serde_json::from_str(&json).unwrap();
        let b = back.sample().unwrap();
        assert_eq!((b.seq, b.t_ns, b.flags, b.global_from_hull_wxyz), (9, s.t_ns, s.flags, s.global_from_hull_wxyz));
        assert!(b.heave_mm.is_nan());
        let bad = AttitudeJson { global_from_hull_wxyz: [2.0, 0.0, 0.0, 0.0], ..back.clone() };
        assert!(bad.sample().unwrap_err().contains("unit quaternion"));
        let nan = AttitudeJson { roll_deg: f64::NAN, ..back };
        assert!(nan.sample().is_err());
    }

    #[test]
    fn a_node_that_takes_attitude_sends_nothing() {
        let p: Params =
            toml::from_str("listen = [\"tcp/127.0.0.1:7447\"]\nattitude_in = \"a/b\"\nkey = \"m\"").unwrap();
        assert!(p.check().unwrap_err().contains("is a source"));
        let p: Params = toml::from_str("connect = [\"tcp/127.0.0.1:7447\"]\nstatus_key = \"\"").unwrap();
        assert_eq!(
            p.check().unwrap(),
            Mode::Out { key: "plumb/measurement".into(), status_key: None, attitude_key: None }
        );
    }
}
