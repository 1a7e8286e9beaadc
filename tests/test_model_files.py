"""Every model file is checked where it enters: a hostile TOML or URDF file (nan, inf, 1e308, a zero axis,
crossed limits, a bad name, too many joints, a missing key, a wrong type) either loads as an arm whose every
number is finite, or is refused with one line; never a traceback, never a model that brings a swarm down."""

from __future__ import annotations

import copy
import json
import math
import os
import subprocess
import sys
import time
import uuid
from xml.sax.saxutils import quoteattr

import numpy as np
import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from arph.bus.keys import check_name
from arph.bus.limits import MAX_JOINTS, MAX_NAME
from arph.bus.session import free_port
from arph.sim.arm import Arm, ArmError
from arph.sim.mobile import MobileArm
from arph.sim.model_files import arm_from_toml
from arph.sim.model_text import MAX_OFFSET_M, MAX_TURN_RAD
from arph.sim.planar import load_planar
from arph.sim.robots import load_arm, mobile_from_toml

yourdfpy = pytest.importorskip("yourdfpy")

NAN, INF = math.nan, math.inf
HOSTILE_NUMBERS = [NAN, INF, -INF, 1e308, -1e308, 5e-324, -5e-324, 0.0, -1.0]
HOSTILE_VALUES = [*HOSTILE_NUMBERS, 0, 10**18, "fast", {"a": 1}, [1.0, 2.0], [], True]
BAD_NAMES = ["a/b*", "", "x" * (MAX_NAME + 1), "a b", "é", "a\nb", "$x", "**"]
MISSING = object()  # a mutation's value: delete the key
EXAMPLES = settings(max_examples=150, suppress_health_check=[HealthCheck.function_scoped_fixture])


@pytest.fixture(autouse=True)
def own_cache(tmp_path, monkeypatch):
    """URDF parses land in this test's cache, never the user's."""
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))


def load_or_refuse(f) -> Arm | None:
    """The arm in file ``f``, checked sane, or None if it was refused with an ArmError of one line naming the
    file; any other exception fails the test."""
    try:
        arm = load_arm(str(f))
    except ArmError as exc:
        message = str(exc)
        assert f.stem in message and "\n" not in message and "\r" not in message, repr(message)
        event("refused")  # --hypothesis-show-statistics: how often each way
        return None
    assert_sane(arm)
    event("loaded")
    return arm


def assert_sane(arm: Arm) -> None:
    """Every number of ``arm`` finite, in order, and its forward kinematics finite and bounded at zero and at
    random configurations within the limits."""
    n = arm.n
    assert 1 <= n <= MAX_JOINTS and len(set(arm.joints)) == n
    assert all(check_name(j) == j for j in arm.joints)
    for values in (arm.lower, arm.upper, arm.max_speed):
        assert np.shape(values) == (n,) and np.isfinite(values).all()
    assert (arm.lower <= arm.upper).all() and (np.abs([arm.lower, arm.upper]) <= MAX_TURN_RAD).all()
    assert (arm.max_speed > 0).all()
    rng = np.random.default_rng(0)
    qs = np.vstack([np.zeros(n), arm.zero(), rng.uniform(arm.lower, arm.upper, size=(8, n))])
    bound = (n + 1) * MAX_OFFSET_M
    for ee in (arm.fk(qs), arm.points(qs)):
        assert np.isfinite(ee).all() and (np.abs(ee) <= bound).all()
    assert np.isfinite(arm.forward_model()(qs[-1].tolist())).all()
    assert 0 <= arm.reach() <= bound


# --- TOML -------------------------------------------------------------------------------------------------


