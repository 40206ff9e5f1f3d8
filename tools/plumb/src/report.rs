//! `plumb report DIR`: per-stage latency and drops of a finished run, from the data the stages
//! stamped themselves (`latency_us` of every line of `measurements.jsonl`), as a table, in
//! `summary.json` (`report`), and as a CDF plot (`latency_cdf.png`).

use crate::plot::{Chart, Series, PALETTE};
use anyhow::{bail, Context, Result};
use plumb_publish::summary::{latency_table, stage_order};
use plumb_runtime::output::LatencyLine;
use serde_json::{json, Value};
use std::collections::BTreeMap;
use std::path::Path;
use std::process::ExitCode;

/// Drops a run recorded: frames that never reached a measurement (per camera, from
/// `summary.json`) and what each node's Rerun logger shed (`rerun/NODE.stats.json`).
fn drops(dir: &Path, summary: Option<&Value>) -> BTreeMap<String, u64> {
    let mut out = BTreeMap::new();
    if let Some(frames) = summary.and_then(|s| s["frames"].as_object()) {
        for (camera, f) in frames {
            out.insert(format!("camera:{camera}"), f["dropped"].as_u64().unwrap_or(0));
        }
    }
    if let Ok(entries) = std::fs::read_dir(dir.join("rerun")) {
        for e in entries.flatten() {
            let name = e.file_name().to_string_lossy().into_owned();
            let Some(node) = name.strip_suffix(".stats.json") else { continue };
            let stats: Option<Value> =
                std::fs::read_to_string(e.path()).ok().and_then(|t| serde_json::from_str(&t).ok());
            if let Some(d) = stats.as_ref().and_then(|s| s["dropped"].as_u64()) {
                out.insert(format!("rerun:{node}"), d);
            }
        }
    }
    out
}

/// What one `.rrd` file holds: its recording ids, entities and archetypes.
#[derive(Debug, Default, serde::Serialize)]
pub struct RrdSummary {
    pub file: String,
    pub recording_ids: std::collections::BTreeSet<String>,
    pub application_ids: std::collections::BTreeSet<String>,
    pub chunks: usize,
    pub rows: usize,
    pub blueprint: bool,
    pub entities: std::collections::BTreeSet<String>,
    pub archetypes: std::collections::BTreeSet<String>,
}

/// Reads a Rerun file back (with the decoder of the SDK's own version).
pub fn read_rrd(path: &Path) -> Result<RrdSummary> {
    use plumb_runtime::viz::rerun::log::{Chunk, LogMsg};
    let file = std::fs::File::open(path).with_context(|| format!("{}", path.display()))?;
    let mut out = RrdSummary { file: path.display().to_string(), ..RrdSummary::default() };
    for msg in re_log_encoding::DecoderApp::decode_lazy(std::io::BufReader::new(file)) {
        let msg = msg.with_context(|| format!("{}: not a readable Rerun file", path.display()))?;
        let id = msg.store_id();
        if id.is_recording() {
            out.recording_ids.insert(id.recording_id().to_string());
            out.application_ids.insert(id.application_id().to_string());
        } else {
            out.blueprint = true;
        }
        if let LogMsg::ArrowMsg(_, arrow) = &msg {
            let chunk = Chunk::from_arrow_msg(arrow).with_context(|| format!("{}: a chunk", path.display()))?;
            out.chunks += 1;
            out.rows += chunk.num_rows();
            if id.is_recording() {
                out.entities.insert(chunk.entity_path().to_string());
                for d in chunk.component_descriptors() {
                    if let Some(a) = &d.archetype {
                        out.archetypes.insert(a.to_string());
                    }
                }
            }
        }
    }
    Ok(out)
}

/// Every `.rrd` of a run, read back.
pub fn read_recording(dir: &Path) -> Vec<Result<RrdSummary>> {
    let mut files: Vec<std::path::PathBuf> = std::fs::read_dir(dir.join("rerun"))
        .map(|d| d.flatten().map(|e| e.path()).filter(|p| p.extension().is_some_and(|x| x == "rrd")).collect())
        .unwrap_or_default();
    files.sort();
    files.iter().map(|f| read_rrd(f)).collect()
}

