//! The node contract, as a user meets it: a bad key in any node's table, an unknown kind, an
//! exec node without its executable, a graph with a cycle or an input nothing writes: each
//! makes `plumb run` fail before any process starts, naming the file, the node and the key.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)] // test code: a failed unwrap is a failed test

mod util;

use util::*;

fn pipeline() -> toml::Table {
    toml::from_str(&std::fs::read_to_string(repo().join("pipeline.toml")).unwrap()).unwrap()
}

fn nodes(t: &mut toml::Table) -> &mut Vec<toml::Value> {
    t.get_mut("node").and_then(|n| n.as_array_mut()).unwrap()
}

/// Runs the edited pipeline; returns stderr, after checking that the run failed before any
/// process started (the output folder is created just before the first node starts).
fn refused(sb: &Sandbox, file: &str, t: &toml::Table) -> String {
    let path = sb.dir.path().join(file);
    std::fs::write(&path, toml::to_string(t).unwrap()).unwrap();
    let out = sb.command().arg("run").arg(&path).args(["--seconds", "5", "--out"]).arg(sb.out()).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr).to_string();
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(!sb.out().exists(), "the run got as far as its output folder: {err}");
    assert!(err.contains(file), "the message names the file: {err}");
    assert!(sb.leftovers().is_empty(), "shared memory left behind: {:?}", sb.leftovers());
    err
}

#[test]
fn a_bad_key_in_any_node_fails_before_anything_starts() {
    let sb = Sandbox::new("badkey");
    let names: Vec<String> = nodes(&mut pipeline()).iter().map(|n| n["name"].as_str().unwrap().to_string()).collect();
    assert_eq!(names.len(), 7);
    for (i, name) in names.iter().enumerate() {
        let mut t = pipeline();
        nodes(&mut t)[i].as_table_mut().unwrap().insert("frobnicate_hz".into(), toml::Value::Integer(3));
        let err = refused(&sb, "bad_key.toml", &t);
        assert!(err.contains(&format!("node {name}:")) && err.contains("frobnicate_hz"), "{name}: {err}");
    }
}

/// A heading input (a gyro compass), which only a live attitude stream can take.
fn heading() -> toml::Table {
    toml::from_str("source = \"udp\"\nlisten = \"127.0.0.1:5603\"").unwrap()
}

#[test]
fn a_bad_value_is_refused_by_its_kind() {
    let sb = Sandbox::new("badvalue");
    let edits: [(&str, &str, toml::Value, &str); 9] = [
        ("camera-left", "source", "usb".into(), "\"usb\" is not one of"),
        ("attitude", "rate_hz", 0.0.into(), "rate_hz"),
        ("axis-right", "row_step", 0.into(), "row_step"),
        ("axis-left", "gamma", 9.0.into(), "gamma must be in [0.2, 5], got 9"),
        ("fusion", "max_sigma_deg", (-1.0).into(), "max_sigma_deg"),
        ("publish", "print_every_s", f64::NAN.into(), "print_every_s"),
        ("publish", "truth_from", "no/such/dataset".into(), "truth_from \"no/such/dataset\" is not a folder"),
        ("attitude", "heading", toml::Value::Table(heading()), "a heading input merges into a live stream"),
        ("fusion", "restart", "sometimes".into(), "restart = \"sometimes\" is not one of"),
    ];
    for (node, key, value, says) in edits {
        let mut t = pipeline();
        let n = nodes(&mut t).iter_mut().find(|n| n["name"].as_str() == Some(node)).unwrap();
        n.as_table_mut().unwrap().insert(key.into(), value);
        let err = refused(&sb, "bad_value.toml", &t);
        assert!(err.contains(&format!("node {node}:")) && err.contains(says), "{node}: {err}");
    }
}

