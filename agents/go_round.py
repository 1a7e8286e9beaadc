"""The base agent going round what it cannot pass: the paper's deadlock wait, generalised to a room.

When the platform, approaching a goal, is held back by the keep-clear rule (``agents/clearway.py``: it wants to drive
on, and no motion toward the goal is clear) and the gripper makes no progress either, it first leaves the arm
priority for ``patience`` ticks (the arm may reach the goal from here, as over a table's edge); with the goal within the
arm's reach it then turns to face the nearest surface squarely (a corner, not the front, met a table's edge: the arm's
foot comes nearer square on) and drives up to it, and the arm has its turn again; then it goes round the
obstacle (at once where an echo close ahead stands well short of a goal that lies ahead: it is in the way), keeping it on one side at ``follow_m`` as its side sensors read it (the side the goal lies to, or the
more open one), turning away from what comes up ahead and round the obstacle's end where the side reads open.  It
leaves the obstacle once the goal is nearer than where it was stopped and the belt reads the way toward it free:
a bug algorithm, with only the belt to feel the obstacle.  Wedged (it wants to turn, and a corner against what it
would turn from leaves it no room), it backs up a little over the ground it just came over: the one motion backwards,
``back_m`` at most an approach, as the belt faces the front.  Each episode alone, vectorised over a batch.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from arph.agents.policy import StateArrays
from arph.sim.mobile import MobileArm


@dataclass(frozen=True)
class RoundParams:
    patience: int = 50  # ticks held back with the gripper making no progress before going round
    progress_m: float = 0.005  # the gripper this much nearer the goal is progress: the arm's turn goes on
    follow_m: float = 0.35  # the side sensors hold the obstacle this far while going round it ...
    gain: float = 1.5  # ... turning this many rad/s per metre off it
    front_m: float = 0.55  # an echo this close ahead: turn away from it (going round, or where the goal lies ...
    beyond_m: float = 1.0  # ... this much farther: the obstacle is in the way, not what the arm reaches over)
    ahead_deg: float = 90.0  # ... of a goal within this of the heading (one behind is turned to, not gone round for)
    lost_m: float = 1.0  # the side reads beyond this: the obstacle's end, turn round it
    free_m: float = 1.2  # the way toward the goal is free where the sensor facing it reads beyond this (or the goal)
    leave_m: float = 0.1  # ... and the goal is this much nearer than where the platform was stopped
    speed: float = 0.6  # share of the top speed going round ...
    follow_ticks: int = 1500  # ... for at most this many ticks: then the approach has its turn again
    stay_m: float = 0.15  # held back with the gripper this near the goal, the platform stays: the arm finishes
    reach_m: float = 1.0  # held back with the goal this near the arm's foot: square up to the obstacle first ...
    square_ticks: int = 800  # ... for at most this many ticks
    back_v: float = 0.05  # wedged (no room to turn): back up at this speed (m/s) ...
    back_m: float = 0.3  # ... at most this far an approach (over ground it just came over) ...
    crawl_v: float = 0.01  # ... and, the goal within ``reach_m``, wedged too where keep clear admits no more than
    crawl_w: float = 0.02  # this (m/s) and this (rad/s): creeping along a table's corner is going nowhere


class GoRound(StateArrays):
    """Per episode: ticks held back, the least gripper distance since, the side going round (0: not), the distance
    to the goal where it was stopped."""

    _fields = ("held", "least", "side", "hit", "square", "squared", "backed", "squaring", "following")

    def __init__(self, body: MobileArm, dt: float, params: RoundParams = RoundParams()):
        self.body, self.dt, self.params = body, dt, params
        a = body.belt.angles()
        self._angles = a
        self._front = np.abs(a) < np.radians(45)
        self._right, self._left = a <= -np.radians(50), a >= np.radians(50)
        self._facing_mask = np.abs(a) < np.radians(70)
        self.reset(0)

    def reset(self, batch: int) -> None:
        self.held = np.zeros(batch, dtype=int)
        self.least = np.full(batch, np.inf)
        self.side = np.zeros(batch)  # +1: round by the left (the obstacle on the right), -1: by the right
        self.hit = np.full(batch, np.inf)
        self.square = np.zeros(batch, dtype=bool)  # squaring up to what holds it back, the goal within the arm's reach
        self.squared = np.zeros(batch, dtype=bool)  # ... done once this approach: held back again, it goes round
        self.backed = np.zeros(batch)  # metres backed up squaring, this approach
        self.squaring = np.zeros(batch, dtype=int)  # ticks squaring up
        self.following = np.zeros(batch, dtype=int)  # ticks going round

    def back(self, wedged: np.ndarray) -> np.ndarray:
        """Where a wedged platform may back up: within its budget of ``back_m`` an approach."""
        return wedged & (self.backed < self.params.back_m) if len(self.backed) == len(wedged) else wedged & False

    def moved(self, backwards: np.ndarray) -> None:
        """Count ``backwards`` (m/s, <= 0) driven this tick against the budget."""
        if len(self.backed) == len(backwards):
            self.backed = self.backed - backwards * self.dt

    def step(self, belt: np.ndarray, bearing: np.ndarray, dist: np.ndarray, gap: np.ndarray, wanted: np.ndarray,
             admitted: np.ndarray, approach: np.ndarray, face: np.ndarray | None = None,
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:  # fmt: skip
        """(going round, v, w) per episode: ``belt`` (B, S) ranges, ``bearing`` of the goal off the heading (rad),
        ``dist`` of the goal from the arm's foot and ``gap`` from the gripper (m), the forward speed the approach
        ``wanted`` and the one the keep-clear rule ``admitted``, ``approach`` where the base approaches a still goal,
        ``face`` the turn that faces the nearest surface squarely (default: toward the belt's least reading)."""
        p, lim = self.params, self.body.limits
        if len(self.side) != len(belt):
            self.reset(len(belt))
        held_back = (
            approach & (wanted > 0.05 * lim.max_v) & (admitted < 0.25 * wanted) & (self.side == 0) & ~self.square
        )
        progress = gap < self.least - p.progress_m
        self.least = np.where(held_back, np.where(progress | (self.held == 0), gap, self.least), np.inf)
        self.held = np.where(held_back, np.where(progress, 1, self.held + 1), 0)
        ahead = belt[:, self._front].min(axis=1)
        # in the way only of a goal ahead: with the goal behind, the approach turns from the echo to face it
        in_way = approach & (self.side == 0) & (ahead < p.front_m) & (dist - ahead > p.beyond_m)
        in_way &= np.abs(bearing) < np.radians(p.ahead_deg)
        start = (self.held >= p.patience) | in_way
        # Held back with the goal within the arm's reach beyond the obstacle (a table's edge): first face the
        # obstacle squarely, so the platform's front, not a corner, meets it and the arm's foot comes nearest.
        square = start & ~in_way & (dist < p.reach_m) & ~self.squared
        self.square = (self.square | square) & approach & ~(start & ~square)
        self.squared = (self.squared | square) & approach
        self.squaring = np.where(self.square, self.squaring + 1, 0)
        start &= ~square & (gap > p.stay_m)  # the gripper near the goal: the platform stays, the arm's to finish
        right, left = belt[:, self._right].min(axis=1), belt[:, self._left].min(axis=1)
        # away from the nearer side's obstacle; with none beside, toward the goal's side
        sided = np.minimum(left, right) < p.lost_m
        way = np.where(sided, np.where(left >= right, 1.0, -1.0), np.where(bearing >= 0, 1.0, -1.0))
        self.side = np.where(start, way, self.side)
        self.hit = np.where(start, dist, self.hit)
        self.held = np.where(start | square, 0, self.held)

        facing = np.abs(self._angles[None] - np.clip(bearing, self._angles[0], self._angles[-1])[:, None]).argmin(
            axis=1
        )
        toward = np.take_along_axis(belt, facing[:, None], axis=1)[:, 0]
        free = (
            (np.abs(bearing) < np.radians(70)) & (toward > np.minimum(dist, p.free_m)) & (dist < self.hit - p.leave_m)
        )
        self.following = np.where(self.side != 0, self.following + 1, 0)
        self.side = np.where(free | ~approach | (self.following > p.follow_ticks), 0.0, self.side)  # or give it up
        going = self.side != 0

        if face is None:  # the nearest surface's way, as the belt reads it
            face = self._angles[np.argmin(np.where(self._facing_mask, belt, np.inf), axis=1)]
        turn = np.clip(2.0 * face, -0.8, 0.8) * lim.max_w
        square_v = np.where(np.abs(face) < np.radians(10), wanted, 0.0)
        self.backed = np.where(approach, self.backed, 0.0)  # a budget per approach
        faced = self.square & ((np.abs(face) < np.radians(10)) | (self.squaring > p.square_ticks))
        self.square &= ~faced  # square on (or out of time): the approach drives up, the arm has its turn again
        s = self.side
        wall = np.where(s > 0, right, left)
        v = np.where(ahead < p.front_m, 0.0, np.where(wall > p.lost_m, 0.5, 1.0) * p.speed * lim.max_v)
        w = np.where(ahead < p.front_m, s * 0.6 * lim.max_w,
                     np.where(wall > p.lost_m, -s * 0.5 * lim.max_w, s * np.clip(p.gain * (p.follow_m - wall), -1, 1) * lim.max_w))  # fmt: skip
        going = going | self.square
        return going, np.where(self.square, square_v, v), np.where(self.square, turn, w)
