"""Arms from URDF files: FK against the TOML model and yourdfpy's own FK, bad input, the CLI."""

from __future__ import annotations

import json
import subprocess
import sys
import tomllib
from importlib import resources

import numpy as np
import pytest
from typer.testing import CliRunner

from arph.cli.app import app
from arph.sim.arm import ArmError
from arph.sim.model_text import DEFAULT_SPEED
from arph.sim.robots import load_arm
from arph.sim.urdf import cache_dir

yourdfpy = pytest.importorskip("yourdfpy")
runner = CliRunner()


@pytest.fixture(autouse=True)
def own_cache(tmp_path, monkeypatch):
    """Every test parses afresh, and none writes to the user's cache."""
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))


def joint(name, kind, parent, child, xyz="0 0 0", rpy="0 0 0", axis=None, limit=None, extra=""):
    """One <joint> element; ``limit`` is a dict of its attributes."""
    axis_el = "" if axis is None else f'<axis xyz="{axis}"/>'
    limit_el = "" if limit is None else "<limit " + " ".join(f'{k}="{v}"' for k, v in limit.items()) + "/>"
    return (
        f'<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>'
        f'<origin xyz="{xyz}" rpy="{rpy}"/>{axis_el}{limit_el}{extra}</joint>'
    )


def robot(name, joints, links=None):
    """A <robot> whose links are every link the joints name (plus ``links``)."""
    names = list(dict.fromkeys([*(links or []), *(n for j in joints for n in _ends(j))]))
    body = "".join(f'<link name="{n}"/>' for n in names) + "".join(joints)
    return f'<?xml version="1.0"?>\n<robot name="{name}">{body}</robot>\n'


def _ends(element: str) -> list[str]:
    return [part.split('"')[0] for part in element.split('link="')[1:]]


def write(tmp_path, text, name="arm.urdf"):
    f = tmp_path / name
    f.write_text(text)
    return f


REV = {"lower": -1.5, "upper": 1.5, "effort": 10, "velocity": 2.0}


def three_joint(tmp_path):
    """A small spatial arm: yaw, shoulder pitch, elbow pitch, a 0.3 m forearm."""
    return write(
        tmp_path,
        robot(
            "tri",
            [
                joint("yaw", "revolute", "base", "l1", xyz="0 0 0.2", axis="0 0 1", limit=REV),
                joint("shoulder", "revolute", "l1", "l2", xyz="0 0 0.1", axis="0 1 0", limit=REV),
                joint("elbow", "revolute", "l2", "l3", xyz="0.3 0 0", axis="0 1 0", limit=REV),
                joint("tip", "fixed", "l3", "tool", xyz="0.3 0 0"),
            ],
        ),
    )


def test_manus_from_urdf_equals_the_toml_model(tmp_path):
    data = tomllib.loads((resources.files("arph.sim") / "models" / "manus.toml").read_text())
    joints, parent = [], "base"
    for i, j in enumerate(data["joint"]):
        rpy = " ".join(str(np.radians(a)) for a in j.get("rpy_deg", [0, 0, 0]))
        limit = {
            "lower": np.radians(j["lower_deg"]),
            "upper": np.radians(j["upper_deg"]),
            "velocity": np.radians(j["max_speed_deg_s"]),
            "effort": 1,
        }
        xyz, axis = " ".join(map(str, j["xyz"])), " ".join(map(str, j["axis"]))
        joints.append(joint(j["name"], "revolute", parent, f"l{i}", xyz=xyz, rpy=rpy, axis=axis, limit=limit))
        parent = f"l{i}"
    joints.append(joint("tool", "fixed", parent, "gripper", xyz=" ".join(map(str, data["tool"]["xyz"]))))
    arm, ref = load_arm(str(write(tmp_path, robot("manus-urdf", joints)))), load_arm("manus")

    assert arm.name == "manus-urdf" and arm.joints == ref.joints and arm.dim == 3
    np.testing.assert_allclose(arm.lower, ref.lower, atol=1e-12)
    np.testing.assert_allclose(arm.upper, ref.upper, atol=1e-12)
    np.testing.assert_allclose(arm.max_speed, ref.max_speed, atol=1e-12)
    q = np.random.default_rng(4).uniform(ref.lower, ref.upper, size=(200, ref.n))
    for got, want in zip(arm.chain.frames(q), ref.chain.frames(q), strict=True):
        np.testing.assert_allclose(got, want, atol=1e-9)
    assert arm.position_joints == ()  # every joint places the gripper: no rule in a URDF says otherwise


