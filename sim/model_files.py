"""Arm model files (TOML), and the checks every model passes where it enters, whatever its format.

What passes reaches every process of a swarm: a loader returns a model whose every number is
finite and within these bounds, or raises ``ArmError`` with one line naming the file, the
joint and the problem:

- 1 to ``MAX_JOINTS`` joints, with unique names that are key chunks (``keys.check_name``);
- every offset (a planar link, a joint origin, the tool) at most ``MAX_OFFSET_M`` long;
- every axis non-zero (normalised on reading);
- position limits finite, lower <= upper, within one turn either way (``MAX_TURN_RAD``);
  a TOML file's beyond it are refused (a person wrote them: a typo), a URDF file's are
  clamped to it (an exporter wrote them: ``sim/urdf.py`` says why);
- speeds within ``MIN_SPEED_RAD_S``..``MAX_SPEED_RAD_S``; zero or absent: ``DEFAULT_SPEED``.

In a TOML file a missing key or a value of the wrong type is an ``ArmError`` too (``Fields``).
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from arph.bus.keys import check_name
from arph.bus.limits import MAX_JOINTS, MAX_NAME
from arph.sim.arm import Arm, ArmError
from arph.sim.kinematics import PlanarChain, SpatialChain

DEFAULT_SPEED = 1.0  # rad/s, for a joint whose file gives no speed (or 0, as CAD exporters write when unknown)


MAX_OFFSET_M = 100.0  # length of one offset: ten times any arm's, and far below where float error grows


MAX_TURN_RAD = 2 * math.pi  # |position limit|: one turn either way is every orientation, twice


MIN_SPEED_RAD_S = 1e-6  # joint speed: a turn in 73 days; below it, ticks to sweep a range overflow an int64


MAX_SPEED_RAD_S = 100.0  # joint speed: ~16 turns a second, beyond any motor an arm carries


def read_model(path: Path) -> str:
    """A model file's text; a file that cannot be read as text is an ArmError, not an OSError."""
    try:
        return path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ArmError(f"{path}: cannot read it: {one_line(str(exc))}") from None


def arm_from_toml(text: str, name: str, source: str | None = None) -> Arm:
    """The arm a TOML model file describes; ``name`` is its name if the file gives none, ``source`` names
    the file in errors (default: ``arm <name>``)."""
    source = source or f"arm {name}"
    data = parse_toml(text, source)
    kind = data.text("kind", "planar")
    if kind == "mobile":  # a robot file naming its arm, not an arm: say so, not "no joints"
        arm = data.raw.get("arm")
        arm = arm if isinstance(arm, str) and 0 < len(arm) <= MAX_NAME and arm.isprintable() else "an arm"
        raise ArmError(
            f"{name} is a mobile manipulator ({arm} on a base); this command takes a fixed-base arm:"
            f" {arm}, another built-in or a model file"
        )
    if kind not in ("planar", "spatial"):
        raise ArmError(f"{source}: kind must be planar or spatial, not {kind!r:.80}")
    entries = data.tables("joint")
    if not entries:
        raise ArmError(f"{source}: no [[joint]] entries")
    if len(entries) > MAX_JOINTS:
        raise ArmError(f"{source}: {len(entries)} joints; an arm has at most {MAX_JOINTS}")
    joints = [Fields(e.raw, f"{source}: joint {e.text('name')!r:.80}") for e in entries]
    names = tuple(j.text("name") for j in joints)
    lower = np.radians([j.number("lower_deg") for j in joints])
    upper = np.radians([j.number("upper_deg") for j in joints])
    speed = np.array([speed_or_default(j.number("max_speed_deg_s", 0.0), math.pi / 180) for j in joints])
    if kind == "planar":
        chain: PlanarChain | SpatialChain = PlanarChain(np.array([j.number("link") for j in joints]))
    else:
        offsets = np.stack([_pose(j) for j in joints])
        axes = np.array([unit_axis(j.numbers("axis", 3), j.where) for j in joints])
        chain = SpatialChain(offsets, axes, _pose(data.table("tool", {})))
    position = tuple(data.texts("position_joints", []))
    return check_arm(Arm(data.text("name", name), names, chain, lower, upper, speed, position), source)


def parse_toml(text: str, source: str) -> Fields:
    """A TOML file's top-level table; a syntax error is an ArmError naming the file."""
    try:
        return Fields(tomllib.loads(text), source)
    except tomllib.TOMLDecodeError as exc:
        raise ArmError(f"{source}: not valid TOML: {one_line(str(exc))}") from None


def _pose(fields: Fields) -> np.ndarray:
    """A table's ``xyz`` (m) and ``rpy_deg`` as a transform; both default to zero."""
    return _transform(fields.numbers("xyz", 3, [0, 0, 0]), fields.numbers("rpy_deg", 3, [0, 0, 0]))