def toml_value(v) -> str:
    """``v`` as a TOML inline value (nan and inf included: TOML has them)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf") if math.isinf(v) else repr(v)
    if isinstance(v, int):
        return str(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list):
        return "[" + ", ".join(map(toml_value, v)) + "]"
    return "{" + ", ".join(f"{json.dumps(k)} = {toml_value(x)}" for k, x in v.items()) + "}"


def toml_text(model: dict) -> str:
    return "".join(f"{json.dumps(k)} = {toml_value(v)}\n" for k, v in model.items())


def planar_joint(i: int, link: float = 0.2) -> dict:
    return {"name": f"joint{i + 1}", "link": link, "lower_deg": -170, "upper_deg": 170, "max_speed_deg_s": 120}


def spatial_joint(i: int, xyz=(0.0, 0.0, 0.2), axis=(0, 0, 1)) -> dict:
    return {"name": f"joint{i + 1}", "xyz": list(xyz), "axis": list(axis), "lower_deg": -170, "upper_deg": 170,
            "max_speed_deg_s": 60}  # fmt: skip


coordinate = st.floats(-0.5, 0.5)
axes = st.lists(st.sampled_from([-1, 0, 0.5, 1]), min_size=3, max_size=3).filter(any)


@st.composite
def toml_models(draw) -> dict:
    """A valid planar or spatial arm of 1 to 6 joints."""
    kind = draw(st.sampled_from(["planar", "spatial"]))
    n = draw(st.integers(1, 6))
    joints = []
    for i in range(n):
        if kind == "planar":
            j = planar_joint(i, draw(st.floats(0.01, 1.0)))
        else:
            j = spatial_joint(i, draw(st.tuples(coordinate, coordinate, coordinate)), draw(axes))
            j["rpy_deg"] = draw(st.lists(st.floats(-180, 180), min_size=3, max_size=3))
        j["lower_deg"], j["upper_deg"] = draw(st.floats(-180, 0)), draw(st.floats(0, 180))
        j["max_speed_deg_s"] = draw(st.floats(1, 360))
        joints.append(j)
    model = {"name": "generated", "kind": kind, "joint": joints}
    if kind == "spatial":
        model["tool"] = {"xyz": [0.1, 0.0, 0.0]}
    return model


JOINT_KEYS = ["name", "link", "xyz", "rpy_deg", "axis", "lower_deg", "upper_deg", "max_speed_deg_s"]
TOP_KEYS = ["name", "kind", "joint", "tool", "position_joints"]


@st.composite
def toml_mutations(draw, model: dict) -> dict:
    """``model`` with one to three hostile changes."""
    model = copy.deepcopy(model)
    for _ in range(draw(st.integers(1, 3))):
        joints = model.get("joint")
        if not (isinstance(joints, list) and joints and all(isinstance(j, dict) for j in joints)):
            joints = [{}]  # an earlier change replaced them: the changes below land nowhere
        j = draw(st.sampled_from(joints))
        what = draw(st.sampled_from(["key", "element", "zero axis", "cross", "name", "top", "many", "tool"]))
        if what == "key":
            _set(j, draw(st.sampled_from(JOINT_KEYS)), draw(st.sampled_from([*HOSTILE_VALUES, MISSING])))
        elif what == "element":
            vector = j.get(draw(st.sampled_from(["xyz", "rpy_deg", "axis"])))
            if isinstance(vector, list) and vector:
                vector[draw(st.integers(0, len(vector) - 1))] = draw(st.sampled_from(HOSTILE_VALUES))
        elif what == "zero axis":
            j["axis"] = [0, 0, 0]
        elif what == "cross":
            j["lower_deg"], j["upper_deg"] = draw(st.floats(1, 180)), draw(st.floats(-180, 0))
        elif what == "name":
            j["name"] = draw(st.sampled_from([*BAD_NAMES, "joint1"]))  # joint1: a duplicate (unless it lands on joint1)
        elif what == "top":
            hostile = [*HOSTILE_VALUES, MISSING, "mobile", "cylindrical", ["nope"], ["joint1"], [{"a": 1}]]
            _set(model, draw(st.sampled_from(TOP_KEYS)), draw(st.sampled_from(hostile)))
        elif what == "many":
            joints.extend({**joints[0], "name": f"extra{i}"} for i in range(MAX_JOINTS + 1 - len(joints)))
        elif what == "tool":
            model["tool"] = {"xyz": [draw(st.sampled_from(HOSTILE_NUMBERS)), 0, 0]}
    return model


def _set(table: dict, key: str, value) -> None:
    if value is MISSING:
        table.pop(key, None)
    else:
        table[key] = copy.deepcopy(value)


@EXAMPLES
@given(st.data())
def test_a_hostile_toml_file_loads_sane_or_is_refused_in_one_line(tmp_path, data):
    model = data.draw(toml_models().flatmap(toml_mutations))
    f = tmp_path / "hostile.toml"
    f.write_text(toml_text(model))
    load_or_refuse(f)


@EXAMPLES
@given(toml_models())
def test_a_valid_toml_file_loads(tmp_path, model):
    f = tmp_path / "valid.toml"
    f.write_text(toml_text(model))
    assert load_or_refuse(f) is not None


def same_as_floats(f) -> None:
    """A planar arm's agent process reads its file as floats (``sim/planar.py``): the same refusal, word for word,
    or the same numbers as ``load_arm``'s; a file of another kind is not its to read (None)."""
    try:
        arm = load_arm(str(f))
    except ArmError as exc:
        try:
            model = load_planar(str(f))
        except ArmError as mine:
            assert str(mine) == str(exc)
        else:
            assert model is None  # not a planar file: load_arm's refusal is the one the process gives
        return
    model = load_planar(str(f))
    if arm.dim != 2:
        assert model is None
        return
    assert (model.name, model.joints, model.position_joints) == (arm.name, arm.joints, arm.position_joints)
    for mine, theirs in ((model.lower, arm.lower), (model.upper, arm.upper), (model.max_speed, arm.max_speed),
                         (model.chain.lengths, arm.chain.lengths)):  # fmt: skip
        assert all(type(x) is float for x in mine) and list(mine) == theirs.tolist()


