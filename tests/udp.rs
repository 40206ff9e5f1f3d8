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

/// The default pipeline with its attitude node reading `source` (the node's keys) in `protocol`.
fn sensor_pipeline(sb: &Sandbox, source: &str, protocol: &str) -> std::path::PathBuf {
    let text = std::fs::read_to_string(repo().join("pipeline.toml"))
        .unwrap()
        .replace("source = \"sim\"\nrate_hz = 20.0", source)
        .replace("[rig]\n", &format!("[attitude]\nprotocol = \"{protocol}\"\n\n[rig]\n"));
    assert!(!text.contains("rate_hz = 20.0"), "the attitude node's table was not replaced");
    let path = sb.dir.path().join("sensor.toml");
    std::fs::write(&path, text).unwrap();
    path
}

fn run_with_udp_sensor(tag: &str, garbage: bool) {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let sb = Sandbox::new(tag);
    let port = std::net::UdpSocket::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port();
    // A bare port listens on 127.0.0.1 (the default); the other run names the address.
    let listen = if garbage { format!("{port}") } else { format!("127.0.0.1:{port}") };
    let path = sensor_pipeline(&sb, &format!("source = \"udp\"\nlisten = \"{listen}\""), "psxn23");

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
    assert!(err.contains(&format!("psxn23 sentences on udp 127.0.0.1:{port}")), "{err}");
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

/// A UDP port that another program holds, and a `listen` that is no address: one line each.
#[test]
fn a_udp_port_in_use_is_one_clear_line() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let sb = Sandbox::new("udpinuse");
    let holder = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    let port = holder.local_addr().unwrap().port();
    let run = |path: &std::path::Path| {
        run_to_end(
            sb.command().arg("run").arg(path).args(["--seconds", "3", "--no-rerun", "--out"]).arg(sb.out()),
            Duration::from_secs(120),
        )
    };
    let (status, _, err) = run(&sensor_pipeline(&sb, &format!("source = \"udp\"\nlisten = \"{port}\""), "psxn23"));
    assert!(!status.success(), "{err}");
    let line = format!("node attitude: attitude: udp port {port} on 127.0.0.1 is in use by another program");
    assert!(err.contains(&line), "{err}");
    // A listen value that is no address is refused before anything starts.
    let (status, _, err) = run(&sensor_pipeline(&sb, "source = \"udp\"\nlisten = \"sensor-host\"", "psxn23"));
    assert!(!status.success() && err.contains("is neither \"PORT\" nor \"ADDRESS:PORT\""), "{err}");
    assert!(sb.leftovers().is_empty(), "shared memory left behind: {:?}", sb.leftovers());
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
    let path = sensor_pipeline(&sb, &format!("source = \"tcp\"\nconnect = \"127.0.0.1:{port}\""), "pashr");
    let stop = Arc::new(AtomicBool::new(false));
    let server = {
        let stop = stop.clone();
        std::thread::spawn(move || {
            let mut connections = 0;
            listener.set_nonblocking(false).unwrap();
            while !stop.load(Ordering::Relaxed) && connections < 2 {
                let Ok((mut s, _)) = listener.accept() else { continue };
                connections += 1;
                // 2 s of samples at 20 Hz, then hang up; one of them with the sensor's clock
                // gone back 5 s (skipped and counted).
                for i in 0..40 {
                    let now = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).unwrap().as_secs_f64();
                    let tod = (now - if i == 20 { 5.0 } else { 0.0 }) % 86_400.0;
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
    assert!(err.contains("the sensor's time went back 4."), "a clock that jumps back is said: {err}");
    let lines = read_jsonl(&sb.out().join("measurements.jsonl"));
    let ok = lines.iter().filter(|l| l["status"] == "ok").count();
    assert!(lines.len() >= 20 && ok * 10 >= lines.len() * 6, "{ok} of {} ok", lines.len());
    assert!(lines
        .iter()
        .filter(|l| l["status"] == "ok")
        .all(|l| (l["verticality_deg"].as_f64().unwrap() - 89.5).abs() < 0.02));
}

/// A sensor that falls silent: the measurements say so from the first frame after its last
/// sample (fusion waits `attitude_wait_ms` = 2 periods of a 20 Hz sensor), and recover after.
#[test]
fn a_sensor_dropout_shows_in_the_status_at_once() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let sb = Sandbox::new("dropout");
    let port = std::net::UdpSocket::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port();
    let path = sensor_pipeline(&sb, &format!("source = \"udp\"\nlisten = \"127.0.0.1:{port}\""), "psxn23");
    let now_ns = || std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).unwrap().as_nanos() as i64;
    let sender = std::thread::spawn(move || {
        let s = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
        let good = plumb_sensors::with_checksum("PSXN,23,0.000,0.000,0.000,0.000");
        // 2.5 s of samples at 20 Hz, 1.5 s of silence, then samples again; returns when they resumed.
        // The clock starts once the attitude node listens (its port can no longer be bound), so
        // a slow start of the graph does not eat the samples before the dropout.
        let listening = std::time::Instant::now();
        while std::net::UdpSocket::bind(("127.0.0.1", port)).is_ok() && listening.elapsed() < Duration::from_secs(60) {
            std::thread::sleep(Duration::from_millis(20));
        }
        let mut resumed = None;
        let start = std::time::Instant::now();
        while start.elapsed() < Duration::from_secs(6) {
            let t = start.elapsed().as_secs_f64();
            if (2.5..4.0).contains(&t) {
                std::thread::sleep(Duration::from_millis(10));
                continue;
            }
            if t >= 4.0 && resumed.is_none() {
                resumed = Some(now_ns());
            }
            let _ = s.send_to(format!("{good}\r\n").as_bytes(), ("127.0.0.1", port));
            std::thread::sleep(Duration::from_millis(50));
        }
        resumed.unwrap_or(i64::MAX)
    });
    let (status, _, err) = run_to_end(
        sb.command().arg("run").arg(&path).args(["--seconds", "6", "--out"]).arg(sb.out()),
        Duration::from_secs(120),
    );
    let resumed = sender.join().unwrap();
    assert!(status.success(), "{err}");
    let lines = read_jsonl(&sb.out().join("measurements.jsonl"));
    let statuses: Vec<(i64, String)> =
        lines.iter().map(|l| (l["t_ns"].as_i64().unwrap(), l["status"].as_str().unwrap().to_string())).collect();
    let flagged: Vec<_> = statuses.iter().filter(|(_, s)| s.starts_with("attitude_")).collect();
    assert!(!flagged.is_empty(), "the dropout is flagged: {statuses:?}");
    // The first flagged frame follows the last ok one directly: no frame after the dropout is ok.
    let first = statuses.iter().position(|(_, s)| s.starts_with("attitude_")).unwrap();
    assert!(first > 5 && statuses[first - 1].1 == "ok", "{statuses:?}");
    let gap: Vec<_> = statuses.iter().skip(first).take_while(|(_, s)| s != "ok").collect();
    assert!(gap.len() >= 10, "1.5 s of silence at 10 Hz: {gap:?}");
    // First held from the last sample (within attitude_stale_ms), then too old to use.
    assert_eq!(gap[0].1, "attitude_extrapolated", "{gap:?}");
    assert!(gap.iter().any(|(_, s)| s == "attitude_stale"), "{gap:?}");
    for l in lines.iter().filter(|l| l["status"] != "ok") {
        assert!(l["verticality_deg"].is_null() && l["status_detail"].is_string(), "{l}");
    }
    // It recovers once the sensor is back.
    assert!(statuses.iter().any(|(t, s)| *t > resumed + 200_000_000 && s == "ok"), "{statuses:?}");
}

/// A serial sensor (a FIFO stands in for the device) whose writer goes away and comes back.
#[test]
fn serial_sensor_is_reopened_after_it_goes_away() {
    use std::io::Write;
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let sb = Sandbox::new("serial");
    let dev = sb.dir.path().join("ttyFAKE");
    assert!(std::process::Command::new("mkfifo").arg(&dev).status().unwrap().success());
    let path = sensor_pipeline(&sb, &format!("source = \"serial\"\ndevice = \"{}\"", dev.display()), "psxn23");
    let writer = {
        let dev = dev.clone();
        std::thread::spawn(move || {
            for _ in 0..2 {
                let Ok(mut f) = std::fs::OpenOptions::new().write(true).open(&dev) else { return };
                for _ in 0..40 {
                    let line = plumb_sensors::with_checksum("PSXN,23,0.000,0.000,0.000,0.000");
                    if f.write_all(format!("{line}\r\n").as_bytes()).is_err() {
                        break;
                    }
                    std::thread::sleep(Duration::from_millis(50));
                }
                drop(f);
                std::thread::sleep(Duration::from_millis(300));
            }
        })
    };
    let (status, _, err) = run_to_end(
        sb.command().arg("run").arg(&path).args(["--seconds", "5", "--out"]).arg(sb.out()),
        Duration::from_secs(120),
    );
    writer.join().unwrap();
    assert!(status.success(), "{err}");
    assert!(err.contains("connection 2"), "reopened: {err}");
    let lines = read_jsonl(&sb.out().join("measurements.jsonl"));
    let ok = lines.iter().filter(|l| l["status"] == "ok").count();
    assert!(ok >= 20, "{ok} of {} ok", lines.len());
}

/// One garbage line of a flood: random bytes, broken checksums, cut sentences, numbers that are
/// no numbers, impossible angles behind a good checksum, other talkers, and overlong lines.
fn garbage(rng: &mut u64, good: &str) -> String {
    let mut next = || {
        *rng ^= *rng << 13;
        *rng ^= *rng >> 7;
        *rng ^= *rng << 17;
        *rng
    };
    match next() % 9 {
        0 => (0..(10 + next() % 190)).map(|_| char::from(b' ' + (next() % 95) as u8)).collect(),
        1 => good.replacen("0.000", "9.000", 1),
        2 => good[..(next() as usize % good.len()).max(1)].to_string(),
        3 => plumb_sensors::with_checksum("PSXN,23,nan,inf,-0,1e999"),
        4 => plumb_sensors::with_checksum("PSXN,23,0.000,400.000,0.000,0.000"),
        5 => plumb_sensors::with_checksum("PSXN,23,0.000,25.000,-25.000,0.000"),
        6 => plumb_sensors::with_checksum("GPGGA,123519,4807.038,N,01131.000,E,1,08,0.9,545.4,M,46.9,M,,"),
        7 => "A".repeat(3000),
        _ => "$*".to_string(),
    }
}

/// A flood of garbage beside a sensor's good sentences, for 4 s, 20 garbage lines to each good
/// one (about 1,000 a second), on loopback: the node keeps ≥ 99% of the good samples, counts
/// the bad ones, and the graph keeps measuring.
fn flood(tag: &str, tcp: bool) {
    use std::io::{BufRead, Write};
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let sb = Sandbox::new(tag);
    let (source, udp_port, listener) = if tcp {
        let listener = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
        let port = listener.local_addr().unwrap().port();
        (format!("source = \"tcp\"\nconnect = \"127.0.0.1:{port}\""), 0, Some(listener))
    } else {
        let port = std::net::UdpSocket::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port();
        (format!("source = \"udp\"\nlisten = \"{port}\""), port, None)
    };
    let path = sensor_pipeline(&sb, &source, "psxn23");
    let mut child = sb.spawn_run(&path, "9");
    // The node's lines, as they come: the flood starts once it listens (or has connected).
    let (tx, rx) = std::sync::mpsc::channel::<String>();
    let stderr = child.stderr.take().unwrap();
    let reader = std::thread::spawn(move || {
        let mut all = String::new();
        for line in std::io::BufReader::new(stderr).lines().map_while(Result::ok) {
            let _ = tx.send(line.clone());
            all.push_str(&line);
            all.push('\n');
        }
        all
    });
    let ready = if tcp { "sentences from tcp" } else { "sentences on udp" };
    let deadline = std::time::Instant::now() + Duration::from_secs(60);
    while !rx.recv_timeout(Duration::from_secs(1)).is_ok_and(|l| l.contains(ready)) {
        assert!(std::time::Instant::now() < deadline, "the attitude node never came up");
    }
    let mut stream = listener.map(|l| l.accept().unwrap().0);
    let udp = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    let mut send = |line: &str| match stream.as_mut() {
        Some(s) => s.write_all(format!("{line}\r\n").as_bytes()).unwrap(),
        None => {
            udp.send_to(format!("{line}\r\n").as_bytes(), ("127.0.0.1", udp_port)).unwrap();
        }
    };
    let good = plumb_sensors::with_checksum("PSXN,23,0.000,0.000,0.000,0.000");
    let (mut rng, mut sent_good, mut sent_bad) = (0x9e37_79b9_7f4a_7c15u64, 0u64, 0u64);
    let start = std::time::Instant::now();
    while start.elapsed() < Duration::from_secs(4) {
        send(&good);
        sent_good += 1;
        for _ in 0..20 {
            send(&garbage(&mut rng, &good));
            sent_bad += 1;
            std::thread::sleep(Duration::from_micros(900));
        }
    }
    let status = wait_with(&mut child, Duration::from_secs(120), |_| {});
    drop(stream);
    let err = reader.join().unwrap();
    assert!(status.success(), "{err}");
    // "stopped: N samples, M bad sentences"
    let stopped = err.lines().find_map(|l| l.split_once("stopped: ")).map(|(_, s)| s.to_string()).expect(&err);
    let count = |what: &str| -> u64 {
        let words: Vec<&str> = stopped.split([' ', ',']).collect();
        let i = words.iter().position(|w| *w == what).unwrap();
        words[i - 1].parse().unwrap()
    };
    let (samples, bad) = (count("samples"), count("bad"));
    eprintln!("{tag}: {samples} of {sent_good} good samples kept, {bad} bad counted of {sent_bad} garbage lines");
    assert!(samples * 100 >= sent_good * 99 && samples <= sent_good, "{stopped}");
    assert!(bad * 10 >= sent_bad * 9, "{stopped}");
    let lines = read_jsonl(&sb.out().join("measurements.jsonl"));
    let ok = lines.iter().filter(|l| l["status"] == "ok").count();
    assert!(ok >= 20, "{ok} of {} ok: {err}", lines.len());
    assert!(sb.leftovers().is_empty(), "shared memory left behind: {:?}", sb.leftovers());
}

#[test]
fn a_garbage_flood_over_udp_keeps_the_good_samples() {
    flood("udpflood", false);
}

#[test]
fn a_garbage_flood_over_tcp_keeps_the_good_samples() {
    flood("tcpflood", true);
}
