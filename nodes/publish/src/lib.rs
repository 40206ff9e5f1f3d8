//! Output publish node: turns measurements from `plumb/measurement` into the run's outputs
//! (INTERFACES.md §5): `measurements.jsonl` (one line each, in time order, flushed as written),
//! a human line per second on stdout, and `summary.json` with counts, latency percentiles per
//! stage and, when the simulator knows the truth, the error statistics.

pub mod operator;
pub mod summary;

use anyhow::{anyhow, Context, Result};
use iceoryx2::prelude::*;
use plumb_runtime::clock::mono_ns;
use plumb_runtime::contract::{NodeContext, NodeContract, Ports};
use plumb_runtime::viz::{rerun, Viz};
use plumb_runtime::{ports, Flow, NodeSpec, PipelineConfig};
use plumb_shm_types::{
    measurement_flags, measurement_status, names, tolerance_band, PileMeasurement, Stage, NO_CAMERA,
};
use serde::Deserialize;
use std::io::{Seek, Write};
use std::path::{Path, PathBuf};
use summary::Summary;

/// What the operator was last told: the status, and whether the alarm was raised.
#[derive(Debug, Default)]
struct Told {
    status: Option<u32>,
    alarm: bool,
}

/// The alarm's change at this measurement, if any: `Some(true)` raised, `Some(false)` cleared.
/// Fusion decides the alarm (`measurement_flags::ALARM`, with hysteresis); publish acts on it.
fn alarm_change(m: &PileMeasurement, told: &mut Told) -> Option<bool> {
    let raised = m.flags & measurement_flags::ALARM != 0;
    (raised != told.alarm).then(|| {
        told.alarm = raised;
        raised
    })
}

/// The alarm in words, for the log, Rerun and the console.
fn alarm_text(m: &PileMeasurement, raised: bool, tol_deg: f64) -> String {
    if raised {
        format!(
            "ALARM: inclination {:.3}° is outside the {tol_deg}° tolerance (leaning towards {:.1}°)",
            m.inclination_deg, m.azimuth_deg
        )
    } else if m.status == measurement_status::OK {
        format!("alarm cleared: inclination {:.3}° is back within the {tol_deg}° tolerance", m.inclination_deg)
    } else {
        "alarm cleared".to_string()
    }
}

