"""The evaluation's modes, defined once for Python: the schema's `Mode` (proto/ikq/v1/jobs.proto)
by the name experiment files, tables and `ikq-rollout --modes` use (the enum's name without
`MODE_`, lower case, `-` for `_`: `MODE_IKINQP_RL` is "ikinqp-rl"; the orchestrator reads the
same names, `experiment.rs`)."""

from __future__ import annotations

from enum import StrEnum

from ikq_sim.proto import jobs_pb2


class Mode(StrEnum):
    BASELINE = "baseline"  # the policy alone
    CORRECTED = "ikinqp-rl"  # every proposal corrected (the paper's Algorithm 1)
    SHIELD = "shield"  # the policy's action unless a verified brake is needed (docs/shield.md)

    @classmethod
    def from_proto(cls, value: int) -> Mode:
        """The mode of a job's `mode` field; a ValueError names the field for any other value."""
        try:
            name = jobs_pb2.Mode.Name(value)
        except ValueError:
            name = ""
        if not name or value == jobs_pb2.MODE_UNSPECIFIED:
            raise ValueError(f"invalid mode: {value!r} is no mode of the schema")
        return cls(name.removeprefix("MODE_").lower().replace("_", "-"))

    def to_proto(self) -> int:
        return jobs_pb2.Mode.Value("MODE_" + self.value.upper().replace("-", "_"))
