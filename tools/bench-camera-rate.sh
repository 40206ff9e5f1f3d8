#!/usr/bin/env bash
# Camera rate: the default pipeline (two 2048×4096 cameras on the built-in simulator, a still
# scene, so each camera sends frames from its pool) at FPS frames a second for SECONDS, with the
# simulated attitude sensor at 200 Hz (at the default 20 Hz a pair waits up to 50 ms for the
# sample after its exposure, and that wait, not the graph, is what `frame_to_out` would show).
# Prints the run's summary and `plumb report`: each stage, each hop, frames dropped.
# Usage: tools/bench-camera-rate.sh [SECONDS=60] [FPS=30]
set -euo pipefail
seconds="${1:-60}"
fps="${2:-30}"
target="${CARGO_TARGET_DIR:-target}"
plumb="$target/release/plumb"
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
sed -e "s/^frame_rate_hz = [0-9.]*/frame_rate_hz = $fps/" \
    -e '/^kind = "attitude"/,/^rate_hz/ s/^rate_hz = [0-9.]*/rate_hz = 200.0/' pipeline.toml > "$work/pipeline.toml"
grep -q "^frame_rate_hz = $fps" "$work/pipeline.toml" && grep -q '^rate_hz = 200.0' "$work/pipeline.toml" \
  || { echo "bench-camera-rate: pipeline.toml no longer has the keys this script sets" >&2; exit 1; }
"$plumb" run "$work/pipeline.toml" --seconds "$seconds" --out "$work/out" > "$work/run.log" 2>&1 || { tail -20 "$work/run.log"; exit 1; }
grep -E "^summary:" "$work/run.log"
"$plumb" report "$work/out" | sed -n '1,/^drops/p'
python3 - "$work/out/summary.json" <<'PY'
import json, sys
s = json.load(open(sys.argv[1]))
ok = s["by_status"].get("ok", 0)
print(f"pairs ok: {ok} of {s['measurements']} ({100 * ok / max(1, s['measurements']):.2f}%)")
PY
