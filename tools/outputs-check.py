#!/usr/bin/env python3
"""Independent clients of plumb's outputs, as the vessel's systems would run them: an NMEA
listener on UDP, a Modbus TCP client (pymodbus) and a Zenoh subscriber (eclipse-zenoh), all on
127.0.0.1 with Zenoh's scouting off. They record what they receive while a run goes, then check
it against the run's measurements.jsonl and print, per output, what arrived and how late: from
the exposure (t_ns) to the moment this process received it, on the host's clock.

    pip install pymodbus eclipse-zenoh
    tools/bench-outputs.sh 30          # runs plumb with the three outputs and this script

Not part of the build or the tests (tests/outputs.rs holds the same checks in Rust).
"""

import argparse
import json
import math
import socket
import struct
import threading
import time


def checksum_ok(sentence):
    body, _, hh = sentence.strip().lstrip("$").rpartition("*")
    x = 0
    for c in body.encode():
        x ^= c
    return f"{x:02X}" == hh, body


def pct(values, q):
    if not values:
        return float("nan")
    v = sorted(values)
    return v[min(len(v) - 1, max(0, math.ceil(q * len(v)) - 1))]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--nmea", type=int, required=True)
    ap.add_argument("--modbus", type=int, required=True)
    ap.add_argument("--zenoh", type=int, required=True)
    ap.add_argument("--seconds", type=float, required=True)
    ap.add_argument("--jsonl", required=True)
    a = ap.parse_args()

    stop = threading.Event()
    nmea, zen, regs = [], [], []

    def listen_nmea():
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.bind(("127.0.0.1", a.nmea))
        s.settimeout(0.2)
        while not stop.is_set():
            try:
                data, _ = s.recvfrom(2048)
            except socket.timeout:
                continue
            nmea.append((time.time_ns(), data.decode("ascii", "replace")))

    def poll_modbus():
        from pymodbus.client import ModbusTcpClient

        c = ModbusTcpClient("127.0.0.1", port=a.modbus)
        while not stop.is_set():
            if not c.connected:
                c.connect()
            try:
                r = c.read_input_registers(0, count=19)
                if not r.isError():
                    regs.append((time.time_ns(), list(r.registers)))
            except Exception:  # the server is not up yet, or went away: try again
                c.close()
            time.sleep(0.05)
        c.close()

    import zenoh

    cfg = zenoh.Config()
    cfg.insert_json5("mode", '"peer"')
    cfg.insert_json5("listen/endpoints", json.dumps([f"tcp/127.0.0.1:{a.zenoh}"]))
    cfg.insert_json5("scouting/multicast/enabled", "false")
    session = zenoh.open(cfg)
    session.declare_subscriber(
        "plumb/**", lambda s: zen.append((time.time_ns(), str(s.key_expr), s.payload.to_string()))
    )
    threads = [threading.Thread(target=listen_nmea), threading.Thread(target=poll_modbus)]
    for t in threads:
        t.start()
    time.sleep(a.seconds)
    stop.set()
    for t in threads:
        t.join()
    session.close()

    lines = [json.loads(l) for l in open(a.jsonl)]
    by_seq = {l["seq"]: l for l in lines}
    print(f"measurements.jsonl: {len(lines)} lines, {sum(l['status'] == 'ok' for l in lines)} ok")

    bad = [s for _, s in nmea if not checksum_ok(s)[0]]
    xdr = [(t, checksum_ok(s)[1]) for t, s in nmea if "XDR," in s]
    plmv = [(t, checksum_ok(s)[1]) for t, s in nmea if s.startswith("$PPLMV,")]
    late = [(t - l["t_ns"]) / 1e6 for (t, _), l in zip(plmv, lines)]
    mismatched = 0
    for (_, p), l in zip(plmv, lines):
        f = p.split(",")
        want = l["inclination_deg"]
        got = float(f[3]) if f[3] else None
        if (want is None) != (got is None) or (want is not None and abs(got - want) > 0.00005 + 1e-9):
            mismatched += 1
    print(
        f"nmea:   {len(xdr)} XDR, {len(plmv)} PPLMV, {len(bad)} bad checksums, {mismatched} PPLMV inclinations off; "
        f"exposure → received p50 {pct(late, .5):.2f} ms, p99 {pct(late, .99):.2f} ms"
    )

    ms = [(t, json.loads(p)) for t, k, p in zen if k.endswith("/measurement")]
    late = [(t - m["t_ns"]) / 1e6 for t, m in ms]
    missing = set(by_seq) - {m["seq"] for _, m in ms}
    differ = 0
    for _, m in ms:
        want = dict(by_seq.get(m["seq"], {}))
        want.pop("latency_us", None)
        got = dict(m)
        got.pop("latency_us", None)
        differ += got != want
    statuses = {json.loads(p)["node"] for _, k, p in zen if k.endswith("/status")}
    print(
        f"zenoh:  {len(ms)} measurements ({len(missing)} of the JSONL missing, {differ} differing), "
        f"status of {len(statuses)} nodes; exposure → received p50 {pct(late, .5):.2f} ms, p99 {pct(late, .99):.2f} ms"
    )

    matched, stale, beats = 0, [], [r[14] for _, r in regs]
    for t, r in regs:
        if r[12] == 0xFFFF:
            continue
        cand = [l for l in lines if (l["seq"] & 0xFFFF) == r[13]]
        if not cand:
            continue
        l = cand[-1]
        incl = struct.unpack(">f", struct.pack(">HH", r[2], r[3]))[0]
        want = l["inclination_deg"]
        if (want is None and math.isnan(incl)) or (want is not None and incl == struct.unpack(">f", struct.pack(">f", want))[0]):
            matched += 1
        stale.append((t - l["t_ns"]) / 1e6)
    print(
        f"modbus: {len(regs)} reads, {matched} matching a measurement to float32, heartbeat {beats[0] if beats else '-'}"
        f" → {beats[-1] if beats else '-'}; age of the value read p50 {pct(stale, .5):.1f} ms, p99 {pct(stale, .99):.1f} ms"
    )


if __name__ == "__main__":
    main()
