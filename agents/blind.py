"""The blind joint agent: MSMA with external localisation only (the rule, ``agents/msma.py``).

It sees the measured end effector (its pose, for a pose goal) and the goal, nothing of the arm: it probes its own joint, keeps what
brought the end effector closer, returns from what did not, and explores by sweeping its range.  In a room it also sees how clear
of everything the arm is, as the simulator measures it (``Observation.clearance``), and nothing else of the room: a probe that
brought the arm within the margin, or deeper within it, failed, as one that took the gripper away from the goal did, and a sweep
that brought it there steps back and ends (``agents/clearance.py``)."""

from __future__ import annotations

import numpy as np

from arph.agents import chance, clearance
from arph.agents.msma import JointAgent, MsmaParams
from arph.agents.policy import Observation
from arph.sim import pose
from arph.sim.arm import Arm


class BlindJointAgent(JointAgent):
    """Sees only the measured end effector; probes, keeps what helped, returns from what did not.

    It knows its own motor (speed limit, range of motion) but nothing of the arm; once it has homed
    against a stop, it knows where its joint stands from the steps it commanded since."""

    def __init__(self, arm: Arm, joint: int, dt: float, params: MsmaParams, body=None, room=None):
        self.span = float(arm.upper[joint] - arm.lower[joint])
        super().__init__(arm, joint, dt, params, body, room)

    _fields = (
        "step", "direction", "bias", "offset", "accepted", "mark", "idle", "explored", "sweep", "back", "seen", "best",
        "origin", "pos", "target", "floor", "missed",
    )  # fmt: skip

    def reset(self, batch: int) -> None:
        self.step = np.full(batch, self.params.step0 * self.max_step)
        self.direction = np.zeros(batch)
        self.bias = np.zeros(batch)  # learnt preference for +1 (>0) or -1 (<0)
        self.offset = np.zeros(batch)  # my probe: where my joint stands relative to the accepted point
        self.accepted = np.full(batch, np.inf)  # inf: measure afresh this tick
        self.mark = np.full(batch, np.inf)
        self.idle = np.zeros(batch, dtype=int)
        self.explored = np.zeros(batch, dtype=int)
        self.sweep = np.zeros(batch, dtype=int)  # ticks of exploration sweep left ...
        self.back = np.zeros(batch, dtype=int)  # ... of which the last ones come back from the stop
        self.seen = np.zeros((batch, 0))
        self.best = np.full(batch, np.inf)  # the least distance seen this episode
        self.origin = np.full(batch, np.inf)  # the distance where the present descent began
        self.pos = np.full(batch, np.nan)  # my joint as I reckon it, from the stop I homed to and my steps since; nan: not homed
        self.target = np.full(batch, np.nan)  # a reckoned sweep's set-point; nan: none (or a sweep that homes)
        self.floor = np.full(batch, np.inf)  # the distance a failed probe was judged against, till its return is measured
        self.missed = np.zeros(batch)  # how often lately a return did not come back to that distance

    def act(self, obs: Observation) -> np.ndarray:
        p = self.params
        with np.errstate(over="ignore"):  # a gripper reported 1e308 off is infinitely far, not a warning in my log
            d = pose.distance(obs.ee, obs.goal) if pose.is_pose(obs.goal) else np.linalg.norm(obs.ee - obs.goal, axis=1)
        if obs.clearance is not None:
            d = clearance.judged(d, obs.clearance, p.clear_m)
        record = d < self.best
        self.best = np.minimum(self.best, d)
        judged = np.isfinite(self.accepted) & (self.offset != 0)
        success = judged & (d < self.accepted)
        failure = judged & ~success
        fresh = ~judged

        reward = np.where(success, np.sign(self.direction), -np.sign(self.direction))
        self.bias = np.where(judged, (1 - p.learn) * self.bias + p.learn * reward, self.bias)
        drawn = chance.uniform(p.seed, self.joint, obs.episode, obs.tick, 1) < 0.5 * (1 + self.bias)
        exponent = p.spread * (2 * self._draw(obs, 4) - 1)
        spread = np.ones_like(exponent)
        rows = np.flatnonzero(fresh)
        # C's pow, as the scalar twin's ``**``: numpy's vectorised power differs from it by an ulp on AVX-512 CPUs
        spread[rows] = [2.0**e for e in exponent[rows].tolist()]
        self.direction = np.where(fresh, np.where(drawn, 1.0, -1.0) * spread, self.direction)
        grown = np.minimum(self.step * p.blind_grow, self.max_step)
        shrunk = np.maximum(self.step * p.blind_shrink, p.min_step)
        self.step = np.where(success, grown, np.where(failure, shrunk, self.step))
        # Success or fresh: (re)measure here and probe on; failure: go back, measure next tick.
        # A return measured off the distance its probe set out from: some joint's probe ran into its stop and came
        # back by more than it went (the team shares the distance and returns as one, so every agent sees it).
        returned = np.isfinite(self.floor)
        with np.errstate(invalid="ignore"):  # inf - inf: no return to judge (nan compares False)
            miss = np.abs(d - self.floor) > 1e-9 * self.floor
        self.missed = np.where(returned, (1 - p.wall_learn) * self.missed + p.wall_learn * miss, self.missed)
        self.floor = np.where(failure, self.accepted, np.inf)
        self.accepted = np.where(failure, np.inf, d)
        probe = np.clip(self.direction * self.step, -self.max_step, self.max_step)
        move = np.where(failure, -self.offset, probe)
        self.offset = np.where(failure, 0.0, probe)

        # Explore like a robot without encoders homes: drive my joint against one of its hard
        # stops (a full range at full speed), then back by a random share of the range: a
        # set-point uniform over my range, found with no encoder and no model.  Homed once, I
        # know where my joint stands from my own steps since (dead reckoning: I know my stops and
        # what I commanded), so a later sweep heads straight for its set-point, a third of my range
        # on average rather than the whole of it to the stop and half of it back.
        moved = self._goal_moved(obs)
        self.origin = np.where((self.mark == np.inf) | moved, d, self.origin)  # a descent begins here
        # Wandering along a stop, the team's step never collapses: the crawl's wait is then the blind patience's.
        stuck = self._watch(d, moved, d < self.origin * p.closing, p.blind_patience, self.missed > p.wall)
        start = stuck & (self.sweep == 0)
        home = int(np.ceil(self.span / self.max_step))
        share = self._draw(obs, 2)  # where in my range the sweep leaves my joint
        back = np.floor(share * self.span / self.max_step).astype(int)
        direct = start & np.isfinite(self.pos) & p.blind_reckon
        target = self.lo + share * self.span
        away = np.where(direct, np.abs(target - self.pos), 0.0)  # (nan where not homed, and not cast)
        straight = np.maximum(np.ceil(away / self.max_step), 1).astype(int)  # ticks to the set-point, reckoned
        self.sweep = np.where(start, np.where(direct, straight, home + back), self.sweep)
        self.back = np.where(start & ~direct, back, np.where(direct, 0, self.back))
        self.target = np.where(direct, target, np.where(start, np.nan, self.target))
        self.explored = self.explored + start
        cut = record & ~start & (self.sweep > 0)  # a sweep nearer the goal than ever ends with this tick
        self.sweep = np.where(cut, 1, self.sweep)
        sweeping = self.sweep > 0
        toward = chance.sign(p.seed, self.joint, obs.episode, self.explored, 3)
        aim = sweeping & np.isfinite(self.target)
        if aim.any():  # a reckoned sweep heads one way, to its set-point (toward: that way, for a step back in a room)
            toward = np.where(aim, np.where(self.target > self.pos, 1.0, -1.0), toward)
        move = np.where(sweeping, np.where(self.sweep > self.back, toward, -toward) * self.max_step, move)
        if aim.any():
            move = np.where(aim, np.clip(self.target - self.pos, -self.max_step, self.max_step), move)
        homed = sweeping & ~aim & (self.sweep == self.back + 1)  # this tick's step is the last toward my stop
        if obs.clearance is not None:
            move = self._step_back(clearance.within(d) & ~start & sweeping, toward, move)
        self.sweep = np.maximum(self.sweep - 1, 0)
        ended = sweeping & (self.sweep == 0)
        # After a sweep: start afresh from wherever the arm now is.
        self.idle = np.where(sweeping, 0, self.idle)
        self.mark = np.where(ended, np.inf, self.mark)
        self.target = np.where(ended, np.nan, self.target)
        self.step = np.where(ended, p.step0 * self.max_step, self.step)

        hold = d <= p.hold_m
        move = np.where(hold, 0.0, move)
        self.offset = np.where(hold | sweeping, 0.0, self.offset)
        self.accepted = np.where(hold | sweeping, np.inf, self.accepted)
        self.floor = np.where(hold | sweeping, np.inf, self.floor)
        self.missed = np.where(ended, 0.0, self.missed)
        self.pos = np.clip(self.pos + move, self.lo, self.hi)  # nan (not homed) stays nan
        homed &= move == toward * self.max_step  # (not where a sweep in a room stepped back instead)
        self.pos = np.where(homed, np.where(toward > 0, self.hi, self.lo), self.pos)
        return move

    def _step_back(self, breach: np.ndarray, toward: np.ndarray, move: np.ndarray) -> np.ndarray:
        """Where a sweep's last step (toward its stop while more than ``back`` ticks were left, then back) brought the
        arm within the margin: this tick undoes it and is the sweep's last."""
        if not breach.any():
            return move
        last = np.where(self.sweep >= self.back, toward, -toward)
        self.sweep = np.where(breach, 1, self.sweep)
        return np.where(breach, -last * self.max_step, move)
