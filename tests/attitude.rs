//! The attitude sensor's conventions, applied once whatever the source: a vessel off level and
//! off north, its sensor's signs flipped (each axis in some source), the rig's `signs` set to
//! match, measured within 0.02° (verticality) and 0.05° (azimuth) through every source kind:
//! a replayed `attitude.csv` and `attitude.log` in every protocol, and live `sim`, `udp`,
//! `tcp` and `serial` streams. TSS1 carries no heading: with a gyro compass's `$HEHDT` lines
//! beside it the azimuth is global; without them it is reported relative to the hull.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)] // test code: a failed unwrap is a failed test

mod util;

use plumb_model::EulerDeg;
use plumb_sensors::Protocol;
use std::io::Write;
use std::process::Stdio;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;
use util::*;

/// A small moving scene: the vessel heads 32° off north and rolls, pitches and yaws. The pile
/// leans 10°, so its lean direction is well defined (at 0.5°, 0.002° of vision noise across the
/// lean is already 0.2° of azimuth, and TSS1 resolves roll and pitch to 0.01° only).
fn moving_scene() -> String {
    format!(
        r#"
pile_diameter_mm = 6000.0
pile_top_mm = 25000.0
inclination_deg = 10.0
azimuth_deg = 140.0
vessel_deg = [0.8, -0.5, 32.0]
[layout]
distance_s_mm = 30000.0
axis_angle_deg = 90.0
{SMALL_CAMERA_AND_LOOK}[motion]
roll_amplitude_deg = 2.0
roll_period_s = 6.0
pitch_amplitude_deg = 1.0
pitch_period_s = 8.0
yaw_amplitude_deg = 0.5
yaw_period_s = 20.0
[sensor]
rate_hz = 20.0
noise_deg = 0.003
signs = [-1.0, 1.0, -1.0]
"#
    )
}

fn summary(out: &std::path::Path) -> serde_json::Value {
    read_summary(out)
}

fn max_error(s: &serde_json::Value, key: &str) -> f64 {
    s["error"][key]["max_abs"].as_f64().unwrap_or(f64::NAN)
}

/// The device's readings of a recorded `attitude.csv`: (t_ns, roll, pitch, yaw) as the
/// (sign-flipped) sensor gave them.
fn readings(ds: &std::path::Path) -> Vec<(i64, EulerDeg)> {
    std::fs::read_to_string(ds.join("attitude.csv"))
        .unwrap()
        .lines()
        .skip(1)
        .map(|l| {
            let v: Vec<f64> = l.split(',').map(|x| x.parse().unwrap()).collect();
            (v[0] as i64, EulerDeg::new(v[1], v[2], v[3]))
        })
        .collect()
}

/// Rewrites the dataset's attitude as raw sentences of `protocol` (arrival = sample time),
/// with a gyro compass's `$HEHDT` lines between them when `gyro`, and the rig's protocol.
fn as_log(ds: &std::path::Path, samples: &[(i64, EulerDeg)], protocol: Protocol, name: &str, gyro: bool) {
    let mut log = String::new();
    for (t, e) in samples {
        let tod = t.rem_euclid(86_400_000_000_000) as f64 / 1e9;
        for s in plumb_sensors::write_sentence(protocol, e, 0.0, tod) {
            log.push_str(&format!("{t}\t{s}\n"));
        }
        if gyro {
            log.push_str(&format!("{}\t{}\n", t + 25_000_000, plumb_sensors::write_hdt(e.yaw_deg)));
        }
    }
    std::fs::write(ds.join("attitude.log"), log).unwrap();
    let _ = std::fs::remove_file(ds.join("attitude.csv"));
    let rig = std::fs::read_to_string(ds.join("rig.toml")).unwrap();
    let rig = rig.replace("protocol = \"csv\"", &format!("protocol = \"{name}\""));
    std::fs::write(ds.join("rig.toml"), rig).unwrap();
}

