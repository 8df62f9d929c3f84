#!/usr/bin/env python3
"""Credentials, certificates and router configs for a zenohd router with access control.

Every ikq service connects with its own identity, and the router lets each one use only its own
key space (`proto/KEYS.md`):

  registry      serves registry/*/{update,snapshot}, publishes scene/*
  corrector     serves corrector/correct, reads scene/*, asks registry/*/snapshot
  orchestrator  serves jobs/**
  rerun         reads trace/** and episode/**
  probe         liveliness queries on alive/** (health checks, ikq-alive)
  <worker X>    leases/renews/reports jobs, asks corrector/correct, and only in its own names
                "X.<anything>": updates the worlds registry/X.*/update, publishes
                trace/<run>/<job>/X.* and episode/<run>/<job>/X.*, announces alive/worker/X.*,
                and may ask whether registry and corrector are alive (liveliness queries on
                alive/registry/* and alive/corrector/*); run its workers with
                `ikq-worker --identity X`

so a worker cannot serve or answer jobs (the orchestrator's results), publish scenes, update
another identity's worlds, publish traces or episode events as another identity, or announce
itself as another identity's worker. Worker identities are 1-40 of a-z 0-9 - (no '.': the '.'
ends the identity, so "worker." never starts a name of "worker-b"). Replicas that share a worker
identity (compose's `--scale`) share its names; give each machine or team its own identity
(--workers).

Writes into DIR (default deploy/zenoh/secrets, git-ignored) one directory per identity, which is
all that identity's processes need (compose mounts each service's own, and the probe's where a
health check runs):

  router/       router.json5      tcp/7447 (--listen), user/password + access control
                router-tls.json5  tls/7448 (--tls-listen), mutual TLS + the same access control
                                  by certificate common name
                users.txt         every identity's user:password
                router.pem, router-key.pem, ca.pem
  <identity>/   client.json5      user/password config for that identity (tcp)
                client-tls.json5  mutual-TLS config for that identity
                <identity>.pem, <identity>-key.pem (certificate, CN = identity), ca.pem
  registry/, corrector/  also scene.key, their shared key for signed scenes (--scene-key)

Every file is 0600 and every directory 0700, owned by whoever runs this (the containers run as
root, which reads them). The CA's private key is never written to DIR: it lives in a temporary
directory while the certificates are signed and is deleted then (run the script again to add an
identity: it makes all of them anew). Running it again replaces what it wrote before, also the
flat layout of earlier versions (whose ca-key.pem every container could read).

Paths inside the configs are `--path PATH` (default: DIR itself; compose mounts DIR's
sub-directories at /etc/ikq/zenoh/secrets/<identity> and passes that). Needs openssl for the
certificates.

    python3 deploy/zenoh/make_secrets.py
    python3 deploy/zenoh/make_secrets.py --path /etc/ikq/zenoh/secrets --workers worker guest
"""

from __future__ import annotations

import argparse
import json
import re
import secrets
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

