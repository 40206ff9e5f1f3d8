//! The outputs as the vessel's systems receive them. An NMEA listener on a UDP socket, a
//! Modbus TCP client (`tokio-modbus`'s client, not plumb's server code) and a Zenoh session
//! in this test's process read a live run of the default scene, and each is checked against the
//! run's `measurements.jsonl`. Then the tolerance alarm, raised and cleared, with its command.
//! Loopback only: every socket is on 127.0.0.1, and Zenoh's scouting is off.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)] // test code

mod util;

use std::net::{SocketAddr, TcpListener, UdpSocket};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;
use util::*;
use zenoh::Wait;

fn free_tcp_port() -> u16 {
    TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port()
}

/// `$body*hh\r\n` with a checksum that matches: the body, else a panic naming the sentence.
fn checked_body(sentence: &str) -> &str {
    let s = sentence.strip_suffix("\r\n").unwrap_or_else(|| panic!("no CR LF: {sentence:?}"));
    assert!(sentence.len() <= 82, "longer than NMEA's 82 characters: {sentence:?}");
    let s = s.strip_prefix('$').unwrap_or_else(|| panic!("no $: {sentence:?}"));
    let (body, hh) = s.rsplit_once('*').unwrap_or_else(|| panic!("no checksum: {sentence:?}"));
    let sum = body.bytes().fold(0u8, |a, b| a ^ b);
    assert_eq!(format!("{sum:02X}"), hh, "checksum of {sentence:?}");
    body
}

/// The signed tilt in one vertical plane from its angle (INTERFACES.md §1): 0 when vertical.
fn tilt(angle_deg: f64) -> f64 {
    if angle_deg >= 0.0 {
        90.0 - angle_deg
    } else {
        -90.0 - angle_deg
    }
}

fn field(fields: &[&str], i: usize) -> Option<f64> {
    fields.get(i).filter(|f| !f.is_empty()).map(|f| f.parse().unwrap_or_else(|_| panic!("field {i} of {fields:?}")))
}

/// Whether `got` (a sentence's field, `decimals` decimals) is `want` rounded, or both none.
fn same(got: Option<f64>, want: Option<f64>, decimals: i32) -> bool {
    match (got, want) {
        (None, None) => true,
        (Some(g), Some(w)) => (g - w).abs() <= 0.5 * 10f64.powi(-decimals) + 1e-9,
        _ => false,
    }
}

fn utc_hhmmss(t_ns: i64) -> String {
    let centis = t_ns.div_euclid(10_000_000);
    let s = centis.rem_euclid(8_640_000) / 100;
    format!("{:02}{:02}{:02}.{:02}", s / 3600, s / 60 % 60, s % 60, centis.rem_euclid(100))
}

/// Zenoh in this process: a peer listening on `port` of 127.0.0.1, scouting off.
fn zenoh_listener(port: u16) -> zenoh::Session {
    let mut c = zenoh::Config::default();
    c.insert_json5("mode", "\"peer\"").unwrap();
    c.insert_json5("listen/endpoints", &format!("[\"tcp/127.0.0.1:{port}\"]")).unwrap();
    c.insert_json5("scouting/multicast/enabled", "false").unwrap();
    zenoh::open(c).wait().unwrap()
}

/// One read of the Modbus map: the 19 input registers, and the same by function 03.
type Read = (Vec<u16>, Vec<u16>);

/// Reads registers 0–18 every 100 ms until `stop`, from a client of its own.
fn modbus_reader(addr: SocketAddr, stop: Arc<AtomicBool>) -> std::thread::JoinHandle<(Vec<Read>, bool)> {
    std::thread::spawn(move || {
        use tokio_modbus::prelude::*;
        let rt = tokio::runtime::Builder::new_current_thread().enable_all().build().unwrap();
        rt.block_on(async move {
            let mut reads = Vec::new();
            let mut refused_beyond_the_map = false;
            let mut ctx = None;
            while !stop.load(Ordering::Relaxed) {
                if ctx.is_none() {
                    ctx = tokio_modbus::client::tcp::connect(addr).await.ok();
                }
                let mut lost = false;
                if let Some(c) = ctx.as_mut() {
                    match (c.read_input_registers(0, 19).await, c.read_holding_registers(0, 19).await) {
                        (Ok(Ok(input)), Ok(Ok(holding))) => reads.push((input, holding)),
                        _ => lost = true,
                    }
                    if !refused_beyond_the_map {
                        if let Ok(r) = c.read_input_registers(10, 20).await {
                            refused_beyond_the_map = r == Err(ExceptionCode::IllegalDataAddress);
                        }
                    }
                }
                if lost {
                    ctx = None;
                }
                tokio::time::sleep(Duration::from_millis(100)).await;
            }
            (reads, refused_beyond_the_map)
        })
    })
}

