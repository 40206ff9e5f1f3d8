//! Helpers for tests that spawn the real `plumb` binary: each run gets its own iceoryx2 prefix
//! and temp dir, a watchdog, and is checked for shared memory left behind.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)] // test code: a failed unwrap is a failed test
#![allow(dead_code)] // each test crate uses part of the helpers

use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::Mutex;
use std::time::{Duration, Instant};

/// Pipelines use both cores; run them one at a time.
pub static SERIAL: Mutex<()> = Mutex::new(());

/// The camera and look of the tests' small scenes (a scene file's `[camera]` and `[look]`
/// tables): 1024×1536 frames of an orange pile over a textured sea, light noise and blur.
pub const SMALL_CAMERA_AND_LOOK: &str = r#"
[camera]
width = 1024
height = 1536
fx = 3000.0
fy = 3000.0
cx = 512.0
cy = 768.0
[look]
paint = "orange"
ambient = 0.5
sky = 200.0
sea = 60.0
sea_texture = 10.0
noise_sigma = 1.5
blur_sigma_px = 0.8
"#;

pub fn plumb() -> PathBuf {
    PathBuf::from(env!("CARGO_BIN_EXE_plumb"))
}

pub fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// One isolated run: a unique iceoryx2 prefix and a temp dir.
pub struct Sandbox {
    pub prefix: String,
    pub dir: tempfile::TempDir,
}

impl Sandbox {
    pub fn new(tag: &str) -> Self {
        let nanos =
            std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_nanos()).unwrap_or(0);
        Self {
            prefix: format!("plumbtest_{tag}_{}_{}_", std::process::id(), nanos % 1_000_000_000),
            dir: tempfile::tempdir().unwrap(),
        }
    }

    pub fn out(&self) -> PathBuf {
        self.dir.path().join("out")
    }

    pub fn command(&self) -> Command {
        let mut c = Command::new(plumb());
        c.env("PLUMB_IOX_PREFIX", &self.prefix).current_dir(self.dir.path()).stdin(Stdio::null());
        c
    }

    /// `plumb run PIPELINE --seconds S --no-rerun --out OUT`, started with both pipes taken, for
    /// a test that acts on the run while it goes.
    pub fn spawn_run(&self, pipeline: &Path, seconds: &str) -> Child {
        self.command()
            .arg("run")
            .arg(pipeline)
            .args(["--seconds", seconds, "--no-rerun", "--out"])
            .arg(self.out())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap()
    }

    /// Files of this run's prefix left in /dev/shm or under iceoryx2's root.
    pub fn leftovers(&self) -> Vec<String> {
        let mut found = Vec::new();
        for dir in ["/dev/shm", "/tmp/iceoryx2", "/tmp/iceoryx2/nodes", "/tmp/iceoryx2/services"] {
            if let Ok(entries) = std::fs::read_dir(dir) {
                for e in entries.flatten() {
                    let name = e.file_name().to_string_lossy().to_string();
                    if name.contains(&self.prefix) {
                        found.push(format!("{dir}/{name}"));
                    }
                    // Node directories are named by id; their files carry the prefix.
                    if let Ok(inner) = std::fs::read_dir(e.path()) {
                        for f in inner.flatten() {
                            if f.file_name().to_string_lossy().contains(&self.prefix) {
                                found.push(format!("{dir}/{name}/{}", f.file_name().to_string_lossy()));
                            }
                        }
                    }
                }
            }
        }
        found
    }
}

