"""Reading a model file: its text, its tables key by key, and the checks of its numbers that need no arrays.

Every loader (``sim/model_files.py``, ``sim/urdf.py``, ``sim/robots.py``) and a process that runs without numpy
(``sim/planar.py``: a planar arm's agent) read and check through these, so what one refuses the others refuse in the
same words: one line naming the file, the joint and the problem (``ArmError``).
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from arph.bus.keys import check_name
from arph.bus.limits import MAX_JOINTS, MAX_NAME

# The built-in arms' files, found beside this module: importlib.resources would load tempfile and shutil into
# every process that reads an arm.
MODELS = Path(__file__).with_name("models")


def builtin_arms() -> list[str]:
    return sorted(p.name.removesuffix(".toml") for p in MODELS.iterdir() if p.name.endswith(".toml"))


class ArmError(ValueError):
    """A robot model that cannot be used, with a message meant for people: one line, always (a name read
    from a file may hold a line break or a control character; they are shown escaped)."""

    def __init__(self, message: str):
        super().__init__("".join(c if c.isprintable() else repr(c)[1:-1] for c in str(message)))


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


def parse_toml(text: str, source: str) -> Fields:
    """A TOML file's top-level table; a syntax error is an ArmError naming the file."""
    try:
        return Fields(tomllib.loads(text), source)
    except tomllib.TOMLDecodeError as exc:
        raise ArmError(f"{source}: not valid TOML: {one_line(str(exc))}") from None


@dataclass(frozen=True)
class ArmTable:
    """An arm file's facts, read and typed (angles in radians, speeds in rad/s): what each loader builds from."""

    kind: str  # planar or spatial
    name: str
    source: str  # the file, as errors name it
    joints: tuple[Fields, ...]
    names: tuple[str, ...]
    lower: tuple[float, ...]
    upper: tuple[float, ...]
    speed: tuple[float, ...]
    position: tuple[str, ...]
    data: Fields

    def links(self) -> tuple[float, ...]:
        """A planar arm's link lengths (m)."""
        return tuple(j.number("link") for j in self.joints)


def read_arm_table(text: str, name: str, source: str | None = None) -> ArmTable:
    """The facts of the arm a TOML model file describes; ``name`` is its name if the file gives none, ``source`` names
    the file in errors (default: ``arm <name>``)."""
    source = source or f"arm {name}"
    return arm_table(parse_toml(text, source), name, source)


def arm_table(data: Fields, name: str, source: str) -> ArmTable:
    """``read_arm_table`` of a file already parsed (``parse_toml``)."""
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
    joints = tuple(Fields(e.raw, f"{source}: joint {e.text('name')!r:.80}") for e in entries)
    names = tuple(j.text("name") for j in joints)
    lower = tuple(math.radians(j.number("lower_deg")) for j in joints)
    upper = tuple(math.radians(j.number("upper_deg")) for j in joints)
    speed = tuple(speed_or_default(j.number("max_speed_deg_s", 0.0), math.pi / 180) for j in joints)
    position = tuple(data.texts("position_joints", []))
    return ArmTable(kind, data.text("name", name), source, joints, names, lower, upper, speed, position, data)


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


def check_label(name: object, source: str) -> str:
    """A robot's own name (shown, never a key): 1 to ``MAX_NAME`` printable characters."""
    if not (isinstance(name, str) and 0 < len(name) <= MAX_NAME and name.isprintable()):
        raise ArmError(f"{source}: the robot's name {name!r:.80} is not 1 to {MAX_NAME} printable characters")
    return name


def check_names(label: object, joints: Sequence[str], source: str) -> None:
    """A model's name and its joints' names: 1 to ``MAX_JOINTS`` joints, unique, each a key chunk."""
    check_label(label, source)
    n = len(joints)
    if not 0 < n <= MAX_JOINTS:
        raise ArmError(f"{source}: {n} joints; an arm has 1 to {MAX_JOINTS}")
    for joint in joints:
        try:
            check_name(joint)
        except ValueError as exc:
            raise ArmError(f"{source}: a joint's name is a key chunk: {exc}") from None
    if len(set(joints)) < n:
        twice = sorted({j for j in joints if list(joints).count(j) > 1})
        raise ArmError(f"{source}: joint names must be unique; repeated: {', '.join(twice)}")


def check_joint(lo: float, hi: float, speed: float, where: str) -> None:
    """A joint's position limits (rad) and speed limit (rad/s)."""
    _check_range(lo, hi, where)
    _check_speed(speed, where)


def check_link(length: float, where: str) -> None:
    """A planar link's length (m)."""
    if not abs(length) <= MAX_OFFSET_M:
        raise ArmError(f"{where}: link {length:g} m is not a length within ±{MAX_OFFSET_M:g} m")


def check_position_joints(position: Sequence[str], joints: Sequence[str], source: str) -> None:
    for j in position:
        if j not in joints:
            raise ArmError(f"{source}: position joint {j!r:.80} is not one of {', '.join(joints)}")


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


def one_line(message: str, width: int = 160) -> str:
    """The first line of a library's message, cut to ``width``: an ArmError is one line."""
    line = message.strip().splitlines()[0] if message.strip() else "(no message)"
    return line if len(line) <= width else line[: width - 1] + "…"
