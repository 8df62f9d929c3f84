#!/usr/bin/env python3
"""The compose stack as a Docker Swarm stack file: `deploy/compose.yaml`, the one definition of
the services, turned into what `docker stack deploy` reads (its schema 3 has no health-gated
`depends_on` and no `restart:`), written to stdout.

    .venv/bin/python deploy/stack.py | docker stack deploy --resolve-image never -c - ikq

What changes, and nothing else:
- `${VAR:-default}` is filled in from this environment (the compose file's settings: IKQ_RUN,
  IKQ_SECRETS, ...) and relative host paths are made absolute against `deploy/`, as compose
  does, because a stack read from stdin has no directory of its own;
- `depends_on` goes: swarm starts every service at once. Nothing needs the order: a worker
  leases no job before the registry and the corrector are alive (their liveliness tokens);
- `restart: unless-stopped` becomes swarm's `restart_policy: any` (a service that started before
  the router restarts until it is there), the orchestrator's `restart: "no"` becomes `none` (it
  serves one experiment into a fresh directory and exits), and it waits for the router first;
- every service is reached by DNS round robin (`endpoint_mode: dnsrr`), not a virtual IP, and
  the router's port is published on the node that runs it (`mode: host`): no IPVS, which a
  node inside a container may lack (here: "No route to host" to the virtual IP);
- the workers: `replicas` (IKQ_WORKERS, default 2) spread over the swarm's nodes
  (`placement.preferences: spread node.id`), so `docker service scale <stack>_worker=N` or a
  node joining adds workers where there is room.
The images must be on every node (no registry: `deploy/images/build.sh` there, or
`docker save | ssh node docker load`), as must the host paths (secrets, experiments, results).
"""

from __future__ import annotations

import argparse
import os
import re
import sys
from pathlib import Path

import yaml

DEPLOY = Path(__file__).resolve().parent
VAR = re.compile(r"\$\$|\$\{([A-Za-z_][A-Za-z0-9_]*)(?::?-([^}]*))?\}")
RESTART = {"unless-stopped": "any", "always": "any", "on-failure": "on-failure", "no": "none"}


def interpolate(value, env):
    """Compose's `${VAR}` and `${VAR:-default}` in every string of a loaded document; `$$`
    stays, for `docker stack deploy` to turn into `$` (it interpolates its file too)."""
    if isinstance(value, str):
        return VAR.sub(
            lambda m: "$$" if m.group(0) == "$$" else env.get(m.group(1)) or (m.group(2) or ""),
            value,
        )
    if isinstance(value, list):
        return [interpolate(v, env) for v in value]
    if isinstance(value, dict):
        return {k: interpolate(v, env) for k, v in value.items()}
    return value


def absolute_volume(spec: str) -> str:
    """`host:container[:mode]` with a relative host path made absolute against deploy/ (a named
    volume, without a `/` or a leading `.`, stays as it is)."""
    host, sep, rest = spec.partition(":")
    if sep and host.startswith("."):
        host = str((DEPLOY / host).resolve())
    return host + sep + rest


def after_router(command: list[str], env: dict) -> list[str]:
    """A command that starts once the router accepts connections. Swarm starts every service
    at once; the others restart until the router is there, but a service that must not restart
    (the orchestrator: it serves one run into a fresh directory) waits for it instead."""
    endpoint = (env.get("IKQ_ROUTER") or "tcp/router:7447").split("/", 1)[1]
    host, _, port = endpoint.rpartition(":")
    wait = f'until (exec 3<>"/dev/tcp/{host}/{port}") 2>/dev/null; do sleep 1; done; exec "$$@"'
    return ["bash", "-c", wait, command[0], *command]


def host_port(spec: str) -> dict:
    """`published:target` as swarm's long form, published on the node that runs the task."""
    published, _, target = str(spec).rpartition(":")
    return {"target": int(target), "published": int(published), "protocol": "tcp", "mode": "host"}


def stack(doc: dict, env: dict) -> dict:
    doc = interpolate(doc, env)
    out = {k: v for k, v in doc.items() if not k.startswith("x-")}
    services = {}
    for name, svc in doc["services"].items():
        svc = dict(svc)
        svc.pop("depends_on", None)
        policy = RESTART[str(svc.pop("restart", "no"))]
        deploy = dict(svc.get("deploy", {}))
        deploy["restart_policy"] = {"condition": policy}
        # names resolve to the tasks themselves (DNS round robin), not to a virtual IP: no
        # IPVS, which a node inside a container (as here) may lack
        deploy["endpoint_mode"] = "dnsrr"
        if policy == "none":
            svc["command"] = after_router(svc["command"], env)
        if name == "worker":
            deploy["replicas"] = int(env.get("IKQ_WORKERS") or 2)
            deploy["placement"] = {"preferences": [{"spread": "node.id"}]}
        svc["deploy"] = deploy
        svc["volumes"] = [absolute_volume(v) for v in svc.get("volumes", [])]
        # dnsrr has no routing mesh: a published port is the node's own (mode host)
        svc["ports"] = [host_port(p) for p in svc.get("ports", [])]
        services[name] = svc
    out["services"] = services
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument(
        "--compose", type=Path, default=DEPLOY / "compose.yaml", help="the compose file to convert"
    )
    args = ap.parse_args(argv)
    doc = yaml.safe_load(args.compose.read_text())
    yaml.safe_dump(stack(doc, dict(os.environ)), sys.stdout, sort_keys=False)
    return 0


if __name__ == "__main__":
    sys.exit(main())