/// The pids of the children of `pid` (from /proc).
pub fn children_of(pid: u32) -> Vec<(u32, String)> {
    let mut out = Vec::new();
    let Ok(entries) = std::fs::read_dir("/proc") else { return out };
    for e in entries.flatten() {
        let Ok(child) = e.file_name().to_string_lossy().parse::<u32>() else { continue };
        let Ok(stat) = std::fs::read_to_string(format!("/proc/{child}/stat")) else { continue };
        // The ppid is the 2nd field after the ")" that closes the command name.
        let Some(rest) = stat.rfind(')').map(|i| &stat[i + 1..]) else { continue };
        let ppid = rest.split_whitespace().nth(1).and_then(|p| p.parse::<u32>().ok());
        if ppid == Some(pid) {
            let cmd = std::fs::read(format!("/proc/{child}/cmdline")).unwrap_or_default();
            let cmd = String::from_utf8_lossy(&cmd).replace('\0', " ");
            out.push((child, cmd));
        }
    }
    out
}

/// Waits for a child with a watchdog (a hung run fails the test instead of hanging CI), calling
/// `each` while it runs.
pub fn wait_with(child: &mut Child, watchdog: Duration, mut each: impl FnMut(&Child)) -> ExitStatus {
    let start = Instant::now();
    loop {
        if let Some(s) = child.try_wait().unwrap() {
            return s;
        }
        if start.elapsed() > watchdog {
            let _ = child.kill();
            panic!("watchdog: the run did not end within {watchdog:?}");
        }
        each(child);
        std::thread::sleep(Duration::from_millis(100));
    }
}

/// Runs a command to its end under a watchdog; its exit status, stdout and stderr.
pub fn run_to_end(cmd: &mut Command, watchdog: Duration) -> (ExitStatus, String, String) {
    let mut child = cmd.stdout(Stdio::piped()).stderr(Stdio::piped()).spawn().unwrap();
    // Read both pipes while it runs, so a chatty child never blocks on a full pipe.
    let out = child.stdout.take().map(|o| std::thread::spawn(move || std::io::read_to_string(o).unwrap_or_default()));
    let err = child.stderr.take().map(|e| std::thread::spawn(move || std::io::read_to_string(e).unwrap_or_default()));
    let status = wait_with(&mut child, watchdog, |_| {});
    let join = |h: Option<std::thread::JoinHandle<String>>| h.map(|h| h.join().unwrap_or_default()).unwrap_or_default();
    (status, join(out), join(err))
}

/// `plumb sim record` of `scene` into the sandbox's folder `name`, with more `args`
/// (`--seconds`, `--attitude-log`, ...); the test fails with the tool's stderr if it does.
pub fn sim_record(sb: &Sandbox, name: &str, scene: &Path, args: &[&str]) -> PathBuf {
    let ds = sb.dir.path().join(name);
    let out = sb.command().args(["sim", "record"]).arg(&ds).arg("--scene").arg(scene).args(args).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    ds
}

/// The lines of a `measurements.jsonl`, each checked against the format's serde type (every
/// key known, every type right) and given back as JSON for the test to look into.
pub fn read_jsonl(path: &Path) -> Vec<serde_json::Value> {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    text.lines()
        .map(|l| {
            let typed: plumb_runtime::output::MeasurementLine =
                serde_json::from_str(l).unwrap_or_else(|e| panic!("not a measurement line: {e}: {l}"));
            let back = serde_json::to_value(&typed).unwrap();
            let v: serde_json::Value = serde_json::from_str(l).unwrap();
            assert_eq!(back, v, "the line reads back to itself");
            v
        })
        .collect()
}

/// A run's `summary.json`, checked against the format's serde type.
pub fn read_summary(out: &Path) -> serde_json::Value {
    let path = out.join("summary.json");
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let _typed: plumb_runtime::output::SummaryFile =
        serde_json::from_str(&text).unwrap_or_else(|e| panic!("not a summary: {e}: {text}"));
    serde_json::from_str(&text).unwrap()
}

pub fn send_signal(pid: u32, signal: i32) {
    let status = Command::new("kill").arg(format!("-{signal}")).arg(pid.to_string()).status().unwrap();
    assert!(status.success());
}

