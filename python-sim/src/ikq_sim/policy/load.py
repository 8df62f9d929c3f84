"""Which policy a worker runs, from one string (`--policy`, an experiment's `policy`):

- empty or None: the shipped policy of the robot (`reach_sac.npz` for the Kinova3,
  `panda_reach_sac.npz` for the Panda);
- `package.module:factory`: `factory(robot: str)` from a module on `PYTHONPATH`, returning an
  object with `act(obs: np.ndarray) -> np.ndarray` (the env's action, each value in [-1, 1])
  and optionally `reset(seed: int)`, called before every episode with the episode's seed (so a
  stochastic policy gives the same episode for the same seed on any worker);
- anything else: the path of an exported actor (`.npz`, `ikq_sim.policy.numpy_policy`).

A worker imports only what its operator allows (SEC-26): a factory's module must be on the
allow-list, `--allow-policy` of `ikq-worker` or `IKQ_ALLOW_POLICY` (comma-separated module
names; a name allows its submodules; `*` allows any), by default the factories this project
ships (`SHIPPED_FACTORY_MODULES`). So an experiment file naming `os:system` runs nothing. An
exported actor is data (read without pickle), never code.

`load_policy` imports and builds it and `check_policy` calls it once on the task's observation
shape, so a policy that does not import, or that maps the wrong shapes, is a clean error before
any episode. Every action it gives during an episode goes through `CheckedPolicy`, which
refuses (names) a wrong shape, a non-finite value or one outside [-1, 1].
"""

from __future__ import annotations

import hashlib
import importlib
import inspect
import os
import re
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from ikq_sim import arms, task_model
from ikq_sim.policy.numpy_policy import SHIPPED_POLICIES, NumpyPolicy
from ikq_sim.provenance import policy_sha256

# `a.b.c:make`: Python identifiers, dotted module path, one attribute.
FACTORY = re.compile(r"[A-Za-z_]\w*(\.[A-Za-z_]\w*)*:[A-Za-z_]\w*")
ROBOT = task_model.DEFAULT_ARM  # the robot whose policy a factory is asked for by default
# The factories the project ships (`examples/`, with that directory on PYTHONPATH).
SHIPPED_FACTORY_MODULES = ("random_policy", "goal_seeker")
ALLOW_ENV = "IKQ_ALLOW_POLICY"


class PolicyError(ValueError):
    """A policy that cannot be loaded or that does not fit the task; the message names it."""


def is_factory(spec: str) -> bool:
    """Whether `spec` names a `module:factory` (and not a file that happens to look like one)."""
    return bool(FACTORY.fullmatch(spec)) and not Path(spec).exists()


def allowed_modules(flag: str | None = None) -> tuple[str, ...]:
    """The modules a factory may come from: `flag` (a worker's `--allow-policy`), else
    `$IKQ_ALLOW_POLICY`, else (unset or empty) the shipped ones; comma-separated names, `*`
    for any."""
    text = flag or os.environ.get(ALLOW_ENV)
    if not text:
        return SHIPPED_FACTORY_MODULES
    names = tuple(n.strip() for n in text.split(",") if n.strip())
    for n in names:
        if n != "*" and not re.fullmatch(r"[A-Za-z_]\w*(\.[A-Za-z_]\w*)*", n):
            raise PolicyError(f"{ALLOW_ENV} / --allow-policy: {n!r} is not a module name or '*'")
    return names


def is_allowed(module: str, allow: Sequence[str]) -> bool:
    """Whether `module` is on `allow` (a name allows itself and its submodules)."""
    return any(a == "*" or module == a or module.startswith(a + ".") for a in allow)


def load_policy(
    spec: str | None, robot: str = ROBOT, allow: Sequence[str] | None = None
) -> CheckedPolicy:
    """The policy `spec` names (see the module's docstring), checked on one observation; a
    factory only from a module on `allow` (default `allowed_modules()`)."""
    name = spec or "the shipped policy"
    obs_dim, action_dim = task_dims(robot)
    if not spec:
        if robot not in SHIPPED_POLICIES:
            raise PolicyError(
                f"policy: no shipped policy for robot {robot!r} (shipped for: "
                f"{', '.join(sorted(SHIPPED_POLICIES))}); name one with --policy or `policy =`"
            )
        inner = NumpyPolicy.load(robot=robot)
    elif is_factory(spec):
        allow = allowed_modules() if allow is None else tuple(allow)
        module = spec.partition(":")[0]
        if not is_allowed(module, allow):
            raise PolicyError(
                f"policy {spec}: module {module!r} is not on this worker's allow-list "
                f"({', '.join(allow) or 'empty'}); a worker imports only modules its operator "
                f"allows: --allow-policy or {ALLOW_ENV}={module} (comma-separated; '*' for any)"
            )
        inner = _from_factory(spec, robot)
    else:
        try:
            inner = NumpyPolicy.load(spec)
        except (OSError, KeyError, ValueError) as e:
            raise PolicyError(f"policy {name}: cannot load it: {type(e).__name__}: {e}") from e
        out_dim = inner.layers[-1][0].shape[0]
        if (inner.obs_dim, out_dim) != (obs_dim, action_dim):
            raise PolicyError(
                f"policy {name}: maps {inner.obs_dim} observations to {out_dim} actions; the "
                f"task has {obs_dim} and {action_dim}"
            )
    policy = CheckedPolicy(inner, name, action_dim)
    check_policy(policy, obs_dim)
    return policy


