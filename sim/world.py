"""The simulated robot's state and faults, advanced tick by tick: pure, no bus, no clock.

The simulator process owns one ``World``; the batch harness uses the same
``sim.joints.advance`` underneath, so joints move identically in both.  Faults act on
the robot, never on the agents: ``locked`` (motor dead, driven to its angle then
held), ``noisy`` (random motion added to what is commanded), ``encoder`` (the
blackboard keeps reporting the value the encoder had when it died).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from arph.sim.arm import Arm
from arph.sim.joints import advance
from arph.sim.mobile import MobileArm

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


class World:
    """The arm's joints, their faults and the goal; with ``body`` (a mobile manipulator) also the
    base, driven by (v, w) commands under the base's speed and acceleration limits."""

    def __init__(self, arm: Arm, dt: float, q: np.ndarray | None = None, seed: int = 0, body: MobileArm | None = None):
        self.arm = arm
        self.dt = dt
        self.body = body
        self._fk_one = getattr(arm.chain, "fk_one", None) if body is None else None  # planar: floats
        home_q, self.base = body.home() if body is not None else (arm.zero(), None)
        self.vw = np.zeros(2)  # the base's (v, w) now
        self.q = home_q if q is None else arm.clip(np.asarray(q, dtype=float))
        self.faults = [JointFault() for _ in range(arm.n)]
        self.goal: np.ndarray | None = None
        self.goal_seq = 0
        self.goal_since = 0
        self.tick = 0
        self._rng = np.random.default_rng(seed)
        self._faulted()

    def set_fault(self, joint: int, kind: str, q: float | None = None, amp: float = 0.0) -> None:
        """Inject (or with ``none`` repair) a fault; a lock without an angle holds where it is."""
        if kind not in FAULTS:
            raise ValueError(f"unknown fault {kind!r}; valid: {', '.join(FAULTS)}")
        if kind == "locked":
            q = float(self.q[joint]) if q is None else float(np.clip(q, self.arm.lower[joint], self.arm.upper[joint]))
        elif kind == "encoder":
            q = float(self.q[joint]) if q is None else float(q)
        else:
            q = None
        self.faults[joint] = JointFault(kind, q, amp if kind == "noisy" else 0.0)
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

    def set_goal(self, p: np.ndarray, follow: bool = False) -> None:
        """Adopt a goal from the next tick on; every goal gets a new sequence number, except a
        ``follow`` goal (a trajectory's next point), which moves the goal of the episode in effect."""
        self.goal = np.asarray(p, dtype=float)
        if not follow or self.goal_seq == 0:
            self.goal_seq += 1
            self.goal_since = self.tick

    def step(self, dq: np.ndarray, vw: np.ndarray | None = None) -> None:
        """One tick: joint steps ``dq``; for a mobile arm the base's commanded (v, w) (None: stop,
        the deadman, within the acceleration limits)."""
        noise = None if self._amp is None else self._rng.uniform(-1, 1, self.arm.n) * self._amp
        self.q = advance(self.arm, self.q, dq, self.dt, self._locked, self._locked_at, noise)
        if self.body is not None:
            v, w = (0.0, 0.0) if vw is None else vw
            v, w = self.body.limit(v, w, self.vw[0], self.vw[1], self.dt)
            self.vw = np.array([v, w], dtype=float)
            self.base = self.body.drive(self.base, np.float64(v), np.float64(w), self.dt)
        self.tick += 1

    def encoders(self) -> np.ndarray:
        """What the blackboard reports: the true angle, except where the encoder is dead (a new array)."""
        return self.q.copy() if self._dead is None else np.where(self._dead, self._reading, self.q)

    def ee(self) -> np.ndarray:
        return self.arm.fk(self.q) if self.body is None else self.body.fk(self.q, self.base)

    def reading(self) -> tuple[list[float], list[float]]:
        """``encoders()`` and ``ee()`` as lists of floats, for a tick's messages: a planar arm's end effector by
        its ``fk_one`` (the same values as ``fk``, without numpy's cost per call on one configuration)."""
        q = self.q.tolist()
        enc = q if self._dead is None else self.encoders().tolist()
        return enc, list(self._fk_one(q)) if self._fk_one is not None else self.ee().tolist()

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
