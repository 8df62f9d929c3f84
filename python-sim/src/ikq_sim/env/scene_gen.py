"""Scenes nobody tuned for: seeded random obstacle layouts around the reach task, to test that
the certificate holds for what the simulator executes (`scripts/scene_sweep.py` runs hundreds;
`python-sim/tests/test_scene_gen.py` a few).

Kinds (`KINDS`), each a function of (kind, seed) only:
- `wall`: one wide, tall box across the way from the start to the target (the Middle block made
  2-4 times as wide);
- `boxes`: 2-4 boxes of random size and yaw between the start and the target;
- `beside-link`: a box placed 2-8 cm beside one of the arm's links (or the gripper) at the start
  pose, plus one on the way;
- `late`: 1-2 boxes on the way that appear while the arm moves (steps 2-30);
- `random`: 1-3 boxes anywhere over the table, any yaw, some appearing late;
- `block`: the Middle block changed as a new user would try it (issue 33): moved up to 5 cm
  along the table and towards the start, 1-1.5 times as tall, 1-2 times as wide, and in half
  of the scenes a second box on the way; its far face always 3 cm or more before the target,
  so the target stays clear and a way over or around is left. Never used in tuning.

The start pose, the target and the noise are the evaluation conditions' (`middle`). Boxes that
would leave the start inside the corrector's buffer are the sweep's business: it measures the
start and reports such episodes apart (no controller can be blamed for them).
"""

from __future__ import annotations

import math

import numpy as np

from ikq_sim.env.scenario import Box, Scenario, load

KINDS = ("wall", "boxes", "beside-link", "late", "random", "block")
TABLE_TOP_Z_M = 0.8
# The way from the start (peg over y ~ -0.25) to the target (y = 0.20): x and y ranges (m).
WAY_X_M = (-0.32, -0.13)
WAY_Y_M = (-0.12, 0.12)


def _yaw_quat(yaw_rad: float) -> tuple[float, float, float, float]:
    return (math.cos(yaw_rad / 2), 0.0, 0.0, math.sin(yaw_rad / 2))


def _standing_box(rng, box_id: str, x, y, half_xy, height_m, yaw=0.0, step=0) -> Box:
    """A box standing on the table (its bottom face on the table top)."""
    return Box(
        id=box_id,
        center_m=(float(x), float(y), TABLE_TOP_Z_M + height_m / 2),
        half_extents_m=(float(half_xy[0]), float(half_xy[1]), height_m / 2),
        quat_wxyz=_yaw_quat(yaw),
        appear_at_step=int(step),
    )


def _on_the_way(rng, box_id: str, step: int = 0, yaw_rad: float = 0.0) -> Box:
    return _standing_box(
        rng,
        box_id,
        rng.uniform(*WAY_X_M),
        rng.uniform(*WAY_Y_M),
        rng.uniform(0.02, 0.06, 2),
        rng.uniform(0.06, 0.22),
        yaw=yaw_rad,
        step=step,
    )


def _middle_block_changed(rng) -> Box:
    """The Middle block (`scenarios/middle.toml`) moved, made taller and wider (`block`)."""
    (block,) = load("middle").obstacles
    cx, cy, _ = block.center_m
    hx, hy, hz = block.half_extents_m
    hx *= rng.uniform(1.0, 2.0)
    height = 2 * hz * rng.uniform(1.0, 1.5)
    target = load("middle").target
    far_face_max = target.center_m[1] - target.half_extents_m[1] - 0.03
    y = min(cy + rng.uniform(-0.05, 0.05), far_face_max - hy)
    return _standing_box(rng, "block", cx + rng.uniform(-0.05, 0.05), y, (hx, hy), height)


def _beside_link(rng, box_id: str) -> Box:
    """A small box 2-8 cm beside a random capsule of the arm at its start pose."""
    from ikq_sim.robot_geometry import RobotGeometry

    base = load("middle")
    caps = RobotGeometry.load().world_capsules(np.asarray(base.initial_q_rad))
    i = int(rng.integers(1, len(caps.links)))  # not the base
    rot = _quat_xyzw_matrix(caps.quat_xyzw[i])
    centre = caps.start_m[i] + rot[:, 2] * caps.length_m[i] * rng.uniform(0, 1)
    direction = rng.normal(size=3)
    direction[2] *= 0.3
    direction /= np.linalg.norm(direction)
    half = rng.uniform(0.02, 0.05, 3)
    gap = rng.uniform(0.02, 0.08)
    # Far enough along `direction` that the box's bounding sphere clears the capsule by `gap`.
    offset = caps.radius_m[i] + float(np.linalg.norm(half)) + gap
    c = centre + direction * offset
    c[2] = max(c[2], TABLE_TOP_Z_M + half[2])
    return Box(id=box_id, center_m=tuple(map(float, c)), half_extents_m=tuple(map(float, half)))


def _quat_xyzw_matrix(q) -> np.ndarray:
    x, y, z, w = q
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def generate(kind: str, seed: int) -> Scenario:
    """The scene of `kind` for `seed` (the same on every machine: numpy's PCG64)."""
    if kind not in KINDS:
        raise ValueError(f"kind: {kind!r} is not one of {', '.join(KINDS)}")
    rng = np.random.default_rng([KINDS.index(kind), seed])
    if kind == "wall":
        boxes = [
            _standing_box(
                rng,
                "wall",
                rng.uniform(-0.26, -0.19),
                rng.uniform(-0.04, 0.04),
                (rng.uniform(0.03, 0.06), rng.uniform(0.10, 0.24)),
                rng.uniform(0.15, 0.25),
            )
        ]
    elif kind == "boxes":
        boxes = [
            _on_the_way(rng, f"box{i}", yaw_rad=rng.uniform(-0.8, 0.8))
            for i in range(int(rng.integers(2, 5)))
        ]
    elif kind == "beside-link":
        boxes = [_beside_link(rng, "beside"), _on_the_way(rng, "way")]
    elif kind == "late":
        boxes = [
            _on_the_way(rng, f"late{i}", step=int(rng.integers(2, 31)))
            for i in range(int(rng.integers(1, 3)))
        ]
    elif kind == "block":
        boxes = [_middle_block_changed(rng)]
        if rng.uniform() < 0.5:
            boxes.append(_on_the_way(rng, "second"))
    else:
        boxes = [
            _standing_box(
                rng,
                f"any{i}",
                rng.uniform(-0.45, 0.0),
                rng.uniform(-0.35, 0.35),
                rng.uniform(0.02, 0.08, 2),
                rng.uniform(0.04, 0.3),
                yaw=rng.uniform(-math.pi, math.pi),
                step=int(rng.integers(0, 31)) if rng.uniform() < 0.3 else 0,
            )
            for i in range(int(rng.integers(1, 4)))
        ]
    base = load("middle")
    return Scenario(
        name=f"{kind}-{seed}",
        target=base.target,
        obstacles=tuple(boxes),
        initial_q_rad=base.initial_q_rad,
        noise_rad=base.noise_rad,
        horizon_steps=base.horizon_steps,
        goal_height_m=base.goal_height_m,
        source=f"scene_gen:{kind}:{seed}",
    )
