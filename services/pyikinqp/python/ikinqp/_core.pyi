"""Type stubs of the Rust extension (src/lib.rs); use the typed API in `ikinqp`."""

from collections.abc import Sequence

import numpy as np

# a joint vector: a list, a tuple or a one-dimensional array of numbers
Joints = Sequence[float] | np.ndarray

# a box (id, center_m, half_extents_m, quat_wxyz, velocity_m_s | None, max_speed_m_s | None,
# max_accel_m_s2 | None) or a capsule (id, a_m, b_m, radius_m, a_velocity_m_s | None,
# b_velocity_m_s | None, max_speed_m_s | None, max_accel_m_s2 | None)
Vec = list[float]
ObstacleArgs = (
    tuple[str, Vec, Vec, Vec, Vec | None, float | None, float | None]
    | tuple[str, Vec, Vec, float, Vec | None, Vec | None, float | None, float | None]
)

MAX_OBSTACLES: int

class Scene:
    def __init__(self, obstacles: list[ObstacleArgs]) -> None: ...
    def __len__(self) -> int: ...

class Corrector:
    def __init__(
        self, model: str | None = None, tool: bool = True, cell: str | None = None
    ) -> None: ...
    @property
    def dof(self) -> int: ...
    def correct_json(self, request: str) -> str: ...
    def correct(
        self,
        q0: Joints,
        qd0: Joints,
        q1: Joints | None,
        obstacles: Scene | list[ObstacleArgs],
        q_last_safe: Joints | None,
        params_json: str | None,
        eef_target_json: str | None = None,
    ) -> tuple[
        str,
        str,
        int,
        bytearray,
        float,
        str,
        str,
        tuple[int, int, int, int],
        float,
        tuple[float, float, bool] | None,
    ]: ...
    def shield(
        self,
        q0: Joints,
        qd0: Joints,
        setpoint: Joints,
        obstacles: Scene | list[ObstacleArgs],
        params_json: str | None,
    ) -> tuple[str, list[float], bool, float, float, float]: ...
    def plan_detour(
        self,
        q0: Joints,
        goal: Joints,
        tool_point_m: list[float],
        obstacles: Scene | list[ObstacleArgs],
        params_json: str | None,
    ) -> tuple[list[float] | None, str, int, int, float, float]: ...
    def planned_against_json(
        self,
        obstacles: Scene | list[ObstacleArgs],
        step: int,
        params_json: str | None,
    ) -> str: ...
    def clearance(
        self,
        q: Joints,
        obstacles: Scene | list[ObstacleArgs],
    ) -> tuple[float, str]: ...
    def fk_json(self, q: Joints) -> str: ...
    def eef_pose(self, q: Joints) -> tuple[list[float], list[list[float]]]: ...
    def params_json(self) -> str: ...
    def resolved_json(self, overrides_json: str) -> str: ...