def _from_factory(spec: str, robot: str):
    module_name, _, attr = spec.partition(":")
    try:
        module = importlib.import_module(module_name)
    except Exception as e:  # noqa: BLE001 - any import failure is the user's to see
        raise PolicyError(
            f"policy {spec}: cannot import {module_name!r} ({type(e).__name__}: {e}); is its "
            "directory on PYTHONPATH?"
        ) from e
    factory = getattr(module, attr, None)
    if not callable(factory):
        raise PolicyError(f"policy {spec}: {module_name} has no callable {attr!r}")
    try:
        inner = factory(robot)
    except Exception as e:  # noqa: BLE001
        raise PolicyError(f"policy {spec}: {attr}({robot!r}) raised {type(e).__name__}: {e}") from e
    if not callable(getattr(inner, "act", None)):
        raise PolicyError(
            f"policy {spec}: {attr}({robot!r}) returned {type(inner).__name__}, which has no "
            "act(obs) method"
        )
    return inner


def task_dims(robot: str) -> tuple[int, int]:
    """The observation and action sizes of `robot`'s task (the shipped 7-joint arms without
    building anything; another arm by its joint count)."""
    if robot in task_model.ARMS:
        return task_model.ARMS[robot].obs_dim, task_model.ARMS[robot].action_dim
    try:
        arm = arms.arm(robot)
    except ValueError as e:
        raise PolicyError(f"policy: {e}") from None
    return arm.obs_dim, arm.action_dim


def check_policy(policy: CheckedPolicy, obs_dim: int = task_model.OBS_DIM) -> None:
    """Call the policy once on a zero observation of the task's shape: it must answer with the
    task's action shape, finite and in [-1, 1] (`CheckedPolicy.act` raises otherwise)."""
    policy.act(np.zeros(obs_dim))


class CheckedPolicy:
    """A policy whose every action is checked: shape (action_dim,), finite, in [-1, 1]."""

    def __init__(self, inner, name: str, action_dim: int = task_model.ACTION_DIM):
        self.inner = inner
        self.name = name
        self.action_dim = action_dim

    def reset(self, seed: int) -> None:
        """Start an episode: the inner policy's `reset(seed)`, if it has one."""
        reset = getattr(self.inner, "reset", None)
        if callable(reset):
            reset(int(seed))

    def act(self, obs: np.ndarray) -> np.ndarray:
        try:
            raw = self.inner.act(obs)
        except PolicyError:
            raise
        except Exception as e:  # noqa: BLE001 - named, then the episode fails
            raise PolicyError(f"policy {self.name}: act raised {type(e).__name__}: {e}") from e
        action = np.asarray(raw, dtype=np.float64)
        if action.shape != (self.action_dim,):
            raise PolicyError(
                f"policy {self.name}: act returned shape {action.shape}; the task's action has "
                f"shape ({self.action_dim},)"
            )
        if not np.all(np.isfinite(action)) or np.any(np.abs(action) > 1.0):
            raise PolicyError(
                f"policy {self.name}: act returned {np.round(action, 4).tolist()}; every value "
                "must be finite and in [-1, 1]"
            )
        return action

    def provenance(self) -> dict[str, str]:
        """What identifies the policy in a run's provenance: its spec and a digest (of the
        weights for an exported actor, of the factory's source file for a module)."""
        inner = self.inner
        # The orchestrator takes values of at most 128 bytes: a long path keeps its end.
        name = self.name if len(self.name.encode()) <= 128 else "..." + self.name[-120:]
        if isinstance(inner, NumpyPolicy):
            return {"policy": name, "policy_sha256": policy_sha256(inner)}
        try:
            source = Path(inspect.getfile(type(inner))).read_bytes()
            digest = hashlib.sha256(source).hexdigest()
        except (OSError, TypeError):
            digest = "unknown"
        return {"policy": name, "policy_source_sha256": digest}
