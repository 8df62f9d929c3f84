"""Every arm the reach task can run, by name: the ones written by hand (`task_model.ARMS`) and
each robosuite arm whose model is exported into `task_model.MODELS_DIR`
(`ikq_sim.robosuite_arms`, derived from robosuite's MJCF)."""

from __future__ import annotations

from ikq_sim import robosuite_arms, task_model


def arm_names() -> list[str]:
    """Every arm the task can run: the hand-written ones and each exported in MODELS_DIR."""
    exported = {p.parent.name for p in task_model.MODELS_DIR.glob("*/*_peg.scene.json")}
    return sorted(set(task_model.ARMS) | exported)


def arm(name: str) -> task_model.Arm:
    """The arm called `name` ("kinova3", "panda", "iiwa", ...): a hand-written one, or the
    robosuite arm of that name whose model is exported; a ValueError names the known ones."""
    if name in task_model.ARMS:
        return task_model.ARMS[name]
    if isinstance(name, str) and name.isidentifier():
        found = robosuite_arms.exported(name, task_model.MODELS_DIR)
        if found is not None:
            return found
    raise ValueError(f"robot {name!r} is not one of {arm_names()}")