pub fn run(dir: &Path, json_out: bool) -> Result<ExitCode> {
    let path = dir.join("measurements.jsonl");
    let text = std::fs::read_to_string(&path).with_context(|| format!("{}: not a finished run", path.display()))?;
    let mut latencies: BTreeMap<String, Vec<f64>> = BTreeMap::new();
    let (mut lines, mut bad) = (0usize, 0usize);
    for line in text.lines().filter(|l| !l.trim().is_empty()) {
        lines += 1;
        let Ok(v) = serde_json::from_str::<Value>(line) else {
            bad += 1;
            continue;
        };
        if let Some(l) = v["latency_us"].as_object() {
            for (stage, us) in l {
                if let Some(us) = us.as_f64().filter(|u| u.is_finite()) {
                    latencies.entry(stage.clone()).or_default().push(us);
                }
            }
        }
    }
    if latencies.is_empty() {
        bail!("{}: {lines} lines and no latency_us in any", path.display());
    }
    if bad > 0 {
        eprintln!("warning: {}: {bad} of {lines} lines are not JSON (a run cut short?); left out", path.display());
    }
    let summary_path = dir.join("summary.json");
    let mut summary: Option<Value> =
        std::fs::read_to_string(&summary_path).ok().and_then(|t| serde_json::from_str(&t).ok());
    let drops = drops(dir, summary.as_ref());
    let table: BTreeMap<String, LatencyLine> = latencies.iter().map(|(k, v)| (k.clone(), LatencyLine::of(v))).collect();
    let mut rerun = Vec::new();
    for r in read_recording(dir) {
        match r {
            Ok(s) => rerun.push(s),
            Err(e) => eprintln!("warning: {}", crate::error_chain(&e)),
        }
    }
    let ids: std::collections::BTreeSet<&String> = rerun.iter().flat_map(|r| r.recording_ids.iter()).collect();
    let report = json!({
        "measurements": lines - bad,
        "latency_us": &table,
        "drops": drops,
        "rerun": {
            "recording_ids": ids,
            "files": rerun.iter().map(|r| json!({
                "file": Path::new(&r.file).file_name().map(|f| f.to_string_lossy().into_owned()),
                "chunks": r.chunks, "rows": r.rows, "blueprint": r.blueprint,
                "entities": r.entities.len(), "archetypes": r.archetypes,
            })).collect::<Vec<_>>(),
        },
    });
    // The same table goes into summary.json (created when the run left none).
    let mut s = summary.take().filter(Value::is_object).unwrap_or_else(|| json!({}));
    s["report"] = report.clone();
    std::fs::write(&summary_path, serde_json::to_string_pretty(&s)? + "\n")
        .with_context(|| format!("writing {}", summary_path.display()))?;
    let plot = dir.join("latency_cdf.png");
    cdf_chart(&latencies).save(&plot)?;
    if json_out {
        plumb_runtime::outln!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        plumb_runtime::outln!("{}: {} measurements", dir.display(), lines - bad);
        plumb_runtime::outln!("{}", latency_table(&table));
        let d: Vec<String> = drops.iter().map(|(k, v)| format!("{k} {v}")).collect();
        plumb_runtime::outln!("drops: {}", if d.is_empty() { "none recorded".into() } else { d.join(", ") });
        if !rerun.is_empty() {
            let idl: Vec<&str> = ids.iter().map(|s| s.as_str()).collect();
            plumb_runtime::outln!("rerun: {} files, recording id {}", rerun.len(), idl.join(", "));
            for r in &rerun {
                let short: Vec<String> = r
                    .archetypes
                    .iter()
                    .map(|a| {
                        a.trim_start_matches("rerun.archetypes.").trim_start_matches("rerun.blueprint.").to_string()
                    })
                    .collect();
                plumb_runtime::outln!(
                    "  {:<22} {:>6} rows  {}",
                    Path::new(&r.file).file_name().map_or_else(String::new, |f| f.to_string_lossy().into_owned()),
                    r.rows,
                    if r.blueprint && r.entities.is_empty() { "blueprint".to_string() } else { short.join(" ") }
                );
            }
        }
        plumb_runtime::outln!(
            "wrote the table into {} (report) and the CDF into {}",
            summary_path.display(),
            plot.display()
        );
    }
    Ok(ExitCode::SUCCESS)
}

/// The latency CDF of every stage and of the total, on a log axis in ms.
fn cdf_chart(latencies: &BTreeMap<String, Vec<f64>>) -> Chart {
    let mut keys: Vec<&String> = latencies.keys().collect();
    keys.sort_by_key(|k| stage_order(k));
    let series = keys
        .iter()
        .enumerate()
        .map(|(i, k)| {
            let mut v = latencies[*k].clone();
            v.sort_by(f64::total_cmp);
            let n = v.len() as f64;
            Series {
                label: (*k).clone(),
                points: v.iter().enumerate().map(|(j, us)| (us / 1e3, (j + 1) as f64 / n)).collect(),
                color: if k.as_str() == "total" { [0, 0, 0] } else { PALETTE[i % (PALETTE.len() - 1)] },
            }
        })
        .collect();
    Chart {
        title: "Latency per stage (CDF)".into(),
        x_label: "latency, ms (log scale)".into(),
        y_label: "fraction of measurements".into(),
        series,
        h_lines: vec![(0.99, "p99".into())],
        y_from_zero: true,
        x_log: true,
    }
}
