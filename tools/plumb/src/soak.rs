//! `plumb soak`: a pipeline at camera rate for a long time (30 minutes by default), sampled
//! every few seconds from outside: each process's memory (RSS) and open file descriptors, the
//! run's shared-memory segments and the measurements' rate, ok share and latency. Writes
//! `OUT/soak_processes.csv` and `OUT/soak_run.csv`, prints a line a minute and at the end what
//! grew. File descriptors and shared memory cannot grow in a healthy run (every port and
//! segment is made at start), so growth of either fails the soak; memory is reported as the
//! private part of each process's RSS and its slope (MiB per hour) after the warm-up, for a
//! person to judge (the rest of the RSS is shared memory, whose pages count as they are touched).

use anyhow::{bail, Context, Result};
use std::collections::BTreeMap;
use std::io::{Read, Seek, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitCode, Stdio};
use std::time::{Duration, Instant};

/// What the soak is asked to do.
#[derive(Debug, clap::Args)]
pub struct SoakArgs {
    /// The pipeline (default: ./pipeline.toml); its frame rate is set to --fps.
    pub pipeline: Option<PathBuf>,
    /// How long to run.
    #[arg(long, default_value_t = 30.0)]
    pub minutes: f64,
    /// How long to run, in seconds (instead of --minutes, for short runs).
    #[arg(long)]
    pub seconds: Option<f64>,
    /// Frames a second of every camera.
    #[arg(long, default_value_t = 30.0)]
    pub fps: f64,
    /// Seconds between samples.
    #[arg(long, default_value_t = 10.0)]
    pub every: f64,
    /// Keep Rerun's logging on (its .rrd files grow by megabytes a second at 30 fps).
    #[arg(long)]
    pub rerun: bool,
    /// Where the samples and the run's outputs go.
    #[arg(long, default_value = "out/soak")]
    pub out: PathBuf,
}

/// One process of the run at one sample.
#[derive(Debug, Clone)]
struct ProcSample {
    node: String,
    pid: u32,
    rss_kib: u64,
    /// The private part of the RSS: what a leak grows. The rest is mostly shared memory, whose
    /// pages count once a process first touches them (a frame slot of 8 MiB at a time, up to
    /// the segment's size).
    anon_kib: u64,
    fds: u64,
}

/// The run as a whole at one sample.
#[derive(Debug, Clone, Default)]
struct RunSample {
    t_s: f64,
    shm_segments: u64,
    shm_size_kib: u64,
    shm_kib: u64,
    measurements: u64,
    ok_in_window: u64,
    in_window: u64,
    rate_hz: f64,
    frame_to_out_p50_ms: f64,
    frame_to_out_p99_ms: f64,
}

/// The processes below `pid` (and itself), from /proc's children lists.
fn descendants(pid: u32) -> Vec<u32> {
    let mut out = vec![pid];
    let mut i = 0;
    while i < out.len() {
        let p = out[i];
        if let Ok(tasks) = std::fs::read_dir(format!("/proc/{p}/task")) {
            for t in tasks.flatten() {
                let text = std::fs::read_to_string(t.path().join("children")).unwrap_or_default();
                out.extend(text.split_whitespace().filter_map(|c| c.parse::<u32>().ok()));
            }
        }
        i += 1;
    }
    out
}

/// A process's node name (`--name X` on its command line), or "launcher" for the run itself.
fn node_name(pid: u32, launcher: u32) -> String {
    if pid == launcher {
        return "launcher".into();
    }
    let cmdline = std::fs::read(format!("/proc/{pid}/cmdline")).unwrap_or_default();
    let args: Vec<String> = cmdline.split(|b| *b == 0).map(|a| String::from_utf8_lossy(a).into_owned()).collect();
    match args.iter().position(|a| a == "--name") {
        Some(i) => args.get(i + 1).cloned().unwrap_or_default(),
        None => args.first().and_then(|a| Path::new(a).file_name()).map_or("?".into(), |n| n.to_string_lossy().into()),
    }
}