#[test]
fn kinds_and_edges_are_checked() {
    let sb = Sandbox::new("badgraph");
    let exec = |name: &str, inputs: &[&str], outputs: &[&str]| exec_node(name, "/bin/true", inputs, outputs);
    // An unknown kind: the message lists the kinds there are.
    let mut t = pipeline();
    nodes(&mut t)[0].as_table_mut().unwrap().insert("kind".into(), "webcam".into());
    let err = refused(&sb, "kind.toml", &t);
    assert!(err.contains("node camera-left: unknown kind \"webcam\"") && err.contains("\"axis\""), "{err}");
    // An exec node without its executable.
    let mut t = pipeline();
    let mut n = exec("tap", &["plumb/measurement"], &[]);
    n.as_table_mut().unwrap().remove("exec");
    nodes(&mut t).push(n);
    let err = refused(&sb, "exec.toml", &t);
    assert!(err.contains("node tap: kind = \"exec\" needs exec"), "{err}");
    // An input that no node writes.
    let mut t = pipeline();
    nodes(&mut t).push(exec("tap", &["plumb/nowhere"], &[]));
    let err = refused(&sb, "missing.toml", &t);
    assert!(err.contains("node tap: no node writes its input plumb/nowhere"), "{err}");
    // Two nodes that feed each other.
    let mut t = pipeline();
    nodes(&mut t).push(exec("ping", &["plumb/pong"], &["plumb/ping"]));
    nodes(&mut t).push(exec("pong", &["plumb/ping"], &["plumb/pong"]));
    let err = refused(&sb, "cycle.toml", &t);
    assert!(err.contains("ping, pong feed each other in a cycle"), "{err}");
}

#[test]
fn output_tables_are_checked() {
    let sb = Sandbox::new("badoutput");
    let node = |text: &str| -> toml::Value { toml::from_str(text).unwrap() };
    let cases = [
        ("name = \"n\"\nkind = \"nmea\"\nudp = \"localhost:10110\"", "expected an address HOST:PORT"),
        ("name = \"n\"\nkind = \"nmea\"\nudp = \"127.0.0.1:10110\"\ntalker = \"yx\"", "two capital letters"),
        ("name = \"n\"\nkind = \"nmea\"\nudp = \"192.168.1.255:10110\"", "set broadcast = true"),
        ("name = \"n\"\nkind = \"nmea\"", "exactly one of udp"),
        ("name = \"n\"\nkind = \"nmea\"\nserial = \"/dev/ttyS0\"\nbaud = 1234", "baud 1234 is not one of"),
        ("name = \"m\"\nkind = \"modbus\"\nlisten = \"port 502\"", "listen = \"port 502\""),
        ("name = \"m\"\nkind = \"modbus\"\nstale_after_s = 0.0", "stale_after_s must be > 0"),
        ("name = \"z\"\nkind = \"zenoh\"", "reaches no one"),
        ("name = \"z\"\nkind = \"zenoh\"\nconnect = [\"quic/127.0.0.1:7447\"]", "TCP only"),
        ("name = \"z\"\nkind = \"zenoh\"\nlisten = [\"tcp/127.0.0.1:7447\"]\nkey = \"plumb/*\"", "needs no wildcards"),
        ("name = \"p\"\nkind = \"publish\"\nalarm_command = [\"\"]", "alarm_command"),
    ];
    for (i, (text, says)) in cases.iter().enumerate() {
        let mut t = pipeline();
        nodes(&mut t).push(node(text));
        let name = node(text)["name"].as_str().unwrap().to_string();
        let err = refused(&sb, &format!("output{i}.toml"), &t);
        assert!(err.contains(&format!("node {name}:")) && err.contains(says), "{text}: {err}");
    }
    let mut t = pipeline();
    t.insert("tolerance".into(), toml::from_str::<toml::Value>("near_deg = 0.3").unwrap());
    let err = refused(&sb, "tolerance.toml", &t);
    assert!(err.contains("near_deg ≤ inclination_deg"), "{err}");
}