fn replay(sb: &Sandbox, ds: &std::path::Path, out: &std::path::Path) -> Vec<serde_json::Value> {
    let (status, _, err) = run_to_end(
        sb.command().arg("replay").arg(ds).arg("--out").arg(out).arg("--no-rerun"),
        Duration::from_secs(180),
    );
    assert!(status.success(), "{err}");
    read_jsonl(&out.join("measurements.jsonl"))
}

#[test]
fn replayed_attitude_in_every_protocol_with_flipped_signs() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let sb = Sandbox::new("signsds");
    let scene = sb.dir.path().join("moving.toml");
    std::fs::write(&scene, moving_scene()).unwrap();
    let base = sim_record(&sb, "base", &scene, &["--seconds", "1"]);
    let rig = std::fs::read_to_string(base.join("rig.toml")).unwrap();
    assert!(rig.contains("signs = [-1.0, 1.0, -1.0]"), "the record writes the device's signs: {rig}");
    let samples = readings(&base);
    let copy = |name: &str| {
        let ds = sb.dir.path().join(name);
        std::fs::create_dir_all(ds.join("frames")).unwrap();
        for entry in std::fs::read_dir(&base).unwrap().flatten() {
            if entry.path().is_file() {
                std::fs::copy(entry.path(), ds.join(entry.file_name())).unwrap();
            }
        }
        for entry in std::fs::read_dir(base.join("frames")).unwrap().flatten() {
            std::fs::hard_link(entry.path(), ds.join("frames").join(entry.file_name())).unwrap();
        }
        ds
    };
    let mut report = Vec::new();
    let kinds: [(&str, Option<Protocol>, bool); 7] = [
        ("csv", None, true),
        ("tss1", Some(Protocol::Tss1), true),
        ("pashr", Some(Protocol::Pashr), true),
        ("psxn23", Some(Protocol::Psxn23), true),
        ("phtro_hdt", Some(Protocol::PhtroHdt), true),
        ("inclinometer", Some(Protocol::Inclinometer), true),
        ("tss1", Some(Protocol::Tss1), false),
    ];
    for (i, (name, protocol, gyro)) in kinds.into_iter().enumerate() {
        let ds = copy(&format!("ds{i}"));
        if let Some(p) = protocol {
            as_log(&ds, &samples, p, name, gyro && p == Protocol::Tss1);
        }
        let out = sb.dir.path().join(format!("out{i}"));
        let lines = replay(&sb, &ds, &out);
        assert_eq!(lines.len(), 10, "{name}");
        assert!(
            lines.iter().all(|l| l["status"] == "ok"),
            "{name}: {:?}",
            lines.iter().map(|l| &l["status"]).collect::<Vec<_>>()
        );
        let s = summary(&out);
        let (vert, azimuth) = (max_error(&s, "verticality_deg"), max_error(&s, "azimuth_deg"));
        report.push(format!(
            "{name}{}: verticality {vert:.4}°, azimuth {azimuth:.4}°",
            if gyro { "" } else { " (no gyro)" }
        ));
        assert!(vert <= 0.02, "{name}: verticality off by {vert}° with the signs applied");
        let reference = if gyro { "global" } else { "hull" };
        assert!(lines.iter().all(|l| l["azimuth_reference"] == reference), "{name}: {}", lines[0]);
        if gyro {
            assert!(azimuth <= 0.05, "{name}: azimuth off by {azimuth}°");
        }
    }
    eprintln!("{}", report.join("\n"));
}

/// The default pipeline's simulator with the vessel off level and off north, and its attitude
/// node's keys replaced by `source`, reading `protocol` with `signs`.
fn tilted_pipeline(
    sb: &Sandbox,
    source: &str,
    protocol: &str,
    signs: [f64; 3],
    sim_signs: Option<[f64; 3]>,
) -> std::path::PathBuf {
    let mut text = std::fs::read_to_string(repo().join("pipeline.toml"))
        .unwrap()
        .replace("inclination_deg = 0.5", "inclination_deg = 4.0")
        .replace(
            "vessel_deg = [0.0, 0.0, 0.0]",
            &format!("vessel_deg = [{}, {}, {}]", VESSEL.roll_deg, VESSEL.pitch_deg, VESSEL.yaw_deg),
        )
        .replace("source = \"sim\"\nrate_hz = 20.0", source)
        .replace(
            "[rig]\n",
            &format!(
                "[attitude]\nprotocol = \"{protocol}\"\nsigns = [{:?}, {:?}, {:?}]\n\n[rig]\n",
                signs[0], signs[1], signs[2]
            ),
        );
    if let Some(s) = sim_signs {
        // The scene's tables go before the first [[node]] (after it they would be the node's).
        let table = format!("[scene.sensor]\nsigns = [{:?}, {:?}, {:?}]\n\n[[node]]", s[0], s[1], s[2]);
        text = text.replacen("[[node]]", &table, 1);
    }
    let path = sb.dir.path().join("tilted.toml");
    std::fs::write(&path, text).unwrap();
    path
}