_REQUIRED = object()


class Fields:
    """A TOML table read key by key, each as the type it must have: a missing key (without a default) or a
    value of another type is an ArmError naming ``where`` and the key, so no KeyError or TypeError escapes."""

    def __init__(self, raw: object, where: str):
        if not isinstance(raw, dict):
            raise ArmError(f"{where}: must be a table, not {_kind(raw)}")
        self.raw, self.where = raw, where

    def _get(self, key: str, default: object) -> object:
        if key in self.raw:
            return self.raw[key]
        if default is _REQUIRED:
            raise ArmError(f"{self.where}: missing {key}")
        return default

    def _finite(self, value: object, what: str) -> float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ArmError(f"{self.where}: {what} must be a number, not {_kind(value)}")
        x = float(value)
        if not math.isfinite(x):
            raise ArmError(f"{self.where}: {what} is {x}, not a finite number")
        return x

    def number(self, key: str, default: object = _REQUIRED) -> float:
        return self._finite(self._get(key, default), key)

    def numbers(self, key: str, count: int, default: object = _REQUIRED) -> list[float]:
        value = self._get(key, default)
        if not isinstance(value, list) or len(value) != count:
            raise ArmError(f"{self.where}: {key} must be a list of {count} numbers, not {_kind(value)}")
        return [self._finite(v, f"{key}[{i}]") for i, v in enumerate(value)]

    def text(self, key: str, default: object = _REQUIRED) -> str:
        value = self._get(key, default)
        if not isinstance(value, str):
            raise ArmError(f"{self.where}: {key} must be a string, not {_kind(value)}")
        return value

    def texts(self, key: str, default: object = _REQUIRED) -> list[str]:
        value = self._get(key, default)
        if not (isinstance(value, list) and all(isinstance(v, str) for v in value)):
            raise ArmError(f"{self.where}: {key} must be a list of strings, not {_kind(value)}")
        return value

    def table(self, key: str, default: object = _REQUIRED) -> Fields:
        return Fields(self._get(key, default), f"{self.where} [{key}]")

    def tables(self, key: str) -> list[Fields]:
        """An array of tables (``[[key]]``); absent: none."""
        value = self._get(key, [])
        if not isinstance(value, list):
            raise ArmError(f"{self.where}: {key} must be [[{key}]] tables, not {_kind(value)}")
        return [Fields(v, f"{self.where}: {key} {i + 1}") for i, v in enumerate(value)]


def _kind(value: object) -> str:
    """What a TOML value is, for a message (never the value itself: it may be huge)."""
    if isinstance(value, list):
        return f"a list of {len(value)}"
    names = {bool: "a boolean", int: "an integer", float: "a number", str: "a string", dict: "a table"}
    return names.get(type(value), f"a {type(value).__name__}")


def speed_or_default(speed: float | None, unit: float = 1.0) -> float:
    """A joint's speed limit in rad/s from a file's value in ``unit`` rad/s: none or zero means unknown,
    hence ``DEFAULT_SPEED`` (the test is on the value as written: a tiny one is not taken for none)."""
    return DEFAULT_SPEED if not speed else float(speed) * unit


def unit_axis(axis: Sequence[float], where: str) -> np.ndarray:
    """``axis`` normalised.  An axis whose norm would underflow or overflow (1e-320, 1e308) is scaled by its
    largest component first; any other is divided by its norm alone, as it always was (the same bits).
    A non-finite or zero axis is an ArmError."""
    v = np.asarray(axis, float)
    if v.shape != (3,) or not np.isfinite(v).all() or not v.any():
        raise ArmError(f"{where} has no usable axis ({v.tolist()}: not a finite, non-zero 3-vector)")
    if not 1e-150 < np.abs(v).max() < 1e150:
        v = v / np.abs(v).max()
    return v / np.linalg.norm(v)


def check_transform(m: np.ndarray, where: str) -> None:
    """A fixed transform: finite, rigid (a rotation, no mirror) and at most ``MAX_OFFSET_M`` long."""
    m = np.asarray(m, float)
    if m.shape != (4, 4) or not np.isfinite(m).all():
        raise ArmError(f"{where} is not a finite 4x4 transform")
    length = math.hypot(*m[:3, 3])
    if not length <= MAX_OFFSET_M:
        raise ArmError(f"{where} is {length:g} m long, beyond the {MAX_OFFSET_M:g} m bound")
    rot = m[:3, :3]
    rigid = np.allclose(rot.T @ rot, np.eye(3), atol=1e-6) and np.linalg.det(rot) > 0
    if not (rigid and np.array_equal(m[3], [0, 0, 0, 1])):
        raise ArmError(f"{where} is not a rigid transform (a rotation and a translation)")