@EXAMPLES
@given(st.data())
def test_a_planar_file_read_as_floats_is_the_arm_or_the_same_refusal(tmp_path, data):
    model = data.draw(st.one_of(toml_models(), toml_models().flatmap(toml_mutations)))
    f = tmp_path / "hostile.toml"
    f.write_text(toml_text(model))
    same_as_floats(f)


def test_the_built_in_arms_read_as_floats():
    assert load_planar("planar5") is not None
    for name in ("manus", "mobile-manus", "no-such-arm", "robot.urdf", "robot.urdf#base=a&tip=b"):
        assert load_planar(name) is None, name  # ``load_arm`` reads them, or says why not


# --- URDF -------------------------------------------------------------------------------------------------


def urdf_text(robot: str, joints: list[dict]) -> str:
    """A serial URDF: joint i joins link l<i> to l<i+1>; each joint a dict of its attributes (``xyz``,
    ``rpy``, ``axis``: 3 values or a string; ``limit``: a dict of attributes, absent for none)."""

    def attr(v) -> str:
        return quoteattr(v if isinstance(v, str) else " ".join(repr(float(x)) for x in v))

    body = [f'<link name="l{i}"/>' for i in range(len(joints) + 1)]
    for i, j in enumerate(joints):
        origin = "".join(f" {k}={attr(j[k])}" for k in ("xyz", "rpy") if k in j)
        parts = [f'<parent link="l{i}"/><child link="l{i + 1}"/><origin{origin}/>']
        if "axis" in j:
            parts.append(f"<axis xyz={attr(j['axis'])}/>")
        if "limit" in j:
            parts.append("<limit" + "".join(f" {k}={quoteattr(str(v))}" for k, v in j["limit"].items()) + "/>")
        body.append(f"<joint name={quoteattr(j['name'])} type={quoteattr(j['type'])}>{''.join(parts)}</joint>")
    return f'<?xml version="1.0"?>\n<robot name={quoteattr(robot)}>{"".join(body)}</robot>\n'


def urdf_joint(i: int, xyz=(0.0, 0.0, 0.2), axis=(0, 0, 1), kind="revolute") -> dict:
    return {"name": f"j{i + 1}", "type": kind, "xyz": list(xyz), "rpy": [0.0, 0.0, 0.0], "axis": list(axis),
            "limit": {"lower": -1.5, "upper": 1.5, "velocity": 2.0, "effort": 1}}  # fmt: skip


