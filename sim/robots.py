"""Robots by name or file: the built-in arms (``sim/models/*.toml``), arm model files (``.toml``, ``.urdf``) and
mobile manipulators (an arm on a base, in a robot file of ``kind = "mobile"``).

A robot file is checked as an arm file is (``sim/model_files.py``): its base limits are finite,
> 0 and within ``BASE_LIMITS``' bounds, its mount at most ``MAX_OFFSET_M`` from the deck's
origin, its home posture finite with one angle per joint, its home base finite and within
``GOAL_BOUND_M`` of the world origin; else ``ArmError`` says which value, in one line.
"""

from __future__ import annotations

import math
import tomllib
from pathlib import Path

import numpy as np

from arph.bus.limits import GOAL_BOUND_M
from arph.sim.arm import Arm
from arph.sim.mobile import BaseLimits, MobileArm
from arph.sim.model_files import arm_from_toml
from arph.sim.model_text import (
    MAX_OFFSET_M,
    MAX_SPEED_RAD_S,
    MODELS,
    ArmError,
    Fields,
    builtin_arms,
    check_label,
    parse_toml,
    read_model,
)  # fmt: skip

CHAIN = "#"  # a URDF arm's spec: ``robot.urdf#base=LINK&tip=LINK`` names the chain's ends (``chain_spec``)


def chain_spec(arm: str, base: str | None = None, tip: str | None = None) -> str:
    """The one string that names a URDF arm and its chain, as every process is handed it (``--arm``): the
    file, then the chain's ends where they are named."""
    if base is None and tip is None:
        return arm
    if Path(arm).suffix.lower() != ".urdf":
        raise ArmError(f"--base and --tip choose the chain of a URDF arm; {arm!r} is not a .urdf file")
    named = [f"{key}={link}" for key, link in (("base", base), ("tip", tip)) if link is not None]
    for link in (base, tip):
        if link is not None and (not link or any(c in link for c in f"{CHAIN}&=")):
            raise ArmError(f"link name {link!r}: empty, or it holds one of {CHAIN} & =")
    return f"{arm}{CHAIN}{'&'.join(named)}"


def split_spec(name: str) -> tuple[str, dict[str, str]]:
    """``chain_spec``'s inverse: the arm's name or file, and the chain's ends it names ({} for none)."""
    head, mark, tail = name.rpartition(CHAIN)
    if not mark or Path(head).suffix.lower() != ".urdf":
        return name, {}
    ends = dict(item.partition("=")[::2] for item in tail.split("&"))
    if not set(ends) <= {"base", "tip"} or not all(ends.values()):
        raise ArmError(f"{name!r}: a URDF arm's chain is written file.urdf{CHAIN}base=LINK&tip=LINK")
    return head, ends


def load_arm(name: str) -> Arm:
    """A built-in arm by name (``planar5``, ...) or a model file (``.toml``, ``.urdf``, with its chain's ends:
    ``chain_spec``) by path."""
    name, ends = split_spec(name)
    path = Path(name)
    if path.suffix.lower() == ".urdf":
        from arph.sim.urdf import arm_from_urdf  # lazily: yourdfpy is an optional extra

        return arm_from_urdf(path, ends.get("base"), ends.get("tip"))
    if path.suffix == ".toml" and path.exists():
        return arm_from_toml(read_model(path), path.stem, source=str(path))
    if name not in builtin_arms():
        raise ArmError(f"unknown arm {name!r}; valid: {', '.join(builtin_arms())}")
    text = (MODELS / f"{name}.toml").read_text()
    return arm_from_toml(text, name)


MAX_BASE_SPEED_M_S = 100.0  # a motorway's speed: beyond it no indoor platform goes


MAX_BASE_ACCEL = 1000.0  # m/s² and rad/s²: a hundred g, beyond any platform's motors


DEG = math.pi / 180


BASE_LIMITS = (  # key in [base], its unit in SI, its bound in SI: the fields of BaseLimits, in order
    ("max_speed_m_s", 1.0, MAX_BASE_SPEED_M_S),
    ("max_turn_deg_s", DEG, MAX_SPEED_RAD_S),
    ("max_accel_m_s2", 1.0, MAX_BASE_ACCEL),
    ("max_turn_accel_deg_s2", DEG, MAX_BASE_ACCEL),
)


def is_mobile(name: str) -> bool:
    return name in builtin_arms() and _data(name).get("kind") == "mobile"


def _data(name: str) -> dict:
    return tomllib.loads((MODELS / f"{name}.toml").read_text())


def load_mobile(name: str) -> MobileArm:
    if not is_mobile(name):
        mobiles = [a for a in builtin_arms() if is_mobile(a)]
        raise ArmError(f"{name!r} is not a mobile manipulator; valid: {', '.join(mobiles)}")
    return mobile_from_toml((MODELS / f"{name}.toml").read_text(), name)


def mobile_from_toml(text: str, name: str, source: str | None = None) -> MobileArm:
    """The mobile manipulator a TOML robot file describes (its arm loaded by ``load_arm``); ``source`` names
    the file in errors (default: ``robot <name>``)."""
    source = source or f"robot {name}"
    data = parse_toml(text, source)
    if data.text("kind") != "mobile":
        raise ArmError(f'{source}: not a mobile manipulator (kind = "mobile")')
    arm = load_arm(data.text("arm"))
    base = data.table("base")
    mount = base.numbers("mount", 3)
    if not math.hypot(*mount) <= MAX_OFFSET_M:
        raise ArmError(
            f"{base.where}: mount is {math.hypot(*mount):g} m from the deck's origin, beyond {MAX_OFFSET_M:g} m"
        )
    limits = BaseLimits(*(_base_limit(base, key, unit, bound) for key, unit, bound in BASE_LIMITS))
    home = data.table("home", {})
    home_q = np.radians(home.numbers("q_deg", arm.n)) if "q_deg" in home.raw else None
    home_base = None
    if "base" in home.raw:
        x, y, heading = home.numbers("base", 3)
        if not math.hypot(x, y) <= GOAL_BOUND_M:
            raise ArmError(f"{home.where}: base is {math.hypot(x, y):g} m from the origin, beyond {GOAL_BOUND_M:g} m")
        home_base = np.array([x, y, math.radians(heading)])
    label = check_label(data.text("name", name), source)
    return MobileArm(label, arm, np.array(mount), limits, home_q, home_base)


def _base_limit(base: Fields, key: str, unit: float, bound: float) -> float:
    """One of the base's limits in SI units: > 0 and at most ``bound``."""
    written = base.number(key)
    if not 0 < written * unit <= bound:
        raise ArmError(f"{base.where}: {key} is {written:g}, not > 0 and at most {bound / unit:g}")
    return written * unit


def load_robot(name: str) -> tuple[Arm, MobileArm | None]:
    """An arm by name or file, with its mobile base if it is a mobile manipulator: what a process runs."""
    if is_mobile(name):
        body = load_mobile(name)
        return body.arm, body
    return load_arm(name), None
