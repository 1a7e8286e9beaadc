"""The keys of ``arph teleop`` as a moving goal: pure, the clock given (``now``), so a test drives it without a
terminal or a bus.

One set of keys moves the gripper's goal, never a joint: arrows or WASD in the horizontal plane, ``r``/``f``
(or PageUp/PageDown) up and down, ``+``/``-`` a speed step, space holds where the gripper is, ``h`` goes back
to where the gripper was when driving began, ``t`` switches between the world frame and the platform's (the
way the user sits in the wheelchair), ``q`` leaves.  A terminal gives no key-up event: the goal moves while
a key repeats and stops after the last repeat, as a real teleop's deadman does: ``DEADMAN_S`` after a first press,
and, once the key repeats, a few of its repeat intervals (the terminal's rate: a stop as quick as the keyboard
allows), never longer.  A terminal that speaks the kitty keyboard protocol (kitty, WezTerm, foot, Ghostty, ...)
reports the key's release when asked (``arph.cli.keyboard``): the goal then stops where it is at the release, and the
deadman only guards a release that never comes.  A goal driven beyond what the robot can do is held at the edge
(``Reach``) and ``Drive.note`` says so.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from arph.bus.limits import GOAL_BOUND_M
from arph.cli.keyboard import RELEASED
from arph.sim.arm import Arm
from arph.sim.mobile import MobileArm, to_world
from arph.sim.workspace import random_configurations

SPEEDS = (0.01, 0.02, 0.05, 0.1, 0.2)  # m/s, the speed steps
START_SPEED = 2  # index into SPEEDS: 5 cm/s
DEADMAN_S = 0.15  # the goal stops at most this long after the last key (repeat) ...
MIN_DEADMAN_S = 0.05  # ... and at least this long (a repeat read late by a busy terminal is not a stop)
RELEASE_GUARD_S = 0.7  # a terminal that reports releases: the goal moves until the release, or this long at most
# after the last key event (longer than a keyboard's repeat delay: a held key does not pause before it repeats)
REPEATS = 3  # ... a held key's deadman: this many of its longest recent repeat intervals
KEPT_REPEATS = 4  # the repeat intervals that count
FLOOR_M = 0.02  # a mobile arm's gripper stays this high above the floor
SAMPLES = 20000  # random postures whose end effectors bound a spatial arm's reach
EDGE = "held at the edge of reach"

# Key tokens (``arph.cli.keyboard.keys_of``) -> a direction in the driving frame: forward, left, up.
MOVES = {
    "up": (1, 0, 0), "w": (1, 0, 0), "down": (-1, 0, 0), "s": (-1, 0, 0),
    "left": (0, 1, 0), "a": (0, 1, 0), "right": (0, -1, 0), "d": (0, -1, 0),
    "r": (0, 0, 1), "pgup": (0, 0, 1), "f": (0, 0, -1), "pgdn": (0, 0, -1),
}  # fmt: skip
FASTER, SLOWER = ("+", "="), ("-", "_")
@dataclass(frozen=True)
class Reach:
    """Where the goal may go: a ball about the arm's shoulder (fixed arms), or, for a mobile arm whose base
    drives anywhere, the floor plan within the goal bound and the heights the arm reaches from its deck."""

    dim: int
    centre: np.ndarray | None = None  # fixed arm: the ball's centre and radius
    radius: float = 0.0
    low: float = 0.0  # mobile arm: the heights the gripper can be at
    high: float = 0.0

    def hold(self, goal: np.ndarray) -> tuple[np.ndarray, bool]:
        """``goal`` brought within reach, and whether it had to be."""
        if self.centre is None:
            out = goal.copy()
            out[2] = min(max(out[2], self.low), self.high)
            far = math.hypot(out[0], out[1])
            if far > GOAL_BOUND_M:
                out[:2] *= GOAL_BOUND_M / far
        else:
            off = goal - self.centre
            far = float(np.linalg.norm(off))
            out = self.centre + off * (self.radius / far) if far > self.radius else goal.copy()
        return out, not np.allclose(out, goal, rtol=0, atol=1e-12)


def reach_of(arm: Arm, body: MobileArm | None) -> Reach:
    """The ``Reach`` of a robot, from its model: a planar chain's reach is its links' length; a spatial arm's is
    bounded by many random postures' end effectors (deterministic: a fixed seed)."""
    if arm.dim == 2:
        return Reach(2, np.asarray(arm.points(arm.zero())[0], dtype=float), 0.98 * arm.reach())
    q = random_configurations(arm, {}, SAMPLES, np.random.default_rng(0))
    ee = arm.fk(q)
    if body is not None:
        z = ee[:, 2] + body.mount[2]
        return Reach(3, low=max(FLOOR_M, float(z.min())), high=0.98 * float(z.max()))
    centre = np.asarray(arm.points(arm.zero())[1], dtype=float)  # the first joint's origin (the column's top)
    return Reach(3, centre, 0.98 * float(np.linalg.norm(ee - centre, axis=1).max()))


def heading_of(base: Sequence[float] | None) -> float:
    return 0.0 if base is None else float(base[2])


