#!/usr/bin/env bash
# The operator's view as the crew sees it: two short runs of the default pipeline (a pile
# within tolerance, one outside it), each opened in the real Rerun viewer under Xvfb with the
# software Vulkan driver, and a screenshot of each into docs/img/.
#
#   tools/operator-screenshots.sh            # needs: xvfb mesa-vulkan-drivers, pip install rerun-sdk==0.36.3
#
# Not part of the build or the tests.
set -euo pipefail
cd "$(dirname "$0")/.."
target="${CARGO_TARGET_DIR:-target}"
plumb="$target/release/plumb"
work="$(mktemp -d)"
trap 'kill "${xvfb:-0}" 2>/dev/null || true; rm -rf "$work"' EXIT
mkdir -p docs/img

Xvfb :77 -screen 0 8000x4800x24 >/dev/null 2>&1 &
xvfb=$!
sleep 2
# A screen large enough that its centre, where Xvfb keeps the pointer, lies outside the
# viewer's window (1600×1000 at the viewer's scale of 2): no hover tooltip covers a view.

shoot() { # name inclination_deg
  local name=$1 incl=$2
  sed "s/^inclination_deg = 0.5$/inclination_deg = $incl/" pipeline.toml > "$work/$name.toml"
  "$plumb" run "$work/$name.toml" --seconds "${PLUMB_SECONDS:-6}" --out "$work/$name" >/dev/null
  DISPLAY=:77 WGPU_BACKEND=vulkan timeout 120 rerun "$work/$name"/rerun/*.rrd \
    --window-size 1600x1000 --screenshot-to "docs/img/operator-$name.png" >/dev/null 2>&1 || true
  test -s "docs/img/operator-$name.png"
  # Half size for the README (the viewer renders at scale 2).
  python3 -c 'import sys; from PIL import Image; p = sys.argv[1]; i = Image.open(p); i.resize((i.width // 2, i.height // 2), Image.LANCZOS).save(p, optimize=True)' \
    "docs/img/operator-$name.png" 2>/dev/null || true
  echo "docs/img/operator-$name.png"
}
shoot within 0.12
shoot outside 0.5
