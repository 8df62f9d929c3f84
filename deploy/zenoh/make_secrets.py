#!/usr/bin/env python3
"""Credentials, certificates and router configs for a zenohd router with access control.

Every ikq service connects with its own identity, and the router lets each one use only its own
key space (`proto/KEYS.md`):

  registry      serves registry/*/{update,snapshot}, publishes scene/*
  corrector     serves corrector/correct, reads scene/*, asks registry/*/snapshot
  orchestrator  serves jobs/**
  rerun         reads trace/** and episode/**
  probe         liveliness queries on alive/** (health checks, ikq-alive)
  <worker id>   leases/renews/reports jobs, asks corrector/correct, publishes trace/** and
                episode/**, and updates only the worlds named "<worker id>-*"

so a worker cannot serve or answer jobs (the orchestrator's results), publish scenes, or update
another identity's worlds. Replicas that share a worker identity (compose's `--scale`) share its
worlds; give each machine or team its own identity (--workers).

Writes into DIR (default deploy/zenoh/secrets, git-ignored):
  users.txt                          user:password dictionary for the router
  client-<identity>.json5            usrpwd config for that identity (tcp)
  router.json5                       router: tcp/7447 (--listen), usrpwd + access control
  ca.pem, router.pem, <identity>.pem (+ -key.pem)   a CA and certificates (CN = identity)
  client-<identity>-tls.json5        mutual-TLS config for that identity
  router-tls.json5                   router: tls/7448 (--tls-listen), mutual TLS + the same
                                     access control by certificate common name

Paths inside the configs are `--path PATH` (default: DIR itself; compose mounts DIR at
/etc/ikq/zenoh/secrets and passes that). Needs openssl for the certificates.

    python3 deploy/zenoh/make_secrets.py
    python3 deploy/zenoh/make_secrets.py --path /etc/ikq/zenoh/secrets --workers worker guest
"""

from __future__ import annotations

import argparse
import json
import secrets
import subprocess
import sys
from pathlib import Path

R = "ikq/v1"
SERVICES = ("registry", "corrector", "orchestrator", "rerun", "probe")


def rule(rid: str, messages: list[str], flow: str, key_exprs: list[str]) -> dict:
    return {
        "id": rid,
        "messages": messages,
        "flows": [flow],
        "permission": "allow",
        "key_exprs": key_exprs,
    }


def token(service: str) -> list[dict]:
    """Its own liveliness token (and nothing else's)."""
    return [rule(f"{service}-alive", ["liveliness_token"], "ingress", [f"{R}/alive/{service}/*"])]


def rules_for(identity: str, worker: bool) -> list[dict]:
    if worker:
        world = f"{R}/registry/{identity}-$*/update"
        queries = [f"{R}/jobs/*/lease", f"{R}/jobs/*/renew", f"{R}/jobs/*/result"]
        queries += [f"{R}/corrector/correct", world]
        traces = [f"{R}/trace/**", f"{R}/episode/**"]
        return [
            rule(f"{identity}-asks", ["query"], "ingress", queries),
            rule(f"{identity}-answers", ["reply", "declare_queryable"], "egress", queries),
            rule(f"{identity}-traces", ["put"], "ingress", traces),
            # a publisher sends only once it knows a subscriber exists
            rule(f"{identity}-trace-readers", ["declare_subscriber"], "egress", traces),
            rule(f"{identity}-alive", ["liveliness_token"], "ingress", [f"{R}/alive/worker/*"]),
        ]
    served = {
        "registry": [f"{R}/registry/*/update", f"{R}/registry/*/snapshot"],
        "corrector": [f"{R}/corrector/correct"],
        "orchestrator": [f"{R}/jobs/**"],
    }.get(identity, [])
    out = token(identity) if identity != "probe" else []
    if served:
        out += [
            rule(f"{identity}-serves", ["declare_queryable", "reply"], "ingress", served),
            rule(f"{identity}-asked", ["query"], "egress", served),
        ]
    if identity == "registry":
        out += [
            rule("registry-publishes", ["put"], "ingress", [f"{R}/scene/*"]),
            rule("registry-scene-readers", ["declare_subscriber"], "egress", [f"{R}/scene/*"]),
        ]
    if identity == "corrector":
        out += [
            rule("corrector-reads", ["declare_subscriber"], "ingress", [f"{R}/scene/*"]),
            rule("corrector-receives", ["put"], "egress", [f"{R}/scene/*"]),
            rule("corrector-snapshots", ["query"], "ingress", [f"{R}/registry/*/snapshot"]),
            rule(
                "corrector-snapshot-replies",
                ["reply", "declare_queryable"],
                "egress",
                [f"{R}/registry/*/snapshot"],
            ),
        ]
    if identity == "rerun":
        traces = [f"{R}/trace/**", f"{R}/episode/**"]
        out += [
            rule("rerun-reads", ["declare_subscriber"], "ingress", traces),
            rule("rerun-receives", ["put"], "egress", traces),
        ]
    if identity in ("probe", "orchestrator"):
        out += [
            rule(f"{identity}-looks", ["liveliness_query"], "ingress", [f"{R}/alive/**"]),
            rule(f"{identity}-sees", ["liveliness_token", "reply"], "egress", [f"{R}/alive/**"]),
        ]
    return out