fn float_of(hi: u16, lo: u16) -> f32 {
    f32::from_bits((u32::from(hi) << 16) | u32::from(lo))
}

#[test]
fn nmea_modbus_and_zenoh_receive_every_measurement() {
    let _one = SERIAL.lock();
    let sb = Sandbox::new("outputs");
    let nmea = UdpSocket::bind("127.0.0.1:0").unwrap();
    nmea.set_read_timeout(Some(Duration::from_millis(200))).unwrap();
    let (modbus_port, zenoh_port) = (free_tcp_port(), free_tcp_port());
    let session = zenoh_listener(zenoh_port);
    let subscriber = session.declare_subscriber("plumb/site7/**").wait().unwrap();

    let text = std::fs::read_to_string(repo().join("pipeline.toml")).unwrap()
        + &format!(
            r#"
[[node]]
name = "nmea"
kind = "nmea"
udp = "{}"
talker = "II"

[[node]]
name = "modbus"
kind = "modbus"
listen = "127.0.0.1:{modbus_port}"

[[node]]
name = "zenoh"
kind = "zenoh"
connect = ["tcp/127.0.0.1:{zenoh_port}"]
key = "plumb/site7/measurement"
status_key = "plumb/site7/status"
attitude_out = "plumb/site7/attitude"
"#,
            nmea.local_addr().unwrap()
        );
    let path = sb.dir.path().join("pipeline.toml");
    std::fs::write(&path, text).unwrap();

    let stop = Arc::new(AtomicBool::new(false));
    let datagrams = Arc::new(Mutex::new(Vec::<String>::new()));
    let listener = {
        let (stop, datagrams) = (stop.clone(), datagrams.clone());
        std::thread::spawn(move || {
            let mut buf = [0u8; 2048];
            while !stop.load(Ordering::Relaxed) {
                if let Ok((n, _)) = nmea.recv_from(&mut buf) {
                    datagrams.lock().unwrap().push(String::from_utf8_lossy(&buf[..n]).into_owned());
                }
            }
        })
    };
    let modbus = modbus_reader(format!("127.0.0.1:{modbus_port}").parse().unwrap(), stop.clone());
    let received = Arc::new(Mutex::new(Vec::<(String, String)>::new()));
    let zenoh_reader = {
        let (stop, received) = (stop.clone(), received.clone());
        std::thread::spawn(move || {
            while !stop.load(Ordering::Relaxed) {
                if let Ok(Some(s)) = subscriber.recv_timeout(Duration::from_millis(200)) {
                    let text = s.payload().try_to_string().unwrap().into_owned();
                    received.lock().unwrap().push((s.key_expr().to_string(), text));
                }
            }
        })
    };

    let mut child = sb.spawn_run(&path, "8");
    let (out, err) = (child.stdout.take().unwrap(), child.stderr.take().unwrap());
    let out = std::thread::spawn(move || std::io::read_to_string(out).unwrap_or_default());
    let err = std::thread::spawn(move || std::io::read_to_string(err).unwrap_or_default());
    let status = wait_with(&mut child, Duration::from_secs(120), |_| {});
    // What is still on its way over loopback.
    std::thread::sleep(Duration::from_millis(500));
    stop.store(true, Ordering::Relaxed);
    let (_out, err) = (out.join().unwrap(), err.join().unwrap());
    assert!(status.success(), "{err}");
    listener.join().unwrap();
    let (reads, refused) = modbus.join().unwrap();
    zenoh_reader.join().unwrap();
    session.close().wait().unwrap();
    assert!(sb.leftovers().is_empty(), "{:?}", sb.leftovers());

    let lines = read_jsonl(&sb.out().join("measurements.jsonl"));
    let ok = lines.iter().filter(|l| l["status"] == "ok").count();
    assert!(lines.len() >= 50 && ok * 10 >= lines.len() * 9, "{ok} ok of {}", lines.len());
    let cameras = ["left", "right"];
    let code_of = |l: &serde_json::Value| {
        plumb_shm_types::measurement_status::ALL
            .into_iter()
            .find(|&c| {
                (0..cameras.len()).any(|i| {
                    plumb_shm_types::measurement_status::name(c, Some(cameras[i])) == l["status"].as_str().unwrap()
                })
            })
            .unwrap_or_else(|| panic!("a status with no code: {l}"))
    };

    // NMEA: an XDR and a PPLMV for every measurement, in order, checksums right, values those
    // of the line to the sentence's precision.
    let datagrams = datagrams.lock().unwrap().clone();
    let (xdr, plmv): (Vec<_>, Vec<_>) =
        datagrams.iter().map(|d| checked_body(d)).partition(|b| b.starts_with("IIXDR,"));
    assert!(plmv.iter().all(|b| b.starts_with("PPLMV,")), "{plmv:?}");
    assert_eq!((xdr.len(), plmv.len()), (lines.len(), lines.len()), "one XDR and one PPLMV per measurement");
    for ((x, p), l) in xdr.iter().zip(&plmv).zip(&lines) {
        let x: Vec<&str> = x.split(',').collect();
        assert_eq!(
            [x[1], x[3], x[4], x[5], x[7], x[8], x[9], x[11], x[12]],
            ["A", "D", "PILE_X", "A", "D", "PILE_Y", "A", "D", "PILE_INCL"]
        );
        let f = |k: &str| l[k].as_f64();
        assert!(same(field(&x, 2), f("roll_deg").map(tilt), 3), "{x:?} {l}");
        assert!(same(field(&x, 6), f("pitch_deg").map(tilt), 3), "{x:?} {l}");
        assert!(same(field(&x, 10), f("inclination_deg"), 3), "{x:?} {l}");
        let p: Vec<&str> = p.split(',').collect();
        assert_eq!(p[1], utc_hhmmss(l["t_ns"].as_i64().unwrap()), "{p:?} {l}");
        assert!(same(field(&p, 2), f("verticality_deg"), 4), "{p:?} {l}");
        assert!(same(field(&p, 3), f("inclination_deg"), 4), "{p:?} {l}");
        assert!(same(field(&p, 4), f("azimuth_deg"), 2), "{p:?} {l}");
        assert!(same(field(&p, 6), f("sigma_deg"), 4), "{p:?} {l}");
        assert_eq!(p[5], if l["status"] == "ok" { "T" } else { "" });
        assert_eq!(p[7].parse::<u32>().unwrap(), code_of(l), "{p:?} {l}");
        let band = l["tolerance"].as_str().map_or("", |b| &b[..1]).to_uppercase();
        assert_eq!((p[9], p[10]), (band.as_str(), if l["alarm"] == true { "1" } else { "0" }), "{p:?} {l}");
    }

    // Modbus: the registers a PLC reads are a measurement of the run, to float32, and the
    // heartbeat counts the seconds.
    assert!(reads.len() >= 30, "{} reads", reads.len());
    assert!(refused, "a read beyond the map is refused with IllegalDataAddress");
    let mut matched = 0;
    let same_seq = reads.iter().filter(|(i, h)| i[13] == h[13] && i[12] == h[12]).count();
    assert!(same_seq >= 10, "{same_seq} pairs of reads of one measurement");
    for (regs, holding) in &reads {
        if regs[13] == holding[13] && regs[12] == holding[12] {
            assert_eq!(regs[..13], holding[..13], "functions 03 and 04 read one map");
        }
        if regs[12] == 0xFFFF {
            continue; // before the first measurement
        }
        let l = lines
            .iter()
            .find(|l| (l["seq"].as_u64().unwrap() & 0xFFFF) as u16 == regs[13])
            .unwrap_or_else(|| panic!("registers {regs:?} hold no measurement of the run"));
        assert_eq!(u32::from(regs[12]), code_of(l));
        for (i, key) in ["verticality_deg", "inclination_deg", "azimuth_deg", "roll_deg", "pitch_deg", "sigma_deg"]
            .iter()
            .enumerate()
        {
            let got = float_of(regs[2 * i], regs[2 * i + 1]);
            match l[key].as_f64() {
                Some(want) => assert_eq!(got, want as f32, "register {} ({key}) of {l}", 2 * i),
                None => assert!(got.is_nan(), "register {} ({key}) of a measurement that is not ok", 2 * i),
            }
        }
        let band = ["within", "near", "outside"].iter().position(|b| l["tolerance"] == *b).map_or(0, |i| i + 1);
        assert_eq!((regs[15], regs[16]), (band as u16, u16::from(l["alarm"] == true)), "{regs:?} {l}");
        matched += 1;
    }
    assert!(matched >= 20, "{matched} reads matched a measurement");
    let beats: Vec<u16> = reads.iter().map(|(r, _)| r[14]).collect();
    assert!(beats.windows(2).all(|w| w[1] >= w[0]), "the heartbeat only counts up: {beats:?}");
    let counted = beats.last().unwrap() - beats[0];
    assert!((4..=12).contains(&counted), "the heartbeat counted {counted} over the reads of an 8 s run: {beats:?}");

    // Zenoh: every measurement, as its JSONL line (but the latencies, which each output stamps
    // as far as it goes), and the nodes' status.
    let received = received.lock().unwrap().clone();
    let measurements: Vec<serde_json::Value> = received
        .iter()
        .filter(|(k, _)| k == "plumb/site7/measurement")
        .map(|(_, t)| serde_json::from_str(t).unwrap())
        .collect();
    assert_eq!(measurements.len(), lines.len(), "every measurement over Zenoh");
    for (got, want) in measurements.iter().zip(&lines) {
        let strip = |v: &serde_json::Value| {
            let mut v = v.clone();
            v.as_object_mut().unwrap().remove("latency_us");
            v
        };
        assert_eq!(strip(got), strip(want));
    }
    let status_nodes: std::collections::BTreeSet<String> = received
        .iter()
        .filter(|(k, _)| k == "plumb/site7/status")
        .map(|(_, t)| serde_json::from_str::<serde_json::Value>(t).unwrap()["node"].as_str().unwrap().to_string())
        .collect();
    for node in ["camera-left", "axis-right", "fusion", "publish", "nmea", "modbus", "zenoh"] {
        assert!(status_nodes.contains(node), "no status of {node} over Zenoh: {status_nodes:?}");
    }
    // The attitude at the sensor's 20 Hz, of a level vessel.
    let attitude: Vec<serde_json::Value> = received
        .iter()
        .filter(|(k, _)| k == "plumb/site7/attitude")
        .map(|(_, t)| serde_json::from_str(t).unwrap())
        .collect();
    assert!(attitude.len() >= 100, "{} attitude samples over Zenoh in 8 s", attitude.len());
    let level = |a: &serde_json::Value| {
        a["roll_deg"].as_f64().unwrap().abs() < 1e-9
            && (a["global_from_hull_wxyz"][0].as_f64().unwrap() - 1.0).abs() < 1e-12
    };
    assert!(attitude.iter().all(level), "{:?}", attitude.first());
}

