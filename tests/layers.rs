//! The layering of the workspace, from `cargo metadata` and transitive: crates only point down
//! (shm_types → libraries → nodes → the plumb command), no node crate reaches another, only
//! plumb-vision reaches OpenCV, only plumb-runtime reaches the Rerun SDK, and the runtime does
//! not reach the simulator, and the integrator's SDK reaches none of them.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)] // test code: a failed unwrap is a failed test

use std::collections::{BTreeMap, BTreeSet};

const NODES: [&str; 5] = ["plumb-camera", "plumb-attitude", "plumb-axis", "plumb-fusion", "plumb-publish"];

/// The resolved graph of normal (non-dev, non-build) dependencies, by package name.
struct Graph {
    deps: BTreeMap<String, Vec<String>>,
    members: Vec<String>,
}

impl Graph {
    fn load() -> Self {
        let out = std::process::Command::new(env!("CARGO"))
            .args(["metadata", "--format-version", "1"])
            .current_dir(env!("CARGO_MANIFEST_DIR"))
            .output()
            .unwrap();
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        let meta: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        let name_of: BTreeMap<&str, &str> = meta["packages"]
            .as_array()
            .unwrap()
            .iter()
            .map(|p| (p["id"].as_str().unwrap(), p["name"].as_str().unwrap()))
            .collect();
        let mut deps = BTreeMap::new();
        for node in meta["resolve"]["nodes"].as_array().unwrap() {
            let normal: Vec<String> = node["deps"]
                .as_array()
                .unwrap()
                .iter()
                .filter(|d| d["dep_kinds"].as_array().unwrap().iter().any(|k| k["kind"].is_null()))
                .map(|d| name_of[d["pkg"].as_str().unwrap()].to_string())
                .collect();
            deps.insert(name_of[node["id"].as_str().unwrap()].to_string(), normal);
        }
        let members = meta["workspace_members"]
            .as_array()
            .unwrap()
            .iter()
            .map(|m| name_of[m.as_str().unwrap()].to_string())
            .collect();
        Self { deps, members }
    }

    /// Every package `from` reaches, not walking through `except`.
    fn reaches(&self, from: &str, except: &str) -> BTreeSet<String> {
        let mut seen = BTreeSet::new();
        let mut todo = vec![from.to_string()];
        while let Some(p) = todo.pop() {
            for d in self.deps.get(&p).into_iter().flatten() {
                if d != except && seen.insert(d.clone()) {
                    todo.push(d.clone());
                }
            }
        }
        seen
    }
}

#[test]
fn crates_only_point_down() {
    let g = Graph::load();
    assert_eq!(g.deps["plumb-shm-types"], vec!["iceoryx2".to_string()], "shm_types depends on iceoryx2 only");
    assert!(
        !g.reaches("plumb-model", "").iter().any(|d| d.starts_with("plumb-")),
        "the model depends on no plumb crate"
    );
    for lib in ["plumb-model", "plumb-sim", "plumb-vision", "plumb-runtime", "plumb-sensors", "plumb-shm-types"] {
        for node in NODES {
            assert!(!g.reaches(lib, "").contains(node), "library {lib} reaches node crate {node}");
        }
    }
    for node in NODES {
        for other in NODES {
            assert!(!g.reaches(node, "").contains(other), "node crate {node} reaches node crate {other}");
        }
    }
}

#[test]
fn heavy_stacks_stay_in_their_layer() {
    let g = Graph::load();
    assert!(g.members.len() >= 12, "{:?}", g.members);
    for m in &g.members {
        if m != "plumb-vision" {
            assert!(
                !g.reaches(m, "plumb-vision").contains("opencv"),
                "{m} reaches OpenCV other than through plumb-vision"
            );
        }
        if m != "plumb-runtime" {
            assert!(
                !g.reaches(m, "plumb-runtime").contains("rerun"),
                "{m} reaches the Rerun SDK other than through plumb-runtime"
            );
        }
    }
    let runtime = g.reaches("plumb-runtime", "");
    assert!(!runtime.contains("plumb-sim"), "the runtime reaches the simulator");
    assert!(!runtime.contains("opencv"), "the runtime reaches OpenCV");
    // The integrator's SDK is small: the wire types, iceoryx2, serde and toml.
    let sdk = g.reaches("plumb-sdk", "");
    for heavy in ["rerun", "opencv", "plumb-sim", "plumb-runtime", "plumb-vision", "image"] {
        assert!(!sdk.contains(heavy), "plumb-sdk reaches {heavy}");
    }
    // The nodes that do not simulate link neither the renderer nor OpenCV unless they see images.
    for node in ["plumb-fusion", "plumb-publish"] {
        let r = g.reaches(node, "");
        assert!(!r.contains("plumb-sim") && !r.contains("opencv"), "{node} links the simulator or OpenCV");
    }
}
