"""Worker -> corrector -> worker round trip over Zenoh on loopback, as a worker sees it, and
where its time goes.

Starts `ikq-registry` and `ikq-corrector serve` (release build by default), publishes one world
(the `middle` red block), then sends --requests corrections from the scenarios' start pose
through the worker's own client (`ikq_sim.remote.ZenohCorrector`) and prints the round trip and
the corrector's solve time (p50/p99), and their difference: transport + encoding. The
breakdown, each part timed alone over the same number of calls (medians, µs):
- `client_encode`: the world check (`World.sync`, nothing changed) and building and encoding
  the `CorrectionRequest`;
- `client_decode`: decoding a reply and making it a `Correction`;
- `transport_floor`: a query the corrector refuses at once (an undecodable payload): Python
  zenoh, the loopback, the corrector's receive and its error reply, no scene lookup or solve;
- the rest of the round trip, minus those and the solve: the corrector's validation, scene
  lookup, hand-off to its solver thread and reply encoding.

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

START_Q = [0.55, 0.3, 0.0, 1.8, 0.0, 1.042, -1.5707963]
RED = {"id": "red", "center_m": [-0.225, 0.0, 0.9], "half_extents_m": [0.05, 0.06, 0.1]}


def main(argv=None, repo: Path | None = None) -> int:
    """`repo`: the checkout whose target/ holds the binaries (default: the working directory)."""
    repo = repo or Path.cwd()
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--requests", type=int, default=2000)
    ap.add_argument("--bin-dir", type=Path, default=repo / "target" / "release")
    args = ap.parse_args(argv)
    from ikq_sim import keys
    from ikq_sim.correction import Request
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
        request = Request(START_Q, [0.0] * 7, [q + 0.1 for q in START_Q], obstacles=[RED])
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
        parts = breakdown(session, client, request, args.requests)
        out = {
            "requests": args.requests,
            "round_trip_p50_ms": float(np.percentile(rtt, 50)),
            "round_trip_p99_ms": float(np.percentile(rtt, 99)),
            "solve_p50_ms": float(np.percentile(solve, 50)),
            "solve_p99_ms": float(np.percentile(solve, 99)),
            "overhead_p50_ms": float(np.percentile(rtt - solve, 50)),
            **{f"{k}_p50_us": v for k, v in parts.items()},
        }
        out["corrector_rest_p50_us"] = (
            1e3 * out["overhead_p50_ms"]
            - parts["client_encode"]
            - parts["client_decode"]
            - parts["transport_floor"]
        )
        print(json.dumps(out, indent=2))
    finally:
        for p in procs:
            p.terminate()
            p.wait(timeout=5)
        session.close()
    return 0


def breakdown(session, client, request, n: int) -> dict[str, float]:
    """Median µs of each client-side part and of the refused-query floor (see the docstring)."""
    from ikq_sim import keys
    from ikq_sim.correction import Correction
    from ikq_sim.proto import correction_pb2

    def median_us(fn) -> float:
        times = []
        for _ in range(n):
            t0 = time.perf_counter()
            fn()
            times.append(time.perf_counter() - t0)
        return 1e6 * float(np.median(times))

    obstacles = list(request.obstacles)

    def encode() -> bytes:
        version = client.world.sync(obstacles)
        return request.message(client.world.name, version, client.params_msg).SerializeToString()

    payload = encode()
    reply = next(iter(session.get(keys.correct(), payload=payload, timeout=2.0)))
    reply_bytes = reply.ok.payload.to_bytes()

    def decode() -> Correction:
        return Correction.from_message(correction_pb2.CorrectionReply.FromString(reply_bytes))

    def refused() -> None:
        for r in session.get(keys.correct(), payload=b"\xff\xff", timeout=2.0):
            assert r.ok is None  # the corrector refuses it
            return

    return {
        "client_encode": median_us(encode),
        "client_decode": median_us(decode),
        "transport_floor": median_us(refused),
    }


if __name__ == "__main__":
    sys.exit(main())
