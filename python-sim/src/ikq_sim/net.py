"""The Zenoh flags every ikq process shares (the same as the Rust services' `ZenohArgs`) and
the session they open."""

from __future__ import annotations

import argparse
import json
import os
import socket


def add_zenoh_args(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("zenoh")
    # zenoh's own short flags as aliases: -m, -e, -l, -c
    g.add_argument("-m", "--mode", choices=("peer", "client"), default="peer", help="session mode")
    g.add_argument(
        "-e", "--connect", action="append", default=[], help="endpoint to connect to (repeatable)"
    )
    g.add_argument("-l", "--listen", action="append", default=[], help="endpoint to listen on")
    g.add_argument(
        "-c", "--zenoh-config", default=None, help="a zenoh JSON5 config file (TLS, ...)"
    )
    g.add_argument(
        "--multicast-scouting", action="store_true", help="find peers by UDP multicast (off)"
    )


def open_session(args: argparse.Namespace):
    import zenoh

    config = zenoh.Config.from_file(args.zenoh_config) if args.zenoh_config else zenoh.Config()
    config.insert_json5("mode", json.dumps(args.mode))
    if args.connect:
        config.insert_json5("connect/endpoints", json.dumps(args.connect))
    if args.listen:
        config.insert_json5("listen/endpoints", json.dumps(args.listen))
    if not args.zenoh_config or args.multicast_scouting:
        config.insert_json5("scouting/multicast/enabled", json.dumps(bool(args.multicast_scouting)))
    return zenoh.open(config)


def instance_id() -> str:
    """`<host>-<pid>`, usable as a key chunk: the default id of a worker or bridge."""
    host = "".join(c if c.isalnum() or c in "-_." else "-" for c in socket.gethostname())[:60]
    return f"{host or 'host'}-{os.getpid()}"
