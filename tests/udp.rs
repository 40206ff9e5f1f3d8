//! A live attitude sensor over UDP ($PSXN,23 sentences at 20 Hz from this test), with and without
//! garbage in half of the datagrams: the graph keeps measuring, and the bad sentences are
//! counted and skipped.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)] // test code: a failed unwrap is a failed test

mod util;

use std::process::Stdio;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;
use util::*;

fn run_with_udp_sensor(tag: &str, garbage: bool) {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let sb = Sandbox::new(tag);
    let port = std::net::UdpSocket::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port();
    let pipeline = std::fs::read_to_string(repo().join("pipeline.toml"))
        .unwrap()
        .replace("source = \"sim\"\nrate_hz = 20.0", &format!("source = \"udp\"\nlisten = \"127.0.0.1:{port}\""))
        .replace("[rig]\n", "[attitude]\nprotocol = \"psxn23\"\n\n[rig]\n");
    assert!(pipeline.contains("source = \"udp\""));
    let path = sb.dir.path().join("udp.toml");
    std::fs::write(&path, pipeline).unwrap();

    let stop = Arc::new(AtomicBool::new(false));
    let sender = {
        let stop = stop.clone();
        std::thread::spawn(move || {
            let s = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
            let mut i = 0u64;
            while !stop.load(Ordering::Relaxed) {
                let good = plumb_sensors::with_checksum("PSXN,23,0.000,0.000,0.000,0.000");
                let msg = if garbage && i % 2 == 1 {
                    match i % 6 {
                        1 => good.replacen("0.000", "4.000", 1), // wrong checksum
                        3 => "\u{1}\u{2}garbage\u{ff}".to_string(),
                        _ => good[..good.len() / 2].to_string(), // truncated
                    }
                } else {
                    good
                };
                let _ = s.send_to(format!("{msg}\r\n").as_bytes(), ("127.0.0.1", port));
                i += 1;
                std::thread::sleep(Duration::from_millis(if garbage { 25 } else { 50 }));
            }
        })
    };
    let mut child = sb
        .command()
        .arg("run")
        .arg(&path)
        .args(["--seconds", "5", "--out"])
        .arg(sb.out())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let status = wait_with(&mut child, Duration::from_secs(120), |_| {});
    stop.store(true, Ordering::Relaxed);
    sender.join().unwrap();
    let err = std::io::read_to_string(child.stderr.take().unwrap()).unwrap();
    assert!(status.success(), "{err}");
    if garbage {
        assert!(err.contains("skipping a bad sentence"), "{err}");
    }
    let lines = read_jsonl(&sb.out().join("measurements.jsonl"));
    let ok: Vec<_> = lines.iter().filter(|l| l["status"] == "ok").collect();
    assert!(lines.len() >= 20 && ok.len() * 10 >= lines.len() * 8, "{} of {} ok", ok.len(), lines.len());
    for l in ok {
        assert!((l["verticality_deg"].as_f64().unwrap() - 89.5).abs() < 0.02, "{l}");
    }
    assert!(sb.leftovers().is_empty(), "shared memory left behind: {:?}", sb.leftovers());
}

#[test]
fn live_udp_sensor() {
    run_with_udp_sensor("udp", false);
}

#[test]
fn live_udp_sensor_sending_garbage_half_of_the_time() {
    run_with_udp_sensor("udpgarbage", true);
}

/// A TCP sensor ($PASHR, stamped on its own UTC time) that drops the connection: the attitude
/// node reconnects by itself and the graph keeps measuring.
#[test]
fn tcp_sensor_that_drops_the_connection_is_reconnected() {
    use std::io::Write;
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let sb = Sandbox::new("tcp");
    let listener = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let port = listener.local_addr().unwrap().port();
    let pipeline = std::fs::read_to_string(repo().join("pipeline.toml"))
        .unwrap()
        .replace("source = \"sim\"\nrate_hz = 20.0", &format!("source = \"tcp\"\nconnect = \"127.0.0.1:{port}\""))
        .replace("[rig]\n", "[attitude]\nprotocol = \"pashr\"\n\n[rig]\n");
    let path = sb.dir.path().join("tcp.toml");
    std::fs::write(&path, pipeline).unwrap();
    let stop = Arc::new(AtomicBool::new(false));
    let server = {
        let stop = stop.clone();
        std::thread::spawn(move || {
            let mut connections = 0;
            listener.set_nonblocking(false).unwrap();
            while !stop.load(Ordering::Relaxed) && connections < 2 {
                let Ok((mut s, _)) = listener.accept() else { continue };
                connections += 1;
                // 2 s of samples at 20 Hz, then hang up.
                for _ in 0..40 {
                    let now = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).unwrap().as_secs_f64();
                    let tod = now % 86_400.0;
                    let e = plumb_model::EulerDeg::new(0.0, 0.0, 0.0);
                    for line in plumb_sensors::write_sentence(plumb_sensors::Protocol::Pashr, &e, 0.0, tod) {
                        if s.write_all(format!("{line}\r\n").as_bytes()).is_err() {
                            break;
                        }
                    }
                    std::thread::sleep(Duration::from_millis(50));
                }
            }
        })
    };
    let mut child = sb
        .command()
        .arg("run")
        .arg(&path)
        .args(["--seconds", "5", "--out"])
        .arg(sb.out())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let status = wait_with(&mut child, Duration::from_secs(120), |_| {});
    stop.store(true, Ordering::Relaxed);
    // Unblock the accept if the node never came back.
    let _ = std::net::TcpStream::connect(("127.0.0.1", port));
    server.join().unwrap();
    let err = std::io::read_to_string(child.stderr.take().unwrap()).unwrap();
    assert!(status.success(), "{err}");
    assert!(err.contains("connection 2"), "reconnected: {err}");
    let lines = read_jsonl(&sb.out().join("measurements.jsonl"));
    let ok = lines.iter().filter(|l| l["status"] == "ok").count();
    assert!(lines.len() >= 20 && ok * 10 >= lines.len() * 6, "{ok} of {} ok", lines.len());
    assert!(lines
        .iter()
        .filter(|l| l["status"] == "ok")
        .all(|l| (l["verticality_deg"].as_f64().unwrap() - 89.5).abs() < 0.02));
}
