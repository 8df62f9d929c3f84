"""An arm from its own file (`ikq-export-model --mjcf / --urdf`, `ikq_sim.export.any_arm`),
checked against MuJoCo's compile of that file: the IIWA's MJCF and the Panda's URDF as
robosuite ships them (neither is a shipped model's source: those come from robosuite's task)."""

from __future__ import annotations

import os
import re
from pathlib import Path

import ikinqp
import mujoco
import numpy as np
import pytest
import robosuite

from ikq_sim.export import any_arm, own_arm_check
from ikq_sim.export.cli import main as export_main

ASSETS = Path(os.path.dirname(robosuite.__file__)) / "models" / "assets"
IIWA = dict(file=ASSETS / "robots/iiwa/robot.xml", base="base", tip="right_hand", urdf=False)
PANDA = dict(
    file=ASSETS / "bullet_data/panda_description/urdf/panda_arm.urdf",
    base="panda_link0",
    tip="panda_link8",
    urdf=True,
)
PANDA_HOME = "0,0.196,0,-2.618,0,2.94,0.785"  # robosuite's Panda start; 0 is outside q4's range
IIWA_SPEED = "1.48,1.48,1.75,1.31,2.27,2.36,2.36"  # KUKA's data sheet (rad/s)


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    """Both arms exported through the command line, once."""
    out = {}
    for name, arm, extra in (
        ("iiwa", IIWA, ["--velocity-rad-s", IIWA_SPEED]),
        ("panda", PANDA, ["--home", PANDA_HOME]),
    ):
        d = tmp_path_factory.mktemp(name)
        flag = "--urdf" if arm["urdf"] else "--mjcf"
        args = [flag, str(arm["file"]), "--base", arm["base"], "--tip", arm["tip"], "--out", str(d)]
        assert export_main(args + extra) == 0
        out[name] = (d, arm)
    return out


def chain_of(arm) -> any_arm.Chain:
    return any_arm.read_chain(any_arm.load(arm["file"], arm["urdf"])[0], arm["base"], arm["tip"])


def random_poses(chain, n, seed=0):
    m = chain.m
    lo = [m.jnt_range[j][0] if m.jnt_limited[j] else -np.pi for j in chain.joints]
    hi = [m.jnt_range[j][1] if m.jnt_limited[j] else np.pi for j in chain.joints]
    return np.random.default_rng(seed).uniform(lo, hi, (n, len(chain.joints)))


@pytest.mark.parametrize("name", ["iiwa", "panda"])
def test_every_link_frame_is_mujocos_within_1e_9_m(exported, name):
    out, arm = exported[name]
    corrector, chain = ikinqp.Corrector(str(out)), chain_of(arm)
    for q in random_poses(chain, 50):
        chain.set_q(q)
        links = corrector.fk(q)["links"]
        assert [link["name"] for link in links] == chain.links
        for li, link in enumerate(links):
            p, r = chain.frame(li)
            assert np.abs(link["position_m"] - p).max() < 1e-9, (name, link["name"], q)
            rq = np.zeros(4)
            mujoco.mju_mat2Quat(rq, r.reshape(-1))
            assert min(np.abs(link["quat_wxyz"] - s * rq).max() for s in (1, -1)) < 1e-9


@pytest.mark.parametrize("name", ["iiwa", "panda"])
def test_the_capsules_hold_every_point_of_mujocos_collision_geometry(exported, name):
    """At 200 random poses every vertex of every collision mesh (a box's corners, ...) of a
    link is inside one of that link's capsules in the written model: capsules are convex, so
    they hold the geoms MuJoCo collides with (the hulls of those points) whole."""
    out, arm = exported[name]
    corrector, chain = ikinqp.Corrector(str(out)), chain_of(arm)
    geoms = chain.geoms_of_links()
    assert sum(len(gs) for gs in geoms.values()) >= 7
    for q in random_poses(chain, 200, seed=1):
        chain.set_q(q)
        shapes = corrector.fk(q)["shapes"]
        for li, gs in geoms.items():
            caps = [s for s in shapes if s["link"] == chain.links[li]]
            for g in gs:
                points = any_arm.rm.geom_points_world(chain.m, chain.d, g)
                inside = np.zeros(len(points), dtype=bool)
                for c in caps:
                    inside |= segment_distances(points, c["a_m"], c["b_m"]) <= c["radius_m"]
                assert inside.all(), (name, chain.links[li], g, q)


def segment_distances(points, a, b):
    ab = b - a
    t = np.clip((points - a) @ ab / max(ab @ ab, 1e-18), 0.0, 1.0)
    return np.linalg.norm(points - (a + np.outer(t, ab)), axis=1)


