//! `plumb run`: starts every node of a pipeline as its own process, watches them, and stops them
//! all cleanly at the end of the run, on Ctrl-C or SIGTERM, or when one fails.
//!
//! Order matters twice, and it comes from the edges the nodes declare (`registry::check`). At
//! start, readers come up before sources (sinks first), so no early frame is lost. At stop,
//! sources stop first and the rest drain before they are stopped stage by stage down the
//! graph, so the last measurements are written. Children are in their own process group (Ctrl-C
//! reaches only the launcher, which stops them in order) and die with it if it is killed.

use anyhow::{anyhow, bail, Context, Result};
use iceoryx2::node::NodeView;
use iceoryx2::prelude::*;
use plumb_runtime::config::Restart;
use plumb_runtime::config::PREFIX_ENV;
use plumb_runtime::contract::EXEC;
use plumb_runtime::{NodeSpec, PipelineConfig};
use std::collections::{HashMap, VecDeque};
use std::io::{BufRead, BufReader};
use std::os::unix::process::{CommandExt, ExitStatusExt};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitCode, ExitStatus, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// How long a node may take to come up, and to stop once asked.
const START_TIMEOUT: Duration = Duration::from_secs(30);
const STOP_TIMEOUT: Duration = Duration::from_secs(5);
/// How long the graph drains after the sources stopped.
const DRAIN: Duration = Duration::from_millis(600);

/// A running node process.
struct Running {
    name: String,
    /// Its place in the pipeline's `[[node]]` list.
    index: usize,
    /// Its stage in the graph: 0 for a source.
    stage: usize,
    /// It writes no service: the end of the graph.
    sink: bool,
    exec: bool,
    child: Child,
    /// The last lines it wrote to stderr, for the failure report.
    tail: Arc<Mutex<VecDeque<String>>>,
    forwarder: Option<std::thread::JoinHandle<()>>,
    status: Option<ExitStatus>,
}

impl Running {
    fn last_line(&self) -> String {
        self.tail.lock().ok().and_then(|t| t.back().cloned()).unwrap_or_default()
    }
    fn pid(&self) -> u32 {
        self.child.id()
    }
}

fn describe(status: &ExitStatus) -> String {
    match (status.code(), status.signal()) {
        (Some(c), _) => format!("exit code {c}"),
        (None, Some(s)) => format!("killed by signal {s}"),
        _ => "ended".into(),
    }
}

/// Resolves the pipeline file: the one given, else ./pipeline.toml, else the built-in default
/// (written into the output folder so the nodes can read it).
fn resolve_pipeline(given: Option<PathBuf>, out: Option<&Path>) -> Result<PathBuf> {
    if let Some(p) = given {
        return Ok(p);
    }
    let local = PathBuf::from("pipeline.toml");
    if local.is_file() {
        return Ok(local);
    }
    let dir = out.map_or_else(|| PathBuf::from("out"), Path::to_path_buf);
    std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
    let path = dir.join("pipeline.toml");
    std::fs::write(&path, crate::DEFAULT_PIPELINE).with_context(|| format!("writing {}", path.display()))?;
    Ok(path)
}

/// Names of the live iceoryx2 nodes under the run's prefix (dead ones are cleaned up).
fn live_nodes(config: &iceoryx2::config::Config) -> Result<Vec<(String, u32)>> {
    let mut out = Vec::new();
    Node::<ipc::Service>::list(config, |state| {
        match state {
            NodeState::Alive(view) => {
                if let Some(d) = view.details() {
                    out.push((d.name().as_str().to_string(), d.process_id().value() as u32));
                }
            }
            NodeState::Dead(view) => {
                let _ = view.try_remove_stale_resources();
            }
            _ => {}
        }
        CallbackProgression::Continue
    })
    .map_err(|e| anyhow!("listing iceoryx2 nodes: {e:?}"))?;
    Ok(out)
}

