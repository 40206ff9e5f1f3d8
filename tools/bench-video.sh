#!/usr/bin/env bash
# Video sources: a scene recorded (plumb sim record), encoded per camera with each codec
# (plumb video), and replayed from the files (plumb replay --video), against the replay of the
# recording's own PNG files. Prints, per codec, the file size, the pairs ok and the error.
# Usage: tools/bench-video.sh [SCENE=scenes/full_gripper.toml] [SECONDS=2] [CODECS="ffv1 mjpeg:95 mjpeg:80 h264"]
set -euo pipefail
scene="${1:-scenes/full_gripper.toml}"
seconds="${2:-2}"
codecs="${3:-ffv1 mjpeg:95 mjpeg:80 h264}"
target="${CARGO_TARGET_DIR:-target}"
plumb="$target/release/plumb"
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
"$plumb" sim record "$work/ds" --scene "$scene" --seconds "$seconds" --rate 10 > /dev/null
figures() { # OUT: pairs ok, max and RMS verticality error, from the run's summary
  python3 - "$1/summary.json" <<'PY'
import json, sys
s = json.load(open(sys.argv[1]))
e = s.get("error", {}).get("verticality_deg", {})
ok = s["by_status"].get("ok", 0)
print(f"{ok}/{s['measurements']} ok, max {e.get('max_abs', float('nan')):.5f}°, rms {e.get('rms', float('nan')):.5f}°")
PY
}
"$plumb" replay "$work/ds" --no-rerun --out "$work/png" > /dev/null 2>&1
printf '%-10s %12s  %s\n' source "MB/camera" "pairs and |Δvert|"
printf '%-10s %12s  %s\n' png "$(du -sk "$work/ds/frames" | awk '{printf "%.1f", $1 / 2048}')" "$(figures "$work/png")"
for codec in $codecs; do
  dir="$work/video-${codec//:/-}"
  "$plumb" video "$work/ds" --out "$dir" --codec "$codec" > /dev/null
  "$plumb" replay "$work/ds" --video "$dir" --no-rerun --out "$dir/out" > /dev/null 2>&1
  size=$(du -k "$dir"/left.* | awk '{printf "%.1f", $1 / 1024}')
  printf '%-10s %12s  %s\n' "$codec" "$size" "$(figures "$dir/out")"
done