@pytest.mark.parametrize("name", ["iiwa", "panda"])
def test_corrected_motion_round_a_box_keeps_mujocos_geometry_clear(exported, name):
    """Seeded random goals across the joint ranges, a box where the end effector is half-way
    there (module `own_arm_check`): every goal is reached, and MuJoCo's closest distance from
    the arm to the box, the fixed bodies and its own checked pairs stays at the buffer or more
    though the arm comes close to it (the box was in the way)."""
    out, arm = exported[name]
    buffer_m = ikinqp.Corrector(str(out)).params()["buffer_m"]
    result = own_arm_check.run(out, episodes=4, steps=300, seed=0, **arm)
    assert result.collisions == 0 and result.closest_m >= buffer_m, result
    assert result.goals_reached == 4 and result.closest_m < 0.05, result


def test_the_written_files_name_their_source_and_keep_no_tool(exported):
    out, arm = exported["panda"]
    assert {p.suffix for p in out.iterdir()} == {".urdf", ".srdf", ".json"}
    urdf = next(out.glob("*.urdf")).read_text()
    assert "panda_arm.urdf (MuJoCo's compiled URDF)" in urdf
    assert 'name="tool"' not in urdf
    assert 'velocity="2.175"' in urdf  # the URDF's own speed limit


@pytest.mark.parametrize(
    ("change", "named"),
    [
        ({"base": "no_such_body"}, "--base: no body 'no_such_body'"),
        ({"tip": "base", "base": "link_3"}, "is not below --base"),
        ({"velocity_rad_s": None}, "--velocity-rad-s: the file gives no speed limit"),
        ({"velocity_rad_s": "1,2"}, "--velocity-rad-s: 2 values for an arm of 7 joints"),
        ({"velocity_rad_s": "40"}, "outside (0, 20] rad/s"),
        ({"home": "0,0,0,0,0,0,9"}, "--home: joint 'joint_7' at 9.0000 rad is outside"),
        ({"home": "0,0,x,0,0,0,0"}, "--home: '0,0,x,0,0,0,0' is not 7 comma-separated"),
        ({"failsafe": "0,0,0,0,0,0,0;0,0,0,0,0,0,0"}, "--failsafe: one pose or three"),
        # folded down into its own base: no joint range keeps that pair apart
        ({"home": "0,1.9,0,-2,0,-2,0"}, "(base|link_6)"),
    ],
)
def test_bad_input_is_refused_naming_it(tmp_path, change, named):
    kwargs = dict(file=IIWA["file"], base="base", tip="right_hand", velocity_rad_s="1.5")
    kwargs.update(change)
    with pytest.raises(ValueError, match=re.escape(named)):
        any_arm.export(tmp_path / "out", log=lambda *_: None, **kwargs)
    assert not list(tmp_path.rglob("*.*")), "nothing is written for a model the loader refuses"


def test_joints_and_files_the_chain_cannot_take_are_refused_naming_them(tmp_path):
    slide = tmp_path / "slide.xml"
    slide.write_text(
        '<mujoco><worldbody><body name="b0"><geom size="0.1"/>'
        '<body name="b1"><joint name="rail" type="slide"/><geom size="0.05"/>'
        '<body name="b2"><joint name="j2"/><geom type="capsule" size="0.02 0.1"/>'
        "</body></body></body></worldbody></mujoco>"
    )
    with pytest.raises(ValueError, match="joint 'rail' of body 'b1' is not revolute \\(slide\\)"):
        any_arm.export(tmp_path / "o", slide, "b0", "b2", velocity_rad_s="1", log=print)
    loose = tmp_path / "loose.xml"  # a ball joint hanging from the hand
    loose.write_text(
        '<mujoco><worldbody><body name="b0"><geom size="0.1"/>'
        '<body name="b1"><joint name="j1"/><geom type="capsule" size="0.02 0.1"/>'
        '<body name="ball"><joint name="loose" type="ball"/><geom size="0.03"/>'
        "</body></body></body></worldbody></mujoco>"
    )
    with pytest.raises(ValueError, match="joint 'loose' of body 'ball' below the tip is a ball"):
        any_arm.export(tmp_path / "o", loose, "b0", "b1", velocity_rad_s="1", log=print)
    missing = tmp_path / "arm.urdf"
    missing.write_text(
        '<robot name="r"><link name="a"><collision><geometry><mesh filename="gone.stl"/>'
        "</geometry></collision></link></robot>"
    )
    with pytest.raises(ValueError, match="mesh gone.stl: no file"):
        any_arm.export(tmp_path / "o", missing, "a", "a", urdf=True, log=print)
    with pytest.raises(ValueError, match="--mjcf: no file"):
        any_arm.export(tmp_path / "o", tmp_path / "none.xml", "a", "b", log=print)
    (tmp_path / "o").mkdir()
    (tmp_path / "o" / "other.urdf").write_text("<robot/>")
    with pytest.raises(ValueError, match="--out: .* holds another model \\(other.urdf\\)"):
        any_arm.export(tmp_path / "o", IIWA["file"], "base", "right_hand", velocity_rad_s="1")


