//! GigE Vision on loopback, as a user meets it: two of Aravis's fake cameras
//! (`arv-fake-gv-camera-0.8`, Debian's `aravis-tools`) on 127.0.0.1 and 127.0.0.2, opened by
//! address (never discovered), stream through the real protocol into the pipeline; a camera
//! that is not there fails the run in one line; a camera that goes away is reopened when it
//! comes back, and the frames in between are flagged.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)] // test code: a failed unwrap is a failed test

mod util;

use std::process::{Child, Command, Stdio};
use std::sync::Mutex;
use std::time::Duration;
use util::*;

/// The fake cameras listen on fixed addresses and ports: one test at a time.
static SERIAL: Mutex<()> = Mutex::new(());

const FAKE: &str = "arv-fake-gv-camera-0.8";

/// A fake GigE Vision camera serving 512×512 Mono8 on `ip`; killed when dropped.
struct FakeCamera(Child);

impl FakeCamera {
    fn start(ip: &str, serial: &str) -> Self {
        let child = Command::new(FAKE)
            .args(["-i", ip, "-s", serial])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap_or_else(|e| panic!("{FAKE} (apt-get install aravis-tools, or tools/setup.sh --deps-only): {e}"));
        // It answers once its sockets are bound: asked as the camera node asks, by unicast.
        assert!(answers_within(ip, Duration::from_secs(10)), "{FAKE} on {ip} does not answer");
        Self(child)
    }
}

/// Whether a GigE Vision camera at `ip` acknowledges a unicast discovery command (GVCP) within
/// `timeout`, asking every 100 ms.
fn answers_within(ip: &str, timeout: Duration) -> bool {
    let socket = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    socket.set_read_timeout(Some(Duration::from_millis(100))).unwrap();
    let deadline = std::time::Instant::now() + timeout;
    let mut ack = [0u8; 512];
    while std::time::Instant::now() < deadline {
        // GVCP: key 0x42, flags (acknowledge), DISCOVERY_CMD, no payload, request id 1.
        let _ = socket.send_to(&[0x42, 0x01, 0x00, 0x02, 0x00, 0x00, 0x00, 0x01], (ip, 3956));
        if matches!(socket.recv_from(&mut ack), Ok((n, _)) if n >= 8 && ack[2..4] == [0x00, 0x03]) {
            return true;
        }
    }
    false
}