#[test]
fn a_remote_attitude_sensor_over_zenoh_feeds_the_measurement() {
    let _one = SERIAL.lock();
    let sb = Sandbox::new("zattitude");
    let port = free_tcp_port();
    // The default pipeline, its attitude node replaced by a Zenoh node that takes the samples
    // another host puts: here this test, as that host, sends a level vessel's attitude at 50 Hz.
    let text = std::fs::read_to_string(repo().join("pipeline.toml")).unwrap().replace(
        "name = \"attitude\"\nkind = \"attitude\"\nsource = \"sim\"\nrate_hz = 20.0",
        &format!("name = \"attitude\"\nkind = \"zenoh\"\nlisten = [\"tcp/127.0.0.1:{port}\"]\nattitude_in = \"vessel/attitude\""),
    );
    assert!(text.contains("attitude_in"), "pipeline.toml changed");
    let path = sb.dir.path().join("pipeline.toml");
    std::fs::write(&path, text).unwrap();
    let stop = Arc::new(AtomicBool::new(false));
    let sender = {
        let stop = stop.clone();
        std::thread::spawn(move || {
            let mut c = zenoh::Config::default();
            c.insert_json5("mode", "\"peer\"").unwrap();
            c.insert_json5("connect/endpoints", &format!("[\"tcp/127.0.0.1:{port}\"]")).unwrap();
            c.insert_json5("listen/endpoints", "[]").unwrap();
            c.insert_json5("scouting/multicast/enabled", "false").unwrap();
            let session = zenoh::open(c).wait().unwrap();
            let publisher = session.declare_publisher("vessel/attitude").wait().unwrap();
            let mut seq = 0u64;
            while !stop.load(Ordering::Relaxed) {
                let t_ns =
                    std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).unwrap().as_nanos() as i64;
                let json = format!(
                    "{{\"t_ns\":{t_ns},\"seq\":{seq},\"global_from_hull_wxyz\":[1.0,0.0,0.0,0.0],\"roll_deg\":0.0,\"pitch_deg\":0.0,\"yaw_deg\":0.0}}"
                );
                publisher.put(json).wait().unwrap();
                // A garbled one now and then: refused and counted, the rest go on.
                if seq % 100 == 7 {
                    publisher.put("{\"t_ns\": \"soon\"}").wait().unwrap();
                }
                seq += 1;
                std::thread::sleep(Duration::from_millis(20));
            }
            session.close().wait().unwrap();
        })
    };
    let (status, _, err) = run_to_end(
        sb.command().arg("run").arg(&path).args(["--seconds", "8", "--no-rerun", "--out"]).arg(sb.out()),
        Duration::from_secs(120),
    );
    stop.store(true, Ordering::Relaxed);
    sender.join().unwrap();
    assert!(status.success(), "{err}");
    let mut lines = read_jsonl(&sb.out().join("measurements.jsonl"));
    // Until the remote's link is up (its first connect may come before this side listens, and
    // it retries a second later), the measurements rightly have no attitude.
    let start_up = lines.iter().take_while(|l| l["status"] != "ok").count();
    let waiting = |l: &serde_json::Value| l["status"].as_str().is_some_and(|s| s.contains("attitude"));
    assert!(lines[..start_up].iter().all(waiting), "{:?}", &lines[..start_up]);
    lines.drain(..start_up);
    let ok: Vec<_> = lines.iter().filter(|l| l["status"] == "ok").collect();
    assert!(ok.len() >= 40 && ok.len() * 20 >= lines.len() * 19, "{} ok of {}: {err}", ok.len(), lines.len());
    for l in &ok {
        let e = (l["verticality_deg"].as_f64().unwrap() - 89.5).abs();
        assert!(e < 0.01, "{l}");
        assert_eq!(l["azimuth_reference"], "global");
    }
    assert!(err.contains("is refused"), "the garbled samples are said: {err}");
}