/// Removes the 16-byte node counter that iceoryx2 keeps per prefix, the last file of a run.
fn remove_domain_segment(iox: &iceoryx2::config::Config) {
    // SAFETY: iceoryx2 requires that no process uses the prefix; the caller has just listed
    // its nodes and found none, and this launcher's own node is dropped.
    #[allow(unsafe_code)]
    let removed = unsafe { iceoryx2::testing::remove_global_mgmt_segment::<ipc::Service>(iox) };
    if let Err(e) = removed {
        eprintln!("plumb: could not remove the iceoryx2 domain segment: {e:?}");
    }
}

/// Removes what is left of this run's prefix once no node of it lives: a node stopped while it was
/// still creating a service can leave that service's static file behind. The launcher owns the
/// prefix for the run (it refused to start on a prefix in use), so what remains is stale.
fn sweep_prefix(iox: &iceoryx2::config::Config) {
    let prefix = iox.global.prefix.as_string().to_string();
    if prefix.is_empty() || prefix == "iox2_" {
        return;
    }
    let dirs = [iox.global.service_dir().to_string(), iox.global.node_dir().to_string(), "/dev/shm".to_string()];
    let ours = |path: &Path| path.file_name().is_some_and(|n| n.to_string_lossy().starts_with(&prefix));
    for dir in dirs {
        let Ok(entries) = std::fs::read_dir(&dir) else { continue };
        for e in entries.flatten() {
            let path = e.path();
            // A node's directory is named by its id; its files carry the prefix (a node stopped
            // while it was starting leaves one behind).
            let stale = ours(&path)
                || (path.is_dir()
                    && std::fs::read_dir(&path).is_ok_and(|mut inner| inner.any(|f| f.is_ok_and(|f| ours(&f.path())))));
            if stale {
                let removed = if path.is_dir() { std::fs::remove_dir_all(&path) } else { std::fs::remove_file(&path) };
                if removed.is_ok() {
                    tracing::debug!("removed stale {}", path.display());
                }
            }
        }
    }
}

/// How far ahead of their start the sources are told to begin: more than a live camera's
/// start-up (its first render of a 2048×4096 scene), so all cameras begin on one slot.
const SOURCE_LEAD: Duration = Duration::from_millis(700);

fn spawn(
    (index, spec, checked): (usize, &NodeSpec, &crate::registry::Checked),
    cfg_path: &Path,
    out: &Path,
    (prefix, recording): (&str, Option<&str>),
    (run_start_ns, restarts): (Option<i64>, u32),
) -> Result<Running> {
    let exec = spec.kind == EXEC;
    let mut cmd = match (exec, &spec.exec) {
        (true, Some(exec)) => {
            let mut c = Command::new(exec);
            c.env(plumb_sdk::env::PIPELINE, cfg_path)
                .env(plumb_sdk::env::NODE, &spec.name)
                .env(plumb_sdk::env::OUT, out);
            c
        }
        _ => {
            let exe = std::env::current_exe().context("finding the plumb executable")?;
            let mut c = Command::new(exe);
            c.arg("node")
                .arg(&spec.kind)
                .arg("--pipeline")
                .arg(cfg_path)
                .arg("--name")
                .arg(&spec.name)
                .arg("--out")
                .arg(out);
            c
        }
    };
    match recording {
        Some(id) => cmd.env(plumb_runtime::viz::RECORDING_ID_ENV, id),
        None => cmd.env(plumb_runtime::viz::ENABLED_ENV, "0"),
    };
    if let Some(t) = run_start_ns {
        cmd.env(plumb_runtime::clock::RUN_START_ENV, t.to_string());
    }
    if restarts > 0 {
        cmd.env(plumb_sdk::env::RESTARTS, restarts.to_string());
    }
    cmd.env(PREFIX_ENV, prefix).stdin(Stdio::null()).stdout(Stdio::inherit()).stderr(Stdio::piped()).process_group(0);
    let mut child = cmd.spawn().with_context(|| format!("starting node {}", spec.name))?;
    // A built-in node pins its own stage thread; an exec node's whole process is pinned here.
    if exec && !spec.cpus.is_empty() {
        let pid = rustix::process::Pid::from_child(&child);
        match plumb_runtime::affinity::pin_process(pid, &spec.cpus) {
            Ok(pinned) => {
                if let Some(warning) = pinned.warning() {
                    eprintln!("plumb: node {}: {warning}", spec.name);
                }
            }
            Err(e) => eprintln!("plumb: node {}: {e}; it runs on any CPU", spec.name),
        }
    }
    let tail = Arc::new(Mutex::new(VecDeque::new()));
    let forwarder = child.stderr.take().map(|stderr| {
        let (tail, name) = (tail.clone(), spec.name.clone());
        std::thread::spawn(move || {
            for line in BufReader::new(stderr).lines().map_while(Result::ok) {
                eprintln!("[{name}] {line}");
                if let Ok(mut t) = tail.lock() {
                    if t.len() == 8 {
                        t.pop_front();
                    }
                    t.push_back(line);
                }
            }
        })
    });
    Ok(Running {
        name: spec.name.clone(),
        index,
        stage: checked.stage,
        sink: checked.ports.outputs.is_empty(),
        exec,
        child,
        tail,
        forwarder,
        status: None,
    })
}