@st.composite
def urdf_models(draw) -> list[dict]:
    """A valid serial arm of 1 to 4 revolute or continuous joints, maybe with a fixed tool frame."""
    joints = []
    for i in range(draw(st.integers(1, 4))):
        j = urdf_joint(i, draw(st.tuples(coordinate, coordinate, coordinate)), draw(axes))
        j["type"] = draw(st.sampled_from(["revolute", "continuous"]))
        j["rpy"] = draw(st.lists(st.floats(-3.2, 3.2), min_size=3, max_size=3))
        j["limit"]["lower"], j["limit"]["upper"] = draw(st.floats(-3, -0.1)), draw(st.floats(0.1, 3))
        joints.append(j)
    if draw(st.booleans()):
        joints.append({"name": "tip", "type": "fixed", "xyz": [0.1, 0.0, 0.0]})
    return joints


HOSTILE_TEXT = ["nan", "inf", "-inf", "1e308", "-1e308", "5e-324", "-5e-324", "0", "-1", "abc", ""]


@st.composite
def urdf_mutations(draw, joints: list[dict]) -> tuple[str, list[dict]]:
    """A robot name and ``joints`` with one to three hostile changes."""
    joints, robot = copy.deepcopy(joints), "generated"
    hostile = st.sampled_from(HOSTILE_TEXT)
    for _ in range(draw(st.integers(1, 3))):
        j = draw(st.sampled_from(joints))
        what = draw(st.sampled_from(["vector", "element", "zero axis", "limit", "no limit", "cross", "name", "type",
                                     "many", "robot"]))  # fmt: skip
        if what == "vector":
            j[draw(st.sampled_from(["xyz", "rpy", "axis"]))] = " ".join(draw(st.lists(hostile, min_size=3, max_size=3)))
        elif what == "element":
            key = draw(st.sampled_from(["xyz", "rpy", "axis"]))
            words = j[key].split() if isinstance(j.get(key), str) else [repr(float(x)) for x in j.get(key, [0, 0, 1])]
            words[draw(st.integers(0, 2)) % len(words)] = draw(hostile)
            j[key] = " ".join(words)
        elif what == "zero axis":
            j["axis"] = "0 0 0"
        elif what == "limit":
            _set(
                j.setdefault("limit", {}),
                draw(st.sampled_from(["lower", "upper", "velocity"])),
                draw(st.sampled_from([*HOSTILE_TEXT, MISSING])),
            )
        elif what == "no limit":
            j.pop("limit", None)
        elif what == "cross":
            j.setdefault("limit", {}).update(lower=1.0, upper=-1.0)
        elif what == "name":
            j["name"] = draw(st.sampled_from([*BAD_NAMES, "j1"]))
        elif what == "type":
            j["type"] = draw(st.sampled_from(["prismatic", "floating", "planar", "fixed", "bogus"]))
        elif what == "many":
            joints.extend(urdf_joint(i) for i in range(len(joints), MAX_JOINTS + 1))
        elif what == "robot":
            robot = draw(st.sampled_from(["", "x" * (MAX_NAME + 1), "a\nb", "robot"]))
    return robot, joints


def load_twice(f) -> Arm | None:
    """Parsed, then from the cache: both ways must end in the same verdict and the same arm."""
    first = load_or_refuse(f)
    again = load_or_refuse(f)
    assert (first is None) == (again is None)
    if first is not None:
        assert first.joints == again.joints and np.array_equal(first.chain.offsets, again.chain.offsets)
    return first


@EXAMPLES
@given(st.data())
def test_a_hostile_urdf_file_loads_sane_or_is_refused_in_one_line(tmp_path, data):
    robot, joints = data.draw(urdf_models().flatmap(urdf_mutations))
    f = tmp_path / "hostile.urdf"
    f.write_text(urdf_text(robot, joints))
    load_twice(f)


@settings(EXAMPLES, max_examples=50)
@given(urdf_models())
def test_a_valid_urdf_file_loads(tmp_path, joints):
    f = tmp_path / "valid.urdf"
    f.write_text(urdf_text("valid", joints))
    assert load_twice(f) is not None


# --- mobile manipulator -------------------------------------------------------------------------------------

MOBILE = {
    "name": "mobile",
    "kind": "mobile",
    "arm": "manus",
    "base": {"mount": [0.1, -0.05, 0.06], "max_speed_m_s": 0.3, "max_turn_deg_s": 45, "max_accel_m_s2": 0.5,
             "max_turn_accel_deg_s2": 90},
    "home": {"q_deg": [0, 120, -125, 0, 0, 0], "base": [0.0, 0.0, 90.0]},
}  # fmt: skip