def fixed_folded(tmp_path):
    """A tilted base offset, a fixed bracket between joints, an oblique axis, a continuous
    joint without limits, a flange and a TCP: every fixed joint has to fold somewhere."""
    return write(
        tmp_path,
        robot(
            "folded",
            [
                joint("mount", "fixed", "world", "base", xyz="0.1 -0.2 0.3", rpy="0.1 0.2 0.3"),
                joint("j1", "revolute", "base", "l1", xyz="0 0 0.25", rpy="0 0 0.4", axis="0 0 1", limit=REV),
                joint("bracket", "fixed", "l1", "b1", xyz="0.05 0.02 0.1", rpy="-0.3 0.5 0.2"),
                joint("j2", "revolute", "b1", "l2", xyz="0.2 0 0", axis="0 0.6 0.8", limit={"lower": -2, "upper": 0.5}),
                joint("j3", "continuous", "l2", "l3", xyz="0.3 0.01 -0.02", rpy="1.2 0 0", axis="1 0 0"),
                joint("flange", "fixed", "l3", "flange", xyz="0.08 0 0", rpy="0 1.5707963 0"),
                joint("tcp", "fixed", "flange", "tcp", xyz="0 0.01 0.12", rpy="0.2 -0.1 0.7"),
            ],
        ),
    )


def test_fixed_joints_fold_and_fk_matches_yourdfpy(tmp_path):
    f = fixed_folded(tmp_path)
    arm = load_arm(str(f))
    assert arm.joints == ("j1", "j2", "j3")
    np.testing.assert_allclose(arm.lower, [-1.5, -2, -np.pi])
    np.testing.assert_allclose(arm.upper, [1.5, 0.5, np.pi])
    np.testing.assert_allclose(arm.max_speed, [2.0, DEFAULT_SPEED, DEFAULT_SPEED])  # no velocity: the default
    model = yourdfpy.URDF.load(str(f), load_meshes=False)
    rng = np.random.default_rng(11)
    for q in rng.uniform(arm.lower, arm.upper, size=(100, 3)):
        model.update_cfg(dict(zip(arm.joints, q, strict=True)))
        want = model.get_transform("tcp", "world")
        rots, poss = arm.chain.frames(q)
        np.testing.assert_allclose(rots[-1], want[:3, :3], atol=1e-9)
        np.testing.assert_allclose(poss[-1], want[:3, 3], atol=1e-9)
        np.testing.assert_allclose(arm.fk(q), want[:3, 3], atol=1e-9)


def test_gripper_fingers_off_the_chain_end_it_at_the_hand(tmp_path):
    """Panda-like: two prismatic fingers (one mimics) and a TCP branch off the hand; the
    tied paths share every revolute joint, so the chain ends where they part (the hand)."""
    f = write(
        tmp_path,
        robot(
            "hand",
            [
                joint("j1", "revolute", "base", "l1", xyz="0 0 0.3", axis="0 0 1", limit=REV),
                joint("j2", "revolute", "l1", "l2", xyz="0.4 0 0", rpy="0.3 0 0", axis="0 1 0", limit=REV),
                joint("wrist", "fixed", "l2", "hand", xyz="0.1 0 0.05", rpy="0 0.2 0"),
                joint("tcp", "fixed", "hand", "tcp", xyz="0 0 0.1"),
                joint(
                    "f1",
                    "prismatic",
                    "hand",
                    "left",
                    xyz="0 0.02 0.05",
                    axis="0 1 0",
                    limit={"lower": 0, "upper": 0.04, "velocity": 0.2},
                ),
                joint(
                    "f2",
                    "prismatic",
                    "hand",
                    "right",
                    axis="0 -1 0",
                    limit={"lower": 0, "upper": 0.04, "velocity": 0.2},
                    extra='<mimic joint="f1"/>',
                ),
            ],
        ),
    )
    arm = load_arm(str(f))
    assert arm.joints == ("j1", "j2")
    model = yourdfpy.URDF.load(str(f), load_meshes=False)
    q = np.array([0.4, -0.7])
    model.update_cfg({"j1": q[0], "j2": q[1]})
    np.testing.assert_allclose(arm.fk(q), model.get_transform("hand", "base")[:3, 3], atol=1e-9)


