"""What a worker runs, for a run's provenance (`JobResult.software`, bounded by the
orchestrator: at most 32 entries, names of at most 64 and values of at most 128 bytes)."""

from __future__ import annotations

import hashlib
import platform
from importlib import metadata

DISTRIBUTIONS = (
    "ikq-sim",
    "robosuite",
    "mujoco",
    "numpy",
    "gymnasium",
    "eclipse-zenoh",
    "protobuf",
)


def policy_sha256(policy) -> str:
    """A digest of the policy's weights (float64, layer by layer): equal for equal weights
    wherever the file lives."""
    h = hashlib.sha256()
    for w, b in policy.layers:
        h.update(w.astype("<f8").tobytes())
        h.update(b.astype("<f8").tobytes())
    return h.hexdigest()


def software(policy) -> dict[str, str]:
    """Python's version, the installed versions of the simulation's packages, and the policy's
    digest."""
    out = {"python": platform.python_version()}
    for dist in DISTRIBUTIONS:
        try:
            out[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            out[dist] = "not installed"
    out["policy_sha256"] = policy_sha256(policy)
    return out
