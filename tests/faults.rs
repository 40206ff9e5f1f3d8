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
fn killed_nodes_are_started_again_and_the_run_carries_on() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let sb = Sandbox::new("kill");
    let mut child = sb.spawn_run(&repo().join("pipeline.toml"), "60");
    let err = child.stderr.take().map(|e| std::thread::spawn(move || std::io::read_to_string(e).unwrap_or_default()));
    // Once measurements flow, a node of each kind is killed in turn, each once 80 more
    // measurements are written (8 s at 10 Hz); the run clock's time of each kill is kept.
    let victims = ["axis-left", "camera-right", "publish", "fusion", "attitude"];
    let mut kills: Vec<(&str, i64)> = Vec::new();
    let mut next_at = 5;
    let status = wait_with(&mut child, Duration::from_secs(120), |c| {
        let Some(victim) = victims.get(kills.len()) else { return };
        let n = std::fs::read_to_string(sb.out().join("measurements.jsonl")).map(|t| t.lines().count()).unwrap_or(0);
        if n > next_at {
            let name = format!("--name {victim} ");
            if let Some((pid, _)) = children_of(c.id()).into_iter().find(|(_, cmd)| cmd.contains(&name)) {
                send_signal(pid, 9);
                kills.push((victim, plumb_runtime::clock::run_clock_ns()));
                next_at = n + 80;
            }
        }
    });
    let err = err.map(|h| h.join().unwrap()).unwrap_or_default();
    assert_eq!(kills.len(), victims.len(), "measurements stopped flowing after {kills:?}: {err}");
    assert!(status.success(), "the run carries on through killed nodes: {err}");
    for (victim, _) in &kills {
        assert!(
            err.contains(&format!("node {victim} (pid ")) && err.contains("(killed by signal 9): starting it again"),
            "{err}"
        );
    }
    // Measurements resume after each kill; nothing written is lost or written twice (the
    // restarted publish appends, the restarted fusion numbers on past what may be in flight).
    let lines = read_jsonl(&sb.out().join("measurements.jsonl"));
    let seqs: Vec<u64> = lines.iter().map(|l| l["seq"].as_u64().unwrap()).collect();
    assert!(seqs.windows(2).all(|w| w[1] > w[0]), "{seqs:?}");
    // Until fusion was killed its numbers run on by one, so a gap is a lost measurement: the
    // restarted publish got what was sent while it was down from the service's history.
    let fusion_killed = kills.iter().find(|(v, _)| *v == "fusion").map(|(_, t)| *t).unwrap();
    let before: Vec<u64> = lines
        .iter()
        .filter(|l| l["t_ns"].as_i64().unwrap() < fusion_killed - 1_000_000_000)
        .map(|l| l["seq"].as_u64().unwrap())
        .collect();
    let gaps: Vec<&[u64]> = before.windows(2).filter(|w| w[1] != w[0] + 1).collect();
    assert!(gaps.is_empty(), "measurements lost while publish was down: {gaps:?}");
    for (victim, t_kill) in &kills {
        let back = lines.iter().find(|l| l["status"] == "ok" && l["t_ns"].as_i64().unwrap() > *t_kill);
        let back = back.unwrap_or_else(|| panic!("never ok again after {victim} was killed"));
        let t_back = back["t_ns"].as_i64().unwrap();
        eprintln!("{victim} killed: ok again {:.2} s later", (t_back - t_kill) as f64 * 1e-9);
        // The missing time is flagged: while an extractor or a camera is down, its pairs say so.
        if let Some(camera) = victim.strip_prefix("axis-").or(victim.strip_prefix("camera-")) {
            let missing: Vec<&serde_json::Value> =
                lines.iter().filter(|l| (*t_kill..t_back).contains(&l["t_ns"].as_i64().unwrap())).collect();
            assert!(
                !missing.is_empty()
                    && missing.iter().all(|l| l["status"].as_str().unwrap().ends_with(&format!(":{camera}"))),
                "{victim}: {:?}",
                missing.iter().map(|l| &l["status"]).collect::<Vec<_>>()
            );
        }
    }
    let summary: serde_json::Value = read_summary(&sb.out());
    // The restarted publish went on counting from where the killed one had got to.
    assert_eq!(summary["measurements"].as_u64(), Some(lines.len() as u64), "{summary}");
    let ok = lines.iter().filter(|l| l["status"] == "ok").count() as u64;
    assert_eq!(summary["by_status"]["ok"].as_u64(), Some(ok), "{summary}");
    assert!(!sb.out().join("publish-state.json").exists(), "publish's state is removed at its end");
    for (victim, _) in &kills {
        assert_eq!(summary["restarts"][victim], 1, "{summary}");
    }
    assert_eq!(summary["restarts"]["axis-right"], 0, "{summary}");
    assert!(sb.leftovers().is_empty(), "shared memory left behind: {:?}", sb.leftovers());
}