/// Polls the children; returns the first that ended.
fn reap(children: &mut [Running]) -> Option<usize> {
    reap_all(children).first().copied()
}

/// Polls the children; returns every one that ended since the last poll.
fn reap_all(children: &mut [Running]) -> Vec<usize> {
    let mut ended = Vec::new();
    for (i, c) in children.iter_mut().enumerate() {
        if c.status.is_none() {
            if let Ok(Some(s)) = c.child.try_wait() {
                c.status = Some(s);
                ended.push(i);
            }
        }
    }
    ended
}

/// Restarts of one node: how many, and when the recent ones were, for the back-off and the limit.
#[derive(Debug, Default)]
struct Restarts {
    count: u32,
    recent: VecDeque<Instant>,
}

/// At most this many restarts of one node within `RESTART_WINDOW`; one more ends the run.
const RESTART_LIMIT: usize = 5;
const RESTART_WINDOW: Duration = Duration::from_secs(60);

impl Restarts {
    /// The wait before the next restart, or `None` when the node has used up its restarts:
    /// the first in the window at once (the crew's reading is back within a second), then
    /// 0.25 s, 0.5 s, 1 s, 2 s.
    fn next_delay(&mut self, now: Instant) -> Option<Duration> {
        while self.recent.front().is_some_and(|t| now.duration_since(*t) > RESTART_WINDOW) {
            self.recent.pop_front();
        }
        if self.recent.len() >= RESTART_LIMIT {
            return None;
        }
        let delay = match self.recent.len() {
            0 => Duration::ZERO,
            k => Duration::from_millis(250 << (k - 1)),
        };
        self.recent.push_back(now + delay);
        self.count += 1;
        Some(delay)
    }
}

/// The launcher's watch on every node's status heartbeat (`plumb/status`, once a second): a
/// node whose status stops coming (the whole process stopped, or deadlocked), or, in a live
/// run, whose main loop has not turned for `[pipeline] hung_after_s`, is hung. A node is judged
/// only once it has been heard from; a lossless replay's loops may wait on backpressure for as
/// long as their readers take, so there only the status itself counts.
struct Heartbeats {
    subscriber: Option<iceoryx2::port::subscriber::Subscriber<ipc::Service, plumb_shm_types::NodeStatus, ()>>,
    /// By pid: when its last status came, and that status's send time and loop beat.
    heard: HashMap<u32, (Instant, i64, i64)>,
    hung_after: Duration,
    live: bool,
}