def access_control(identities: list[str], workers: set[str], by: str) -> dict:
    rules, subjects, policies = [], [], []
    for ident in identities:
        rs = rules_for(ident, ident in workers)
        rules += rs
        subjects.append({"id": f"subject-{ident}", by: [ident]})
        policies.append({"rules": [r["id"] for r in rs], "subjects": [f"subject-{ident}"]})
    return {
        "enabled": True,
        "default_permission": "deny",
        "rules": rules,
        "subjects": subjects,
        "policies": policies,
    }


def write(path: Path, doc: dict, comment: str) -> None:
    path.write_text(
        f"// {comment}\n// Generated by deploy/zenoh/make_secrets.py.\n"
        + json.dumps(doc, indent=2)
        + "\n"
    )


def tls_link(seen: Path, name: str, side: str) -> dict:
    """zenoh's `transport/link/tls` for `name`'s certificate on the `listen` or `connect` side."""
    return {
        "root_ca_certificate": str(seen / "ca.pem"),
        "enable_mtls": True,
        f"{side}_private_key": str(seen / f"{name}-key.pem"),
        f"{side}_certificate": str(seen / f"{name}.pem"),
    }


def openssl(*args: str) -> None:
    subprocess.run(["openssl", *args], check=True, capture_output=True)


def certificates(out: Path, identities: list[str]) -> None:
    ca, ca_key = out / "ca.pem", out / "ca-key.pem"
    openssl(
        "req",
        "-x509",
        "-newkey",
        "rsa:2048",
        "-nodes",
        "-days",
        "365",
        "-subj",
        "/CN=ikq-ca",
        "-keyout",
        str(ca_key),
        "-out",
        str(ca),
    )
    for name in ["router", *identities]:
        key, csr, crt = out / f"{name}-key.pem", out / f"{name}.csr", out / f"{name}.pem"
        openssl(
            "req",
            "-newkey",
            "rsa:2048",
            "-nodes",
            "-subj",
            f"/CN={name}",
            "-keyout",
            str(key),
            "-out",
            str(csr),
        )
        ext = out / f"{name}.ext"
        ext.write_text(
            "subjectAltName=DNS:router,DNS:localhost,IP:127.0.0.1\n"
            "extendedKeyUsage=serverAuth,clientAuth\n"
        )
        openssl(
            "x509",
            "-req",
            "-in",
            str(csr),
            "-CA",
            str(ca),
            "-CAkey",
            str(ca_key),
            "-CAcreateserial",
            "-days",
            "365",
            "-extfile",
            str(ext),
            "-out",
            str(crt),
        )
        csr.unlink()
        ext.unlink()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("dir", nargs="?", type=Path, default=Path(__file__).parent / "secrets")
    ap.add_argument("--path", default=None, help="where DIR is seen by the processes")
    ap.add_argument("--workers", nargs="+", default=["worker", "guest"], help="worker identities")
    ap.add_argument("--no-tls", action="store_true", help="skip the certificates")
    ap.add_argument("--listen", default="tcp/0.0.0.0:7447", help="the router's tcp endpoint")
    ap.add_argument("--tls-listen", default="tls/0.0.0.0:7448", help="its mutual-TLS endpoint")
    args = ap.parse_args(argv)
    out = args.dir.resolve()
    out.mkdir(parents=True, exist_ok=True)
    seen = Path(args.path) if args.path else out
    identities = [*SERVICES, *args.workers]
    bad = [w for w in args.workers if w in SERVICES or not w.replace("-", "").isalnum()]
    if bad:
        print(f"make_secrets.py: invalid worker identities {bad}", file=sys.stderr)
        return 2
    passwords = {i: secrets.token_hex(16) for i in identities}
    (out / "users.txt").write_text("".join(f"{i}:{p}\n" for i, p in passwords.items()))
    for i, p in passwords.items():
        write(
            out / f"client-{i}.json5",
            {"transport": {"auth": {"usrpwd": {"user": i, "password": p}}}},
            f"zenoh client identity '{i}' (user/password) for the ikq router",
        )
    scouting = {"multicast": {"enabled": False}}
    write(
        out / "router.json5",
        {
            "mode": "router",
            "listen": {"endpoints": [args.listen]},
            "scouting": scouting,
            "transport": {"auth": {"usrpwd": {"dictionary_file": str(seen / "users.txt")}}},
            "access_control": access_control(identities, set(args.workers), "usernames"),
        },
        "zenohd with user/password authentication and per-service access control",
    )
    if not args.no_tls:
        certificates(out, identities)
        write(
            out / "router-tls.json5",
            {
                "mode": "router",
                "listen": {"endpoints": [args.tls_listen]},
                "scouting": scouting,
                "transport": {"link": {"tls": tls_link(seen, "router", "listen")}},
                "access_control": access_control(
                    identities, set(args.workers), "cert_common_names"
                ),
            },
            "zenohd with mutual TLS and per-service access control by certificate name",
        )
        for i in identities:
            write(
                out / f"client-{i}-tls.json5",
                {"transport": {"link": {"tls": tls_link(seen, i, "connect")}}},
                f"zenoh client identity '{i}' (mutual TLS) for the ikq router",
            )
    print(f"make_secrets.py: {len(identities)} identities in {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