@st.composite
def mobile_mutations(draw) -> dict:
    model = copy.deepcopy(MOBILE)
    for _ in range(draw(st.integers(1, 3))):
        where = draw(st.sampled_from(["base", "home", "top", "mount", "q"]))
        value = draw(st.sampled_from([*HOSTILE_VALUES, MISSING]))
        base, home = (model[k] if isinstance(model.get(k), dict) else {} for k in ("base", "home"))  # {}: replaced
        if where == "base":
            _set(base, draw(st.sampled_from(sorted(MOBILE["base"]))), value)
        elif where == "home":
            _set(home, draw(st.sampled_from(["q_deg", "base"])), value)
        elif where == "top":
            _set(model, draw(st.sampled_from(["name", "kind", "arm", "base", "home"])), value)
        else:
            vector = base.get("mount") if where == "mount" else home.get("q_deg")
            if isinstance(vector, list) and vector:
                vector[draw(st.integers(0, len(vector) - 1))] = draw(st.sampled_from(HOSTILE_VALUES))
    return model


def assert_sane_mobile(body: MobileArm) -> None:
    assert_sane(body.arm)
    limits = [body.limits.max_v, body.limits.max_w, body.limits.max_dv, body.limits.max_dw]
    assert all(math.isfinite(x) and x > 0 for x in limits)
    q, base = body.home()
    for values in (body.mount, q, base, body.fk(q, base)):
        assert np.isfinite(values).all()


@settings(max_examples=100)
@given(mobile_mutations())
def test_a_hostile_mobile_file_loads_sane_or_is_refused_in_one_line(model):
    try:
        body = mobile_from_toml(toml_text(model), "mobile")
    except ArmError as exc:
        assert "\n" not in str(exc)
        return
    assert_sane_mobile(body)


def test_the_mobile_template_is_valid():
    assert_sane_mobile(mobile_from_toml(toml_text(MOBILE), "mobile"))


@pytest.mark.parametrize(
    "where, key, value, message",
    [
        ("base", "max_speed_m_s", NAN, "max_speed_m_s is nan, not a finite number"),
        ("base", "max_turn_deg_s", 0, "max_turn_deg_s is 0, not > 0"),
        ("base", "max_accel_m_s2", -1.0, "max_accel_m_s2 is -1, not > 0"),
        ("base", "max_turn_accel_deg_s2", 1e308, "max_turn_accel_deg_s2 is 1e+308, not > 0 and at most"),
        ("base", "max_speed_m_s", MISSING, "[base]: missing max_speed_m_s"),
        ("base", "max_speed_m_s", "fast", "max_speed_m_s must be a number, not a string"),
        ("base", "mount", [1e308, 0, 0], "mount is 1e+308 m from the deck's origin"),
        ("base", "mount", [0, 0], "mount must be a list of 3 numbers, not a list of 2"),
        ("home", "q_deg", [0, 120, -125, 0, 0], "q_deg must be a list of 6 numbers, not a list of 5"),
        ("home", "q_deg", [0, 120, NAN, 0, 0, 0], "q_deg[2] is nan"),
        ("home", "base", [INF, 0, 0], "base[0] is inf"),
        ("home", "base", [1e6, 0, 0], "base is 1e+06 m from the origin"),
    ],
)
def test_bad_mobile_base_names_the_value(where, key, value, message):
    model = copy.deepcopy(MOBILE)
    _set(model[where], key, value)
    with pytest.raises(ArmError) as err:
        mobile_from_toml(toml_text(model), "mobile")
    assert message in str(err.value)


# --- the defects found, one by one ----------------------------------------------------------------------------


def refusal(tmp_path, text: str, suffix: str) -> str:
    f = tmp_path / f"bad{suffix}"
    f.write_text(text)
    with pytest.raises(ArmError) as err:
        load_arm(str(f))
    message = str(err.value)
    assert str(f) in message and "\n" not in message
    return message


def one_toml_joint(kind: str, joint: dict, change: dict) -> str:
    """An arm of one joint, ``joint`` with ``change`` (a MISSING value deletes the key)."""
    joint = {k: v for k, v in {**joint, **change}.items() if v is not MISSING}
    return toml_text({"kind": kind, "joint": [joint]})