def test_missing_mesh_files_still_load(tmp_path):
    mesh = '<visual><geometry><mesh filename="package://nowhere/meshes/link.stl"/></geometry></visual>'
    text = robot("meshy", [joint("j1", "revolute", "base", "l1", axis="0 0 1", limit=REV)]).replace(
        '<link name="l1"/>', f'<link name="l1">{mesh}</link>'
    )
    assert "mesh" in text and load_arm(str(write(tmp_path, text))).joints == ("j1",)


J1 = joint("j1", "revolute", "base", "l1", axis="0 0 1", limit=REV)
AFTER = joint("j1", "revolute", "l0", "l1", axis="0 0 1", limit=REV)  # on the chain after base -> l0


@pytest.mark.parametrize(
    "text, message",
    [
        ("hello, not XML", "not valid XML"),
        (robot("r", [J1])[:-30], "not valid XML"),  # truncated: yourdfpy alone would recover half of it
        ("<sdf><model/></sdf>", "root element is <sdf>, not <robot>"),
        ('<robot><link name="a"/></robot>', "yourdfpy cannot read it: KeyError"),
        (
            robot("r", [joint("j1", "revolute", "a", "b", xyz="0 zero 0", limit=REV)]),
            "could not convert string to float",
        ),
        (robot("r", [joint("weld", "fixed", "a", "b")]), "robot 'r' has no revolute chain"),
        (robot("r", [joint("rail", "prismatic", "a", "b", limit=REV)]), "its movable joints: rail (prismatic)"),
        (robot("r", [joint("rail", "prismatic", "base", "l0", limit=REV), AFTER]), "joint 'rail' is prismatic"),
        (robot("r", [joint("deck", "planar", "base", "l0"), AFTER]), "joint 'deck' is planar"),
        (robot("r", [joint("fly", "floating", "base", "l0"), AFTER]), "joint 'fly' is floating"),
        (
            robot("r", [J1, joint("j2", "revolute", "l1", "l2", limit=REV, extra='<mimic joint="j1"/>')]),
            "joint 'j2' mimics 'j1'",
        ),
        (robot("r", [joint("j1", "revolut", "a", "b", limit=REV)]), "joint 'j1' has type 'revolut'"),
        (robot("r", [joint("j1", "revolute", "a", "b")]), "revolute joint 'j1' has no <limit>"),
        (robot("r", [joint("j1", "revolute", "a", "b", limit={"lower": 0, "upper": 0})]), "joint 'j1' cannot move"),
        (robot("r", [joint("j1", "revolute", "a", "b", limit={"lower": "-inf", "upper": 1})]), "are not finite"),
        (robot("r", [joint("j1", "revolute", "a", "b", axis="0 0 0", limit=REV)]), "joint 'j1' has no usable axis"),
        (robot("r", [J1], links=["stray"]), "one root link; found base, stray"),
        (robot("r", [J1]).replace('<link name="l1"/>', ""), "names link 'l1', which is not defined"),
        (
            robot(
                "two",
                [
                    joint("la", "revolute", "base", "a1", limit=REV),
                    joint("lb", "revolute", "a1", "a2", limit=REV),
                    joint("ra", "revolute", "base", "b1", limit=REV),
                    joint("rb", "revolute", "b1", "b2", limit=REV),
                ],
            ),
            "branching tree with no unique longest chain: 2 chains of 2 revolute joints (ending at a2, b2)",
        ),
    ],
)
def test_bad_urdf_names_the_problem(tmp_path, text, message):
    with pytest.raises(ArmError) as err:
        load_arm(str(write(tmp_path, text)))
    assert message in str(err.value)