/// The band and alarm of a stream of inclinations, as docs/OUTPUTS.md defines them (written
/// here again, not taken from plumb): a band rises at its threshold, falls only
/// `hysteresis` below it, and holds through measurements without angles.
fn expected_bands(inclinations: &[Option<f64>], (near, tol, h): (f64, f64, f64)) -> Vec<(Option<&'static str>, bool)> {
    let rank = |x: f64, lower: f64| {
        if x > tol - lower {
            2
        } else if x > near - lower {
            1
        } else {
            0
        }
    };
    let mut band: Option<usize> = None;
    inclinations
        .iter()
        .map(|x| {
            let now = x.map(|x| {
                let (rise, fall) = (rank(x, 0.0), rank(x, h));
                let b = match band {
                    Some(b) if rise > b => rise,
                    Some(b) if fall < b => fall,
                    Some(b) => b,
                    None => rise,
                };
                band = Some(b);
                ["within", "near", "outside"][b]
            });
            (now, band == Some(2))
        })
        .collect()
}

#[test]
fn the_alarm_is_raised_and_cleared_with_hysteresis_and_runs_its_command() {
    let _one = SERIAL.lock();
    let sb = Sandbox::new("alarm");
    // A pile 0.05° from vertical, seen from a vessel that rolls ±0.25° every 4 s through a
    // sensor whose roll sign the rig does not undo: the measured inclination swings from
    // about 0 to 0.5°, across the 0.25° tolerance and back, twice in the run.
    let scene = sb.dir.path().join("swinging.toml");
    std::fs::write(
        &scene,
        format!(
            "pile_diameter_mm = 5000.0\npile_top_mm = 25000.0\ninclination_deg = 0.05\nazimuth_deg = 0.0\n\
             [layout]\ndistance_s_mm = 30000.0\naxis_angle_deg = 90.0\n\
             [motion]\nroll_amplitude_deg = 0.25\nroll_period_s = 4.0\n\
             [sensor]\nsigns = [-1.0, 1.0, 1.0]\n{SMALL_CAMERA_AND_LOOK}"
        ),
    )
    .unwrap();
    let log = sb.dir.path().join("horn.log");
    let text = std::fs::read_to_string(repo().join("pipeline.toml")).unwrap().replace(
        "kind = \"publish\"",
        &format!(
            "kind = \"publish\"\nalarm_command = [\"sh\", \"-c\", \"echo $PLUMB_ALARM $PLUMB_SEQ >> {}\"]",
            log.display()
        ),
    );
    let path = sb.dir.path().join("pipeline.toml");
    std::fs::write(&path, text).unwrap();
    let (status, _, err) = run_to_end(
        sb.command()
            .arg("run")
            .arg(&path)
            .arg("--scene")
            .arg(&scene)
            .args(["--seconds", "10", "--no-rerun", "--out"])
            .arg(sb.out()),
        Duration::from_secs(120),
    );
    assert!(status.success(), "{err}");
    let lines = read_jsonl(&sb.out().join("measurements.jsonl"));
    let inclinations: Vec<Option<f64>> = lines.iter().map(|l| l["inclination_deg"].as_f64()).collect();
    let expected = expected_bands(&inclinations, (0.2, 0.25, 0.01));
    let mut changes = Vec::new();
    let mut raised = false;
    for (l, (band, alarm)) in lines.iter().zip(&expected) {
        assert_eq!(l["tolerance"].as_str(), *band, "{l}");
        assert_eq!(l["alarm"].as_bool(), Some(*alarm), "{l}");
        if *alarm != raised {
            raised = *alarm;
            changes.push(format!("{} {}", if raised { "raised" } else { "cleared" }, l["seq"]));
        }
    }
    let raises = changes.iter().filter(|c| c.starts_with("raised")).count();
    let clears = changes.len() - raises;
    assert!(raises >= 1 && clears >= 1, "the run should raise and clear the alarm: {changes:?}");
    // No chatter: each change is where the inclination passed the band's edge, as the rule above
    // says (checked line by line); a value hovering at 0.25° ± noise changes nothing
    // (`plumb_model::tolerance` tests it). How far apart the changes come depends on how fast the
    // host measures, which this test does not assume.
    let horn = std::fs::read_to_string(&log).unwrap_or_default();
    assert_eq!(horn.lines().collect::<Vec<_>>(), changes, "the alarm command ran once per change, in order");
    assert!(err.contains("ALARM: inclination"), "{err}");
    assert!(err.contains("alarm cleared"), "{err}");
}