def planar(**change) -> str:
    return one_toml_joint("planar", planar_joint(0), change)


def spatial(**change) -> str:
    return one_toml_joint("spatial", spatial_joint(0), change)


@pytest.mark.parametrize(
    "text, message",
    [
        (planar(link=NAN), "joint 'joint1': link is nan, not a finite number"),
        (planar(link=1e308), "joint 'joint1': link 1e+308 m is not a length within ±100 m"),
        (spatial(axis=[0, 0, 0]), "joint 'joint1' has no usable axis"),
        (spatial(xyz=[1e308, 0, 0]), "joint 'joint1': its offset is 1e+308 m long, beyond the 100 m bound"),
        (planar(lower_deg=90, upper_deg=-90), "joint 'joint1': lower limit 90° (1.5708 rad) is above upper limit"),
        (planar(lower_deg=-1e308), "joint 'joint1': lower limit -1e+308°"),
        (planar(upper_deg=361), "joint 'joint1': upper limit 361°"),
        (planar(max_speed_deg_s=-10), "joint 'joint1': speed limit -10°/s"),
        (planar(max_speed_deg_s=NAN), "joint 'joint1': max_speed_deg_s is nan"),
        (planar(max_speed_deg_s=5e-324), "joint 'joint1': speed limit 0°/s"),
        (planar(max_speed_deg_s=1e9), "joint 'joint1': speed limit 1e+09°/s"),
        (planar(link=MISSING), "joint 'joint1': missing link"),
        (planar(lower_deg=MISSING), "joint 'joint1': missing lower_deg"),
        (planar(name=MISSING), "joint 1: missing name"),
        (spatial(axis=MISSING), "joint 'joint1': missing axis"),
        (planar(link="0.2"), "joint 'joint1': link must be a number, not a string"),
        (planar(link=True), "joint 'joint1': link must be a number, not a boolean"),
        (planar(lower_deg={"a": 1}), "joint 'joint1': lower_deg must be a number, not a table"),
        (spatial(axis={"x": 1}), "joint 'joint1': axis must be a list of 3 numbers, not a table"),
        (spatial(xyz=[0, 0]), "joint 'joint1': xyz must be a list of 3 numbers, not a list of 2"),
        (spatial(xyz=[0, "a", 0]), "joint 'joint1': xyz[1] must be a number, not a string"),
        (planar(name=7), "joint 1: name must be a string, not an integer"),
        (planar(name="a/b*"), "invalid name 'a/b*'"),
        (planar(name="x" * 65), "65 characters, at most 64"),
        (toml_text({"joint": {"name": "j"}}), "joint must be [[joint]] tables, not a table"),
        (toml_text({"joint": ["j1"]}), "joint 1: must be a table, not a string"),
        (toml_text({"kind": 3, "joint": [planar_joint(0)]}), "kind must be a string, not an integer"),
        (toml_text({"joint": [planar_joint(0)], "position_joints": "joint1"}), "position_joints must be a list"),
        (toml_text({"joint": [planar_joint(0)], "position_joints": ["joint9"]}), "position joint 'joint9'"),
        (toml_text({"joint": [planar_joint(0), planar_joint(0)]}), "joint names must be unique; repeated: joint1"),
        (toml_text({"joint": [planar_joint(i) for i in range(65)]}), "65 joints; an arm has at most 64"),
        ("[[joint]\n", "not valid TOML"),
    ],
)
def test_bad_toml_names_the_file_the_joint_and_the_problem(tmp_path, text, message):
    assert message in refusal(tmp_path, text, ".toml")


def test_a_zero_toml_speed_is_the_default_and_an_absent_one_too(tmp_path):
    from arph.sim.model_text import DEFAULT_SPEED

    for text in (planar(max_speed_deg_s=0), planar(max_speed_deg_s=MISSING)):
        assert arm_from_toml(text, "x").max_speed.tolist() == [DEFAULT_SPEED]


def one_joint(**change) -> str:
    joint = urdf_joint(0)
    limit = {**joint["limit"], **change.pop("limit", {})}
    return urdf_text("r", [{**joint, **change, "limit": limit}])


