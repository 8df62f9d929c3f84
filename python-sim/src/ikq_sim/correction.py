"""A correction as the loop reads it, whichever client fetched it: `Correction.from_json` (the
in-process corrector, `ikinqp.Corrector.correct_json`) and `Correction.from_message` (an
`ikq.v1.CorrectionReply` over Zenoh) give the same typed value."""

from __future__ import annotations

import enum
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ikq_sim.proto import correction_pb2


class Status(enum.Enum):
    OK = "ok"  # every step solved and verified
    TRUNCATED = "truncated"  # a step failed its exact check: the trajectory stops early
    FAILSAFE = "failsafe"  # the start was inside the buffer: heading for a failsafe
    EVADING = "evading"  # a moving obstacle made the arm give way: it retreats or holds (SAFE-14)
    REJECTED = "rejected"  # the request was refused (the error says why)


# A reply the loop cannot check the measured arm against (an older corrector, or a tube that is
# not one finite value >= 0 per joint of its points): not executed.
NO_TUBE = (
    "the reply carries no valid drift_m_per_rad (one finite value >= 0 per joint): the arm holds"
)


def _is_tube(values, dof: int) -> bool:
    return dof > 0 and len(values) == dof and all(math.isfinite(v) and v >= 0 for v in values)


_FROM_MESSAGE = {
    correction_pb2.CORRECTION_STATUS_OK: Status.OK,
    correction_pb2.CORRECTION_STATUS_TRUNCATED: Status.TRUNCATED,
    correction_pb2.CORRECTION_STATUS_FAILSAFE: Status.FAILSAFE,
    correction_pb2.CORRECTION_STATUS_EVADING: Status.EVADING,
}


def _vector(repeated) -> np.ndarray:
    """A repeated double field as an array (np.asarray on it is 6x slower)."""
    return np.fromiter(repeated, float, len(repeated))


@dataclass(frozen=True)
class Point:
    t_s: float
    q_rad: np.ndarray
    qd_rad_s: np.ndarray
    setpoint_rad: np.ndarray  # the controller input for the step that ends here
    min_distance_m: float  # the certificate: the exact clearance at q_rad


class MessagePoints(Sequence):
    """A reply's points, each decoded on first use: the loop reads the first few of the 11, and
    decoding all of them was most of the client's time (upb builds a Python float per value)."""

    def __init__(self, repeated):
        self._repeated = repeated
        self._decoded: list[Point | None] = [None] * len(repeated)

    def __len__(self) -> int:
        return len(self._decoded)

    def __getitem__(self, k):
        if isinstance(k, slice):
            return [self[i] for i in range(*k.indices(len(self)))]
        point = self._decoded[k]
        if point is None:
            p = self._repeated[k]
            point = self._decoded[k] = Point(
                t_s=p.t_s,
                q_rad=_vector(p.q_rad),
                qd_rad_s=_vector(p.qd_rad_s),
                setpoint_rad=_vector(p.setpoint_rad),
                min_distance_m=p.min_distance_m,
            )
        return point


@dataclass(frozen=True)
class Correction:
    status: Status
    points: Sequence[Point]  # points[0] is the start
    drift_m_per_rad: np.ndarray  # the tube (SAFE-12): shapes move at most this per radian
    min_distance_m: float = float("nan")  # over all points
    closest_pair: str = ""  # the pair that set the start point's clearance
    stopped_by: str = ""  # why the points end early: a pair or a joint limit ("" if they don't)
    corrected_steps: int = 0
    solve_time_us: float = 0.0
    scene_version: int = 0
    error: str = ""

    @property
    def usable(self) -> bool:
        """Something to execute: answered, and more than the start point."""
        return self.status is not Status.REJECTED and len(self.points) >= 2

    @classmethod
    def rejected(cls, error: str) -> Correction:
        return cls(Status.REJECTED, (), np.zeros(0), error=error)

    @classmethod
    def from_json(cls, d: dict) -> Correction:
        status = Status(d["status"])
        if status is Status.REJECTED:
            return cls.rejected(d.get("error", ""))
        points = d.get("points") or [{}]
        if not _is_tube(d.get("drift_m_per_rad", ()), len(points[0].get("q_rad", ()))):
            return cls.rejected(NO_TUBE)
        return cls(
            status=status,
            points=tuple(
                Point(
                    t_s=p["t_s"],
                    q_rad=np.asarray(p["q_rad"]),
                    qd_rad_s=np.asarray(p["qd_rad_s"]),
                    setpoint_rad=np.asarray(p["setpoint_rad"]),
                    min_distance_m=p["min_distance_m"],
                )
                for p in d["points"]
            ),
            drift_m_per_rad=np.asarray(d["drift_m_per_rad"]),
            min_distance_m=d["min_distance_m"],
            closest_pair=d.get("closest_pair", ""),
            stopped_by=d.get("stopped_by", ""),
            corrected_steps=d.get("corrected_steps", 0),
            solve_time_us=d.get("solve_time_us", 0.0),
            scene_version=d.get("scene_version", 0),
        )

    @classmethod
    def from_message(cls, rep: correction_pb2.CorrectionReply) -> Correction:
        status = _FROM_MESSAGE.get(rep.status)
        if status is None:
            return cls.rejected(f"unknown status {rep.status}")
        dof = len(rep.points[0].q_rad) if rep.points else 0
        if not _is_tube(rep.drift_m_per_rad, dof):
            return cls.rejected(NO_TUBE)
        return cls(
            status=status,
            points=MessagePoints(rep.points),
            drift_m_per_rad=_vector(rep.drift_m_per_rad),
            min_distance_m=rep.min_distance_m,
            closest_pair=rep.closest_pair,
            stopped_by=rep.stopped_by,
            corrected_steps=rep.corrected_steps,
            solve_time_us=rep.solve_time_us,
            scene_version=rep.scene_version,
        )
