//! Faults: a bad pipeline file, a node that fails at start, a node that dies mid-run, and a
//! stop by SIGTERM. Each gets a clear message and the right exit code, and leaves no shared
//! memory behind.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)] // test code: a failed unwrap is a failed test

mod util;

use std::process::Stdio;
use std::time::Duration;
use util::*;

fn default_pipeline() -> String {
    std::fs::read_to_string(repo().join("pipeline.toml")).unwrap()
}

#[test]
fn a_missing_key_is_named_and_nothing_starts() {
    let sb = Sandbox::new("badcfg");
    let path = sb.dir.path().join("bad.toml");
    std::fs::write(&path, default_pipeline().replace("fx = 7360.27\n", "")).unwrap();
    let out = sb.command().arg("run").arg(&path).args(["--seconds", "1"]).output().unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("bad.toml") && err.contains("fx"), "{err}");
    assert_eq!(err.lines().filter(|l| l.starts_with("plumb:")).count(), 1, "{err}");
}

#[test]
fn a_node_that_fails_at_start_is_named() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let sb = Sandbox::new("badnode");
    let path = sb.dir.path().join("p.toml");
    // A UDP port that another socket holds: only the attitude process finds out, at its start.
    let held = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    let port = held.local_addr().unwrap().port();
    let text = default_pipeline().replacen(
        "source = \"sim\"\nrate_hz = 20.0",
        &format!("source = \"udp\"\nlisten = \"127.0.0.1:{port}\""),
        1,
    );
    assert!(text.contains(&format!("127.0.0.1:{port}")));
    std::fs::write(&path, text).unwrap();
    let mut child = sb
        .command()
        .arg("run")
        .arg(&path)
        .args(["--seconds", "20", "--out"])
        .arg(sb.out())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let status = wait_with(&mut child, Duration::from_secs(60), |_| {});
    let err = std::io::read_to_string(child.stderr.take().unwrap()).unwrap();
    assert!(!status.success());
    assert!(err.contains("node attitude") && err.contains(&port.to_string()), "{err}");
    drop(held);
    assert!(sb.leftovers().is_empty(), "shared memory left behind: {:?}", sb.leftovers());
}

#[test]
fn a_node_killed_mid_run_fails_the_run_and_is_cleaned_up() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let sb = Sandbox::new("kill");
    let mut child = sb
        .command()
        .arg("run")
        .arg(repo().join("pipeline.toml"))
        .args(["--seconds", "60", "--out"])
        .arg(sb.out())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut killed = false;
    let status = wait_with(&mut child, Duration::from_secs(120), |c| {
        if killed {
            return;
        }
        // Once measurements flow, kill the left extractor.
        let flowing = std::fs::read_to_string(sb.out().join("measurements.jsonl"))
            .map(|t| t.lines().count() > 5)
            .unwrap_or(false);
        if flowing {
            if let Some((pid, _)) = children_of(c.id()).into_iter().find(|(_, cmd)| cmd.contains("--name axis-left")) {
                send_signal(pid, 9);
                killed = true;
            }
        }
    });
    let err = std::io::read_to_string(child.stderr.take().unwrap()).unwrap();
    assert!(killed, "never saw measurements flowing");
    assert!(!status.success(), "a killed node must fail the run");
    assert!(err.contains("node axis-left") && err.contains("signal 9"), "{err}");
    // Measurements written before the fault are kept, and the summary is still written.
    assert!(read_jsonl(&sb.out().join("measurements.jsonl")).len() > 5);
    assert!(sb.out().join("summary.json").is_file());
    assert!(sb.leftovers().is_empty(), "shared memory left behind: {:?}", sb.leftovers());
}

#[test]
fn sigterm_stops_the_run_cleanly() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let sb = Sandbox::new("term");
    let mut child = sb
        .command()
        .arg("run")
        .arg(repo().join("pipeline.toml"))
        .args(["--out"])
        .arg(sb.out())
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    let mut sent = false;
    let status = wait_with(&mut child, Duration::from_secs(120), |c| {
        let n = std::fs::read_to_string(sb.out().join("measurements.jsonl")).map(|t| t.lines().count()).unwrap_or(0);
        if n > 10 && !sent {
            send_signal(c.id(), 15);
            sent = true;
        }
    });
    assert!(sent);
    assert!(status.success(), "SIGTERM is a clean stop: {status}");
    let summary: serde_json::Value = read_summary(&sb.out());
    assert!(summary["measurements"].as_u64().unwrap() > 10);
    assert!(sb.leftovers().is_empty(), "shared memory left behind: {:?}", sb.leftovers());
}
