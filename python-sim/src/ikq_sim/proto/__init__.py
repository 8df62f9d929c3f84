"""The `ikq.v1` messages, generated from the repository's `proto/` (see `generate.py`).

from ikq_sim.proto import correction_pb2, scene_pb2
"""

try:
    from ikq_sim.proto.ikq.v1 import (
        correction_pb2,
        error_pb2,
        jobs_pb2,
        params_pb2,
        report_pb2,
        scene_pb2,
        trace_pb2,
    )
except ImportError:  # not generated yet (a fresh checkout without scripts/setup.sh)
    from ikq_sim.proto.generate import generate

    generate()
    from ikq_sim.proto.ikq.v1 import (
        correction_pb2,
        error_pb2,
        jobs_pb2,
        params_pb2,
        report_pb2,
        scene_pb2,
        trace_pb2,
    )

__all__ = [
    "correction_pb2",
    "error_pb2",
    "jobs_pb2",
    "params_pb2",
    "report_pb2",
    "scene_pb2",
    "trace_pb2",
]
