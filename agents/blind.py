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

    It knows its own motor (speed limit, range of motion) but nothing of the arm."""

    def __init__(self, arm: Arm, joint: int, dt: float, params: MsmaParams, body=None, room=None):
        self.span = float(arm.upper[joint] - arm.lower[joint])
        super().__init__(arm, joint, dt, params, body, room)

    _fields = (
        "step", "direction", "bias", "offset", "accepted", "mark", "idle", "explored", "sweep", "back", "seen", "best",
        "origin", "pos", "target", "legs",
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
        self.pos = np.full(batch, np.nan)  # where I reckon my joint stands, from a stop homed to and my steps since; nan: not homed
        self.target = np.full(batch, np.nan)  # a sweep's set-point, reckoned; nan: none (or a sweep that homes)
        self.legs = np.zeros(batch, dtype=int)  # legs of the present exploration still to go, each to a fresh set-point

    def act(self, obs: Observation) -> np.ndarray:
        p = self.params
        with np.errstate(over="ignore"):  # a gripper reported 1e308 off is infinitely far, not a warning in my log
            d = pose.distance(obs.ee, obs.goal) if pose.is_pose(obs.goal) else np.linalg.norm(obs.ee - obs.goal, axis=1)
        if obs.clearance is not None:
            d = clearance.judged(d, obs.clearance, p.clear_m)
        record = d < self.best * p.blind_cut_ratio
        self.best = np.minimum(self.best, d)
        judged = np.isfinite(self.accepted) & (self.offset != 0)
        success = judged & (d < self.accepted)
        failure = judged & ~success
        fresh = ~judged

        reward = np.where(success, np.sign(self.direction), -np.sign(self.direction))
        self.bias = np.where(judged, (1 - p.learn) * self.bias + p.learn * reward, self.bias)
        drawn = chance.uniform(p.seed, self.joint, obs.episode, obs.tick, 1) < 0.5 * (1 + self.bias)
        spread = 2.0 ** (p.spread * (2 * self._draw(obs, 4) - 1))
        self.direction = np.where(fresh, np.where(drawn, 1.0, -1.0) * spread, self.direction)
        grown = np.minimum(self.step * p.blind_grow, self.max_step)
        shrunk = np.maximum(self.step * p.blind_shrink, p.min_step)
        self.step = np.where(success, grown, np.where(failure, shrunk, self.step))
        # Success or fresh: (re)measure here and probe on; failure: go back, measure next tick.
        self.accepted = np.where(failure, np.inf, d)
        probe = np.clip(self.direction * self.step, -self.max_step, self.max_step)
        if p.blind_clean:  # homed, I know my stop: a probe into it is only as long as my joint can go, and its return exact
            probe = np.where(np.isfinite(self.pos), np.clip(self.pos + probe, self.lo, self.hi) - self.pos, probe)
        move = np.where(failure, -self.offset, probe)
        self.offset = np.where(failure, 0.0, probe)

        # Explore like a robot without encoders homes: drive my joint against one of its hard
        # stops (a full range at full speed), then back by a random share of the range: a
        # set-point uniform over my range, found with no encoder and no model.
        moved = self._goal_moved(obs)
        self.origin = np.where((self.mark == np.inf) | moved, d, self.origin)  # a descent begins here
        stuck = self._watch(d, moved, d < self.origin * p.closing, p.blind_patience)
        start = stuck & (self.sweep == 0)
        home = int(np.ceil(self.span / self.max_step))
        share = 0.5 + (self._draw(obs, 2) - 0.5) * p.blind_width  # where in my range a sweep leaves me
        back = np.floor(share * self.span / self.max_step).astype(int)
        # Homed once, I reckon where my joint stands: the next sweeps head straight for a set-point uniform over my
        # range, a third of the range on average instead of the range to the stop and half of it back.
        relaunch = (self.sweep == 0) & (self.legs > 0) & np.isfinite(self.pos) & ~start  # a leg ended, no record met
        self.legs = np.where(start, p.blind_legs - 1, np.where(relaunch, self.legs - 1, self.legs))
        direct = (start & np.isfinite(self.pos) & p.blind_reckon) | relaunch
        start_leg = start | relaunch
        target = self.lo + share * self.span
        if p.blind_flip:  # stuck against a stop: set off for the far half of my range
            share = (self.pos - self.lo) / self.span
            u = self._draw(obs, 2)
            target = np.where(share > 1 - p.blind_flip, self.lo + 0.5 * u * self.span,
                              np.where(share < p.blind_flip, self.hi - 0.5 * u * self.span, target))
        away = np.where(direct, np.abs(target - self.pos), 0.0)  # (nan where not homed: not cast)
        aim_ticks = np.maximum(np.ceil(away / self.max_step), 1).astype(int)
        self.sweep = np.where(start_leg, np.where(direct, aim_ticks, home + back), self.sweep)
        self.back = np.where(start_leg, np.where(direct, 0, back), self.back)
        self.target = np.where(direct, target, np.where(start, np.nan, self.target))
        self.explored = self.explored + start
        cut = record & ~start_leg & (self.sweep > 0) & ((self.sweep <= self.back) | p.blind_cut_home)  # a sweep nearer the goal than ever ends with this tick
        self.sweep = np.where(cut, 1, self.sweep)
        self.legs = np.where(cut, 0, self.legs)
        sweeping = self.sweep > 0
        toward = chance.sign(p.seed, self.joint, obs.episode, self.explored, 3)
        move = np.where(sweeping, np.where(self.sweep > self.back, toward, -toward) * self.max_step, move)
        aim = sweeping & np.isfinite(self.target)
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
