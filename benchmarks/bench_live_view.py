"""The watched live twin: `lce-car sim --foxglove --rtf 1` with 8 channels subscribed by a client in
another process, against the same twin unwatched; prints the real-time factor of each (issue 21 item 9).

Each round starts `lce-car sim --rtf 1 --duration D --no-record --json` (loopback, its own ROS
domain), once with `--foxglove PORT` and a client process that subscribes to the 8 channels the
shipped layout plots and draws (/clock, /tf, /odom, /joint_states, /lce_car/markers,
/lce_car/rope_temperature, /lce_car/torques, /lce_car/ball_displacement) and reads every message
(parsing each binary frame's header, as a viewer must before decoding), and once without the live
view; rounds alternate. The real-time factor is sim's own (`real_time_factor` of its JSON: sim
time over wall time of the exchanges); the goal is ≥ 0.98 watched. It also prints the client's
message count and rate, the CPU seconds of the sim process (user + sys, from its rusage), and the
machine's load average before each round, so a shortfall can be placed (the twin, the live view's
relay, or a machine shared with other work).

    PYTHONPATH=. .venv/bin/python benchmarks/bench_live_view.py [--duration 300] [--rounds 2] [--port 18770]
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import os
import resource
import statistics
import struct
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from websockets.exceptions import ConnectionClosed
from websockets.sync.client import connect

REPO = Path(__file__).resolve().parents[1]
CHANNELS = ("/clock", "/tf", "/odom", "/joint_states", "/lce_car/markers", "/lce_car/rope_temperature",
            "/lce_car/torques", "/lce_car/ball_displacement")
GOAL = 0.98


def watch(url: str, ready: Any, counts: Any) -> None:
    """The client process: connect (retrying while the server starts), subscribe to CHANNELS, read to the end."""
    deadline = time.monotonic() + 60
    while True:
        try:
            ws = connect(url, subprotocols=["foxglove.sdk.v1"], max_size=None, open_timeout=5, proxy=None)
            break
        except OSError:
            if time.monotonic() > deadline:
                raise
            time.sleep(0.2)
    advertised: dict[str, int] = {}
    messages = 0
    payload = 0
    first = last = 0.0
    with ws:
        while len(advertised) < len(CHANNELS):
            m = ws.recv(timeout=30)
            if isinstance(m, str):
                d = json.loads(m)
                if d.get("op") == "advertise":
                    advertised.update({c["topic"]: c["id"] for c in d["channels"] if c["topic"] in CHANNELS})
        ws.send(json.dumps({"op": "subscribe", "subscriptions": [
            {"id": j, "channelId": advertised[name]} for j, name in enumerate(CHANNELS)]}))
        ready.set()
        try:
            for m in ws:
                if isinstance(m, bytes) and m[0] == 0x01:
                    struct.unpack_from("<IQ", m, 1)  # subscription id, log time
                    messages += 1
                    payload += len(m) - 13
                    last = time.monotonic()
                    first = first or last
        except ConnectionClosed:
            pass
    counts.put((messages, payload, last - first))


def run(duration: float, port: int | None, domain: int) -> dict[str, Any]:
    env = {**os.environ, "PYTHONPATH": str(REPO), "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
           "ROS_DOMAIN_ID": str(domain)}
    cmd = [sys.executable, "-m", "lce_car_ros.cli.main", "sim", "--rtf", "1", "--duration", str(duration),
           "--no-record", "--json"]
    if port is not None:
        cmd += ["--foxglove", str(port)]
    load = os.getloadavg()[0]
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    client = None
    if port is not None:
        ctx = multiprocessing.get_context("spawn")
        ready, counts = ctx.Event(), ctx.Queue()
        client = ctx.Process(target=watch, args=(f"ws://127.0.0.1:{port}", ready, counts), daemon=True)
    proc = subprocess.Popen(cmd, env=env, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    if client is not None:
        client.start()
    out, err = proc.communicate(timeout=duration * 0.1 * 3 + 120)
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if proc.returncode != 0:
        raise SystemExit(f"sim exited {proc.returncode}: {err[-1500:]}")
    summary = json.loads(out)
    row: dict[str, Any] = {"rtf": float(summary["real_time_factor"]), "load": load,
                           "cpu_s": (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)}
    if client is not None:
        messages, payload, span = counts.get(timeout=60)
        client.join(timeout=30)
        row.update(messages=messages, payload_mb=payload / 1e6, rate=messages / span if span > 0 else 0.0)
    return row


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=300.0, help="τ per run (300 τ = 30 s at rtf 1)")
    parser.add_argument("--rounds", type=int, default=2)
    parser.add_argument("--port", type=int, default=18770)
    args = parser.parse_args()
    domain = int(os.environ.get("ROS_DOMAIN_ID", "97"))
    rows: dict[str, list[dict[str, Any]]] = {"watched": [], "unwatched": []}
    for j in range(args.rounds):
        for kind in (("watched", "unwatched") if j % 2 == 0 else ("unwatched", "watched")):
            row = run(args.duration, args.port if kind == "watched" else None, domain)
            rows[kind].append(row)
            extra = (f", {row['messages']} messages to the client ({row['rate']:.0f}/s, {row['payload_mb']:.1f} MB)"
                     if kind == "watched" else "")
            print(f"round {j + 1} {kind:9s}: real-time factor {row['rtf']:.4f}, sim CPU {row['cpu_s']:.1f} s, "
                  f"load before {row['load']:.2f}{extra}", flush=True)
    for kind, got in rows.items():
        print(f"{kind:9s}: median real-time factor {statistics.median(r['rtf'] for r in got):.4f} "
              f"(min {min(r['rtf'] for r in got):.4f}) over {len(got)} runs of {args.duration:g} τ")
    watched = statistics.median(r["rtf"] for r in rows["watched"])
    print(f"goal ≥ {GOAL}: {'met' if watched >= GOAL else 'NOT met'} (watched, 8 channels, client in another process)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
