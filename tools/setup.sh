#!/usr/bin/env bash
# plumb quick start, step 1: install what is missing, build, and run the default pipeline
# (the built-in simulator) for a few seconds.
#
#   tools/setup.sh              # everything
#   tools/setup.sh --deps-only  # only the system packages (what CI needs before the tests)
#
# Environment: PLUMB_SECONDS (default 10) is how long the demo run lasts.
set -euo pipefail
cd "$(dirname "$0")/.."

# OpenCV for calibration; Aravis (and what its pkg-config file needs) for GigE Vision and USB3
# Vision cameras; its fake camera and `ip` for the tests that speak the protocol on loopback;
# gst-rtsp-server (through Python) for tools/rtsp-serve.py, the RTSP server of the video tests.
packages=(libopencv-dev libopencv-contrib-dev clang libclang-dev pkg-config
  libaravis-dev aravis-tools libglib2.0-dev libusb-1.0-0-dev libxml2-dev iproute2
  python3-gi gir1.2-gst-rtsp-server-1.0 gstreamer1.0-plugins-good gstreamer1.0-plugins-ugly)
missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
  echo "setup: installing ${missing[*]}"
  sudo_cmd=()
  [ "$(id -u)" -eq 0 ] || sudo_cmd=(sudo)
  "${sudo_cmd[@]}" apt-get update -qq
  DEBIAN_FRONTEND=noninteractive "${sudo_cmd[@]}" apt-get install -y -qq "${missing[@]}" >/dev/null
fi
[ "${1:-}" = "--deps-only" ] && exit 0

if ! command -v cargo >/dev/null 2>&1; then
  echo "setup: cargo not found; install the Rust toolchain with rustup (https://rustup.rs) and run this again" >&2
  exit 1
fi
echo "setup: building (a cold build takes about 15 minutes on 2 cores)"
cargo build --release --workspace
target="${CARGO_TARGET_DIR:-target}"
echo "setup: running the default pipeline for ${PLUMB_SECONDS:-10} s"
exec "$target/release/plumb" run pipeline.toml --seconds "${PLUMB_SECONDS:-10}" --out out