/// A node that hangs (SIGSTOP: alive, but its status heartbeat stops) is killed once it has
/// been silent for `hung_after_s`, and started again; the run carries on.
#[test]
fn a_hung_node_is_killed_and_started_again() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let sb = Sandbox::new("hung");
    let path = sb.dir.path().join("p.toml");
    let text = default_pipeline().replacen("out = \"out\"\n", "out = \"out\"\nhung_after_s = 3.0\n", 1);
    assert!(text.contains("hung_after_s = 3.0"));
    std::fs::write(&path, text).unwrap();
    let mut child = sb.spawn_run(&path, "14");
    let err = child.stderr.take().map(|e| std::thread::spawn(move || std::io::read_to_string(e).unwrap_or_default()));
    let mut stopped: Option<i64> = None;
    let status = wait_with(&mut child, Duration::from_secs(120), |c| {
        let n = std::fs::read_to_string(sb.out().join("measurements.jsonl")).map(|t| t.lines().count()).unwrap_or(0);
        if stopped.is_none() && n > 10 {
            if let Some((pid, _)) = children_of(c.id()).into_iter().find(|(_, cmd)| cmd.contains("--name axis-left ")) {
                send_signal(pid, 19); // SIGSTOP
                stopped = Some(plumb_runtime::clock::run_clock_ns());
            }
        }
    });
    let err = err.map(|h| h.join().unwrap()).unwrap_or_default();
    let t_stop = stopped.expect("axis-left was never stopped");
    assert!(status.success(), "{err}");
    assert!(err.contains("node axis-left (pid ") && err.contains("is hung: no status for"), "{err}");
    assert!(err.contains("(killed by signal 9): starting it again"), "{err}");
    let lines = read_jsonl(&sb.out().join("measurements.jsonl"));
    // While it hung, its camera's pairs were flagged; after, the pairs are ok again.
    let during = lines.iter().filter(|l| l["t_ns"].as_i64().unwrap() > t_stop + 500_000_000).take(10);
    assert!(during.clone().all(|l| l["status"] != "ok"), "{:?}", during.map(|l| &l["status"]).collect::<Vec<_>>());
    let back = lines.iter().find(|l| l["status"] == "ok" && l["t_ns"].as_i64().unwrap() > t_stop);
    let back = back.unwrap_or_else(|| panic!("never ok again after axis-left hung: {err}"));
    eprintln!("axis-left hung: ok again {:.2} s later", (back["t_ns"].as_i64().unwrap() - t_stop) as f64 * 1e-9);
    assert_eq!(read_summary(&sb.out())["restarts"]["axis-left"], 1);
    assert!(sb.leftovers().is_empty(), "shared memory left behind: {:?}", sb.leftovers());
}

#[test]
fn a_node_that_keeps_failing_ends_the_run_after_its_restarts() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let sb = Sandbox::new("flaky");
    let script = sb.dir.path().join("flaky.sh");
    std::fs::write(&script, "#!/bin/sh\nsleep 3\nexit 3\n").unwrap();
    std::fs::set_permissions(&script, std::os::unix::fs::PermissionsExt::from_mode(0o755)).unwrap();
    let mut t: toml::Table = toml::from_str(&std::fs::read_to_string(repo().join("pipeline.toml")).unwrap()).unwrap();
    let mut flaky = exec_node("flaky", &script.display().to_string(), &["plumb/measurement"], &[]);
    flaky.as_table_mut().unwrap().insert("restart".into(), "always".into());
    t.get_mut("node").and_then(|n| n.as_array_mut()).unwrap().push(flaky);
    let path = sb.dir.path().join("pipeline.toml");
    std::fs::write(&path, toml::to_string(&t).unwrap()).unwrap();
    let (status, _, err) = run_to_end(
        sb.command().arg("run").arg(&path).args(["--seconds", "40", "--no-rerun", "--out"]).arg(sb.out()),
        Duration::from_secs(120),
    );
    assert!(!status.success(), "{err}");
    assert!(err.matches("node flaky (pid ").count() >= 5, "{err}");
    assert!(
        err.contains("node flaky") && err.contains("exit code 3") && err.contains("restarted 5 times within 60s"),
        "{err}"
    );
    // The rest of the graph was stopped in order and cleaned up.
    assert!(sb.leftovers().is_empty(), "shared memory left behind: {:?}", sb.leftovers());
}

#[test]
fn a_full_disk_keeps_the_measurement_going() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let sb = Sandbox::new("full");
    // measurements.jsonl on a device that is always full (every write fails with ENOSPC).
    std::fs::create_dir_all(sb.out()).unwrap();
    std::os::unix::fs::symlink("/dev/full", sb.out().join("measurements.jsonl")).unwrap();
    let (status, out, err) = run_to_end(
        sb.command()
            .arg("run")
            .arg(repo().join("pipeline.toml"))
            .args(["--seconds", "4", "--no-rerun", "--out"])
            .arg(sb.out()),
        Duration::from_secs(120),
    );
    assert!(status.success(), "a full disk does not stop the measurement: {err}");
    // Reported once, with the path; the console still shows the measurements.
    assert_eq!(err.matches("No space left on device").count(), 1, "{err}");
    assert!(err.contains("measurements.jsonl: No space left on device"), "{err}");
    assert!(out.lines().filter(|l| l.starts_with("verticality")).count() >= 2, "{out}");
    let summary = read_summary(&sb.out());
    let n = summary["measurements"].as_u64().unwrap();
    assert!(n >= 20 && summary["unwritten_lines"].as_u64() == Some(n), "{summary}");
    assert!(summary["by_status"]["ok"].as_u64().unwrap() >= 18, "{summary}");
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
