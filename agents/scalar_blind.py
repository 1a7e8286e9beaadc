"""MSMA's blind joint agent for one episode, in plain Python floats: a blind agent process's fast path.

``BlindJointAgent`` (``agents/blind.py``) is written once for a batch of B episodes in numpy; inside an agent
process B = 1, where numpy's cost per call is most of a tick and its import a third of the process's memory.
This is the same rule, line for line, on floats, for an arm on a fixed base and a position goal (the end
effector's distance: its squares summed in order, then the root, as ``np.linalg.norm`` along a row of 2 or 3
sums them), so bit for bit the batch agent's steps: each operation one IEEE operation in the same order, each
random draw ``chance``'s (``agents/chance_one.py``).  ``tests/test_scalar_agent.py`` runs the two side by side,
so a change to the rule in ``blind.py`` that is not made here too fails there.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from arph.agents import chance_one
from arph.agents.params import MsmaParams
from arph.agents.scalar import INF, NAN, _clip, _sign


class ScalarBlindAgent:
    """The state and rule of a ``BlindJointAgent`` for a batch of one, as floats."""

    def __init__(self, arm, joint: int, dt: float, params: MsmaParams):
        """The agent of ``joint`` of a fixed-base ``arm`` (an ``Arm`` or a ``PlanarModel``): it reads its own motor's
        speed and range, as floats, and nothing else of the arm."""
        self.joint, self.params = joint, params
        self.max_step = float(arm.max_speed[joint] * dt)  # JointAgent.max_step
        self.lo, self.hi = float(arm.lower[joint]), float(arm.upper[joint])
        self.span = float(arm.upper[joint] - arm.lower[joint])
        self.collapsed_below = params.collapse * self.max_step
        self.reset()

    @staticmethod
    def covers(agent: object) -> bool:
        """Whether ``agent`` is one this twin follows: a fixed-base blind joint agent (not a wrist's)."""
        from arph.agents.blind import BlindJointAgent  # numpy's: only where a batch agent exists already

        return type(agent) is BlindJointAgent and agent.body is None and agent.room is None

    @classmethod
    def of(cls, agent) -> ScalarBlindAgent:
        if not cls.covers(agent):
            raise TypeError("the blind scalar path covers the fixed-base blind agent only")
        return cls(agent.arm, int(agent.joint), agent.dt, agent.params)

    def reset(self) -> None:
        """A new episode (BlindJointAgent.reset(1))."""
        self.step = self.params.step0 * self.max_step
        self.direction = 0.0
        self.bias = 0.0
        self.offset = 0.0
        self.accepted = INF
        self.mark = INF
        self.idle = 0
        self.explored = 0
        self.sweep = 0
        self.back = 0
        self.seen: tuple[float, ...] | None = None
        self.best = INF
        self.origin = INF
        self.pos = NAN
        self.target = NAN
        self.floor = INF
        self.missed = 0.0

    def _draw(self, episode: int, tick: int, draw: int) -> float:
        return chance_one.uniform(self.params.seed, self.joint, episode, tick, draw)

    def act(self, goal: Sequence[float], episode: int, tick: int, ee: Sequence[float]) -> float:
        """My joint's step for this tick, the end effector measured at ``ee``; ``tick`` counts from the episode's start."""
        p, ms = self.params, self.max_step
        total = 0.0
        for e, g in zip(ee, goal, strict=True):
            total += (e - g) * (e - g)
        d = math.sqrt(total)
        record = d < self.best
        self.best = min(self.best, d)
        judged = math.isfinite(self.accepted) and self.offset != 0
        success = judged and d < self.accepted
        failure = judged and not success
        fresh = not judged

        reward = _sign(self.direction) if success else -_sign(self.direction)
        if judged:
            self.bias = (1 - p.learn) * self.bias + p.learn * reward
        if fresh:  # (counter-based draws: drawing only when used changes none)
            drawn = self._draw(episode, tick, 1) < 0.5 * (1 + self.bias)
            self.direction = (1.0 if drawn else -1.0) * 2.0 ** (p.spread * (2 * self._draw(episode, tick, 4) - 1))
        if success:
            self.step = min(self.step * p.blind_grow, ms)
        elif failure:
            self.step = max(self.step * p.blind_shrink, p.min_step)
        # the return's check against the distance its probe set out from (BlindJointAgent.act)
        if math.isfinite(self.floor):
            miss = abs(d - self.floor) > 1e-9 * self.floor  # (inf - inf: nan, compares False)
            self.missed = (1 - p.wall_learn) * self.missed + p.wall_learn * miss
        self.floor = self.accepted if failure else INF
        self.accepted = INF if failure else d
        probe = _clip(self.direction * self.step, -ms, ms)
        move = -self.offset if failure else probe
        self.offset = 0.0 if failure else probe

        # explore: home against a stop, then reckoned sweeps (BlindJointAgent.act)
        goal = tuple(goal)
        moved = self.seen is not None and goal != self.seen
        self.seen = goal
        if self.mark == INF or moved:
            self.origin = d  # a descent begins here
        stuck = self._watch(d, moved, d < self.origin * p.closing, self.missed > p.wall)
        start = stuck and self.sweep == 0
        if start:
            share = self._draw(episode, tick, 2)  # where in my range the sweep leaves my joint
            direct = math.isfinite(self.pos) and p.blind_reckon
            back = math.floor(share * self.span / ms)
            if direct:
                self.target = self.lo + share * self.span
                self.sweep = max(math.ceil(abs(self.target - self.pos) / ms), 1)
                self.back = 0
            else:
                self.sweep = math.ceil(self.span / ms) + back
                self.back = back
                self.target = NAN
            self.explored += 1
        if record and not start and self.sweep > 0:  # a sweep nearer the goal than ever ends with this tick
            self.sweep = 1
        sweeping = self.sweep > 0
        toward = -1.0 if chance_one.uniform(p.seed, self.joint, episode, self.explored, 3) < 0.5 else 1.0
        aim = sweeping and math.isfinite(self.target)
        if aim:
            toward = 1.0 if self.target > self.pos else -1.0
        if sweeping:
            move = (toward if self.sweep > self.back else -toward) * ms
        if aim:
            move = _clip(self.target - self.pos, -ms, ms)
        homed = sweeping and not aim and self.sweep == self.back + 1
        self.sweep = max(self.sweep - 1, 0)
        ended = sweeping and self.sweep == 0
        if sweeping:
            self.idle = 0
        if ended:
            self.mark, self.target, self.step, self.missed = INF, NAN, p.step0 * ms, 0.0

        if d <= p.hold_m:
            move = 0.0
        if d <= p.hold_m or sweeping:
            self.offset, self.accepted, self.floor = 0.0, INF, INF
        self.pos = _clip(self.pos + move, self.lo, self.hi)  # nan (not homed) stays nan
        if homed and move == toward * ms:
            self.pos = self.hi if toward > 0 else self.lo
        return move

    def _watch(self, d: float, moved: bool, closing: bool, wander: bool) -> bool:
        """JointAgent._watch for one episode, with the blind agent's patience."""
        p = self.params
        if d < self.mark * p.progress or moved:
            self.mark, self.idle = d, 0
        else:
            self.idle += 1
        patience = p.blind_patience if wander else p.patience
        if not self.idle > patience:
            return False
        collapsed = self.step < self.collapsed_below and not closing
        return (collapsed or self.idle > patience * p.crawl) and d > p.hold_m and self.explored < p.max_explorations


class ScalarBlindPolicy(ScalarBlindAgent):
    """The twin behind the agent host's face (``agents/host.py``): a blind joint sees the end effector only."""

    def act(self, goal: Sequence[float], episode: int, tick: int, q=None, ee=None, **more) -> float:
        return super().act(goal, episode, tick, ee)

    def telemetry(self) -> dict:
        return {"step": self.step, "explored": self.explored}