/// A `[[node]]` table of `kind = "exec"`: the executable and the services it reads and writes.
pub fn exec_node(name: &str, exec: &str, inputs: &[&str], outputs: &[&str]) -> toml::Value {
    let list = |s: &[&str]| toml::Value::from(s.iter().map(|s| toml::Value::from(*s)).collect::<Vec<_>>());
    let mut n = toml::Table::new();
    n.insert("name".into(), name.into());
    n.insert("kind".into(), "exec".into());
    n.insert("exec".into(), exec.into());
    n.insert("inputs".into(), list(inputs));
    n.insert("outputs".into(), list(outputs));
    toml::Value::Table(n)
}

/// The default pipeline with its two camera nodes reading `sources` (the lines after
/// `source = `, e.g. `"rtsp"\nurl = "rtsp://…"`), at `rate_hz`, pairing frames within half a
/// period (cameras that are not triggered together), and publish comparing with the truth of
/// the dataset `truth_from`; run it with `--scene` of the scene the dataset was recorded from.
pub fn pipeline_with_sources(sb: &Sandbox, name: &str, sources: [&str; 2], rate_hz: f64, truth_from: &Path) -> PathBuf {
    let mut s = std::fs::read_to_string(repo().join("pipeline.toml")).unwrap();
    for (from, to) in [
        ("camera = \"left\"\nsource = \"sim\"", format!("camera = \"left\"\nsource = {}", sources[0])),
        ("camera = \"right\"\nsource = \"sim\"", format!("camera = \"right\"\nsource = {}", sources[1])),
        ("frame_rate_hz = 10.0", format!("frame_rate_hz = {rate_hz:.1}")),
        ("pair_tolerance_ms = 20.0", format!("pair_tolerance_ms = {:.1}", 500.0 / rate_hz)),
        ("kind = \"publish\"", format!("kind = \"publish\"\ntruth_from = {:?}", truth_from.display().to_string())),
    ] {
        assert!(s.contains(from), "pipeline.toml changed: {from}");
        s = s.replace(from, &to);
    }
    let path = sb.dir.path().join(name);
    std::fs::write(&path, s).unwrap();
    path
}

/// A small still scene (1024×1536), quick to record, serve and stream, written into the sandbox.
pub fn small_scene(sb: &Sandbox) -> PathBuf {
    let path = sb.dir.path().join("small.toml");
    let scene = "pile_diameter_mm = 5000.0\npile_top_mm = 25000.0\ninclination_deg = 0.5\nazimuth_deg = 40.0\n\
                 [layout]\ndistance_s_mm = 30000.0\naxis_angle_deg = 90.0\n";
    std::fs::write(&path, format!("{scene}{SMALL_CAMERA_AND_LOOK}")).unwrap();
    path
}

/// Runs `pipeline` live for `seconds` on `scene` (its attitude and rig); checks that it ends
/// well, that at least `min_ok` pairs are ok, within 0.01° of the truth, and that no shared
/// memory is left; gives back the run's stderr and its lines.
pub fn run_live_and_check(
    sb: &Sandbox,
    pipeline: &Path,
    scene: &Path,
    seconds: &str,
    min_ok: usize,
) -> (String, Vec<serde_json::Value>) {
    let (status, _, err) = run_to_end(
        sb.command()
            .arg("run")
            .arg(pipeline)
            .arg("--scene")
            .arg(scene)
            .args(["--seconds", seconds, "--no-rerun", "--out"])
            .arg(sb.out()),
        Duration::from_secs(120),
    );
    assert!(status.success(), "{err}");
    let lines = read_jsonl(&sb.out().join("measurements.jsonl"));
    let ok = lines.iter().filter(|l| l["status"] == "ok").count();
    assert!(ok >= min_ok, "{ok} ok of {}: {lines:?}", lines.len());
    let summary = read_summary(&sb.out());
    let max_v = summary["error"]["verticality_deg"]["max_abs"].as_f64().unwrap();
    assert!(max_v <= 0.01, "max verticality error {max_v}");
    assert!(sb.leftovers().is_empty(), "shared memory left behind: {:?}", sb.leftovers());
    (err, lines)
}