impl Heartbeats {
    fn new(cfg: &PipelineConfig, node: &Node<ipc::Service>) -> Self {
        let subscriber = plumb_runtime::status::status_service(node, cfg)
            .map_err(|e| anyhow!(e))
            .and_then(|s| s.subscriber_builder().create().map_err(|e| anyhow!("{e:?}")));
        if let Err(e) = &subscriber {
            eprintln!("plumb: no watch on the nodes' heartbeats: {e}");
        }
        Self {
            subscriber: subscriber.ok(),
            heard: HashMap::new(),
            hung_after: Duration::from_secs_f64(cfg.hung_after_s),
            live: !cfg.qos.lossless,
        }
    }

    /// The first running node that is hung, and why.
    fn hung(&mut self, children: &[Running]) -> Option<(usize, String)> {
        let sub = self.subscriber.as_ref()?;
        while let Ok(Some(sample)) = sub.receive() {
            let s = *sample.payload();
            self.heard.insert(s.pid, (Instant::now(), s.t_ns, s.beat_ns));
        }
        let limit_ns = self.hung_after.as_nanos() as i64;
        for (i, c) in children.iter().enumerate().filter(|(_, c)| c.status.is_none()) {
            let Some(&(at, t_ns, beat_ns)) = self.heard.get(&c.pid()) else { continue };
            let why = if at.elapsed() > self.hung_after {
                format!("no status for {:.1} s", at.elapsed().as_secs_f64())
            } else if self.live && beat_ns > 0 && t_ns - beat_ns > limit_ns {
                format!("its main loop has not turned for {:.1} s", (t_ns - beat_ns) as f64 * 1e-9)
            } else {
                continue;
            };
            self.heard.remove(&c.pid());
            return Some((i, why));
        }
        None
    }
}

fn terminate(c: &Running) {
    if c.status.is_none() {
        if let Some(pid) = rustix::process::Pid::from_raw(c.pid() as i32) {
            let _ = rustix::process::kill_process(pid, rustix::process::Signal::TERM);
        }
    }
}