def test_the_command_line_says_what_is_wrong(tmp_path, capsys):
    args = ["--mjcf", str(IIWA["file"]), "--base", "base", "--tip", "nope", "--out", str(tmp_path)]
    assert export_main([*args, "--velocity-rad-s", "1"]) == 2
    assert "--tip: no body 'nope'" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        export_main(["--robosuite", "iiwa", "--base", "base", "--out", str(tmp_path)])
    assert "--base is for --mjcf / --urdf" in capsys.readouterr().err


# A 12 cm peg of 1.2 cm radius held 4-16 cm beyond the Panda URDF's flange (panda_link8)
PEG = "0,0,0.04,0,0,0.16,0.012"


def test_a_held_tool_is_its_own_capsule_sampled_and_measured_with_the_eef(tmp_path):
    """`--tool`: the peg is the eef's last capsule, named "tool", the given capsule grown by the
    enclosing margin (a model loaded with `tool=False` has one capsule fewer); the scene file
    says where it is; MuJoCo samples it with the eef and measures it in the corrected motion
    round a box, which keeps it the buffer clear. Bad values are refused naming --tool."""
    out = tmp_path / "panda-peg"
    flag = ["--urdf", str(PANDA["file"]), "--base", PANDA["base"], "--tip", PANDA["tip"]]
    assert export_main([*flag, "--home", PANDA_HOME, "--tool", PEG, "--out", str(out)]) == 0
    urdf = next(out.glob("*.urdf")).read_text()
    assert urdf.count('name="tool"') == 1
    scene = __import__("json").loads(next(out.glob("*.scene.json")).read_text())
    assert scene["tool"]["a_m"] == [0, 0, 0.04] and scene["tool"]["radius_m"] == 0.012
    held, bare = ikinqp.Corrector(str(out)), ikinqp.Corrector(str(out), tool=False)
    q = np.array([float(v) for v in PANDA_HOME.split(",")])
    tip_caps = [s for s in held.fk(q)["shapes"] if s["link"] == "eef"]
    assert len(tip_caps) == len([s for s in bare.fk(q)["shapes"] if s["link"] == "eef"]) + 1
    peg = tip_caps[-1]
    assert abs(peg["radius_m"] - 0.012 - any_arm.rm.ENCLOSE_MARGIN_M) < 1e-12
    assert abs(np.linalg.norm(np.subtract(peg["b_m"], peg["a_m"])) - 0.12) < 1e-9
    buffer_m = held.params()["buffer_m"]
    result = own_arm_check.run(out, episodes=3, steps=300, seed=1, **PANDA)
    assert result.collisions == 0 and result.closest_m >= buffer_m, result
    assert result.goals_reached == 3, result
    for bad in ("0,0,0.04,0,0,0.16", "0,0,0.04,0,0,0.16,0", "0,0,9,0,0,0.16,0.01", "a,b"):
        with pytest.raises(ValueError, match="--tool"):
            any_arm.Tool.parse(bad)


def test_three_failsafe_poses_are_the_three_presets(tmp_path):
    """`--failsafe A;B;C`: the presets left, center, right, in that order, each checked by the
    loader (the corrector heads for the nearest one clear of the buffer: with no table there
    are no thirds; `safety.rs::with_no_table_the_failsafe_is_the_nearest_clear_preset`)."""
    home = [float(v) for v in PANDA_HOME.split(",")]
    turned = [[home[0] + d, *home[1:]] for d in (0.5, 0.0, -0.5)]
    text = ";".join(",".join(map(str, q)) for q in turned)
    out = tmp_path / "panda"
    flag = ["--urdf", str(PANDA["file"]), "--base", PANDA["base"], "--tip", PANDA["tip"]]
    assert export_main([*flag, "--home", PANDA_HOME, "--failsafe", text, "--out", str(out)]) == 0
    scene = __import__("json").loads(next(out.glob("*.scene.json")).read_text())
    presets = scene["failsafe"]["presets_rad"]
    assert [presets[k] for k in ("left", "center", "right")] == turned
    ikinqp.Corrector(str(out))  # the loader checks each preset
