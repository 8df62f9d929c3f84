"""Worker -> corrector -> worker round trip over Zenoh on loopback, as a worker sees it.

Starts `ikq-registry` and `ikq-corrector serve` (release build by default), publishes one world
(the `middle` red block), then sends --requests corrections from the scenarios' start pose
through the worker's own client (`ikq_sim.remote.ZenohCorrector`) and prints the round trip and
the corrector's solve time (p50/p99), and their difference: transport + encoding.

    .venv/bin/python scripts/bench_roundtrip.py [--requests 2000] [--bin-dir target/release]
"""

from __future__ import annotations

import argparse
import json
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
START_Q = [0.55, 0.3, 0.0, 1.8, 0.0, 1.042, -1.5707963]
RED = {"id": "red", "center_m": [-0.225, 0.0, 0.9], "half_extents_m": [0.05, 0.06, 0.1]}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--requests", type=int, default=2000)
    ap.add_argument("--bin-dir", type=Path, default=REPO / "target" / "release")
    args = ap.parse_args()
    from ikq_sim import keys
    from ikq_sim.net import open_session
    from ikq_sim.remote import World, ZenohCorrector

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        endpoint = f"tcp/127.0.0.1:{s.getsockname()[1]}"
    hub = argparse.Namespace(
        mode="peer", connect=[], listen=[endpoint], zenoh_config=None, multicast_scouting=False
    )
    session = open_session(hub)
    flags = ["--connect", endpoint, "--listen", "tcp/127.0.0.1:0"]
    procs = [
        subprocess.Popen([str(args.bin_dir / "ikq-registry"), *flags], stderr=subprocess.DEVNULL),
        subprocess.Popen(
            [str(args.bin_dir / "ikq-corrector"), "serve", *flags], stderr=subprocess.DEVNULL
        ),
    ]
    try:
        for service in ("registry", "corrector"):
            t0 = time.monotonic()
            while not any(
                r.ok for r in session.liveliness().get(keys.alive_all(service), timeout=0.5)
            ):
                if time.monotonic() - t0 > 30:
                    raise SystemExit(f"{service} did not come up")
        client = ZenohCorrector(session, World(session, "bench"), timeout_s=2.0)
        request = {
            "scene": {"obstacles": [RED]},
            "q0_rad": START_Q,
            "qd0_rad_s": [0.0] * 7,
            "q1_rad": [q + 0.1 for q in START_Q],
        }
        for _ in range(50):  # warm up: first publication, connections, caches
            client.solve(request)
        rtt, solve = [], []
        for _ in range(args.requests):
            t0 = time.perf_counter()
            reply = client.solve(request)
            rtt.append(1e3 * (time.perf_counter() - t0))
            if reply is None or not reply.usable:
                raise SystemExit(f"correction failed: {reply}")
            solve.append(reply.solve_time_us / 1e3)
        rtt, solve = np.asarray(rtt), np.asarray(solve)
        out = {
            "requests": args.requests,
            "round_trip_p50_ms": float(np.percentile(rtt, 50)),
            "round_trip_p99_ms": float(np.percentile(rtt, 99)),
            "solve_p50_ms": float(np.percentile(solve, 50)),
            "solve_p99_ms": float(np.percentile(solve, 99)),
            "overhead_p50_ms": float(np.percentile(rtt - solve, 50)),
        }
        print(json.dumps(out, indent=2))
    finally:
        for p in procs:
            p.terminate()
            p.wait(timeout=5)
        session.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