impl Drop for FakeCamera {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// 127.0.0.2 on `lo` for the second camera (the fake camera serves only an interface's
/// address); removed again when dropped if this test added it.
struct SecondAddress(bool);

impl SecondAddress {
    fn ensure() -> Self {
        let shown = Command::new("ip").args(["-4", "addr", "show", "dev", "lo"]).output().unwrap();
        if String::from_utf8_lossy(&shown.stdout).contains("127.0.0.2/") {
            return Self(false);
        }
        let added = Command::new("ip").args(["addr", "add", "127.0.0.2/8", "dev", "lo"]).status().unwrap();
        assert!(
            added.success(),
            "the second fake camera needs 127.0.0.2 on lo: ip addr add 127.0.0.2/8 dev lo (as root)"
        );
        Self(true)
    }
}

impl Drop for SecondAddress {
    fn drop(&mut self) {
        if self.0 {
            let _ = Command::new("ip").args(["addr", "del", "127.0.0.2/8", "dev", "lo"]).status();
        }
    }
}

/// The default pipeline with 512×512 cameras read from GigE Vision cameras at these addresses.
fn pipeline(sb: &Sandbox, devices: [&str; 2]) -> std::path::PathBuf {
    let mut s = std::fs::read_to_string(repo().join("pipeline.toml")).unwrap();
    for (from, to) in [
        (
            "width = 2048\nheight = 4096\nfx = 7360.27\nfy = 7359.57\ncx = 1043.91\ncy = 2071.70",
            "width = 512\nheight = 512\nfx = 1800.0\nfy = 1800.0\ncx = 256.0\ncy = 256.0",
        ),
        (
            "camera = \"left\"\nsource = \"sim\"",
            &format!("camera = \"left\"\nsource = \"aravis\"\ndevice = \"{}\"", devices[0]),
        ),
        (
            "camera = \"right\"\nsource = \"sim\"",
            &format!("camera = \"right\"\nsource = \"aravis\"\ndevice = \"{}\"", devices[1]),
        ),
        ("frame_rate_hz = 10.0", "frame_rate_hz = 25.0"),
    ] {
        assert!(s.contains(from), "pipeline.toml changed: {from}");
        s = s.replace(from, to);
    }
    let path = sb.dir.path().join("gige.toml");
    std::fs::write(&path, s).unwrap();
    path
}

/// "stopped after N frames (F flagged); stream: C completed, X failed" of a camera node.
fn camera_counts(err: &str, node: &str) -> (u64, u64, u64) {
    let line = err
        .lines()
        .find(|l| l.contains(&format!("node={node}")) && l.contains("stopped after"))
        .unwrap_or_else(|| panic!("{node} did not say how it stopped: {err}"));
    let num = |after: &str| -> u64 {
        let i = line.find(after).unwrap_or_else(|| panic!("{after:?} in {line}")) + after.len();
        line[i..].split(|c: char| !c.is_ascii_digit()).next().unwrap().parse().unwrap()
    };
    (num("stopped after "), num("frames ("), num("stream: "))
}

#[test]
fn two_cameras_over_gige_vision() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let _address = SecondAddress::ensure();
    let (_a, _b) = (FakeCamera::start("127.0.0.1", "PLUMB-L"), FakeCamera::start("127.0.0.2", "PLUMB-R"));
    let sb = Sandbox::new("gige");
    let path = pipeline(&sb, ["127.0.0.1", "127.0.0.2"]);
    let (status, _, err) = run_to_end(
        sb.command().arg("run").arg(&path).args(["--seconds", "3", "--no-rerun", "--out"]).arg(sb.out()),
        Duration::from_secs(120),
    );
    assert!(status.success(), "{err}");
    for node in ["camera-left", "camera-right"] {
        let (sent, flagged, completed) = camera_counts(&err, node);
        // UDP on a loaded host may lose a frame's packets now and then: such a frame is sent
        // flagged, not as a frame, and is rare.
        let lines: Vec<&str> = err.lines().filter(|l| l.contains(node)).collect();
        assert!(
            sent >= 25 && flagged <= 2 && completed >= sent,
            "{node}: {sent} sent, {flagged} flagged, {completed} completed: {lines:#?}"
        );
    }
    // The fake cameras' frames are a test pattern, not a pile: every camera's frames reached
    // its extractor, which found no pile in them.
    let lines = read_jsonl(&sb.out().join("measurements.jsonl"));
    assert!(lines.len() >= 25, "{} measurements", lines.len());
    assert!(lines.iter().any(|l| l["status"].as_str().unwrap().starts_with("pile_not_found")), "{lines:?}");
    let summary = read_summary(&sb.out());
    for cam in ["left", "right"] {
        assert!(summary["frames"][cam]["in_measurements"].as_u64().unwrap() >= 20, "{summary}");
    }
    // Exposure times come from the cameras' clocks: increasing, 40 ms apart at the fake's 25 fps.
    let t: Vec<i64> = lines.iter().map(|l| l["t_ns"].as_i64().unwrap()).collect();
    assert!(t.windows(2).all(|w| w[1] >= w[0]), "{t:?}");
    assert!(sb.leftovers().is_empty(), "shared memory left behind: {:?}", sb.leftovers());

    // A camera that is not there: one clear line, and the run fails.
    let path = pipeline(&sb, ["127.0.0.1", "127.0.0.9"]);
    let (status, _, err) = run_to_end(
        sb.command()
            .arg("run")
            .arg(&path)
            .args(["--seconds", "3", "--no-rerun", "--out"])
            .arg(sb.dir.path().join("out2")),
        Duration::from_secs(120),
    );
    assert!(!status.success(), "{err}");
    assert!(err.contains("camera right: no GigE Vision camera answers at 127.0.0.9"), "{err}");
}

#[test]
fn a_camera_that_goes_away_is_reopened_and_its_gap_flagged() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let _address = SecondAddress::ensure();
    let _left = FakeCamera::start("127.0.0.1", "PLUMB-L");
    let right = FakeCamera::start("127.0.0.2", "PLUMB-R");
    let sb = Sandbox::new("gigegone");
    let path = pipeline(&sb, ["127.0.0.1", "127.0.0.2"]);
    let mut child = sb
        .command()
        .arg("run")
        .arg(&path)
        .args(["--seconds", "10", "--no-rerun", "--out"])
        .arg(sb.out())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let stderr = child.stderr.take().unwrap();
    // The run's log, and word once the right camera streams (its start-up varies with the host).
    let (streaming_tx, streaming) = std::sync::mpsc::channel();
    let reader = std::thread::spawn(move || {
        use std::io::BufRead;
        let mut all = String::new();
        for line in std::io::BufReader::new(stderr).lines().map_while(Result::ok) {
            if line.contains("frames from the camera at 127.0.0.2") {
                let _ = streaming_tx.send(());
            }
            all.push_str(&line);
            all.push('\n');
        }
        all
    });
    // The cable is pulled 2 s after the camera streams, and plugged back 3 s later.
    streaming.recv_timeout(Duration::from_secs(60)).expect("camera right never streamed");
    std::thread::sleep(Duration::from_secs(2));
    drop(right); // the fake camera is killed as it is dropped
    std::thread::sleep(Duration::from_secs(3));
    let right = FakeCamera::start("127.0.0.2", "PLUMB-R");
    let status = wait_with(&mut child, Duration::from_secs(120), |_| {});
    let err = reader.join().unwrap();
    drop(right);
    assert!(status.success(), "{err}");
    assert!(err.contains("camera right at 127.0.0.2 sent nothing for 2 s: reopening it"), "{err}");
    assert!(err.contains("camera right is back"), "{err}");
    let (sent, flagged, _) = camera_counts(&err, "camera-right");
    assert!(flagged > 0 && sent > 0, "camera-right: {sent} sent, {flagged} flagged");
    // Its frames were paired again after it came back: the last measurements have both.
    let lines = read_jsonl(&sb.out().join("measurements.jsonl"));
    let last = &lines[lines.len().saturating_sub(10)..];
    assert!(last.iter().all(|l| !l["status"].as_str().unwrap().ends_with(":right")), "{last:?}");
    assert!(sb.leftovers().is_empty(), "shared memory left behind: {:?}", sb.leftovers());
}

