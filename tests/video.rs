//! Video sources as a user meets them: a recorded scene encoded as video files (`plumb video`)
//! and replayed from them, each frame exposed at its presentation time, measuring as the
//! recording's own files do; and an RTSP stream
//! served from 127.0.0.1 by gst-rtsp-server (`tools/rtsp-serve.py`), measured live.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)] // test code: a failed unwrap is a failed test

mod util;

use std::io::BufRead;
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::Duration;
use util::*;

/// The `t_ns` of a camera's frames in a dataset's frames.csv.
fn frame_times(ds: &Path, camera: &str) -> Vec<i64> {
    std::fs::read_to_string(ds.join("frames.csv"))
        .unwrap()
        .lines()
        .skip(1)
        .filter_map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            (f.get(1) == Some(&camera)).then(|| f[0].parse().unwrap())
        })
        .collect()
}

#[test]
fn a_recorded_scene_is_measured_from_its_video_files() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let sb = Sandbox::new("video");
    // The vessel rolls: each frame must be exposed at its recorded time to meet its attitude.
    let ds = sim_record(&sb, "ds", &repo().join("scenes/full_swell.toml"), &["--seconds", "1.0", "--rate", "10"]);
    let videos = sb.dir.path().join("videos");
    let out = sb.command().arg("video").arg(&ds).arg("--out").arg(&videos).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(videos.join("left.mkv").is_file() && videos.join("right.mkv").is_file());
    let (status, _, err) = run_to_end(
        sb.command().arg("replay").arg(&ds).arg("--video").arg(&videos).arg("--no-rerun").arg("--out").arg(sb.out()),
        Duration::from_secs(180),
    );
    assert!(status.success(), "{err}");
    let lines = read_jsonl(&sb.out().join("measurements.jsonl"));
    assert_eq!(lines.len(), 10, "one line per frame pair: {lines:?}");
    assert!(lines.iter().all(|l| l["status"] == "ok"), "{lines:?}");
    // Exposed at the recorded times: the presentation times, from the camera's first frame.
    let t: Vec<i64> = lines.iter().map(|l| l["t_ns"].as_i64().unwrap()).collect();
    let recorded = frame_times(&ds, "left");
    for (a, b) in t.iter().zip(&recorded) {
        assert!((a - b).abs() <= 1_000_000, "exposure {a} vs recorded {b}");
    }
    // FFV1 is lossless: the same measurements as from the dataset's own files, to the last digit.
    let from_files = sb.dir.path().join("from_files");
    let (status, _, err) = run_to_end(
        sb.command().arg("replay").arg(&ds).arg("--no-rerun").arg("--out").arg(&from_files),
        Duration::from_secs(180),
    );
    assert!(status.success(), "{err}");
    let expected = read_jsonl(&from_files.join("measurements.jsonl"));
    for (a, b) in lines.iter().zip(&expected) {
        assert_eq!(a["verticality_deg"], b["verticality_deg"], "{a} vs {b}");
        assert_eq!(a["sigma_deg"], b["sigma_deg"]);
    }
    assert!(sb.leftovers().is_empty(), "shared memory left behind: {:?}", sb.leftovers());

    // A folder without the right camera's video: one line that says so.
    std::fs::remove_file(videos.join("right.mkv")).unwrap();
    let (status, _, err) = run_to_end(
        sb.command().arg("replay").arg(&ds).arg("--video").arg(&videos).arg("--out").arg(sb.dir.path().join("o2")),
        Duration::from_secs(60),
    );
    assert!(!status.success());
    assert!(err.contains("no video of camera right"), "{err}");
    // A file that is not a video: the camera node names it.
    std::fs::write(videos.join("right.mkv"), b"not a video").unwrap();
    let (status, _, err) = run_to_end(
        sb.command().arg("replay").arg(&ds).arg("--video").arg(&videos).arg("--out").arg(sb.dir.path().join("o3")),
        Duration::from_secs(60),
    );
    assert!(!status.success());
    assert!(err.contains("right.mkv"), "{err}");
}

/// tools/rtsp-serve.py on 127.0.0.1 (a free port); killed when dropped.
struct RtspServer {
    child: Child,
    url: String,
}

impl RtspServer {
    fn start(mounts: &[String]) -> Self {
        let mut child = Command::new("/usr/bin/python3")
            .arg(repo().join("tools/rtsp-serve.py"))
            .args(["--port", "0", "--fps", "5"])
            .args(mounts)
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        let mut line = String::new();
        std::io::BufReader::new(child.stdout.take().unwrap()).read_line(&mut line).unwrap();
        let url = line.trim().strip_prefix("READY ").unwrap_or_else(|| {
            panic!("tools/rtsp-serve.py did not start ({line:?}): tools/setup.sh --deps-only installs gst-rtsp-server")
        });
        Self { url: url.to_string(), child }
    }
}

impl Drop for RtspServer {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

#[test]
fn an_rtsp_stream_is_measured_live() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let sb = Sandbox::new("rtsp");
    let scene = small_scene(&sb);
    let ds = sim_record(&sb, "ds", &scene, &["--seconds", "2.0", "--rate", "10"]);
    let pattern = |cam: &str| format!("/{cam}={}", ds.join(format!("frames/{cam}_%06d.png")).display());
    let server = RtspServer::start(&[pattern("left"), pattern("right")]);
    let source = |cam: &str| format!("\"rtsp\"\nurl = \"{}/{cam}\"", server.url);
    let path = pipeline_with_sources(&sb, "rtsp.toml", [&source("left"), &source("right")], 5.0, &ds);
    // The stream takes ~3 s to open (FFmpeg analyses it); then 5 pairs a second (at 10 the test
    // server's two lossless encoders and the graph outrun a slow 2-core host: BENCHMARKS.md).
    let (err, lines) = run_live_and_check(&sb, &path, &scene, "8", 10);
    for node in ["camera-left", "camera-right"] {
        let line = err.lines().find(|l| l.contains(&format!("node={node}")) && l.contains("stopped after")).unwrap();
        assert!(line.contains("(0 flagged)"), "{line}");
    }
    // Exposures from the stream's presentation times: increasing.
    let t: Vec<i64> = lines.iter().filter(|l| l["status"] == "ok").map(|l| l["t_ns"].as_i64().unwrap()).collect();
    assert!(t.windows(2).all(|w| w[1] > w[0]), "{t:?}");
}
