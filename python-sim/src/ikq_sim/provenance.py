"""What this code is: `--version` for every Python tool, and what a worker runs for a run's
provenance (`JobResult.software`, bounded by the orchestrator: at most 32 entries, names of at
most 64 and values of at most 128 bytes)."""

from __future__ import annotations

import argparse
import hashlib
import platform
import subprocess
from functools import cache
from importlib import metadata
from pathlib import Path

DISTRIBUTIONS = (
    "ikq-sim",
    "robosuite",
    "mujoco",
    "numpy",
    "gymnasium",
    "eclipse-zenoh",
    "protobuf",
)


@cache
def git_revision() -> str:
    """The git revision of the checkout this package is installed from (editable installs, as
    scripts/setup.sh makes them), with `+dirty` when tracked files differ; "" elsewhere."""
    here = Path(__file__).resolve().parent

    def git(*args: str) -> str:
        try:
            out = subprocess.run(
                ["git", "-C", str(here), *args], capture_output=True, text=True, timeout=5
            )
        except (OSError, subprocess.TimeoutExpired):
            return ""
        return out.stdout.strip() if out.returncode == 0 else ""

    rev = git("rev-parse", "HEAD")
    if not rev:
        return ""
    return rev + ("+dirty" if git("status", "--porcelain", "--untracked-files=no") else "")


def version_string() -> str:
    """`0.1.0 (git 1a2b3c4d5e6f)`: the package version and the short revision."""
    rev = git_revision()
    short = (rev[:12] + ("+dirty" if rev.endswith("+dirty") else "")) if rev else "unknown"
    return f"{metadata.version('ikq-sim')} (git {short})"


def add_version_flag(parser: argparse.ArgumentParser) -> None:
    """`--version`: the program's name and `version_string()`."""
    parser.add_argument("--version", action="version", version=f"%(prog)s {version_string()}")


def policy_sha256(policy) -> str:
    """A digest of the policy's weights (float64, layer by layer): equal for equal weights
    wherever the file lives."""
    h = hashlib.sha256()
    for w, b in policy.layers:
        h.update(w.astype("<f8").tobytes())
        h.update(b.astype("<f8").tobytes())
    return h.hexdigest()


def software(policy) -> dict[str, str]:
    """Python's version, the installed versions of the simulation's packages, and what
    identifies the policy (a `ikq_sim.policy.load.CheckedPolicy`: its spec and digest)."""
    out = {"python": platform.python_version(), "ikq-sim git": git_revision() or "unknown"}
    for dist in DISTRIBUTIONS:
        try:
            out[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            out[dist] = "not installed"
    out.update(policy.provenance())
    return out