fn proc_sample(pid: u32, launcher: u32) -> Option<ProcSample> {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let kib = |key: &str| -> u64 {
        status
            .lines()
            .find_map(|l| l.strip_prefix(key))
            .and_then(|v| v.split_whitespace().next()?.parse().ok())
            .unwrap_or(0)
    };
    let fds = std::fs::read_dir(format!("/proc/{pid}/fd")).ok()?.count() as u64;
    Some(ProcSample { node: node_name(pid, launcher), pid, rss_kib: kib("VmRSS:"), anon_kib: kib("RssAnon:"), fds })
}

/// The run's shared-memory segments (the files under /dev/shm that carry its iceoryx2 prefix):
/// how many, their sizes and what of them is in use (a segment is sparse until written), KiB.
fn shm_usage(prefix: &str) -> (u64, u64, u64) {
    let Ok(entries) = std::fs::read_dir("/dev/shm") else { return (0, 0, 0) };
    entries.flatten().filter(|e| e.file_name().to_string_lossy().starts_with(prefix)).fold(
        (0, 0, 0),
        |(n, size, used), e| match e.metadata() {
            Ok(m) => (n + 1, size + m.len() / 1024, used + std::os::unix::fs::MetadataExt::blocks(&m) * 512 / 1024),
            Err(_) => (n, size, used),
        },
    )
}

/// Reads the lines added to `measurements.jsonl` since the last call.
#[derive(Debug, Default)]
struct Tail {
    offset: u64,
    partial: String,
    total: u64,
}

impl Tail {
    /// The new lines' count, ok count and `frame_to_out` latencies (ms).
    fn read(&mut self, path: &Path) -> (u64, u64, Vec<f64>) {
        let mut text = String::new();
        if let Ok(mut f) = std::fs::File::open(path) {
            if f.seek(std::io::SeekFrom::Start(self.offset)).is_ok() {
                let mut bytes = Vec::new();
                if f.read_to_end(&mut bytes).is_ok() {
                    self.offset += bytes.len() as u64;
                    text = String::from_utf8_lossy(&bytes).into_owned();
                }
            }
        }
        let text = std::mem::take(&mut self.partial) + &text;
        let (whole, rest) = text.rsplit_once('\n').unwrap_or(("", &text));
        self.partial = rest.to_string();
        let (mut n, mut ok, mut lat) = (0, 0, Vec::new());
        for line in whole.lines() {
            let Ok(v) = serde_json::from_str::<serde_json::Value>(line) else { continue };
            n += 1;
            ok += u64::from(v["status"] == "ok");
            if let Some(us) = v["latency_us"]["frame_to_out"].as_f64() {
                lat.push(us / 1e3);
            }
        }
        self.total += n;
        (n, ok, lat)
    }
}

/// The pipeline at `fps`, its logging off unless asked for, written where the run can read it.
fn soak_pipeline(args: &SoakArgs) -> Result<PathBuf> {
    let given = args.pipeline.clone().unwrap_or_else(|| PathBuf::from("pipeline.toml"));
    let text = std::fs::read_to_string(&given).with_context(|| format!("{}", given.display()))?;
    let mut table: toml::Table = toml::from_str(&text).with_context(|| format!("{}", given.display()))?;
    let Some(toml::Value::Table(pipeline)) = table.get_mut("pipeline") else {
        bail!("{}: no [pipeline] table", given.display());
    };
    pipeline.insert("frame_rate_hz".into(), toml::Value::Float(args.fps));
    if !args.rerun {
        let rerun = table.entry("rerun").or_insert_with(|| toml::Value::Table(toml::Table::new()));
        if let toml::Value::Table(r) = rerun {
            r.insert("enabled".into(), toml::Value::Boolean(false));
        }
    }
    // A rig file named relative to the pipeline stays found from the soak's folder.
    if let Some(toml::Value::Table(rig)) = table.get_mut("rig") {
        if let Some(toml::Value::String(file)) = rig.get("file") {
            let dir = given.parent().unwrap_or(Path::new("."));
            let abs = std::fs::canonicalize(dir.join(file)).with_context(|| format!("rig file {file}"))?;
            rig.insert("file".into(), toml::Value::String(abs.display().to_string()));
        }
    }
    std::fs::create_dir_all(&args.out).with_context(|| format!("creating {}", args.out.display()))?;
    let path = args.out.join("pipeline.toml");
    std::fs::write(&path, toml::to_string(&table)?).with_context(|| format!("writing {}", path.display()))?;
    Ok(path)
}

