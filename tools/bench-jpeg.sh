#!/usr/bin/env bash
# Frames from another JPEG encoder: records each scene without its own JPEG (PNG frames), then
# re-encodes every frame with Pillow (libjpeg) at QUALITY into .jpg files, once with full chroma
# (4:4:4) and once with chroma at half resolution (4:2:0, what most cameras, PIL, OpenCV and video
# streams send; the camera node flags those from their headers), and replays the PNG, 4:4:4 and
# 4:2:0 datasets through the graph. Prints, per dataset, the statuses, the largest and RMS
# verticality error and the median σ of the ok pairs.
# Needs python3 with Pillow. Usage: tools/bench-jpeg.sh QUALITY SCENE.toml...
set -euo pipefail
quality="${1:?usage: tools/bench-jpeg.sh QUALITY SCENE.toml...}"
shift
target="${CARGO_TARGET_DIR:-target}"
plumb="$target/release/plumb"
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
for scene in "$@"; do
  name="$(basename "$scene" .toml)"
  sed 's/^jpeg_quality = .*/jpeg_quality = 0/' "$scene" > "$work/$name.toml"
  "$plumb" sim record "$work/$name-png" --scene "$work/$name.toml" --seconds 1 > /dev/null
  for sub in 444 420; do
    cp -r "$work/$name-png" "$work/$name-$sub"
    python3 - "$work/$name-$sub" "$quality" "$sub" <<'PY'
import glob, os, sys
from PIL import Image
folder, quality, sub = sys.argv[1], int(sys.argv[2]), sys.argv[3]
for f in glob.glob(folder + "/frames/*.png"):
    im = Image.open(f)
    im.save(f[:-4] + ".jpg", "JPEG", quality=quality, subsampling={"444": 0, "420": 2}[sub])
    os.remove(f)
csv = folder + "/frames.csv"
text = open(csv).read()
open(csv, "w").write(text.replace(".png", ".jpg"))
PY
  done
  for kind in png 444 420; do
    ds="$work/$name-$kind"
    "$plumb" replay "$ds" --out "$ds.out" --no-rerun > "$ds.log" 2>&1 || { tail -5 "$ds.log"; continue; }
    python3 - "$name" "$kind" "$ds.out" <<'PY'
import json, sys
name, kind, out = sys.argv[1:]
s = json.load(open(out + "/summary.json"))
ms = [json.loads(l) for l in open(out + "/measurements.jsonl")]
e = s["error"].get("verticality_deg", {})
sig = sorted(m["sigma_deg"] for m in ms if m["status"] == "ok")
med = sig[len(sig) // 2] if sig else float("nan")
print(f"{name:45s} {kind:4s} {str(s['by_status']):32s} max {e.get('max_abs', float('nan')):.4f}  "
      f"rms {e.get('rms', float('nan')):.4f}  median σ {med:.4f}")
PY
  done
done