class Drive:
    """The goal the keys drive.  ``start`` anchors it at the gripper; ``press`` takes one key token at ``now``;
    ``advance`` moves the goal up to ``now`` (the caller sends it as a ``follow`` goal when it changed)."""

    def __init__(self, reach: Reach, mobile: bool = False, speed: int = START_SPEED):
        self.reach, self.mobile, self.speed_index = reach, mobile, speed
        self.frame = "world"
        self.goal: np.ndarray | None = None
        self.home: np.ndarray | None = None  # where driving began: in the platform frame for a mobile arm
        self.motion: np.ndarray | None = None  # the moving key's direction in its frame (forward, left, up)
        self.homing = False
        self.last_key: float | None = None
        self.repeats: list[float] = []  # the held key's last few repeat intervals (s)
        self.releases = False  # has the terminal reported a key's release?
        self.t = 0.0  # the goal is where it is at this instant
        self.note = ""  # what the display says about the goal (held at the edge, ...)

    @property
    def speed(self) -> float:
        return SPEEDS[self.speed_index]

    @property
    def dim(self) -> int:
        return self.reach.dim

    def start(self, ee: Sequence[float], base: Sequence[float] | None, now: float) -> None:
        """Anchor the goal at the gripper (a new episode), where ``h`` comes back to."""
        self.goal, self.t = self.reach.hold(np.array(ee, dtype=float))[0], now
        self.home = self._platform(self.goal, base) if self.mobile else self.goal.copy()
        self.motion, self.homing, self.last_key, self.note = None, False, None, ""

    def press(self, key: str, now: float, ee: Sequence[float], base: Sequence[float] | None = None) -> bool:
        """One key at ``now``: True for ``q`` (leave).  Keys that mean nothing here are ignored."""
        if self.goal is None:
            return key == "q"
        self.advance(now, base)
        if key == "q":
            return True
        if key.startswith(RELEASED) and key[1:] in MOVES:
            self.releases = True
            if self.motion is not None and np.array_equal(np.array(MOVES[key[1:]], dtype=float), self.motion):
                self.motion, self.last_key = None, None  # released: the goal stays where it is now
            return False
        if key in MOVES and (self.dim == 3 or MOVES[key][2] == 0):
            direction = np.array(MOVES[key], dtype=float)
            repeat = self.moving(now) and self.motion is not None and np.array_equal(direction, self.motion)
            self.repeats = ([*self.repeats, now - self.last_key] if repeat else [])[-KEPT_REPEATS:]
            self.motion, self.homing, self.last_key = direction, False, now
            if self.note == "home":
                self.note = ""
        elif key in FASTER:
            self.speed_index = min(self.speed_index + 1, len(SPEEDS) - 1)
        elif key in SLOWER:
            self.speed_index = max(self.speed_index - 1, 0)
        elif key == "space":
            self.goal, self.motion, self.homing, self.last_key = self.reach.hold(np.array(ee, dtype=float))[0], None, False, None
            self.note = "holding where the gripper is"
        elif key == "h":
            self.motion, self.homing, self.note = None, True, "going home"
        elif key == "t" and self.mobile:
            self.motion, self.last_key = None, None
            self.frame = "platform" if self.frame == "world" else "world"
        return False

    @property
    def deadman(self) -> float:
        """How long after the last key the goal stops: a few repeat intervals of a key that repeats, else the most;
        where releases are reported, only a guard against one that never comes."""
        if self.releases:
            return RELEASE_GUARD_S
        if not self.repeats:
            return DEADMAN_S
        return min(max(REPEATS * max(self.repeats), MIN_DEADMAN_S), DEADMAN_S)

    def moving(self, now: float) -> bool:
        """Is the goal moving at ``now`` (a key held within the deadman, or going home)?"""
        held = self.motion is not None and self.last_key is not None and now - self.last_key <= self.deadman
        return held or self.homing

    def advance(self, now: float, base: Sequence[float] | None = None) -> bool:
        """Move the goal to where it is at ``now``; True when it moved."""
        if self.goal is None or now <= self.t:
            return False
        before, start = self.goal.copy(), self.t
        self.t = now
        if self.homing and self.home is not None:
            target = to_world(self.home, np.asarray(base, dtype=float)) if self.mobile else self.home
            gap = target - self.goal
            far = float(np.linalg.norm(gap))
            step = self.speed * (now - start)
            self.goal = target.copy() if far <= step else self.goal + gap * (step / far)
            if far <= step:
                self.homing, self.note = False, "home"
        elif self.motion is not None and self.last_key is not None:
            end = min(now, self.last_key + self.deadman)
            if end > start:
                self.goal = self.goal + self._world(self.motion, base) * self.speed * (end - start)
        if np.array_equal(before, self.goal):
            return False
        self.goal, held = self.reach.hold(self.goal)
        if held:
            self.note = EDGE
        elif self.note != "home":
            self.note = "going home" if self.homing else ""
        return not np.array_equal(before, self.goal)

    def _world(self, direction: np.ndarray, base: Sequence[float] | None) -> np.ndarray:
        """A (forward, left, up) direction as a world vector: forward is +y on the world's top view (x right,
        y up) and the platform's heading in the platform frame."""
        if self.frame == "platform":
            h = heading_of(base)
            forward, left = np.array([math.cos(h), math.sin(h)]), np.array([-math.sin(h), math.cos(h)])
        else:
            forward, left = np.array([0.0, 1.0]), np.array([-1.0, 0.0])
        flat = direction[0] * forward + direction[1] * left
        return flat if self.dim == 2 else np.array([flat[0], flat[1], direction[2]])

    def _platform(self, p: np.ndarray, base: Sequence[float] | None) -> np.ndarray:
        """A world point in the platform frame (the inverse of ``to_world``)."""
        b = np.zeros(3) if base is None else np.asarray(base, dtype=float)
        c, s = math.cos(b[2]), math.sin(b[2])
        dx, dy = p[0] - b[0], p[1] - b[1]
        return np.array([c * dx + s * dy, -s * dx + c * dy, p[2]])
