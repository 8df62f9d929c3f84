"""A run's `summary.json`, read against its schema: `ikq.v1.RunSummary` (proto/ikq/v1/
report.proto), which the orchestrator builds and serde writes. Every reader of a run's results
(the README's and docs/results.md's tables, `ikq-report`, `ikq-plot`) loads it here.

A summary of layout 3 or later is parsed into the message, so a field the schema does not have,
or a value of the wrong type, is refused naming it. Runs committed before layout 3 are read as
they are (their cells have older fields)."""

from __future__ import annotations

import json
from pathlib import Path

from google.protobuf import json_format

from ikq_sim.modes import Mode
from ikq_sim.proto import report_pb2

FILE = "summary.json"

# The first layout that is `RunSummary` (provenance.rs, SCHEMA_VERSION).
FIRST_CHECKED_VERSION = 3


def _as_message_json(value):
    """What serde writes, in the form protobuf's JSON parser takes: a Mode by its enum name, a
    NaN inside a list as "NaN" (serde writes every NaN as null; the parser takes null only for
    a field, not for a list's element)."""
    if isinstance(value, dict):
        out = {k: _as_message_json(v) for k, v in value.items()}
        if isinstance(out.get("mode"), str) and "scenario" in out:
            out["mode"] = "MODE_" + Mode(out["mode"]).value.upper().replace("-", "_")
        return out
    if isinstance(value, list):
        return ["NaN" if v is None else _as_message_json(v) for v in value]
    return value


def check(summary: dict) -> report_pb2.RunSummary:
    """The summary as the message, or a ValueError naming what the schema does not allow."""
    try:
        return json_format.ParseDict(_as_message_json(summary), report_pb2.RunSummary())
    except (json_format.ParseError, ValueError) as e:
        raise ValueError(f"summary.json is not an ikq.v1.RunSummary: {e}") from None


def load(path: Path) -> dict:
    """A run's summary (`path` is the file or its run directory) as a dict of what serde wrote,
    checked against the schema where its layout is the schema's."""
    path = Path(path)
    if path.is_dir():
        path = path / FILE
    summary = json.loads(path.read_text())
    if summary.get("schema_version", 0) >= FIRST_CHECKED_VERSION:
        try:
            check(summary)
        except ValueError as e:
            raise ValueError(f"{path}: {e}") from None
    return summary