R = "ikq/v1"
SERVICES = ("registry", "corrector", "orchestrator", "rerun", "probe")
# A worker identity: no '.', so "<identity>." starts only that identity's names.
IDENTITY = re.compile(r"[a-z0-9][a-z0-9-]{0,39}")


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
        # Everything the identity names itself is "<identity>.<anything>": identities have no
        # '.', so no other identity's names start that way (a prefix "worker-" would also
        # match the identity "worker-b").
        own = f"{identity}.$*"
        world = f"{R}/registry/{own}/update"
        # jobs/<run>/{lease,renew,result}/<worker id> (ikq_proto::keys::job_lease): a worker
        # asks only as one of its identity's ids, so the orchestrator's per-identity lease cap
        # cannot be dodged by inventing ids of another identity (SEC-9).
        queries = [f"{R}/jobs/*/{kind}/{own}" for kind in ("lease", "renew", "result")]
        queries += [f"{R}/corrector/correct", world]
        # trace/<run>/<job>/<publisher> with the publisher's id (ikq_proto::keys::trace_from)
        published = [f"{R}/trace/*/*/{own}", f"{R}/episode/*/*/{own}"]
        readers = [f"{R}/trace/**", f"{R}/episode/**"]
        needed = [f"{R}/alive/registry/*", f"{R}/alive/corrector/*"]
        return [
            rule(f"{identity}-asks", ["query"], "ingress", queries),
            rule(f"{identity}-answers", ["reply", "declare_queryable"], "egress", queries),
            rule(f"{identity}-traces", ["put"], "ingress", published),
            # a publisher sends only once it knows a subscriber exists
            rule(f"{identity}-trace-readers", ["declare_subscriber"], "egress", readers),
            rule(f"{identity}-alive", ["liveliness_token"], "ingress", [f"{R}/alive/worker/{own}"]),
            # before leasing a job it checks that the registry and the corrector are alive
            rule(f"{identity}-looks", ["liveliness_query"], "ingress", needed),
            rule(f"{identity}-sees", ["liveliness_token", "reply"], "egress", needed),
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


def write(path: Path, text: str) -> None:
    """A secret file: readable by its owner only (root in the containers, which runs them)."""
    path.touch(mode=0o600, exist_ok=True)
    path.chmod(0o600)
    path.write_text(text)


def write_config(path: Path, doc: dict, comment: str) -> None:
    write(
        path,
        f"// {comment}\n// Generated by deploy/zenoh/make_secrets.py.\n"
        + json.dumps(doc, indent=2)
        + "\n",
    )


def tls_link(seen: Path, name: str, side: str) -> dict:
    """zenoh's `transport/link/tls` for `name`'s certificate on the `listen` or `connect` side
    (its files in its own directory `seen/<name>/`)."""
    return {
        "root_ca_certificate": str(seen / name / "ca.pem"),
        "enable_mtls": True,
        f"{side}_private_key": str(seen / name / f"{name}-key.pem"),
        f"{side}_certificate": str(seen / name / f"{name}.pem"),
    }


def openssl(*args: str | Path) -> None:
    subprocess.run(["openssl", *map(str, args)], check=True, capture_output=True)


def certificates(out: Path, names: list[str]) -> None:
    """A CA, and for each name a key and a certificate (CN = name) in `out/<name>/` with a copy
    of the CA's certificate. The CA's key lives in a temporary directory and is deleted when
    every certificate is signed: nothing ever needs it again (this script makes every identity
    and the CA together; to add one, run it again), and a key that no longer exists cannot be
    mounted into a container or leak."""
    with tempfile.TemporaryDirectory(prefix="ikq-ca-") as tmp:
        ca, ca_key = Path(tmp) / "ca.pem", Path(tmp) / "ca-key.pem"
        openssl("req", "-x509", "-newkey", "rsa:2048", "-nodes", "-days", "365",
                "-subj", "/CN=ikq-ca", "-keyout", ca_key, "-out", ca)  # fmt: skip
        for name in names:
            d = out / name
            key, crt = d / f"{name}-key.pem", d / f"{name}.pem"
            csr, ext = Path(tmp) / f"{name}.csr", Path(tmp) / f"{name}.ext"
            write(key, "")  # 0600 before openssl writes the key into it
            openssl("req", "-newkey", "rsa:2048", "-nodes", "-subj", f"/CN={name}",
                    "-keyout", key, "-out", csr)  # fmt: skip
            ext.write_text(
                "subjectAltName=DNS:router,DNS:localhost,IP:127.0.0.1\n"
                "extendedKeyUsage=serverAuth,clientAuth\n"
            )
            write(crt, "")
            openssl("x509", "-req", "-in", csr, "-CA", ca, "-CAkey", ca_key,
                    "-CAcreateserial", "-days", "365", "-extfile", ext, "-out", crt)  # fmt: skip
            write(d / "ca.pem", ca.read_text())


# What earlier versions of this script wrote at the top of DIR (one flat directory that every
# container mounted, the CA's key included): removed, so no stale secret stays behind.
OLD_LAYOUT = ("users.txt", "router*.json5", "client-*.json5", "*.pem", "ca.srl")


def clear(out: Path, names: list[str]) -> None:
    for pattern in OLD_LAYOUT:
        for f in out.glob(pattern):
            f.unlink()
    for d in out.iterdir():
        if d.is_dir() and (d.name in names or (d / "client.json5").exists()):
            shutil.rmtree(d)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("dir", nargs="?", type=Path, default=Path(__file__).parent / "secrets")
    ap.add_argument("--path", default=None, help="where DIR is seen by the processes")
    ap.add_argument("--workers", nargs="+", default=["worker", "guest"], help="worker identities")
    ap.add_argument("--no-tls", action="store_true", help="skip the certificates")
    ap.add_argument("--listen", default="tcp/0.0.0.0:7447", help="the router's tcp endpoint")
    ap.add_argument("--tls-listen", default="tls/0.0.0.0:7448", help="its mutual-TLS endpoint")
    args = ap.parse_args(argv)
    workers = list(dict.fromkeys(args.workers))
    bad = [w for w in workers if w in (*SERVICES, "router") or not IDENTITY.fullmatch(w)]
    if bad:
        print(
            f"make_secrets.py: invalid worker identities {bad}: use 1 to 40 of a-z 0-9 - "
            f"(starting with a letter or digit; no '.', which separates an identity from its "
            f"names), none of {', '.join((*SERVICES, 'router'))}",
            file=sys.stderr,
        )
        return 2
    out = args.dir.resolve()
    out.mkdir(mode=0o700, parents=True, exist_ok=True)
    out.chmod(0o700)
    seen = Path(args.path) if args.path else out
    identities = [*SERVICES, *workers]
    clear(out, ["router", *identities])
    for name in ["router", *identities]:
        (out / name).mkdir(mode=0o700)
    passwords = {i: secrets.token_hex(16) for i in identities}
    # the registry's and the corrector's shared scene key (`--scene-key`): signed scenes only
    scene_key = secrets.token_hex(32) + "\n"
    for i in ("registry", "corrector"):
        write(out / i / "scene.key", scene_key)
    write(out / "router" / "users.txt", "".join(f"{i}:{p}\n" for i, p in passwords.items()))
    for i, p in passwords.items():
        write_config(
            out / i / "client.json5",
            {"transport": {"auth": {"usrpwd": {"user": i, "password": p}}}},
            f"zenoh client identity '{i}' (user/password) for the ikq router",
        )
    scouting = {"multicast": {"enabled": False}}
    write_config(
        out / "router" / "router.json5",
        {
            "mode": "router",
            "listen": {"endpoints": [args.listen]},
            "scouting": scouting,
            "transport": {
                "auth": {"usrpwd": {"dictionary_file": str(seen / "router" / "users.txt")}}
            },
            "access_control": access_control(identities, set(workers), "usernames"),
        },
        "zenohd with user/password authentication and per-service access control",
    )
    if not args.no_tls:
        certificates(out, ["router", *identities])
        write_config(
            out / "router" / "router-tls.json5",
            {
                "mode": "router",
                "listen": {"endpoints": [args.tls_listen]},
                "scouting": scouting,
                "transport": {"link": {"tls": tls_link(seen, "router", "listen")}},
                "access_control": access_control(identities, set(workers), "cert_common_names"),
            },
            "zenohd with mutual TLS and per-service access control by certificate name",
        )
        for i in identities:
            write_config(
                out / i / "client-tls.json5",
                {"transport": {"link": {"tls": tls_link(seen, i, "connect")}}},
                f"zenoh client identity '{i}' (mutual TLS) for the ikq router",
            )
    print(f"make_secrets.py: {len(identities)} identities in {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