def test_missing_urdf_file(tmp_path):
    with pytest.raises(ArmError, match="no such file"):
        load_arm(str(tmp_path / "gone.urdf"))


def test_longest_chain_wins_over_a_shorter_branch(tmp_path):
    """A sensor mast with one revolute joint beside a two-joint arm: the arm is the chain."""
    text = robot(
        "mast",
        [
            joint("pan", "revolute", "base", "cam", limit=REV),
            joint("a1", "revolute", "base", "u1", limit=REV),
            joint("a2", "revolute", "u1", "u2", xyz="0.3 0 0", limit=REV),
        ],
    )
    assert load_arm(str(write(tmp_path, text))).joints == ("a1", "a2")


BLOCKED = "import sys; sys.modules['yourdfpy'] = None  # import yourdfpy now fails\n"


def _without_yourdfpy(code: str) -> str:
    return subprocess.run([sys.executable, "-c", BLOCKED + code], capture_output=True, text=True, check=True).stdout


def test_arph_runs_without_yourdfpy(tmp_path):
    """With yourdfpy not importable, built-in arms work and a URDF says how to get it."""
    f = three_joint(tmp_path)
    out = _without_yourdfpy(
        "from arph.cli.app import app\n"
        "from arph.sim.arm import ArmError\nfrom arph.sim.robots import load_arm\n"
        "assert load_arm('manus').n == 6\n"
        f"try:\n    load_arm({str(f)!r})\nexcept ArmError as e:\n    print(e)\n"
    )
    assert "URDF arms need yourdfpy: pip install 'arph[urdf]'" in out


def test_a_parsed_urdf_is_cached_exactly_and_read_without_yourdfpy(tmp_path):
    """The swarm's processes load the arm the supervisor parsed, without importing yourdfpy."""
    f = fixed_folded(tmp_path)
    first = load_arm(str(f))
    assert len(list(cache_dir().glob("*.json"))) == 1
    again = load_arm(str(f))
    for a, b in [(first.chain.offsets, again.chain.offsets), (first.chain.axes, again.chain.axes),
                 (first.chain.tool, again.chain.tool), (first.lower, again.lower), (first.max_speed, again.max_speed)]:  # fmt: skip
        assert np.array_equal(a, b)
    assert (again.name, again.joints) == (first.name, first.joints)
    q = [0.3, -0.4, 2.0]
    out = _without_yourdfpy(f"from arph.sim.robots import load_arm\nprint(load_arm({str(f)!r}).fk({q}).tolist())\n")
    assert json.loads(out) == first.fk(np.array(q)).tolist()
    f.write_text(f.read_text().replace('name="j3"', 'name="roll"'))  # new content: parsed again
    assert load_arm(str(f)).joints == ("j1", "j2", "roll")


def test_bench_coverage_runs_a_urdf_arm(tmp_path):
    f = three_joint(tmp_path)
    out = tmp_path / "o.json"
    args = ["bench", "coverage", "--arm", str(f), "--random", "50", "--max-ticks", "3000", "--json", str(out)]
    result = runner.invoke(app, args)
    assert result.exit_code == 0, result.output
    data = json.loads(out.read_text())
    assert data["arm"] == "tri" and data["summary"]["n"] == 50
    assert data["summary"]["reached"] >= 40, data["summary"]


def test_up_refuses_a_bad_urdf_before_starting_anything(tmp_path):
    f = write(tmp_path, robot("r", [joint("rail", "prismatic", "base", "l0", limit=REV), AFTER]), "bad.urdf")
    result = runner.invoke(app, ["up", "--arm", str(f), "--headless"])
    assert result.exit_code == 2
    assert "joint 'rail' is prismatic" in result.output and "Traceback" not in result.output