#[test]
fn nmea_over_a_serial_port() {
    use rustix::pty::{grantpt, openpt, ptsname, unlockpt, OpenptFlags};
    let _one = SERIAL.lock();
    let sb = Sandbox::new("nmeaserial");
    // A pseudo-terminal stands in for the serial line: the node writes to its device end, this
    // test reads the other, as the receiving instrument would.
    let master = openpt(OpenptFlags::RDWR | OpenptFlags::NOCTTY).unwrap();
    grantpt(&master).unwrap();
    unlockpt(&master).unwrap();
    let device = ptsname(&master, Vec::new()).unwrap().into_string().unwrap();
    let text = std::fs::read_to_string(repo().join("pipeline.toml")).unwrap()
        + &format!("\n[[node]]\nname = \"nmea\"\nkind = \"nmea\"\nserial = \"{device}\"\nbaud = 115200\n");
    let path = sb.dir.path().join("pipeline.toml");
    std::fs::write(&path, text).unwrap();
    let mut line = std::fs::File::from(master);
    let reader = std::thread::spawn(move || {
        use std::io::Read;
        let mut all = Vec::new();
        let mut buf = [0u8; 4096];
        // The device end closes when the node exits: the read then fails (EIO) and ends.
        while let Ok(n) = line.read(&mut buf) {
            if n == 0 {
                break;
            }
            all.extend_from_slice(&buf[..n]);
        }
        String::from_utf8_lossy(&all).into_owned()
    });
    let (status, _, err) = run_to_end(
        sb.command().arg("run").arg(&path).args(["--seconds", "5", "--no-rerun", "--out"]).arg(sb.out()),
        Duration::from_secs(120),
    );
    assert!(status.success(), "{err}");
    let received = reader.join().unwrap();
    let lines = read_jsonl(&sb.out().join("measurements.jsonl"));
    let sentences: Vec<String> = received.split_inclusive("\r\n").map(str::to_string).collect();
    assert!(sentences.iter().all(|s| s.ends_with("\r\n")), "a sentence cut short: {sentences:?}");
    let plmv: Vec<&str> = sentences.iter().map(|s| checked_body(s)).filter(|b| b.starts_with("PPLMV,")).collect();
    assert_eq!(plmv.len(), lines.len(), "one PPLMV per measurement over the serial line");
    for (p, l) in plmv.iter().zip(&lines) {
        let f: Vec<&str> = p.split(',').collect();
        assert!(same(field(&f, 3), l["inclination_deg"].as_f64(), 4), "{p} {l}");
    }
}
