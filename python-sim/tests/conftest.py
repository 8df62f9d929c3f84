"""Shared fixtures: the repository root and the Rust CLI the cross-language tests call."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="session")
def corrector_bin() -> Path:
    """The `ikq-corrector` binary (IKQ_CORRECTOR_BIN, else target/{debug,release})."""
    env = os.environ.get("IKQ_CORRECTOR_BIN")
    candidates = (
        [Path(env)]
        if env
        else [
            REPO / "target" / "debug" / "ikq-corrector",
            REPO / "target" / "release" / "ikq-corrector",
        ]
    )
    for c in candidates:
        if c.is_file():
            return c
    found = shutil.which("ikq-corrector")
    if found:
        return Path(found)
    pytest.fail("ikq-corrector not built: run `cargo build` first (or set IKQ_CORRECTOR_BIN)")
