"""The keys of ``arph teleop`` as a moving goal: pure, the clock given (``now``), so a test drives it without a
terminal or a bus.

One set of keys moves the gripper's goal, never a joint: arrows or WASD in the horizontal plane, ``r``/``f``
(or PageUp/PageDown) up and down, ``+``/``-`` a speed step, space holds where the gripper is, ``h`` goes back
to where the gripper was when driving began, ``t`` switches between the world frame and the platform's (the
way the user sits in the wheelchair), ``q`` leaves.  A terminal gives no key-up event: the goal moves while
a key repeats and stops after the last repeat, as a real teleop's deadman does: ``DEADMAN_S`` after a first press,
and, once the key repeats, a few of its repeat intervals (the terminal's rate: a stop as quick as the keyboard
allows), never longer.  A terminal that speaks the kitty keyboard protocol (kitty, WezTerm, foot, Ghostty, ...)
reports the key's release when asked (``KEY_EVENTS``): the goal then stops where it is at the release, and the
deadman only guards a release that never comes.  A goal driven beyond what the robot can do is held at the edge
(``Reach``) and ``Drive.note`` says so.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from arph.bus.limits import GOAL_BOUND_M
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

# Key tokens (``keys_of``) -> a direction in the driving frame: forward, left, up.
MOVES = {
    "up": (1, 0, 0), "w": (1, 0, 0), "down": (-1, 0, 0), "s": (-1, 0, 0),
    "left": (0, 1, 0), "a": (0, 1, 0), "right": (0, -1, 0), "d": (0, -1, 0),
    "r": (0, 0, 1), "pgup": (0, 0, 1), "f": (0, 0, -1), "pgdn": (0, 0, -1),
}  # fmt: skip
FASTER, SLOWER = ("+", "="), ("-", "_")
RELEASED = "~"  # a key's release is its token after this ("~up")
# The kitty keyboard protocol, pushed on entry and popped on exit: escape codes for every key (1 | 8) with
# their event types (2: press, repeat, release).  A terminal that does not speak it ignores both.
KEY_EVENTS, KEY_EVENTS_OFF = "\x1b[>11u", "\x1b[<u"
ARROWS = {"A": "up", "B": "down", "C": "right", "D": "left"}
TILDE_KEYS = {"5": "pgup", "6": "pgdn"}
NAMED_CODES = {  # and the keypad's keys (the protocol's codes from 57399 on) as the keys they copy
    32: "space", 13: "enter", 9: "tab", 27: "esc", 127: "backspace",
    57412: "-", 57413: "+", 57415: "=", 57417: "left", 57418: "right", 57419: "up", 57420: "down",
    57421: "pgup", 57422: "pgdn",
}  # fmt: skip
SHIFT, CTRL, LOCKS = 1, 4, 64 | 128  # modifier bits (caps and num lock change no key here)
RELEASE_EVENT = 3


def keys_of(data: str) -> list[str]:
    """Terminal input as key tokens: an arrow's escape sequence is one token ("up"), a letter its lower case,
    Ctrl-C ``q``; a release reported by the kitty protocol the key's token after ``RELEASED``; an escape
    sequence nobody knows (or a key with Ctrl, Alt or Super held) is dropped whole, not read as letters."""
    return _tokens(data)[0]


class KeyReader:
    """``keys_of`` over a stream read in pieces: an escape sequence cut by a read waits for its end (a short
    one only: anything longer than ``PENDING`` is nobody's key)."""

    PENDING = 32

    def __init__(self) -> None:
        self.rest = ""

    def feed(self, data: str) -> list[str]:
        tokens, rest = _tokens(self.rest + data)
        self.rest = rest if len(rest) <= self.PENDING else ""
        return tokens


def _tokens(data: str) -> tuple[list[str], str]:
    """The tokens of ``data``, and an escape sequence left unfinished at its end."""
    out, i = [], 0
    while i < len(data):
        c = data[i]
        if c == "\x1b":
            j = i + 1
            if j == len(data):
                return out, data[i:]
            if data[j] in "[O":
                j += 1
                while data[i + 1] == "[" and j < len(data) and " " <= data[j] <= "?":  # parameter bytes
                    j += 1
                if j == len(data):
                    return out, data[i:]
                if "@" <= data[j] <= "~":  # the final byte
                    token = _escape(data[i + 1], data[i + 2 : j], data[j])
                    if token is not None:
                        out.append(token)
                    j += 1
            i = j  # a sequence cut short (by another escape, say) is dropped, what cut it is read
            continue
        out.append("q" if c == "\x03" else "space" if c == " " else c.lower())
        i += 1
    return out, ""


def _escape(intro: str, params: str, final: str) -> str | None:
    """One ``ESC [ params final`` (or ``ESC O final``) as a token: legacy arrows and page keys, and the kitty
    protocol's ``CSI code ; modifiers : event u`` and its arrows and page keys with modifiers and events."""
    fields = params.split(";")
    code, _, _ = fields[0].partition(":")
    mods_text, _, event_text = (fields[1] if len(fields) > 1 else "").partition(":")
    n, mods, event = _number(code), _number(mods_text or "1"), _number(event_text or "1")
    if (code and n is None) or mods is None or event is None or len(fields) > 3:
        return None
    mods -= 1
    if intro == "O":
        name = ARROWS.get(final) if params == "" else None
    elif final in ARROWS and code in ("", "1"):
        name = ARROWS[final]
    elif final == "~":
        name = TILDE_KEYS.get(code)
    elif final == "u" and n is not None:
        name = NAMED_CODES.get(n) or (chr(n).lower() if 33 <= n < 0x110000 and chr(n).isprintable() else None)
    else:
        name = None
    held = mods & ~(SHIFT | LOCKS)
    if name == "c" and held == CTRL:
        name, held = "q", 0  # Ctrl-C, which the protocol reports as a key instead of interrupting
    if name is None or held:
        return None
    return RELEASED + name if event == RELEASE_EVENT else name


def _number(text: str) -> int | None:
    """A short run of ASCII digits as its number (None otherwise: no other digits, nothing long)."""
    return int(text) if 0 < len(text) <= 9 and all("0" <= ch <= "9" for ch in text) else None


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
