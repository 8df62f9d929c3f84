"""Policies from one string (ikq_sim.policy.load): the shipped actor, a .npz, module:factory;
every failure is a PolicyError naming the policy and what is wrong, before any episode."""

from __future__ import annotations

import sys
import textwrap

import numpy as np
import pytest

from ikq_sim.policy.load import PolicyError, allowed_modules, is_factory, load_policy
from ikq_sim.task_model import ACTION_DIM, OBS_DIM


@pytest.fixture
def module_dir(tmp_path, monkeypatch):
    """A directory on sys.path; `write(name, source)` puts a module there. Any module may be
    a policy here (`IKQ_ALLOW_POLICY=*`)."""
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setenv("IKQ_ALLOW_POLICY", "*")

    def write(name: str, source: str) -> None:
        (tmp_path / f"{name}.py").write_text(textwrap.dedent(source))
        sys.modules.pop(name, None)

    yield write


GOOD = """
import numpy as np
class P:
    def __init__(self, robot):
        self.robot, self.seeds = robot, []
    def reset(self, seed):
        self.seeds.append(seed)
    def act(self, obs):
        return np.full(8, 0.5)
def make(robot):
    return P(robot)
"""


def test_a_factory_is_imported_called_with_the_robot_and_its_actions_checked(module_dir):
    module_dir("good_policy", GOOD)
    policy = load_policy("good_policy:make")
    assert policy.inner.robot == "kinova3"
    assert np.array_equal(policy.act(np.zeros(OBS_DIM)), np.full(ACTION_DIM, 0.5))
    policy.reset(7)
    assert policy.inner.seeds == [7]
    prov = policy.provenance()
    assert prov["policy"] == "good_policy:make" and len(prov["policy_source_sha256"]) == 64


def test_the_shipped_policy_and_a_copy_of_it_by_path(tmp_path):
    shipped = load_policy(None)
    shipped.inner.save(tmp_path / "copy.npz")
    copy = load_policy(str(tmp_path / "copy.npz"))
    assert copy.provenance()["policy_sha256"] == shipped.provenance()["policy_sha256"]
    obs = np.linspace(-1, 1, OBS_DIM)
    assert np.allclose(copy.act(obs), shipped.act(obs), atol=1e-6)


@pytest.mark.parametrize(
    ("source", "spec", "needle"),
    [
        (None, "no_such_module_xyz:make", "cannot import 'no_such_module_xyz'"),
        ("x = 1\n", "bad_a:make", "has no callable 'make'"),
        ("def make(robot):\n    raise RuntimeError('no GPU')\n", "bad_b:make", "no GPU"),
        ("def make(robot):\n    return 3\n", "bad_c:make", "returned int, which has no act"),
        (
            "import numpy as np\nclass P:\n    def act(self, o):\n        return np.zeros(7)\n"
            "def make(robot):\n    return P()\n",
            "bad_d:make",
            "act returned shape (7,)",
        ),
        (
            "import numpy as np\nclass P:\n    def act(self, o):\n        return np.full(8, 2.0)\n"
            "def make(robot):\n    return P()\n",
            "bad_e:make",
            "must be finite and in [-1, 1]",
        ),
        (
            "import numpy as np\nclass P:\n    def act(self, o):\n"
            "        return np.full(8, np.nan)\ndef make(robot):\n    return P()\n",
            "bad_f:make",
            "must be finite",
        ),
    ],
)
def test_a_broken_policy_is_named_before_any_episode(module_dir, source, spec, needle):
    if source is not None:
        module_dir(spec.partition(":")[0], source)
    with pytest.raises(PolicyError) as e:
        load_policy(spec)
    assert needle in str(e.value) and spec in str(e.value)


def test_a_missing_file_and_a_wrong_shaped_actor_are_named(tmp_path):
    from ikq_sim.policy.numpy_policy import NumpyPolicy

    with pytest.raises(PolicyError, match="cannot load it"):
        load_policy(str(tmp_path / "nowhere.npz"))
    small = NumpyPolicy([(np.zeros((ACTION_DIM, 5)), np.zeros(ACTION_DIM))], obs_dim=5)
    small.save(tmp_path / "small.npz")
    says = f"maps 5 observations to {ACTION_DIM} actions; the task has {OBS_DIM}"
    with pytest.raises(PolicyError, match=says):
        load_policy(str(tmp_path / "small.npz"))


def test_a_file_that_looks_like_a_factory_is_a_file(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert is_factory("pkg.mod:make") and not is_factory("a/b.npz") and not is_factory("a:b:c")
    (tmp_path / "weights:v2").write_bytes(b"")
    assert not is_factory("weights:v2")


def test_a_long_policy_name_fits_the_orchestrators_provenance_bounds(tmp_path):
    shipped = load_policy(None)
    deep = tmp_path.joinpath(*["d" * 40] * 5)
    deep.mkdir(parents=True)
    shipped.inner.save(deep / "p.npz")
    prov = load_policy(str(deep / "p.npz")).provenance()
    assert len(prov["policy"].encode()) <= 128 and prov["policy"].endswith("p.npz")


def test_the_workers_check_names_the_policy(module_dir):
    from ikq_sim.worker import check_policy

    module_dir("good_policy", GOOD)
    assert check_policy("good_policy:make") == []
    assert check_policy(None) == []
    (problem,) = check_policy("no_such_module_xyz:make")
    assert "PYTHONPATH" in problem


SIDE_EFFECT = """
from pathlib import Path
Path(__file__).with_name("imported").write_text("ran")
def make(robot):
    raise AssertionError("never called")
"""


def test_a_worker_imports_only_modules_on_its_allow_list(module_dir, tmp_path, monkeypatch):
    from ikq_sim.worker import check_policy

    module_dir("eager", SIDE_EFFECT)
    monkeypatch.delenv("IKQ_ALLOW_POLICY")
    assert allowed_modules() == ("random_policy", "goal_seeker")
    for spec in ["os:system", "builtins:exec", "eager:make"]:
        with pytest.raises(PolicyError, match="not on this worker's allow-list") as e:
            load_policy(spec)
        assert spec in str(e.value) and "IKQ_ALLOW_POLICY" in str(e.value)
    assert not (tmp_path / "imported").exists(), "a refused module is never imported"
    (problem,) = check_policy("eager:make")
    assert "allow-list" in problem
    # The environment, or a worker's flag over it, extends the list; a name allows its
    # submodules, not its siblings; a bad name is refused by name.
    monkeypatch.setenv("IKQ_ALLOW_POLICY", "os, pkg.sub")
    assert allowed_modules() == ("os", "pkg.sub")
    assert allowed_modules("eager") == ("eager",)
    assert allowed_modules("") == ("os", "pkg.sub"), "an empty flag is no flag (compose)"
    with pytest.raises(PolicyError, match="not on this worker's allow-list"):
        load_policy("pkg.subtle:make")
    with pytest.raises(PolicyError, match="cannot import 'pkg.sub.x'"):
        load_policy("pkg.sub.x:make")
    with pytest.raises(PolicyError, match="'a b' is not a module name"):
        allowed_modules("a b")
    assert "never called" in check_policy("eager:make", "eager")[0]
    assert (tmp_path / "imported").exists()
