#!/usr/bin/env bash
# Scenes from another renderer: renders each case of tools/independent-render.py as a dataset
# (once; delete DIR to render again), replays it through the whole graph (`plumb replay`), and
# prints per case the pairs ok, the largest |verticality error|, the median σ, the share of ok
# pairs within 3σ, the largest angle between the measured and the true axis (its lean
# direction too, which σ, the verticality's, does not cover), and the azimuth's error against
# its own σ (`azimuth_sigma_deg`): the share within 3σ and the largest ratio.
# Needs numpy and Pillow (`pip install numpy pillow`).
# Usage: tools/bench-independent.sh [DIR=/tmp/plumb-independent] [FRAMES=6]
set -euo pipefail
dir="${1:-/tmp/plumb-independent}"
frames="${2:-6}"
target="${CARGO_TARGET_DIR:-target}"
plumb="$target/release/plumb"
here="$(cd "$(dirname "$0")" && pwd)"
cases=$(python3 -c "import importlib.util as u, sys; s = u.spec_from_file_location('r', '$here/independent-render.py'); m = u.module_from_spec(s); s.loader.exec_module(m); print(' '.join(sorted(m.CASES)))")
for c in $cases; do
  [ -f "$dir/$c/truth.json" ] || python3 "$here/independent-render.py" "$dir" --case "$c" --frames "$frames" > /dev/null
  rm -rf "$dir/out/$c"
  "$plumb" replay "$dir/$c" --out "$dir/out/$c" --no-rerun > "$dir/$c.log" 2>&1 \
    || { echo "$c: replay failed (see $dir/$c.log)"; tail -3 "$dir/$c.log"; }
done
python3 - "$dir" $cases <<'PY'
import json, math, sys
root, cases = sys.argv[1], sys.argv[2:]
print(f"{'case':28} {'ok':>6} {'max|Δvert|°':>12} {'median σ°':>10} {'≤3σ':>6} {'max axis°':>10} {'axis/σ':>7} {'az≤3σaz':>8} {'Δaz/σaz':>8}  statuses")
for c in cases:
    t = json.load(open(f"{root}/{c}/truth.json"))
    g = t["axis_global"]
    rows = [json.loads(l) for l in open(f"{root}/out/{c}/measurements.jsonl")]
    ok = [m for m in rows if m["status"] == "ok"]
    dv = [abs(m["verticality_deg"] - t["verticality_deg"]) for m in ok]
    axis = [math.degrees(math.acos(min(1.0, sum(a * b for a, b in zip(m["axis_global"], g))))) for m in ok]
    within = sum(1 for m, e in zip(ok, dv) if e <= 3 * m["sigma_deg"])
    ratio = max((a / m["sigma_deg"] for m, a in zip(ok, axis)), default=float("nan"))
    daz = [abs((m["azimuth_deg"] - t["azimuth_deg"] + 180.0) % 360.0 - 180.0) / m["azimuth_sigma_deg"] for m in ok]
    az_share = f"{100 * sum(1 for r in daz if r <= 3.0) / len(ok):.0f}%" if ok else "-"
    sigma = sorted(m["sigma_deg"] for m in ok)[len(ok) // 2] if ok else float("nan")
    statuses = {}
    for m in rows:
        statuses[m["status"]] = statuses.get(m["status"], 0) + 1
    share = f"{100 * within / len(ok):.0f}%" if ok else "-"
    print(f"{c:28} {len(ok):>2}/{len(rows):<3} {max(dv, default=float('nan')):>12.5f} {sigma:>10.5f} {share:>6} "
          f"{max(axis, default=float('nan')):>10.5f} {ratio:>7.1f} {az_share:>8} {max(daz, default=float('nan')):>8.1f}  {statuses}")
PY