def check_label(name: object, source: str) -> str:
    """A robot's own name (shown, never a key): 1 to ``MAX_NAME`` printable characters."""
    if not (isinstance(name, str) and 0 < len(name) <= MAX_NAME and name.isprintable()):
        raise ArmError(f"{source}: the robot's name {name!r:.80} is not 1 to {MAX_NAME} printable characters")
    return name


def check_arm(arm: Arm, source: str) -> Arm:
    """``arm`` if it keeps every rule of the module docstring, else ArmError naming ``source`` and the joint:
    the one check every loader ends in, whatever the format (and the URDF cache)."""
    check_label(arm.name, source)
    n = len(arm.joints)
    if not 0 < n <= MAX_JOINTS:
        raise ArmError(f"{source}: {n} joints; an arm has 1 to {MAX_JOINTS}")
    for joint in arm.joints:
        try:
            check_name(joint)
        except ValueError as exc:
            raise ArmError(f"{source}: a joint's name is a key chunk: {exc}") from None
    if len(set(arm.joints)) < n:
        twice = sorted({j for j in arm.joints if arm.joints.count(j) > 1})
        raise ArmError(f"{source}: joint names must be unique; repeated: {', '.join(twice)}")
    _check_shapes(arm, source)
    for i, joint in enumerate(arm.joints):
        where = f"{source}: joint {joint!r}"
        _check_range(float(arm.lower[i]), float(arm.upper[i]), where)
        _check_speed(float(arm.max_speed[i]), where)
        _check_link(arm.chain, i, where)
    if isinstance(arm.chain, SpatialChain):
        check_transform(arm.chain.tool, f"{source}: the tool offset")
    for j in arm.position_joints:
        if j not in arm.joints:
            raise ArmError(f"{source}: position joint {j!r:.80} is not one of {', '.join(arm.joints)}")
    return arm


def _check_shapes(arm: Arm, source: str) -> None:
    n, chain = arm.n, arm.chain
    shapes = [np.shape(arm.lower), np.shape(arm.upper), np.shape(arm.max_speed)]
    if isinstance(chain, PlanarChain):
        shapes += [np.shape(chain.lengths)]
        want = [(n,)] * 4
    else:
        shapes += [np.shape(chain.offsets), np.shape(chain.axes), np.shape(chain.tool)]
        want = [(n,)] * 3 + [(n, 4, 4), (n, 3), (4, 4)]
    if shapes != want:
        raise ArmError(f"{source}: the model's arrays do not match its {n} joints")


def _check_range(lo: float, hi: float, where: str) -> None:
    for what, x in (("lower", lo), ("upper", hi)):
        if not abs(x) <= MAX_TURN_RAD:  # nan too
            raise ArmError(f"{where}: {what} limit {_angle(x)} is not within ±360° (one turn either way)")
    if lo > hi:
        raise ArmError(f"{where}: lower limit {_angle(lo)} is above upper limit {_angle(hi)}")


def _check_speed(speed: float, where: str) -> None:
    if not MIN_SPEED_RAD_S <= speed <= MAX_SPEED_RAD_S:
        bounds = f"{math.degrees(MIN_SPEED_RAD_S):.2g}..{math.degrees(MAX_SPEED_RAD_S):.0f}°/s"
        raise ArmError(f"{where}: speed limit {_angle(speed, '/s')} is not within {bounds}")


def _angle(rad: float, per: str = "") -> str:
    """An angle (``per``: a rate) in both units: a TOML file says degrees, a URDF file radians."""
    return f"{math.degrees(rad):g}°{per} ({rad:g} rad{per})"


def _check_link(chain: PlanarChain | SpatialChain, i: int, where: str) -> None:
    if isinstance(chain, PlanarChain):
        length = float(chain.lengths[i])
        if not abs(length) <= MAX_OFFSET_M:
            raise ArmError(f"{where}: link {length:g} m is not a length within ±{MAX_OFFSET_M:g} m")
        return
    check_transform(chain.offsets[i], f"{where}: its offset")
    axis = chain.axes[i]
    if not (np.isfinite(axis).all() and abs(np.linalg.norm(axis) - 1) <= 1e-9):
        raise ArmError(f"{where}: axis {axis.tolist()} is not a unit vector")


def _transform(xyz, rpy_deg) -> np.ndarray:
    """A 4x4 transform from a translation and roll-pitch-yaw (URDF convention: R = Rz Ry Rx)."""
    r, p, y = np.radians(rpy_deg)
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    rot = np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )
    out = np.eye(4)
    out[:3, :3] = rot
    out[:3, 3] = xyz
    return out


def one_line(message: str, width: int = 160) -> str:
    """The first line of a library's message, cut to ``width``: an ArmError is one line."""
    line = message.strip().splitlines()[0] if message.strip() else "(no message)"
    return line if len(line) <= width else line[: width - 1] + "…"