/// The least-squares slope of `(t_s, v)`, per hour.
fn slope_per_hour(points: &[(f64, f64)]) -> f64 {
    let n = points.len() as f64;
    if points.len() < 3 {
        return 0.0;
    }
    let (mt, mv) = (points.iter().map(|p| p.0).sum::<f64>() / n, points.iter().map(|p| p.1).sum::<f64>() / n);
    let (mut num, mut den) = (0.0, 0.0);
    for (t, v) in points {
        num += (t - mt) * (v - mv);
        den += (t - mt) * (t - mt);
    }
    if den > 0.0 {
        num / den * 3600.0
    } else {
        0.0
    }
}

pub fn run(args: SoakArgs) -> Result<ExitCode> {
    let seconds = args.seconds.unwrap_or(args.minutes * 60.0);
    if !(seconds.is_finite() && seconds > 0.0 && args.every.is_finite() && args.every > 0.0) {
        bail!("--minutes/--seconds and --every must be positive");
    }
    let pipeline = soak_pipeline(&args)?;
    let prefix = std::env::var(plumb_runtime::config::PREFIX_ENV)
        .unwrap_or_else(|_| format!("plumb_soak{}_", std::process::id()));
    let run_out = args.out.join("run");
    let log_path = args.out.join("run.log");
    let log = std::fs::File::create(&log_path).with_context(|| format!("creating {}", log_path.display()))?;
    let exe = std::env::current_exe().context("finding the plumb executable")?;
    let mut child: Child = Command::new(exe)
        .arg("run")
        .arg(&pipeline)
        .arg("--seconds")
        .arg(seconds.to_string())
        .arg("--out")
        .arg(&run_out)
        .env(plumb_runtime::config::PREFIX_ENV, &prefix)
        .stdin(Stdio::null())
        .stdout(log.try_clone()?)
        .stderr(log)
        .spawn()
        .context("starting plumb run")?;
    let launcher = child.id();
    plumb_runtime::outln!(
        "plumb soak: {} at {} fps for {seconds} s, a sample every {} s → {} (the run's log: {})",
        pipeline.display(),
        args.fps,
        args.every,
        args.out.display(),
        log_path.display()
    );
    let mut procs_csv = std::fs::File::create(args.out.join("soak_processes.csv"))?;
    writeln!(procs_csv, "t_s,node,pid,rss_kib,rss_anon_kib,fds")?;
    let mut run_csv = std::fs::File::create(args.out.join("soak_run.csv"))?;
    writeln!(
        run_csv,
        "t_s,shm_segments,shm_size_kib,shm_used_kib,measurements,ok_in_window,rate_hz,frame_to_out_p50_ms,frame_to_out_p99_ms"
    )?;
    let start = Instant::now();
    let mut tail = Tail::default();
    let mut history: Vec<(RunSample, Vec<ProcSample>)> = Vec::new();
    let mut last_print = -60.0;
    let status = loop {
        // Wait a sample's time, watching for the run's end.
        let due = start + Duration::from_secs_f64(args.every * (history.len() + 1) as f64);
        let mut ended = None;
        while Instant::now() < due {
            if let Some(s) = child.try_wait()? {
                ended = Some(s);
                break;
            }
            std::thread::sleep(Duration::from_millis(100));
        }
        if let Some(s) = ended {
            break s;
        }
        let t_s = start.elapsed().as_secs_f64();
        let procs: Vec<ProcSample> =
            descendants(launcher).into_iter().filter_map(|p| proc_sample(p, launcher)).collect();
        let (shm_segments, shm_size_kib, shm_kib) = shm_usage(&prefix);
        let (n, ok, mut lat) = tail.read(&run_out.join("measurements.jsonl"));
        lat.sort_by(f64::total_cmp);
        let q = |p: f64| plumb_model::stats::quantile(&lat, p);
        let window = history.last().map_or(t_s, |(r, _)| t_s - r.t_s);
        let sample = RunSample {
            t_s,
            shm_segments,
            shm_size_kib,
            shm_kib,
            measurements: tail.total,
            ok_in_window: ok,
            in_window: n,
            rate_hz: n as f64 / window.max(1e-3),
            frame_to_out_p50_ms: q(0.5),
            frame_to_out_p99_ms: q(0.99),
        };
        for p in &procs {
            writeln!(procs_csv, "{t_s:.1},{},{},{},{},{}", p.node, p.pid, p.rss_kib, p.anon_kib, p.fds)?;
        }
        writeln!(
            run_csv,
            "{t_s:.1},{},{},{},{},{},{:.2},{:.3},{:.3}",
            sample.shm_segments,
            sample.shm_size_kib,
            sample.shm_kib,
            sample.measurements,
            sample.ok_in_window,
            sample.rate_hz,
            sample.frame_to_out_p50_ms,
            sample.frame_to_out_p99_ms
        )?;
        if t_s - last_print >= 60.0 || args.every >= 60.0 {
            let rss: u64 = procs.iter().map(|p| p.rss_kib).sum();
            let fds: u64 = procs.iter().map(|p| p.fds).sum();
            plumb_runtime::outln!(
                "t {t_s:>6.0} s  {:>7} measurements  {:>5.1} Hz  ok {:>5.1}%  frame_to_out p50 {:>6.2} ms p99 {:>6.2} ms  RSS {:>7.1} MiB  fds {fds}  shm {shm_segments} ({:.1} MiB)",
                sample.measurements,
                sample.rate_hz,
                100.0 * ok as f64 / n.max(1) as f64,
                sample.frame_to_out_p50_ms,
                sample.frame_to_out_p99_ms,
                rss as f64 / 1024.0,
                shm_kib as f64 / 1024.0
            );
            last_print = t_s;
        }
        history.push((sample, procs));
    };
    let verdict = growth(&history, seconds);
    plumb_runtime::outln!("{}", verdict.table);
    let summary = std::fs::read_to_string(run_out.join("summary.json")).ok();
    if let Some(s) = summary.as_deref().and_then(|t| serde_json::from_str::<serde_json::Value>(t).ok()) {
        let ms =
            |q: &str| s["latency_us"]["frame_to_out"][q].as_f64().map_or("-".into(), |us| format!("{:.2}", us / 1e3));
        plumb_runtime::outln!(
            "the run: {} measurements, {} ok; frame_to_out p50 {} ms, p99 {} ms",
            s["measurements"],
            s["by_status"]["ok"],
            ms("p50_us"),
            ms("p99_us")
        );
    }
    if !status.success() {
        eprintln!("plumb soak: the run failed ({status}); see {}", log_path.display());
        return Ok(ExitCode::FAILURE);
    }
    if !verdict.grew.is_empty() {
        for g in &verdict.grew {
            eprintln!("plumb soak: {g}");
        }
        return Ok(ExitCode::FAILURE);
    }
    Ok(ExitCode::SUCCESS)
}

