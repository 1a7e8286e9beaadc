"""A mobile manipulator: a serial arm standing on a differential-drive (unicycle) base.

The base pose is (x, y, heading) of the wheel axle's midpoint in the world; the arm's
foot is at ``mount`` in the platform frame.  ``fk(q, base)`` is the end effector in the
world, vectorised like the arm's own; ``drive`` advances the base by the unicycle model
under speed and acceleration limits.  Pure: no I/O, no clock.

A robot file is checked as an arm file is (``sim/arm.py``): its base limits are finite,
> 0 and within ``BASE_LIMITS``' bounds, its mount at most ``MAX_OFFSET_M`` from the deck's
origin, its home posture finite with one angle per joint, its home base finite and within
``GOAL_BOUND_M`` of the world origin; else ``ArmError`` says which value, in one line.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from importlib import resources

import numpy as np

from arph.bus.limits import GOAL_BOUND_M
from arph.sim.arm import (
    MAX_OFFSET_M,
    MAX_SPEED_RAD_S,
    Arm,
    ArmError,
    Fields,
    builtin_arms,
    check_label,
    load_arm,
    parse_toml,
)

MAX_BASE_SPEED_M_S = 100.0  # a motorway's speed: beyond it no indoor platform goes
MAX_BASE_ACCEL = 1000.0  # m/s² and rad/s²: a hundred g, beyond any platform's motors
DEG = math.pi / 180
BASE_LIMITS = (  # key in [base], its unit in SI, its bound in SI: the fields of BaseLimits, in order
    ("max_speed_m_s", 1.0, MAX_BASE_SPEED_M_S),
    ("max_turn_deg_s", DEG, MAX_SPEED_RAD_S),
    ("max_accel_m_s2", 1.0, MAX_BASE_ACCEL),
    ("max_turn_accel_deg_s2", DEG, MAX_BASE_ACCEL),
)


@dataclass(frozen=True)
class BaseLimits:
    max_v: float  # m/s, forward (the base may be commanded backwards; the MSMA base agent never is)
    max_w: float  # rad/s
    max_dv: float  # m/s per second
    max_dw: float  # rad/s per second


@dataclass(frozen=True)
class MobileArm:
    name: str
    arm: Arm
    mount: np.ndarray  # (3,) arm foot in the platform frame
    limits: BaseLimits
    home_q: np.ndarray | None = None  # (n,) rad: the start posture of a swarm (None: the arm's zero)
    home_base: np.ndarray | None = None  # (3,) x, y, heading (rad)

    # The joint-facing interface is the arm's, so joint agents work unchanged.
    @property
    def joints(self) -> tuple[str, ...]:
        return self.arm.joints

    @property
    def n(self) -> int:
        return self.arm.n

    dim = 3

    def fk(self, q: np.ndarray, base: np.ndarray) -> np.ndarray:
        """End effector in the world: ``q`` (..., n), ``base`` (..., 3) -> (..., 3)."""
        return to_world(self.arm.fk(q) + self.mount, base)

    def points(self, q: np.ndarray, base: np.ndarray) -> np.ndarray:
        return to_world(self.arm.points(q) + self.mount, np.asarray(base)[..., None, :])

    def drive(self, base: np.ndarray, v: np.ndarray, w: np.ndarray, dt: float) -> np.ndarray:
        """The base pose after ``dt`` at forward speed ``v`` and turn rate ``w`` (exact arc)."""
        x, y, th = base[..., 0], base[..., 1], base[..., 2]
        th2 = th + w * dt
        small = np.abs(w) < 1e-9
        w_safe = np.where(small, 1.0, w)
        dx = np.where(small, v * dt * np.cos(th), v / w_safe * (np.sin(th2) - np.sin(th)))
        dy = np.where(small, v * dt * np.sin(th), -v / w_safe * (np.cos(th2) - np.cos(th)))
        return np.stack([x + dx, y + dy, th2], axis=-1)

    def home(self) -> tuple[np.ndarray, np.ndarray]:
        """Start posture and base pose (copies)."""
        q = self.arm.zero() if self.home_q is None else self.arm.clip(self.home_q)
        base = np.zeros(3) if self.home_base is None else self.home_base.copy()
        return q, base

    def beyond_reach(self, q: np.ndarray, base: np.ndarray, goal: np.ndarray) -> float:
        """How far ``goal`` lies beyond the arm's reach from its foot on the deck, in metres (0: within reach)."""
        foot = self.points(q, base)[..., 0, :]
        return max(0.0, float(np.linalg.norm(np.asarray(goal) - foot)) - self.arm.reach())

    def limit(self, v, w, v_prev, w_prev, dt: float):
        """Commanded (v, w) clipped to the speed and acceleration limits."""
        lim = self.limits
        v = np.clip(np.clip(v, v_prev - lim.max_dv * dt, v_prev + lim.max_dv * dt), -lim.max_v, lim.max_v)
        w = np.clip(np.clip(w, w_prev - lim.max_dw * dt, w_prev + lim.max_dw * dt), -lim.max_w, lim.max_w)
        return v, w


def to_world(p: np.ndarray, base: np.ndarray) -> np.ndarray:
    """Platform-frame points -> world, for base poses (x, y, heading)."""
    c, s = np.cos(base[..., 2]), np.sin(base[..., 2])
    x = c * p[..., 0] - s * p[..., 1] + base[..., 0]
    y = s * p[..., 0] + c * p[..., 1] + base[..., 1]
    return np.stack([x, y, np.broadcast_to(p[..., 2], x.shape)], axis=-1)


def is_mobile(name: str) -> bool:
    return name in builtin_arms() and _data(name).get("kind") == "mobile"


def _data(name: str) -> dict:
    return tomllib.loads((resources.files("arph.sim") / "models" / f"{name}.toml").read_text())


def load_mobile(name: str) -> MobileArm:
    if not is_mobile(name):
        mobiles = [a for a in builtin_arms() if is_mobile(a)]
        raise ArmError(f"{name!r} is not a mobile manipulator; valid: {', '.join(mobiles)}")
    return mobile_from_toml((resources.files("arph.sim") / "models" / f"{name}.toml").read_text(), name)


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