/// `plumb sim gige`: one camera of a dataset served by Aravis's fake camera in that process, at
/// `ip`; killed when dropped.
struct ServedCamera(Child);

impl ServedCamera {
    fn start(ds: &std::path::Path, camera: &str, ip: &str) -> Self {
        use std::io::BufRead;
        let mut child = Command::new(plumb())
            .args(["sim", "gige"])
            .arg(ds)
            .args(["--camera", camera, "--address", ip])
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .unwrap();
        // It prints once the camera answers.
        let mut line = String::new();
        std::io::BufReader::new(child.stdout.take().unwrap()).read_line(&mut line).unwrap();
        assert!(line.starts_with("serving"), "plumb sim gige: {line:?}");
        Self(child)
    }
}

impl Drop for ServedCamera {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

#[test]
fn a_pile_is_measured_through_gige_vision() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let _address = SecondAddress::ensure();
    let sb = Sandbox::new("gigepile");
    let scene = small_scene(&sb);
    let ds = sim_record(&sb, "ds", &scene, &["--seconds", "1.0", "--rate", "10"]);
    let (_l, _r) = (ServedCamera::start(&ds, "left", "127.0.0.1"), ServedCamera::start(&ds, "right", "127.0.0.2"));
    let sources = ["\"aravis\"\ndevice = \"127.0.0.1\"", "\"aravis\"\ndevice = \"127.0.0.2\""];
    let path = pipeline_with_sources(&sb, "gige.toml", sources, 10.0, &ds);
    let (err, _) = run_live_and_check(&sb, &path, &scene, "5", 30);
    for node in ["camera-left", "camera-right"] {
        let (sent, flagged, _) = camera_counts(&err, node);
        // (As in `two_cameras_over_gige_vision`: a rare frame may lose packets on a busy host.)
        let lines: Vec<&str> = err.lines().filter(|l| l.contains(node)).collect();
        assert!(sent >= 30 && flagged <= 2, "{node}: {sent} sent, {flagged} flagged: {lines:#?}");
    }
}

#[test]
fn a_line_triggered_camera_waits_for_its_line_and_ptp_is_asked_for() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let _address = SecondAddress::ensure();
    let (_a, _b) = (FakeCamera::start("127.0.0.1", "PLUMB-L"), FakeCamera::start("127.0.0.2", "PLUMB-R"));
    let sb = Sandbox::new("gigeline");
    let path = pipeline(&sb, ["127.0.0.1", "127.0.0.2"]);
    let with = |key: &str| {
        let s = std::fs::read_to_string(&path)
            .unwrap()
            .replace("device = \"127.0.0.1\"", &format!("device = \"127.0.0.1\"\n{key}"));
        let p = sb.dir.path().join("line.toml");
        std::fs::write(&p, s).unwrap();
        p
    };
    // Nothing drives the fake camera's Line0: it sends no frame, and each slot is flagged.
    let (status, _, err) = run_to_end(
        sb.command()
            .arg("run")
            .arg(with("trigger = \"line0\""))
            .args(["--seconds", "3", "--no-rerun", "--out"])
            .arg(sb.out()),
        Duration::from_secs(120),
    );
    assert!(status.success(), "{err}");
    assert!(err.contains("(Line(0) trigger"), "{err}");
    let (sent, flagged, _) = camera_counts(&err, "camera-left");
    assert!(sent == 0 && flagged > 0, "camera-left: {sent} sent, {flagged} flagged");
    // PTP asked of a camera that has none: one line.
    let (status, _, err) = run_to_end(
        sb.command()
            .arg("run")
            .arg(with("ptp = true"))
            .args(["--seconds", "3", "--no-rerun", "--out"])
            .arg(sb.dir.path().join("o2")),
        Duration::from_secs(120),
    );
    assert!(!status.success(), "{err}");
    assert!(err.contains("ptp = true, but it has no PtpEnable or GevIEEE1588"), "{err}");
}