/// What grew after the warm-up (the first fifth of the run, at most a minute).
struct Verdict {
    table: String,
    /// Growth that a healthy run cannot show: descriptors, shared memory.
    grew: Vec<String>,
}

fn growth(history: &[(RunSample, Vec<ProcSample>)], seconds: f64) -> Verdict {
    let warm_s = (seconds / 5.0).min(60.0);
    let after: Vec<&(RunSample, Vec<ProcSample>)> = history.iter().filter(|(r, _)| r.t_s >= warm_s).collect();
    let mut grew = Vec::new();
    let mut table = format!(
        "{:<14} {:>9} {:>9} {:>11} {:>11} {:>12} {:>8} {:>8}",
        "process", "RSS warm", "RSS end", "private warm", "private end", "private MiB/h", "fds warm", "fds end"
    );
    let (Some(first), Some(last)) = (after.first(), after.last()) else {
        table.push_str("\n(no sample after the warm-up: run longer)");
        return Verdict { table, grew: vec!["no sample after the warm-up".into()] };
    };
    let mut by_node: BTreeMap<&str, Vec<(f64, &ProcSample)>> = BTreeMap::new();
    for (r, procs) in &after {
        for p in procs {
            by_node.entry(p.node.as_str()).or_default().push((r.t_s, p));
        }
    }
    let mib = |kib: u64| kib as f64 / 1024.0;
    for (node, samples) in &by_node {
        let (Some((_, w)), Some((_, e))) = (samples.first(), samples.last()) else { continue };
        // Only one process's life: a restarted node starts its own line of growth.
        let life: Vec<(f64, f64)> =
            samples.iter().filter(|(_, p)| p.pid == e.pid).map(|(t, p)| (*t, mib(p.anon_kib))).collect();
        table.push_str(&format!(
            "\n{node:<14} {:>9.1} {:>9.1} {:>11.1} {:>11.1} {:>12.2} {:>8} {:>8}",
            mib(w.rss_kib),
            mib(e.rss_kib),
            mib(w.anon_kib),
            mib(e.anon_kib),
            slope_per_hour(&life),
            w.fds,
            e.fds
        ));
        if e.pid == w.pid && e.fds > w.fds + 2 {
            grew.push(format!("{node}: open file descriptors grew from {} to {}", w.fds, e.fds));
        }
    }
    let (r0, r1) = (&first.0, &last.0);
    table.push_str(&format!(
        "\nshared memory: {} segments of {:.1} MiB ({:.1} MiB in use) after the warm-up; {} segments of {:.1} MiB ({:.1} MiB in use) at the end",
        r0.shm_segments,
        mib(r0.shm_size_kib),
        mib(r0.shm_kib),
        r1.shm_segments,
        mib(r1.shm_size_kib),
        mib(r1.shm_kib)
    ));
    let rates: Vec<f64> = after.iter().map(|(r, _)| r.rate_hz).collect();
    let p99s: Vec<f64> = after.iter().map(|(r, _)| r.frame_to_out_p99_ms).filter(|v| v.is_finite()).collect();
    let ok: u64 = after.iter().map(|(r, _)| r.ok_in_window).sum();
    let n: u64 = after.iter().map(|(r, _)| r.in_window).sum();
    table.push_str(&format!(
        "\nmeasurements: {} in all; after the warm-up {:.1}–{:.1} Hz per sample, {:.2}% ok, frame_to_out p99 per sample {:.2}–{:.2} ms",
        r1.measurements,
        rates.iter().copied().fold(f64::INFINITY, f64::min),
        rates.iter().copied().fold(0.0, f64::max),
        100.0 * ok as f64 / n.max(1) as f64,
        p99s.iter().copied().fold(f64::INFINITY, f64::min),
        p99s.iter().copied().fold(0.0, f64::max)
    ));
    if r1.shm_segments > r0.shm_segments {
        grew.push(format!("shared-memory segments grew from {} to {}", r0.shm_segments, r1.shm_segments));
    }
    // Segments are sized at creation; their pages fill in as sample slots are first used
    // (bounded by the sizes), but the sizes themselves cannot grow.
    if r1.shm_size_kib > r0.shm_size_kib {
        grew.push(format!(
            "shared-memory segments grew from {:.1} to {:.1} MiB",
            mib(r0.shm_size_kib),
            mib(r1.shm_size_kib)
        ));
    }
    Verdict { table, grew }
}
