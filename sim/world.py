"""The simulated robot's state and faults, advanced tick by tick: pure, no bus, no clock.

The simulator process owns one ``World``; the batch harness uses the same
``sim.joints.advance`` underneath, so joints move identically in both.  Faults act on
the robot, never on the agents: ``locked`` (motor dead, driven to its angle then
held), ``noisy`` (random motion added to what is commanded), ``encoder`` (the
blackboard keeps reporting the value the encoder had when it died).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from arph.bus.limits import GOAL_BOUND_M, MAX_NOISE_DEG, check_goal, check_orientation
from arph.sim import pose
from arph.sim.arm import Arm
from arph.sim.belt import ranges, true_ranges
from arph.sim.contact import Room
from arph.sim.joints import advance
from arph.sim.mobile import MobileArm
from arph.sim.scene import Scene

FAULTS = ("none", "locked", "noisy", "encoder")


@dataclass
class JointFault:
    kind: str = "none"
    q: float | None = None  # locked: target angle (rad); encoder: the frozen reading
    amp: float = 0.0  # noisy: amplitude of the added motion, rad per tick

    def describe(self) -> dict:
        out: dict = {"kind": self.kind}
        if self.kind in ("locked", "encoder") and self.q is not None:
            out["deg"] = round(float(np.degrees(self.q)), 3)
        if self.kind == "noisy":
            out["amp_deg"] = round(float(np.degrees(self.amp)), 3)
        return out


def posable(arm: Arm, body: MobileArm | None) -> bool:
    """Whether the arm's goals may be poses (and its gripper's orientation is published): a fixed-base spatial arm."""
    return arm.dim == 3 and body is None


class World:
    """The arm's joints, their faults and the goal; with ``body`` (a mobile manipulator) also the
    base, driven by (v, w) commands under the base's speed and acceleration limits, in ``scene`` (default the
    empty room: its floor), where the contact rule stops what would run into something (``sim/contact.py``);
    ``base``: where the platform starts (default its home)."""

    def __init__(self, arm: Arm, dt: float, q: np.ndarray | None = None, seed: int = 0, body: MobileArm | None = None,
                 scene: Scene | None = None, base: np.ndarray | None = None):  # fmt: skip
        self.arm = arm
        self.dt = dt
        self.body = body
        self._fk_one = arm.forward_model() if body is None and arm.dim == 2 else None  # planar: floats
        home_q, self.base = body.home() if body is not None else (arm.zero(), None)
        if body is not None and base is not None:
            self.base = np.array(base, dtype=float)
        self.vw = np.zeros(2)  # the base's (v, w) now
        self.q = home_q if q is None else arm.clip(np.asarray(q, dtype=float))
        self.faults = [JointFault() for _ in range(arm.n)]
        self.goal: np.ndarray | None = None
        self.goal_quat: np.ndarray | None = None  # a pose goal's orientation (w, x, y, z)
        self.posable = posable(arm, body)
        self.goal_seq = 0
        self.goal_since = 0
        self.tick = 0
        self._rng = np.random.default_rng(seed)
        self._belt_rng = np.random.default_rng([seed, 1])  # its own stream: reading the belt changes no fault's noise
        self._belt_at: tuple[np.ndarray, np.ndarray] | None = None  # the base pose the belt last saw, its true ranges
        self.room = Room(body, scene or Scene("empty")) if body is not None else None
        self.clear = None if self.room is None else self.room.clearance(self.q, self.base)
        self.collisions = 0  # contacts stopped (a run of ticks pushing into one counts once)
        self.least = self.least_clearance()  # the least clearance since the start (m)
        self._touching = False
        self._faulted()

    def set_fault(self, joint: int, kind: str, q: float | None = None, amp: float = 0.0) -> None:
        """Inject (or with ``none`` repair) a fault; a lock without an angle holds where it is."""
        if kind not in FAULTS:
            raise ValueError(f"unknown fault {kind!r}; valid: {', '.join(FAULTS)}")
        if kind in ("locked", "encoder"):  # an angle the joint can have (an encoder reads within its range too)
            q = float(self.q[joint]) if q is None else float(np.clip(q, self.arm.lower[joint], self.arm.upper[joint]))
        else:
            q = None
        amp = float(np.clip(amp, 0.0, math.radians(MAX_NOISE_DEG))) if kind == "noisy" else 0.0
        self.faults[joint] = JointFault(kind, q, amp)
        self._faulted()

    def _faulted(self) -> None:
        """The fault table as the arrays a tick needs, rebuilt only when a fault changes (not every tick)."""
        f = self.faults
        locked = np.array([x.kind == "locked" for x in f])
        self._locked = locked if locked.any() else None
        self._locked_at = np.array([x.q if x.kind == "locked" else 0.0 for x in f])
        amp = np.array([x.amp for x in f])
        self._amp = amp if amp.any() else None
        dead = np.array([x.kind == "encoder" for x in f])
        self._dead = dead if dead.any() else None
        self._reading = np.array([x.q if x.kind == "encoder" else 0.0 for x in f])

    def set_goal(self, p: np.ndarray, follow: bool = False, quat: np.ndarray | None = None) -> None:
        """Adopt a goal from the next tick on; every goal gets a new sequence number, except a
        ``follow`` goal (a trajectory's next point), which moves the goal of the episode in effect.
        ``quat``: a pose goal's orientation (a unit quaternion, fixed-base spatial arms)."""
        self.goal = np.asarray(p, dtype=float)
        self.goal_quat = None if quat is None or not len(quat) else np.asarray(quat, dtype=float)
        if not follow or self.goal_seq == 0:
            self.goal_seq += 1
            self.goal_since = self.tick

    def step(self, dq: np.ndarray, vw: np.ndarray | None = None) -> None:
        """One tick: joint steps ``dq``; for a mobile arm the base's commanded (v, w) (None: stop,
        the deadman, within the acceleration limits)."""
        noise = None if self._amp is None else self._rng.uniform(-1, 1, self.arm.n) * self._amp
        q = advance(self.arm, self.q, dq, self.dt, self._locked, self._locked_at, noise)
        if self.body is not None:
            v, w = (0.0, 0.0) if vw is None else vw
            v, w = self.body.limit(v, w, self.vw[0], self.vw[1], self.dt)
            self.vw = np.array([v, w], dtype=float)
            base = self.body.drive(self.base, np.float64(v), np.float64(w), self.dt)
            self.room.focus(self.base)
            q, base, contact, self.clear = self.room.step(self.clear, self.q, self.base, q, base)
            if contact.base:
                self.vw = np.zeros(2)  # stopped against it
            touching = bool(contact.any)
            self.collisions += touching and not self._touching
            self._touching = touching
            self.base = base
            self.least = min(self.least, self.least_clearance())
        self.q = q
        self.tick += 1

    def encoders(self) -> np.ndarray:
        """What the blackboard reports: the true angle, except where the encoder is dead (a new array)."""
        return self.q.copy() if self._dead is None else np.where(self._dead, self._reading, self.q)

    def ee(self) -> np.ndarray:
        return self.arm.fk(self.q) if self.body is None else self.body.fk(self.q, self.base)

    def reading(self) -> tuple[list[float], list[float], list[float]]:
        """``encoders()``, ``ee()`` and ``orientation()`` as lists of floats, for a tick's messages: a planar arm's
        end effector by its ``fk_one`` (the same values as ``fk``, without numpy's cost per call on one
        configuration), a posable arm's position and orientation from one forward kinematics."""
        q = self.q.tolist()
        enc = q if self._dead is None else self.encoders().tolist()
        if self._fk_one is not None:
            return enc, list(self._fk_one(q)), []
        if self.posable:
            at, rot = self.arm.frame(self.q)
            return enc, at.tolist(), pose.quat_from_matrix(rot).tolist()
        return enc, self.ee().tolist(), []

    def clearance(self) -> float | None:
        """Metres between the arm and everything else (mobile arms; negative: in contact)."""
        return None if self.clear is None else float(self.clear.arm)

    def base_clearance(self) -> float | None:
        return None if self.clear is None else float(self.clear.base)

    def least_clearance(self) -> float:
        """The arm's or the platform's clearance now, whichever is less (m; inf for a fixed-base arm)."""
        return math.inf if self.clear is None else float(min(self.clear.arm, self.clear.base))

    def belt(self) -> list[float]:
        """The belt's readings now (mobile arms; empty otherwise)."""
        if self.room is None:
            return []
        if self._belt_at is None or not np.array_equal(self._belt_at[0], self.base):  # a still base sees the same
            self.room.focus(self.base)
            self._belt_at = (self.base.copy(), true_ranges(self.body.belt, self.room.belt_scene, self.base))
        return ranges(self.body.belt, self.room.belt_scene, self.base, self._belt_rng, self._belt_at[1])[0].tolist()

    def goal_orientation(self) -> list[float]:
        """A pose goal's orientation as a list (empty for a position goal)."""
        return [] if self.goal_quat is None else self.goal_quat.tolist()

    def angle(self) -> float | None:
        """A pose goal's orientation error (rad); None for a position goal."""
        if self.goal_quat is None:
            return None
        return float(pose.errors(self.arm.pose(self.q), np.r_[self.goal, self.goal_quat])[1])

    def beyond_reach(self) -> float:
        """How far the goal lies beyond the arm's reach (m): a mobile base can close it, a fixed arm cannot."""
        if self.goal is None:
            return 0.0
        if self.body is None:
            return max(0.0, float(np.linalg.norm(self.goal)) - self.arm.reach())
        return self.body.beyond_reach(self.q, self.base, self.goal)

    def distance(self) -> float | None:
        return None if self.goal is None else float(np.linalg.norm(self.ee() - self.goal))

    def fault_table(self) -> dict[str, dict]:
        return {self.arm.joints[j]: f.describe() for j, f in enumerate(self.faults) if f.kind != "none"}

    def resume(self, state: Resume) -> None:
        """Take up a checked saved state (after a restart): joints, faults, base, goal."""
        if state.q is not None:
            self.q = self.arm.clip(np.array(state.q, dtype=float))
        for name, (kind, q, amp) in state.faults.items():
            self.set_fault(self.arm.index(name), kind, q, amp)
        self.tick = state.tick
        if state.base is not None and self.base is not None:
            self.base = np.array(state.base, dtype=float)
        if self.room is not None:  # a pose in contact is taken as it is: the contact rule lets it move only out of it
            self.clear = self.room.clearance(self.q, self.base)
            self.least = self.least_clearance()
        if state.goal is not None:
            self.goal = np.array(state.goal, dtype=float)
            self.goal_quat = None if state.goal_quat is None else np.array(state.goal_quat, dtype=float)
            self.goal_seq = state.goal_seq
            self.goal_since = self.tick


MAX_RESUME_TICK = 2**62  # far beyond any run, far from int64's end: the ticks after it stay int64
MAX_GOAL_SEQ = 2**62


@dataclass(frozen=True)
class Resume:
    """What a restarted simulator takes up: the supervisor's copy of the world, checked before it is used,
    so a value that killed the last process (or a forged heartbeat's) cannot kill the next one."""

    q: tuple[float, ...] | None = None
    tick: int = 0
    goal: tuple[float, ...] | None = None
    goal_seq: int = 1
    base: tuple[float, ...] | None = None
    faults: dict[str, tuple[str, float | None, float]] = field(default_factory=dict)
    goal_quat: tuple[float, ...] | None = None

    @staticmethod
    def checked(arm: Arm, body: MobileArm | None, raw: Any, goal_bound: float = GOAL_BOUND_M) -> Resume:
        """``raw`` (a JSON object) as a Resume for this robot; ValueError names the first field that does not fit."""
        if not isinstance(raw, dict):
            raise ValueError("the saved state is not a map")
        q = raw.get("q")
        if q is not None:
            q = tuple(_finite_list(q, arm.n, "q"))
        tick = _count(raw.get("tick", 0), "tick", MAX_RESUME_TICK)
        goal = raw.get("goal")
        if goal is not None:
            dim = arm.dim if body is None else 3
            goal = tuple(check_goal(goal if isinstance(goal, list | tuple) else [goal], dim, goal_bound))
        quat = raw.get("goal_quat")
        if quat is not None:
            if goal is None or body is not None:
                raise ValueError("saved goal_quat without a goal of a fixed-base arm")
            quat = tuple(check_orientation(_finite_list(quat, 4, "goal_quat"), posable(arm, body)))
        base = raw.get("base")
        if base is not None and body is not None:
            base = tuple(_finite_list(base, 3, "base"))
            if math.hypot(base[0], base[1]) > goal_bound:
                raise ValueError(f"saved base {math.hypot(base[0], base[1]):.3g} m away is beyond the goal bound")
        faults = {}
        for name, f in (raw.get("faults") or {}).items():
            arm.index(name)
            if not isinstance(f, dict) or f.get("kind") not in FAULTS:
                raise ValueError(f"saved fault of {name} is not a fault")
            fq, amp = f.get("q"), f.get("amp", 0.0)
            fq = None if fq is None else _finite_list([fq], 1, f"fault q of {name}")[0]
            amp = _finite_list([amp], 1, f"fault amp of {name}")[0]
            faults[str(name)] = (str(f["kind"]), fq, amp)
        seq = _count(raw.get("goal_seq", 1), "goal_seq", MAX_GOAL_SEQ)
        return Resume(q, tick, goal, max(seq, 1), base if body is not None else None, faults, quat)

    def without_goal(self) -> Resume:
        return Resume(self.q, self.tick, None, self.goal_seq, self.base, self.faults)

    def as_json(self) -> dict:
        faults = {j: {"kind": k, "q": q, "amp": amp} for j, (k, q, amp) in self.faults.items()}
        return {"q": self.q, "tick": self.tick, "goal": self.goal, "goal_seq": self.goal_seq, "base": self.base,
                "faults": faults, "goal_quat": self.goal_quat}  # fmt: skip


def _finite_list(value: Any, n: int, what: str) -> list[float]:
    if not isinstance(value, list | tuple) or len(value) != n:
        raise ValueError(f"saved {what} is not {n} numbers")
    if not all(isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x) for x in value):
        raise ValueError(f"saved {what} holds a value that is not a finite number")
    return [float(x) for x in value]


def _count(value: Any, what: str, most: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value <= most:
        raise ValueError(f"saved {what} is not a count in [0, {most}]")
    return value