const VESSEL: EulerDeg = EulerDeg { roll_deg: 2.4, pitch_deg: -1.7, yaw_deg: 33.0 };

/// The vessel's attitude as a device with these signs reports it.
fn device(signs: [f64; 3]) -> EulerDeg {
    EulerDeg::new(VESSEL.roll_deg * signs[0], VESSEL.pitch_deg * signs[1], VESSEL.yaw_deg * signs[2])
}

/// Runs a live pipeline for 5 s while `feed` sends sentences; checks the measurements against
/// the truth (the default scene, leaning 4° towards azimuth 30°).
fn live(
    sb: &Sandbox,
    path: &std::path::Path,
    what: &str,
    feed: impl FnOnce(Arc<AtomicBool>) -> std::thread::JoinHandle<()>,
) -> String {
    let stop = Arc::new(AtomicBool::new(false));
    let sender = feed(stop.clone());
    let mut child = sb
        .command()
        .arg("run")
        .arg(path)
        .args(["--seconds", "5", "--no-rerun", "--out"])
        .arg(sb.out())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let err_pipe = child.stderr.take().unwrap();
    let err_reader = std::thread::spawn(move || std::io::read_to_string(err_pipe).unwrap_or_default());
    let status = wait_with(&mut child, Duration::from_secs(120), |_| {});
    stop.store(true, Ordering::Relaxed);
    sender.join().unwrap();
    let err = err_reader.join().unwrap();
    assert!(status.success(), "{what}: {err}");
    let lines = read_jsonl(&sb.out().join("measurements.jsonl"));
    let ok = lines.iter().filter(|l| l["status"] == "ok").count();
    assert!(lines.len() >= 20 && ok * 10 >= lines.len() * 8, "{what}: {ok} of {} ok", lines.len());
    let s = summary(&sb.out());
    let (vert, azimuth) = (max_error(&s, "verticality_deg"), max_error(&s, "azimuth_deg"));
    assert!(vert <= 0.02, "{what}: verticality off by {vert}°");
    assert!(azimuth <= 0.05, "{what}: azimuth off by {azimuth}°");
    format!("{what}: verticality {vert:.4}°, azimuth {azimuth:.4}°")
}