@pytest.mark.parametrize(
    "text, message",
    [
        (one_joint(xyz="nan 0 0"), "joint 'j1': its origin is not a finite 4x4 transform"),
        (one_joint(rpy="0 inf 0"), "joint 'j1': its origin is not a finite 4x4 transform"),
        (one_joint(xyz="1e308 0 0"), "joint 'j1': its origin is 1e+308 m long, beyond the 100 m bound"),
        (one_joint(limit={"velocity": "nan"}), "joint 'j1': speed limit nan°/s"),
        (one_joint(limit={"velocity": "-2"}), "joint 'j1': speed limit -114.592°/s (-2 rad/s)"),
        (one_joint(limit={"lower": "nan"}), "joint 'j1' cannot move: limits nan..1.5 rad are not finite"),
        (one_joint(limit={"lower": "1e307", "upper": "1e308"}), "joint 'j1' cannot move"),
        (one_joint(name="a/b*"), "invalid name 'a/b*'"),
        (one_joint(name="a\nb"), "invalid name 'a\\nb'"),
        (urdf_text("r", [urdf_joint(i) for i in range(65)]), "65 joints; an arm has 1 to 64"),
        (urdf_text("r", [urdf_joint(0), urdf_joint(0)]), "joint names must be unique; repeated: j1"),
        (urdf_text("a\nb", [urdf_joint(0)]), "the robot's name 'a\\nb' is not"),
        (urdf_text("x" * 65, [urdf_joint(0)]), "the robot's name"),
    ],
)
def test_bad_urdf_names_the_file_the_joint_and_the_problem(tmp_path, text, message):
    assert message in refusal(tmp_path, text, ".urdf")


def test_huge_urdf_limits_clamp_to_one_turn(tmp_path):
    """±1e308, as an exporter writes for a joint that turns freely: as far as arph lets a joint go."""
    f = tmp_path / "free.urdf"
    f.write_text(one_joint(limit={"lower": "-1e308", "upper": "1e308"}))
    arm = load_arm(str(f))
    assert arm.lower.tolist() == [-MAX_TURN_RAD] and arm.upper.tolist() == [MAX_TURN_RAD]
    assert_sane(arm)


def test_a_tampered_cache_entry_is_not_trusted(tmp_path):
    """A cache entry holding nan (written by hand, or by an old arph) is parsed afresh, not loaded."""
    from arph.sim.urdf import cache_dir

    f = tmp_path / "arm.urdf"
    f.write_text(one_joint())
    good = load_arm(str(f))
    (entry,) = cache_dir().glob("*.json")
    data = json.loads(entry.read_text())
    data["lower"] = [math.nan]
    entry.write_text(json.dumps(data))
    again = load_arm(str(f))
    assert again.lower.tolist() == good.lower.tolist() == [-1.5]
    assert not math.isnan(json.loads(entry.read_text())["lower"][0])  # and the entry is written afresh


# --- through a real process -------------------------------------------------------------------------------


@pytest.mark.integration
@pytest.mark.parametrize(
    "name, text, message",
    [
        ("nan.urdf", one_joint(xyz="nan 0 0"), "its origin is not a finite"),
        ("names.urdf", one_joint(name="a/b*"), "invalid name 'a/b*'"),
        ("speed.toml", planar(max_speed_deg_s="fast"), "max_speed_deg_s must be a number, not a string"),
    ],
)
def test_up_refuses_a_bad_model_file_in_one_line(tmp_path, name, text, message):
    f = tmp_path / name
    f.write_text(text)
    argv = [sys.executable, "-m", "arph.cli.app", "up", "--headless", "--listen", f"tcp/127.0.0.1:{free_port()}",
            "--swarm", f"t{uuid.uuid4().hex[:8]}", "--arm", str(f)]  # fmt: skip
    start = time.monotonic()
    narrow = {**os.environ, "COLUMNS": "80"}  # the one line is not wrapped in a narrow terminal either
    done = subprocess.run(argv, capture_output=True, text=True, timeout=60, env=narrow)
    elapsed = time.monotonic() - start
    assert done.returncode == 2, done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error:"), done.stderr
    assert message in lines[0] and "Traceback" not in done.stderr + done.stdout
    assert elapsed < 20, f"arph up took {elapsed:.1f} s to refuse the file"
