#!/usr/bin/env bash
# The cost of Rerun logging on the pipeline's latency: the default pipeline with logging on
# (the default settings) and off, alternately, ROUNDS times SECONDS each; prints the end-to-end
# and per-stage latency of each run from `plumb report`, then the pooled p50/p99 of both.
# Usage: tools/bench-logging.sh [ROUNDS=3] [SECONDS=30]
set -euo pipefail
rounds="${1:-3}"
seconds="${2:-30}"
target="${CARGO_TARGET_DIR:-target}"
plumb="$target/release/plumb"
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
for i in $(seq 1 "$rounds"); do
  for mode in on off; do
    flag=""
    [ "$mode" = off ] && flag="--no-rerun"
    "$plumb" run pipeline.toml --seconds "$seconds" --out "$work/$mode-$i" $flag > "$work/$mode-$i.log" 2>&1 || { tail -5 "$work/$mode-$i.log"; exit 1; }
    "$plumb" report "$work/$mode-$i" --json > "$work/$mode-$i.json"
    python3 - "$work/$mode-$i.json" "$mode" "$i" <<'PY'
import json, sys
r = json.load(open(sys.argv[1]))["latency_us"]
t = r["total"]
print(f"round {sys.argv[3]} logging {sys.argv[2]:>3}: n {t['count']:>4}  total p50 {t['p50_us']/1e3:6.2f} ms  p99 {t['p99_us']/1e3:6.2f} ms  "
      f"camera p99 {max(r[k]['p99_us'] for k in r if k.startswith('camera'))/1e3:6.2f} ms  "
      f"axis p99 {max(r[k]['p99_us'] for k in r if k.startswith('axis'))/1e3:6.2f} ms")
PY
  done
done
python3 - "$work" <<'PY'
import json, sys, glob
def pooled(mode):
    v = []
    for d in sorted(glob.glob(f"{sys.argv[1]}/{mode}-*/measurements.jsonl")):
        for line in open(d):
            try:
                v.append(json.loads(line)["latency_us"]["total"])
            except Exception:
                pass
    v.sort()
    q = lambda p: v[min(len(v) - 1, max(0, int(-(-p * len(v) // 1)) - 1))]
    return len(v), q(0.5) / 1e3, q(0.99) / 1e3
(n1, a50, a99), (n0, b50, b99) = pooled("on"), pooled("off")
print(f"pooled logging on : n {n1}  p50 {a50:.2f} ms  p99 {a99:.2f} ms")
print(f"pooled logging off: n {n0}  p50 {b50:.2f} ms  p99 {b99:.2f} ms")
print(f"p99 change with logging: {100 * (a99 / b99 - 1):+.1f}%  (p50 {100 * (a50 / b50 - 1):+.1f}%)")
PY