/// Logs a status change or the alarm's change as text (once per change, not per frame), and
/// the end-to-end latency of every measurement.
fn log_measurement(viz: &Viz, m: &PileMeasurement, cameras: &[String], told: &mut Told, alarm: Option<bool>) {
    if !viz.enabled() {
        return;
    }
    let mut texts: Vec<(String, &'static str)> = Vec::new();
    if told.status != Some(m.status) {
        let camera = cameras.get(m.status_camera as usize).map(String::as_str);
        let level = if m.status == measurement_status::OK { "INFO" } else { "WARN" };
        texts.push((format!("status: {}", measurement_status::name(m.status, camera)), level));
        told.status = Some(m.status);
    }
    if let Some(raised) = alarm {
        let text = alarm_text(m, raised, viz.tolerance.inclination_deg);
        texts.push((text, if raised { "ERROR" } else { "INFO" }));
    }
    let node = viz.node().to_string();
    let (seq, t_ns) = (m.seq, m.t_ns);
    // End to end, as the summary counts it (from the first camera's start to the publish
    // stamp), from the later frame's leaving its camera, and each hop between stages.
    let lat = summary::latencies_us(m, cameras);
    let ms = |k: &str| lat.get(k).map(|us| us / 1e3);
    let (e2e_ms, out_ms) = (ms("total"), ms("frame_to_out"));
    let hops: Vec<(String, f64)> =
        lat.iter().filter_map(|(k, us)| Some((k.strip_prefix("hop:")?.replace(':', "_"), us / 1e3))).collect();
    viz.log_at(seq, t_ns, move |rec| {
        for (text, level) in texts {
            rec.log("log/status", &rerun::TextLog::new(text).with_level(level))?;
        }
        for (into, ms) in hops {
            rec.log(format!("latency/hop/{into}_ms"), &rerun::Scalars::single(ms))?;
        }
        if let Some(ms) = out_ms {
            rec.log("latency/frame_to_out_ms", &rerun::Scalars::single(ms))?;
        }
        match e2e_ms {
            Some(ms) => rec.log(format!("latency/{node}_end_to_end_ms"), &rerun::Scalars::single(ms)),
            None => Ok(()),
        }
    });
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Params {
    #[serde(default = "default_print")]
    print_every_s: f64,
    /// A dataset folder whose `truth.json` holds the truth (replay).
    #[serde(default)]
    truth_from: Option<std::path::PathBuf>,
    /// A program (and its arguments) run when the alarm is raised and when it clears, e.g. a
    /// horn relay's script. It gets `PLUMB_ALARM=raised|cleared`, `PLUMB_SEQ`, `PLUMB_T_NS`,
    /// `PLUMB_INCLINATION_DEG` and `PLUMB_AZIMUTH_DEG`; one at a time, in order, and publish does
    /// not wait for it.
    #[serde(default)]
    alarm_command: Vec<String>,
}

fn default_print() -> f64 {
    1.0
}

/// `kind = "publish"`: the sink: `measurements.jsonl`, `summary.json`, the console and Rerun.
#[derive(Debug)]
pub struct Publish;

impl NodeContract for Publish {
    fn kind(&self) -> &'static str {
        "publish"
    }

    fn check(&self, _cfg: &PipelineConfig, spec: &NodeSpec) -> Result<Ports, String> {
        let params: Params = spec.params()?;
        if !(params.print_every_s.is_finite() && params.print_every_s >= 0.0) {
            return Err(format!("print_every_s must be ≥ 0, got {}", params.print_every_s));
        }
        if let Some(dir) = params.truth_from.as_deref().filter(|d| !d.is_dir()) {
            return Err(format!("truth_from {:?} is not a folder", dir));
        }
        if params.alarm_command.first().is_some_and(String::is_empty) {
            return Err("alarm_command: the program's name is empty".into());
        }
        Ok(Ports::measurement_sink())
    }

    fn run(&self, ctx: NodeContext<'_>) -> Result<()> {
        run(ctx.cfg, ctx.spec, ctx.out, ctx.viz)
    }
}

pub fn run(cfg: &PipelineConfig, spec: &NodeSpec, out_dir: &Path, viz: &Viz) -> Result<()> {
    let params: Params = spec.params().map_err(|e| anyhow!(e))?;
    std::fs::create_dir_all(out_dir).with_context(|| format!("creating {}", out_dir.display()))?;
    let jsonl_path = out_dir.join("measurements.jsonl");
    // Started again by the launcher within a run: what is written stays, and the new lines follow.
    let restarted = plumb_runtime::env::restarts() > 0;
    let mut jsonl = LineFile::open(&jsonl_path, restarted)?;
    // The measurement service hands a new reader what is still in its history: those already
    // written before the restart are skipped by `seq` (fusion's numbers only grow), the rest are
    // the ones sent while this node was down.
    let written_up_to = if restarted { plumb_runtime::output::last_seq_written(&jsonl_path) } else { None };
    let mut skipped = 0u64;
    let camera_names: Vec<String> = cfg.rig.cameras.iter().map(|(n, _)| n.clone()).collect();
    // The truth of a replay is its dataset's; of a run on the simulator, the `truth.json` the
    // launcher wrote into the output folder.
    let truth = plumb_runtime::dataset::read_truth(params.truth_from.as_deref().unwrap_or(out_dir))?;
    let state_path = out_dir.join(STATE_FILE);
    let mut summary = match restarted.then(|| resume(&state_path, &jsonl_path)) {
        Some(Ok((summary, unwritten))) => {
            tracing::info!(node = %spec.name, "started again: counting on from {} measurements", summary.count());
            jsonl.unwritten = unwritten;
            summary
        }
        Some(Err(e)) => {
            tracing::warn!(node = %spec.name, "started again, and the counts so far are lost: {e}");
            Summary::new(camera_names.clone(), truth)
        }
        None => Summary::new(camera_names.clone(), truth),
    };
    let mut last_checkpoint = mono_ns();
    let mut finished = false;

    let node = ports::create_node::<ipc::Service>(cfg, &spec.name)?;
    let inlet = ports::message_inlet::<ipc::Service, PileMeasurement>(&node, names::MEASUREMENT, &cfg.qos)?;
    let print_every_ns = (params.print_every_s.max(0.05) * 1e9) as i64;
    let mut last_print = mono_ns();
    let mut since_print = 0u32;
    let mut error: Option<anyhow::Error> = None;
    let mut told = Told::default();
    let mut operator = operator::Operator::default();
    let mut horn = AlarmCommand::new(params.alarm_command.clone(), &spec.name);
    tracing::info!(node = %spec.name, "writing {}", jsonl_path.display());

    let step = || -> Result<Flow> {
        let mut latest = None;
        let r = inlet.for_each(|mut m| {
            if m.status == measurement_status::END_OF_STREAM || finished {
                finished = true;
                return;
            }
            if written_up_to.is_some_and(|seq| m.seq <= seq) {
                skipped += 1;
                return;
            }
            let start = mono_ns();
            // The publish stage is stamped before the line is formatted, so the line carries it.
            m.trace.push(Stage::Publish, NO_CAMERA, start, start);
            match serde_json::to_string(&summary::measurement_line(&m, &camera_names)) {
                Ok(line) => jsonl.write_line(line, &spec.name),
                Err(e) => error = Some(anyhow!("formatting a measurement line: {e}")),
            }
            if let Some(last) = m.trace.stamps.get_mut((m.trace.len as usize).saturating_sub(1)) {
                last.end_mono_ns = mono_ns();
            }
            summary.add(&m);
            let alarm = alarm_change(&m, &mut told);
            if let Some(raised) = alarm {
                let text = alarm_text(&m, raised, cfg.tolerance.inclination_deg);
                if raised {
                    tracing::warn!(node = %spec.name, seq = m.seq, "{text}");
                } else {
                    tracing::info!(node = %spec.name, seq = m.seq, "{text}");
                }
                horn.run(&m, raised);
            }
            log_measurement(viz, &m, &camera_names, &mut told, alarm);
            if viz.enabled() {
                let camera = camera_names.get(m.status_camera as usize).map(String::as_str);
                operator.log(viz, &m, measurement_status::name(m.status, camera));
            }
            since_print += 1;
            latest = Some(m);
        });
        r?;
        horn.reap();
        if skipped > 0 {
            tracing::info!(node = %spec.name, "started again: {skipped} measurements handed over again were written already (seq ≤ {})", written_up_to.unwrap_or(0));
            skipped = 0;
        }
        if let Some(e) = error.take() {
            return Err(e);
        }
        if finished {
            return Ok(Flow::Stop);
        }
        let now = mono_ns();
        if now - last_checkpoint >= CHECKPOINT_EVERY_NS {
            save_state(&state_path, jsonl.len, jsonl.unwritten, &summary);
            last_checkpoint = now;
        }
        if let Some(m) = latest.filter(|_| now - last_print >= print_every_ns) {
            let rate = f64::from(since_print) * 1e9 / (now - last_print) as f64;
            let camera = camera_names.get(m.status_camera as usize).map(String::as_str);
            let band = tolerance_band::name(m.tolerance).unwrap_or("-");
            let alarm = if m.flags & measurement_flags::ALARM != 0 { "  ALARM" } else { "" };
            plumb_runtime::outln!(
                "verticality {:>8.4}°  inclination {:>7.4}°  azimuth {:>6.1}° ±{:.1}°  σ {:.4}°  {:>4.1} Hz  {}  {band}{alarm}",
                m.verticality_deg,
                m.inclination_deg,
                m.azimuth_deg,
                m.azimuth_sigma_deg,
                m.sigma_deg,
                rate,
                measurement_status::name(m.status, camera)
            );
            last_print = now;
            since_print = 0;
        }
        Ok(Flow::Continue)
    };
    let result = plumb_runtime::serve(&[&inlet.listener], None, step);
    horn.finish();
    // Whatever ended the run, the summary is written.
    let path = out_dir.join("summary.json");
    let mut report = summary.to_file();
    report.unwritten_lines = (jsonl.unwritten > 0).then_some(jsonl.unwritten);
    if jsonl.unwritten > 0 {
        tracing::error!(node = %spec.name, "{} of {} measurement lines could not be written to {}", jsonl.unwritten, report.measurements, jsonl_path.display());
    }
    std::fs::write(&path, serde_json::to_string_pretty(&report)? + "\n")
        .with_context(|| format!("writing {}", path.display()))?;
    plumb_runtime::outln!("{}", summary.human());
    // The run is over for this node: the final counts are in summary.json.
    let _ = std::fs::remove_file(&state_path);
    tracing::info!(node = %spec.name, "wrote {} and {}", jsonl_path.display(), path.display());
    result
}

/// `alarm_command`: run on each change of the alarm, one at a time and in order (a horn relay
/// must get "cleared" after "raised", never both at once), never waited for on the measurement's
/// path: a change is queued, and the loop's later turns start the next when the last has ended.
struct AlarmCommand {
    argv: Vec<String>,
    node: String,
    queued: std::collections::VecDeque<Vec<(&'static str, String)>>,
    running: Option<(std::process::Child, std::time::Instant)>,
}

/// A command still running after this long is killed, so that a hung script does not hold
/// back the changes after it.
const ALARM_COMMAND_TIMEOUT: std::time::Duration = std::time::Duration::from_secs(10);

impl AlarmCommand {
    fn new(argv: Vec<String>, node: &str) -> Self {
        Self { argv, node: node.to_string(), queued: Default::default(), running: None }
    }

    fn run(&mut self, m: &PileMeasurement, raised: bool) {
        if self.argv.is_empty() {
            return;
        }
        self.queued.push_back(vec![
            ("PLUMB_ALARM", if raised { "raised" } else { "cleared" }.to_string()),
            ("PLUMB_SEQ", m.seq.to_string()),
            ("PLUMB_T_NS", m.t_ns.to_string()),
            ("PLUMB_INCLINATION_DEG", format!("{:.4}", m.inclination_deg)),
            ("PLUMB_AZIMUTH_DEG", format!("{:.2}", m.azimuth_deg)),
        ]);
        self.reap();
    }

    /// Collects the command that has ended (saying when it failed), kills one past its
    /// timeout, and starts the next change's.
    fn reap(&mut self) {
        if let Some((child, started)) = &mut self.running {
            match child.try_wait() {
                Ok(None) if started.elapsed() < ALARM_COMMAND_TIMEOUT => return,
                Ok(None) => {
                    tracing::warn!(node = %self.node, "alarm_command (pid {}) still running after {ALARM_COMMAND_TIMEOUT:?}: killed", child.id());
                    let _ = child.kill();
                    let _ = child.wait();
                }
                Ok(Some(status)) if !status.success() => {
                    tracing::warn!(node = %self.node, "alarm_command exited with {status}");
                }
                _ => {}
            }
            self.running = None;
        }
        let (Some(env), Some((program, args))) = (self.queued.pop_front(), self.argv.split_first()) else { return };
        let spawned =
            std::process::Command::new(program).args(args).envs(env).stdin(std::process::Stdio::null()).spawn();
        match spawned {
            Ok(child) => self.running = Some((child, std::time::Instant::now())),
            Err(e) => tracing::error!(node = %self.node, "alarm_command {program:?} could not be started: {e}"),
        }
    }

    /// At the end of the run: what is queued still runs, in order, for up to 5 s.
    fn finish(&mut self) {
        let deadline = std::time::Instant::now() + std::time::Duration::from_secs(5);
        while (self.running.is_some() || !self.queued.is_empty()) && std::time::Instant::now() < deadline {
            self.reap();
            std::thread::sleep(std::time::Duration::from_millis(10));
        }
        if let Some((c, _)) = &self.running {
            tracing::warn!(node = %self.node, "alarm_command (pid {}) still running at the end: left to finish on its own; {} changes not run", c.id(), self.queued.len());
        }
    }
}

/// Where publish keeps its counts while it runs (every 2 s), so that a publish started again
/// within the run goes on counting; removed when it ends.
const STATE_FILE: &str = "publish-state.json";
const CHECKPOINT_EVERY_NS: i64 = 2_000_000_000;

/// The saved counts: the summary, and how far into `measurements.jsonl` it had counted.
#[derive(Debug, Deserialize)]
struct State {
    offset: u64,
    unwritten: u64,
    summary: Summary,
}

/// Saves the counts whole or not at all (written beside, then renamed over the last).
fn save_state(path: &Path, offset: u64, unwritten: u64, summary: &Summary) {
    let text = serde_json::json!({ "offset": offset, "unwritten": unwritten, "summary": summary }).to_string();
    let tmp = path.with_extension("json.tmp");
    if let Err(e) = std::fs::write(&tmp, text).and_then(|()| std::fs::rename(&tmp, path)) {
        tracing::debug!("saving {}: {e}", path.display());
    }
}

/// The counts of the publish before this one: its last saved state, and the lines it wrote
/// after that (read back from `measurements.jsonl`).
fn resume(state: &Path, jsonl: &Path) -> Result<(Summary, u64)> {
    use std::io::Read;
    let text = std::fs::read_to_string(state).with_context(|| format!("{}", state.display()))?;
    let State { offset, unwritten, mut summary } =
        serde_json::from_str(&text).with_context(|| format!("{}", state.display()))?;
    let mut file = std::fs::File::open(jsonl).with_context(|| format!("{}", jsonl.display()))?;
    file.seek(std::io::SeekFrom::Start(offset))?;
    let mut rest = String::new();
    file.read_to_string(&mut rest).with_context(|| format!("{}", jsonl.display()))?;
    for line in rest.lines() {
        if let Ok(l) = serde_json::from_str::<plumb_runtime::output::MeasurementLine>(line) {
            summary.add_line(&l);
        }
    }
    Ok((summary, unwritten))
}

/// `measurements.jsonl`: each line written whole, or not at all and counted. A disk that is full
/// or gone read-only does not stop the measurement (the console and Rerun still get every one):
/// the error is reported once, with the path, each line that could not be written is counted
/// (into `summary.json`), and writing resumes by itself when the disk has room again.
struct LineFile {
    path: PathBuf,
    file: std::fs::File,
    /// The file's length after the last whole line: a line cut short is taken back to it.
    len: u64,
    unwritten: u64,
}

impl LineFile {
    fn open(path: &Path, append: bool) -> Result<Self> {
        let file = if append {
            std::fs::OpenOptions::new().append(true).create(true).open(path)
        } else {
            std::fs::File::create(path)
        }
        .with_context(|| format!("opening {}", path.display()))?;
        let len = file.metadata().map_or(0, |m| m.len());
        Ok(Self { path: path.to_path_buf(), file, len, unwritten: 0 })
    }

    fn write_line(&mut self, mut line: String, node: &str) {
        line.push('\n');
        match self.file.write_all(line.as_bytes()) {
            Ok(()) => self.len += line.len() as u64,
            Err(e) => {
                if self.unwritten == 0 {
                    tracing::error!(node = %node, "writing {}: {e}; measuring goes on (console, Rerun), and the lines not written are counted", self.path.display());
                }
                self.unwritten += 1;
                // Take back what part of the line went out, so the file holds whole lines only
                // (a device such as /dev/full has no length to go back to).
                if self.file.set_len(self.len).is_ok() {
                    let _ = self.file.seek(std::io::SeekFrom::Start(self.len));
                }
            }
        }
    }
}
