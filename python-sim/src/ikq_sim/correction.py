"""A correction as the loop asks for it and reads it, whichever client carries it: a `Request`
goes out as the corrector's JSON request (`Request.json`, the in-process corrector) or as an
`ikq.v1.CorrectionRequest` (`Request.message`, over Zenoh); `Correction.from_json` and
`Correction.from_message` give the same typed reply."""

from __future__ import annotations

import enum
import json
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ikq_sim.proto import correction_pb2


def _floats(name: str, values) -> list[float]:
    try:
        return [float(v) for v in values]
    except (TypeError, ValueError) as e:
        raise ValueError(f"invalid {name}: expected numbers ({e})") from None


@dataclass(frozen=True)
class EefTarget:
    """A proposal as a pose of the end effector (the schema's `PoseProposal`): `position_m` (3)
    and `rotation_rad` (3, axis-angle) in `frame` ("world", "base" or "eef"); with `delta` a
    change from the start pose. The corrector solves the inverse kinematics inside its QP."""

    position_m: Sequence[float]
    rotation_rad: Sequence[float]
    frame: str = "world"
    delta: bool = False

    def json(self) -> dict:
        return {
            "frame": self.frame,
            "delta": self.delta,
            "position_m": _floats("eef_target.position_m", self.position_m),
            "rotation_rad": _floats("eef_target.rotation_rad", self.rotation_rad),
        }

    def message(self) -> correction_pb2.PoseProposal:
        return correction_pb2.PoseProposal(**self.json())


@dataclass(frozen=True)
class Request:
    """One correction asked of a client: the measured joint positions (rad) and velocities
    (rad/s), the proposal (a joint target `q1_rad`, or instead a pose of the end effector
    `eef_target`), the obstacles in the corrector's JSON form (boxes and capsules, as
    `ikq_sim.env.scenario`'s `wire()` writes them), the last configuration the loop knows to be
    safe, and the robot model's name ("": the corrector's default). The parameters are the
    client's (the robot's resolved defaults); the schema's `CorrectionRequest` carries them."""

    q0_rad: Sequence[float]
    qd0_rad_s: Sequence[float]
    q1_rad: Sequence[float] | None
    obstacles: Sequence[dict] = ()
    q_last_safe_rad: Sequence[float] | None = None
    robot: str = ""
    eef_target: EefTarget | None = None

    def json(self, params: dict) -> str:
        """The JSON request of `ikq-corrector solve` (and `ikinqp.Corrector.correct_json`),
        with `params` (which has no robot field: the corrector answering is the robot's)."""
        body = {
            "scene": {"obstacles": list(self.obstacles)},
            "q0_rad": _floats("q0_rad", self.q0_rad),
            "qd0_rad_s": _floats("qd0_rad_s", self.qd0_rad_s),
            "params": params,
        }
        if self.q1_rad is not None:
            body["q1_rad"] = _floats("q1_rad", self.q1_rad)
        if self.eef_target is not None:
            body["eef_target"] = self.eef_target.json()
        if self.q_last_safe_rad is not None:
            body["q_last_safe_rad"] = _floats("q_last_safe_rad", self.q_last_safe_rad)
        return json.dumps(body)

    def message(self, world: str, scene_version: int, params) -> correction_pb2.CorrectionRequest:
        """The request over Zenoh: the obstacles are the world's at `scene_version` in the
        registry (published before), `params` the client's `CorrectorParams`."""
        return correction_pb2.CorrectionRequest(
            world=world,
            scene_version=scene_version,
            q0_rad=_floats("q0_rad", self.q0_rad),
            qd0_rad_s=_floats("qd0_rad_s", self.qd0_rad_s),
            q1_rad=_floats("q1_rad", self.q1_rad) if self.q1_rad is not None else [],
            eef_target=self.eef_target.message() if self.eef_target is not None else None,
            q_last_safe_rad=_floats("q_last_safe_rad", self.q_last_safe_rad)
            if self.q_last_safe_rad is not None
            else [],
            params=params,
            robot=self.robot,
        )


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


def _residual(e) -> tuple[float, float, bool] | None:
    """A reply's pose residual (a JSON object or the message) as a tuple."""
    if e is None:
        return None
    if isinstance(e, dict):
        return (e["position_m"], e["orientation_rad"], e["reached"])
    return (e.position_m, e.orientation_rad, e.reached)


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
    # a pose proposal's residual: (position_m, orientation_rad, reached) of the last point's
    # end effector against the target; None for a joint target
    pose_error: tuple[float, float, bool] | None = None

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
            pose_error=_residual(d.get("pose_error")),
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
            pose_error=_residual(rep.pose_error) if rep.HasField("pose_error") else None,
        )