/// Asks the children of the given kinds to stop and waits for them (killing after a timeout).
fn stop(children: &mut [Running], which: impl Fn(&Running) -> bool) {
    for c in children.iter().filter(|c| which(c)) {
        terminate(c);
    }
    let deadline = Instant::now() + STOP_TIMEOUT;
    loop {
        reap(children);
        let waiting: Vec<&mut Running> = children.iter_mut().filter(|c| which(c) && c.status.is_none()).collect();
        if waiting.is_empty() {
            return;
        }
        if Instant::now() > deadline {
            for c in waiting {
                eprintln!("plumb: node {} did not stop within {:?}; killing it", c.name, STOP_TIMEOUT);
                let _ = c.child.kill();
                c.status = c.child.wait().ok();
            }
            return;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// `plumb run --scene FILE`: the pipeline with its `[scene]` replaced by the scene file (and the
/// rig taken from that scene), written to `OUT/pipeline.toml` and run.
pub fn run_with_scene(
    pipeline: Option<PathBuf>,
    scene: &Path,
    seconds: Option<f64>,
    out: Option<PathBuf>,
) -> Result<ExitCode> {
    let base = resolve_pipeline(pipeline, out.as_deref())?;
    let text = std::fs::read_to_string(&base).with_context(|| format!("{}", base.display()))?;
    let mut table: toml::Table = toml::from_str(&text).with_context(|| format!("{}", base.display()))?;
    let scene_text = std::fs::read_to_string(scene).with_context(|| format!("{}", scene.display()))?;
    let mut scene_table: toml::Table = toml::from_str(&scene_text).with_context(|| format!("{}", scene.display()))?;
    if let Some(toml::Value::Table(inner)) = scene_table.remove("scene") {
        scene_table = inner;
    }
    plumb_sim::Scene::from_file(scene)?;
    table.insert("scene".into(), toml::Value::Table(scene_table));
    let mut rig = toml::Table::new();
    rig.insert("from_scene".into(), toml::Value::Boolean(true));
    table.insert("rig".into(), toml::Value::Table(rig));
    let out_dir = out.clone().unwrap_or_else(|| PathBuf::from("out"));
    std::fs::create_dir_all(&out_dir).with_context(|| format!("creating {}", out_dir.display()))?;
    let path = out_dir.join("pipeline.toml");
    std::fs::write(&path, toml::to_string(&table)?).with_context(|| format!("writing {}", path.display()))?;
    run(Some(path), seconds, out)
}

pub fn run(pipeline: Option<PathBuf>, seconds: Option<f64>, out: Option<PathBuf>) -> Result<ExitCode> {
    if let Some(s) = seconds {
        if !(s.is_finite() && s > 0.0) {
            bail!("--seconds must be a positive number, got {s}");
        }
    }
    let cfg_path = resolve_pipeline(pipeline, out.as_deref())?;
    let cfg = crate::registry::load(&cfg_path)?;
    // Every node against its kind's contract, before anything starts.
    let graph = crate::registry::check(&cfg)?;
    let cfg_path = std::fs::canonicalize(&cfg_path).with_context(|| format!("{}", cfg_path.display()))?;
    let out = out.unwrap_or_else(|| cfg.out.clone());
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
    let out = std::fs::canonicalize(&out)?;
    crate::registry::write_run_truth(&cfg, &out)?;

    let iox = cfg.iceoryx_config().map_err(|e| anyhow!(e))?;
    let others = live_nodes(&iox)?;
    if let Some((name, pid)) = others.first() {
        bail!(
            "another run is using iceoryx2 prefix {:?} (node {name}, pid {pid}); stop it or set {PREFIX_ENV}",
            cfg.iceoryx_prefix
        );
    }
    let launcher_name: NodeName = "plumb-launcher".try_into().map_err(|e| anyhow!("{e:?}"))?;
    let node = NodeBuilder::new()
        .name(&launcher_name)
        .config(&iox)
        .create::<ipc::Service>()
        .map_err(|e| anyhow!("creating the launcher's iceoryx2 node: {e:?}"))?;

    plumb_runtime::outln!(
        "plumb: running {} ({} nodes, prefix {}) → {}{}",
        cfg_path.display(),
        cfg.nodes.len(),
        cfg.iceoryx_prefix,
        out.display(),
        seconds.map_or(String::new(), |s| format!(" for {s} s"))
    );
    // One Rerun recording across the processes: the nodes inherit its id.
    let recording = crate::blueprint::prepare(&cfg, &out);
    let mut children: Vec<Running> = Vec::new();
    let mut restarts: HashMap<String, Restarts> = HashMap::new();
    let failure = start_and_watch(
        (&cfg, &graph),
        &cfg_path,
        &out,
        seconds,
        recording.as_deref(),
        &node,
        (&mut children, &mut restarts),
    );

    // Stop: sources first, let the graph drain, then the rest stage by stage.
    stop(&mut children, |c| c.stage == 0);
    if failure.is_none() {
        std::thread::sleep(DRAIN);
    }
    for stage in 1..=graph.iter().map(|g| g.stage).max().unwrap_or(0) {
        stop(&mut children, |c| c.stage == stage);
    }
    for c in &mut children {
        if let Some(f) = c.forwarder.take() {
            let _ = f.join();
        }
    }
    drop(node);
    // Leave no shared memory behind, even of a node that was killed.
    let stale = live_nodes(&iox)?;
    if stale.is_empty() {
        remove_domain_segment(&iox);
        sweep_prefix(&iox);
    } else {
        eprintln!("plumb: iceoryx2 nodes still listed after the run: {stale:?}");
    }

    record_restarts(&cfg, &out, &restarts);

    let mut failed: Vec<String> = Vec::new();
    if let Some(f) = failure {
        failed.push(f);
    }
    for c in &children {
        match c.status {
            Some(s) if s.success() => {}
            // SIGTERM/SIGKILL from us is a clean stop only when the node handled it.
            Some(s) => {
                let line = format!("node {} (pid {}) failed: {}: {}", c.name, c.pid(), describe(&s), c.last_line());
                if !failed.iter().any(|f| f.starts_with(&format!("node {} ", c.name))) {
                    failed.push(line);
                }
            }
            None => failed.push(format!("node {} did not stop", c.name)),
        }
    }
    if failed.is_empty() {
        plumb_runtime::outln!("plumb: all {} nodes stopped cleanly; outputs in {}", children.len(), out.display());
        Ok(ExitCode::SUCCESS)
    } else {
        for f in &failed {
            eprintln!("plumb: {f}");
        }
        Ok(ExitCode::FAILURE)
    }
}

/// The restarts of the run: a line on stdout when there were any, and `restarts` (every node's
/// count) in the `summary.json` that publish wrote.
fn record_restarts(cfg: &PipelineConfig, out: &Path, restarts: &HashMap<String, Restarts>) {
    let counts: serde_json::Map<String, serde_json::Value> =
        cfg.nodes.iter().map(|n| (n.name.clone(), restarts.get(&n.name).map_or(0, |r| r.count).into())).collect();
    let restarted: Vec<String> =
        counts.iter().filter(|(_, c)| c.as_u64() != Some(0)).map(|(n, c)| format!("{n} ×{c}")).collect();
    if !restarted.is_empty() {
        plumb_runtime::outln!("plumb: started again during the run: {}", restarted.join(", "));
    }
    let path = out.join("summary.json");
    let Ok(text) = std::fs::read_to_string(&path) else { return };
    let Ok(serde_json::Value::Object(mut summary)) = serde_json::from_str(&text) else { return };
    summary.insert("restarts".into(), serde_json::Value::Object(counts));
    let written = serde_json::to_string_pretty(&summary).map(|t| std::fs::write(&path, t + "\n"));
    if !matches!(written, Ok(Ok(()))) {
        eprintln!("plumb: could not add the restarts to {}", path.display());
    }
}

/// Starts the nodes and watches them until the end of the run. Returns why the run ended
/// early, if a node failed.
fn start_and_watch(
    (cfg, graph): (&PipelineConfig, &[crate::registry::Checked]),
    cfg_path: &Path,
    out: &Path,
    seconds: Option<f64>,
    recording: Option<&str>,
    node: &Node<ipc::Service>,
    (children, restarts): (&mut Vec<Running>, &mut HashMap<String, Restarts>),
) -> Option<String> {
    let iox = node.config().clone();
    let fail_of = |c: &Running| {
        format!(
            "node {} (pid {}) failed: {}: {}",
            c.name,
            c.pid(),
            c.status.as_ref().map_or("ended".into(), describe),
            c.last_line()
        )
    };
    // Readers first, the sinks first among them; wait until they are up, then the sources.
    let mut sources_begin_ns = plumb_runtime::clock::run_clock_ns();
    for sources in [false, true] {
        if sources {
            sources_begin_ns = plumb_runtime::clock::run_clock_ns() + SOURCE_LEAD.as_nanos() as i64;
        }
        let run_start_ns = sources.then_some(sources_begin_ns);
        let mut order: Vec<(usize, &NodeSpec, &crate::registry::Checked)> = cfg
            .nodes
            .iter()
            .zip(graph)
            .enumerate()
            .filter(|(_, (_, g))| (g.stage == 0) == sources)
            .map(|(i, (spec, g))| (i, spec, g))
            .collect();
        order.sort_by_key(|(_, _, g)| std::cmp::Reverse(g.stage));
        for node in order {
            match spawn(node, cfg_path, out, (&cfg.iceoryx_prefix, recording), (run_start_ns, 0)) {
                Ok(r) => children.push(r),
                Err(e) => return Some(crate::error_chain(&e)),
            }
        }
        let deadline = Instant::now() + START_TIMEOUT;
        loop {
            if let Some(i) = reap(children) {
                return Some(fail_of(&children[i]));
            }
            let up = live_nodes(&iox).unwrap_or_default();
            let waiting: Vec<&str> = children
                .iter()
                .filter(|c| !c.exec && !up.iter().any(|(n, _)| *n == c.name))
                .map(|c| c.name.as_str())
                .collect();
            if waiting.is_empty() {
                break;
            }
            if Instant::now() > deadline {
                return Some(format!("nodes did not come up within {START_TIMEOUT:?}: {}", waiting.join(", ")));
            }
            if node.wait(Duration::from_millis(20)).is_err() {
                return None;
            }
        }
    }
    // `--seconds` counts from the sources' first slot.
    let lead_ns = (sources_begin_ns - plumb_runtime::clock::run_clock_ns()).max(0);
    let started = Instant::now() + Duration::from_nanos(lead_ns as u64);
    // Nodes waiting to be started again: (index in `children`, when).
    let mut due: Vec<(usize, Instant)> = Vec::new();
    let mut watch = Heartbeats::new(cfg, node);
    loop {
        // iceoryx2's wait returns an error on SIGINT/SIGTERM: the user asked us to stop.
        if node.wait(Duration::from_millis(50)).is_err() {
            plumb_runtime::outln!("plumb: stopping (signal)");
            return None;
        }
        if let Some((i, why)) = watch.hung(children) {
            let c = &children[i];
            eprintln!("plumb: node {} (pid {}) is hung: {why}; killing it", c.name, c.pid());
            if let Some(pid) = rustix::process::Pid::from_raw(c.pid() as i32) {
                let _ = rustix::process::kill_process(pid, rustix::process::Signal::KILL);
            }
        }
        for i in reap_all(children) {
            let c = &children[i];
            let failed = !c.status.is_some_and(|s| s.success());
            let again = match cfg.nodes.get(c.index).map_or(Restart::Never, |n| n.restart) {
                Restart::Always => true,
                Restart::OnFailure => failed,
                Restart::Never => false,
            };
            if again {
                let now = Instant::now();
                let Some(delay) = restarts.entry(c.name.clone()).or_default().next_delay(now) else {
                    return Some(format!(
                        "{}; it was restarted {RESTART_LIMIT} times within {RESTART_WINDOW:?}, so the run stops",
                        fail_of(c)
                    ));
                };
                let how = c.status.as_ref().map_or("ended".into(), describe);
                eprintln!("plumb: node {} (pid {}) ended ({how}): starting it again in {delay:?}", c.name, c.pid());
                due.push((i, now + delay));
                continue;
            }
            if failed {
                return Some(fail_of(c));
            }
            // The sinks finish a finite run by themselves, after the end of the stream.
            if c.sink && children.iter().filter(|c| c.sink).all(|c| c.status.is_some_and(|s| s.success())) {
                plumb_runtime::outln!("plumb: the stream ended; {} finished", c.name);
                return None;
            }
        }
        let now = Instant::now();
        let (ready, later): (Vec<_>, Vec<_>) = due.into_iter().partition(|(_, t)| *t <= now);
        due = later;
        for (i, _) in ready {
            // The dead process's iceoryx2 node and its ports go first (listing cleans them), so
            // the new one creates them afresh.
            let _ = live_nodes(&iox);
            let old = &mut children[i];
            if let Some(f) = old.forwarder.take() {
                let _ = f.join();
            }
            let k = old.index;
            let n = restarts.get(&old.name).map_or(1, |r| r.count);
            match spawn((k, &cfg.nodes[k], &graph[k]), cfg_path, out, (&cfg.iceoryx_prefix, recording), (None, n)) {
                Ok(r) => children[i] = r,
                Err(e) => return Some(crate::error_chain(&e)),
            }
        }
        if seconds.is_some_and(|s| Instant::now().saturating_duration_since(started).as_secs_f64() >= s) {
            return None;
        }
    }
}
