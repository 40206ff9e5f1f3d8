#!/usr/bin/env bash
# The outputs from outside: the default pipeline with its NMEA, Modbus and Zenoh outputs on
# loopback, read by independent Python clients (tools/outputs-check.py), which print what
# arrived, whether it matches measurements.jsonl, and how late.
#
#   tools/bench-outputs.sh [SECONDS]       # needs: pip install pymodbus eclipse-zenoh
set -euo pipefail
cd "$(dirname "$0")/.."
seconds="${1:-30}"
target="${CARGO_TARGET_DIR:-target}"
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
cp pipeline.toml "$work/pipeline.toml"
cat >> "$work/pipeline.toml" <<TOML

[[node]]
name = "nmea"
kind = "nmea"
udp = "127.0.0.1:21110"

[[node]]
name = "modbus"
kind = "modbus"
listen = "127.0.0.1:21502"

[[node]]
name = "zenoh"
kind = "zenoh"
connect = ["tcp/127.0.0.1:21447"]
key = "plumb/bench/measurement"
status_key = "plumb/bench/status"
TOML
python3 tools/outputs-check.py --nmea 21110 --modbus 21502 --zenoh 21447 --seconds "$((seconds + 6))" \
  --jsonl "$work/out/measurements.jsonl" &
checker=$!
sleep 2
"$target/release/plumb" run "$work/pipeline.toml" --seconds "$seconds" --no-rerun --out "$work/out" | tail -n 4
wait "$checker"