#[test]
fn live_sources_with_flipped_signs() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let mut report = Vec::new();

    // The simulator's own sensor, its device signs flipped.
    let sb = Sandbox::new("signssim");
    let signs = [-1.0, -1.0, 1.0];
    let path = tilted_pipeline(&sb, "source = \"sim\"\nrate_hz = 20.0", "csv", signs, Some(signs));
    report.push(live(&sb, &path, "sim", |_| std::thread::spawn(|| {})));

    // UDP: $PSXN,23 datagrams.
    let sb = Sandbox::new("signsudp");
    let signs = [1.0, -1.0, -1.0];
    let port = std::net::UdpSocket::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port();
    let path = tilted_pipeline(&sb, &format!("source = \"udp\"\nlisten = \"127.0.0.1:{port}\""), "psxn23", signs, None);
    report.push(live(&sb, &path, "udp psxn23", |stop| {
        std::thread::spawn(move || {
            let s = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
            while !stop.load(Ordering::Relaxed) {
                for line in plumb_sensors::write_sentence(Protocol::Psxn23, &device(signs), 0.0, 0.0) {
                    let _ = s.send_to(format!("{line}\r\n").as_bytes(), ("127.0.0.1", port));
                }
                std::thread::sleep(Duration::from_millis(50));
            }
        })
    }));

    // UDP: TSS1, and the heading from a gyro compass on a second input of the attitude node.
    let sb = Sandbox::new("signsgyro");
    let signs = [1.0, 1.0, -1.0];
    let (port, gyro) = {
        let free = || std::net::UdpSocket::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port();
        (free(), free())
    };
    let keys = format!(
        "source = \"udp\"\nlisten = \"127.0.0.1:{port}\"\nheading = {{ source = \"udp\", listen = \"127.0.0.1:{gyro}\" }}"
    );
    let path = tilted_pipeline(&sb, &keys, "tss1", signs, None);
    report.push(live(&sb, &path, "udp tss1 + udp gyro", |stop| {
        std::thread::spawn(move || {
            let s = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
            let e = device(signs);
            for i in 0.. {
                if stop.load(Ordering::Relaxed) {
                    break;
                }
                for line in plumb_sensors::write_sentence(Protocol::Tss1, &e, 0.0, 0.0) {
                    let _ = s.send_to(format!("{line}\r\n").as_bytes(), ("127.0.0.1", port));
                }
                // The gyro at 10 Hz.
                if i % 2 == 0 {
                    let _ = s.send_to(
                        format!("{}\r\n", plumb_sensors::write_hdt(e.yaw_deg)).as_bytes(),
                        ("127.0.0.1", gyro),
                    );
                }
                std::thread::sleep(Duration::from_millis(50));
            }
        })
    }));

    // TCP: TSS1 with a gyro compass's $HEHDT on the same stream.
    let sb = Sandbox::new("signstcp");
    let signs = [-1.0, 1.0, -1.0];
    let listener = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let port = listener.local_addr().unwrap().port();
    let path = tilted_pipeline(&sb, &format!("source = \"tcp\"\nconnect = \"127.0.0.1:{port}\""), "tss1", signs, None);
    report.push(live(&sb, &path, "tcp tss1+hdt", |stop| {
        std::thread::spawn(move || {
            listener.set_nonblocking(true).unwrap();
            while !stop.load(Ordering::Relaxed) {
                let Ok((mut s, _)) = listener.accept() else {
                    std::thread::sleep(Duration::from_millis(20));
                    continue;
                };
                let e = device(signs);
                while !stop.load(Ordering::Relaxed) {
                    let mut lines = plumb_sensors::write_sentence(Protocol::Tss1, &e, 0.0, 0.0);
                    lines.push(plumb_sensors::write_hdt(e.yaw_deg));
                    if lines.iter().any(|l| s.write_all(format!("{l}\r\n").as_bytes()).is_err()) {
                        break;
                    }
                    std::thread::sleep(Duration::from_millis(50));
                }
            }
        })
    }));

    // Serial (a FIFO stands in for the device): $PASHR, stamped on its own UTC time.
    let sb = Sandbox::new("signsserial");
    let signs = [-1.0, 1.0, 1.0];
    let dev = sb.dir.path().join("ttyFAKE");
    assert!(std::process::Command::new("mkfifo").arg(&dev).status().unwrap().success());
    let path =
        tilted_pipeline(&sb, &format!("source = \"serial\"\ndevice = \"{}\"", dev.display()), "pashr", signs, None);
    report.push(live(&sb, &path, "serial pashr", |stop| {
        std::thread::spawn(move || {
            let Ok(mut f) = std::fs::OpenOptions::new().write(true).open(&dev) else { return };
            while !stop.load(Ordering::Relaxed) {
                let now = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).unwrap().as_secs_f64();
                for line in plumb_sensors::write_sentence(Protocol::Pashr, &device(signs), 0.0, now % 86_400.0) {
                    if f.write_all(format!("{line}\r\n").as_bytes()).is_err() {
                        return;
                    }
                }
                std::thread::sleep(Duration::from_millis(50));
            }
        })
    }));
    eprintln!("{}", report.join("\n"));
}
