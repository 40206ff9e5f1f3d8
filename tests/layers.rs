//! The layering of the workspace, checked from the manifests: crates only point down
//! (shm_types → libraries → nodes → the plumb command), and no node crate depends on another.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)] // test code: a failed unwrap is a failed test

use std::collections::BTreeMap;

const NODES: [&str; 5] = ["plumb-camera", "plumb-attitude", "plumb-axis", "plumb-fusion", "plumb-publish"];

/// The plumb crates each member depends on (normal dependencies only), by package name.
fn manifests() -> BTreeMap<String, Vec<String>> {
    let root = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let ws: toml::Table = toml::from_str(&std::fs::read_to_string(root.join("Cargo.toml")).unwrap()).unwrap();
    let members = ws["workspace"]["members"].as_array().unwrap();
    let mut out = BTreeMap::new();
    for m in members {
        let text = std::fs::read_to_string(root.join(m.as_str().unwrap()).join("Cargo.toml")).unwrap();
        let t: toml::Table = toml::from_str(&text).unwrap();
        let name = t["package"]["name"].as_str().unwrap().to_string();
        let deps =
            t.get("dependencies").and_then(|d| d.as_table()).map(|d| d.keys().cloned().collect()).unwrap_or_default();
        out.insert(name, deps);
    }
    out
}

fn plumb_deps(deps: &[String]) -> Vec<&str> {
    deps.iter().map(String::as_str).filter(|d| d.starts_with("plumb-")).collect()
}

#[test]
fn crates_only_point_down() {
    let m = manifests();
    let shm = &m["plumb-shm-types"];
    assert_eq!(shm, &vec!["iceoryx2".to_string()], "shm_types depends on iceoryx2 only");
    assert!(plumb_deps(&m["plumb-model"]).is_empty(), "the model depends on no plumb crate");
    for lib in ["plumb-model", "plumb-sim", "plumb-vision", "plumb-runtime", "plumb-sensors", "plumb-shm-types"] {
        for d in plumb_deps(&m[lib]) {
            assert!(!NODES.contains(&d), "library {lib} depends on node crate {d}");
        }
    }
    for node in NODES {
        for d in plumb_deps(&m[node]) {
            assert!(!NODES.contains(&d), "node crate {node} depends on node crate {d}");
        }
    }
    for (name, deps) in &m {
        if name != "plumb-vision" {
            assert!(!deps.iter().any(|d| d == "opencv"), "{name} uses OpenCV; only plumb-vision may");
        }
    }
}
