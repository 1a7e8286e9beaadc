"""MSMA's model-mode joint agent for one episode, in plain Python floats: the agent process's fast path.

``ModelJointAgent`` (``agents/msma.py``) is written once for a batch of B episodes in numpy.  Inside
an agent process B = 1, and numpy's cost per call on 1-element arrays is most of a tick (~140 µs for
some 60 calls).  This is the same rule, line for line, on floats.  It stays bit-identical to the batch
path because every operation is one IEEE operation in the same order, and the forward model is the
arm's own: a planar chain's ``fk_one`` and, for the trials (my joint turned, the others held: a rotation
of the end effector about my joint, ``kinematics.Hinges``), its ``hinge_one`` (``sim/planar.py``: its
``fk``, ``hinges`` and ``swing`` in Python floats, the same operations in the same order; the batch's sum
each row on its own and its swings are elementwise, so a row's result does not depend on the rows computed
with it); any other chain's own on a (1, n) array (``Arm.hinge_model``).  This module imports no numpy: a
planar arm's agent process reads its arm as floats (``sim/planar.py``) and runs without it.
``tests/test_scalar_agent.py`` checks the two against each other on random episodes, so a change to the
rule in ``msma.py`` that is not made here too fails there.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from arph.agents import chance_one
from arph.agents.params import UNSEEN, MsmaParams
from arph.sim.arctan import atan2

INF, NAN = math.inf, math.nan


def _clip(x: float, lo: float, hi: float) -> float:
    return min(max(x, lo), hi)


def _sign(x: float) -> float:
    return 1.0 if x > 0 else -1.0 if x < 0 else 0.0


class ScalarModelAgent:
    """The state and rule of a ``ModelJointAgent`` for a batch of one, as floats."""

    def __init__(self, arm, joint: int, dt: float, params: MsmaParams):
        """The agent of ``joint`` of a fixed-base ``arm``: an ``Arm`` or a ``PlanarModel`` (``sim/planar.py``), whose
        numbers it reads as floats (a numpy float64's are the same)."""
        self.fk = arm.forward_model()
        self.hinge = arm.hinge_model()
        self.joint = joint
        self.params = params
        self.max_step = float(arm.max_speed[joint] * dt)  # JointAgent.max_step
        self.lo = float(arm.lower[joint])
        self.hi = float(arm.upper[joint])
        self.dt = dt
        self.speeds = [float(v) for v in arm.max_speed]  # every joint's (``busy``, ``_turned``)
        self.lowers = [float(v) for v in arm.lower]
        self.uppers = [float(v) for v in arm.upper]
        self.aims = params.aim > 0 and arm.dim == 2  # ModelJointAgent._aims (the scalar path: position goals)
        # the end effector and one joint's pivot, in floats (a PlanarChain's, or a PlanarModel's own floats)
        self.sums = getattr(arm.chain, "floats", arm.chain).sums_one if self.aims else None
        self.reset()

    @staticmethod
    def covers(agent: object) -> bool:
        """Whether ``agent`` is one this twin follows: a fixed-base model-mode joint agent (not a subclass)."""
        from arph.agents.msma import ModelJointAgent  # numpy's: only where a batch agent exists already

        return type(agent) is ModelJointAgent and agent.body is None

    @classmethod
    def of(cls, agent, column: int | None = None) -> ScalarModelAgent:
        """The twin of ``agent`` (a ``ModelJointAgent`` that ``covers``), or in a group (``ModelTeam``) of its
        ``column``'s agent."""
        if not cls.covers(agent):
            raise TypeError("the scalar path covers the fixed-base model-mode agent only")
        joint = int(agent.joint[column]) if column is not None else int(agent.joint)
        return cls(agent.arm, joint, agent.dt, agent.params)

    @classmethod
    def taking_over(cls, agent, row: int, column: int | None = None) -> ScalarModelAgent:
        """The scalar twin of ``agent`` (its ``column`` in a group) that goes on with episode ``row`` of
        its batch from where it stands: the same state, as floats, so the same steps from here on."""
        twin = cls.of(agent, column)
        at = (row,) if column is None else (row, column)
        for name in ("step", "last", "velocity", "mark", "target", "best", "best_q"):
            setattr(twin, name, float(getattr(agent, name)[at]))
        twin.idle, twin.explored = int(agent.idle[at]), int(agent.explored[at])
        twin.unmoved = int(agent.unmoved[row])
        # No goal or blackboard seen yet (width 0) is the scalar's None; else what it saw last.
        twin.seen = tuple(agent.seen[row].tolist()) if agent.seen.shape[-1] else None
        twin.q_prev = agent.q_prev[row].tolist() if agent.q_prev.shape[-1] else None
        twin.q_seen = agent.q_seen[row].tolist() if agent.q_seen.shape[-1] else None
        twin.stirred = agent.stirred[row].tolist() if agent.stirred.shape[-1] else None
        return twin

    def reset(self) -> None:
        """A new episode (ModelJointAgent.reset(1))."""
        self.step = self.params.step0 * self.max_step
        self.last = 0.0
        self.velocity = 0.0
        self.mark = INF
        self.idle = 0
        self.explored = 0
        self.target = NAN
        self.best = INF
        self.best_q = 0.0
        self.seen: tuple[float, ...] | None = None
        self.unmoved = UNSEEN
        self.q_prev: list[float] | None = None
        self.q_seen: list[float] | None = None
        self.stirred: list[bool] | None = None

    @staticmethod
    def _distance(ee: Sequence[float], goal: Sequence[float]) -> float:
        # kinematics.distance for one point: the squares summed in order, then the root (a plane's two squares
        # added as 0.0 + a + b is, without the loop: this runs four times a tick)
        if len(goal) == 2:
            dx, dy = ee[0] - goal[0], ee[1] - goal[1]
            return math.sqrt(dx * dx + dy * dy)
        total = 0.0
        for e, g in zip(ee, goal, strict=True):
            total += (e - g) * (e - g)
        return math.sqrt(total)

    def _aimer(self, ahead: list[float], row: list[float], pivot: int, goal: Sequence[float]):
        """ModelJointAgent._turned for one configuration: a trial end effector's distance once joint ``pivot``
        (none: -1) turns it towards the goal within ``aim`` ticks of its speed and its limits."""
        k = max(pivot, 0)
        _, _, px, py = self.sums(ahead, k)
        qk = row[k]
        reach = self.params.aim * self.speeds[k] * self.dt
        below, above = self.lowers[k] - qk, self.uppers[k] - qk
        gx, gy = goal[0], goal[1]
        wx, wy = gx - px, gy - py

        def aimed(xy: Sequence[float]) -> float:
            rx, ry = xy[0] - px, xy[1] - py
            want = atan2(rx * wy - ry * wx, rx * wx + ry * wy)  # not math.atan2: the batch's, bit for bit
            turn = min(max(want, max(below, -reach)), min(above, reach)) if pivot >= 0 else 0.0
            c, s = math.cos(turn), math.sin(turn)
            ax, ay = px + c * rx - s * ry - gx, py + s * rx + c * ry - gy
            return math.sqrt(ax * ax + ay * ay)

        return aimed

    def act(self, goal: Sequence[float], episode: int, tick: int, q: Sequence[float]) -> float:
        """My joint's step for this tick; ``tick`` counts from the episode's start, as ``Observation.tick``."""
        p, j, ms, lo, hi = self.params, self.joint, self.max_step, self.lo, self.hi
        row = [float(x) for x in q]  # what np.array([q], dtype=float) holds
        qj = row[j]
        busy = False  # the blackboard: which joints have moved, and whether one moves at nearly full speed (_see)
        if p.busy or p.aim:
            if self.q_seen is None or len(self.q_seen) != len(row):
                self.q_seen, self.stirred = row, [False] * len(row)
            steps = [a - b for a, b in zip(row, self.q_seen, strict=True)]
            self.stirred = [was or step != 0 for was, step in zip(self.stirred, steps, strict=True)]
            self.q_seen = row
            if p.busy:  # a joint travelling at nearly its speed, not a noisy motor's jolt beyond it
                busy = any(
                    p.busy * (v * self.dt) < abs(step) <= (v * self.dt) * (1 + 1e-9)
                    for step, v in zip(steps, self.speeds, strict=True)
                )
        goal = tuple(goal)
        moved = self.seen is not None and goal != self.seen
        self.seen = goal
        self.unmoved = 0 if moved else self.unmoved + 1
        if self.unmoved == p.stopped_ticks:  # the goal stopped (_decide): my step starts afresh
            self.step = max(self.step, p.step0 * ms)
        if moved and not math.isnan(self.target):  # a moving goal ends an exploration (_leave_exploration)
            self.target, self.velocity, self.step, self.mark = NAN, 0.0, p.step0 * ms, INF
        # trials (ModelJointAgent._trials); the others ahead (_others_ahead): their last motion kept while the goal moves
        prev = row if self.q_prev is None or len(self.q_prev) != len(row) else self.q_prev
        self.q_prev = row
        others = [2 * a - b for a, b in zip(row, prev, strict=True)] if moved else row
        ee, turned = self.hinge(others, j)  # my trials swing the end effector about my joint (_distances)
        d0 = self._distance(self.fk(row) if moved else ee, goal)
        if d0 < self.best:
            self.best_q = qj
        self.best = min(self.best, d0)

        center = _clip(qj + (self.velocity if moved else 0.0), lo, hi)
        step = self.step
        up, down = min(center + step, hi), max(center - step, lo)
        ahead_j = others[j]
        distance = self._distance
        if self.aims:  # judged aimed (ModelJointAgent._aimed): the nearest joint before mine seen to move turns us
            pivot = max((i for i in range(j) if self.stirred[i]), default=-1)
            aimed = self._aimer(others, row, pivot, goal)
            d_plus, d_minus = aimed(turned(up - ahead_j)), aimed(turned(down - ahead_j))
            d_center = aimed(turned(center - ahead_j))
        else:
            d_plus, d_minus = distance(turned(up - ahead_j), goal), distance(turned(down - ahead_j), goal)
            d_center = distance(turned(center - ahead_j), goal) if moved else d0
        # choose (_choose): the better side, else part way to the vertex
        side = up if d_plus <= d_minus else down
        better = min(d_plus, d_minus) < d_center
        curve = d_plus - 2 * d_center + d_minus
        vertex = _clip(0.5 * step * (d_minus - d_plus) / (curve if curve > 0 else INF), -step, step)
        inside = _clip(center + p.settle * vertex, lo, hi)
        move = _clip((side if better else inside) - qj, -ms, ms)
        # Rprop (_rprop)
        direction = _sign(side - center) if better else 0.0
        kept = better and direction == self.last
        factor = p.grow if kept else 1.0 if better and moved else p.shrink
        self.step = _clip(step * factor, p.min_step, ms)
        self.last = direction

        # explore (_explore): the stuck watch (JointAgent._watch), then a random value of my range
        if d0 < self.mark * p.progress or moved:
            self.mark, self.idle = d0, 0
        elif not busy:
            self.idle += 1
        collapsed = self.step < p.collapse * ms
        stuck = (
            self.idle > p.patience
            and (collapsed or self.idle > p.patience * p.crawl)
            and d0 > p.hold_m
            and self.explored < p.max_explorations
        )
        if stuck and math.isnan(self.target):
            draw = chance_one.uniform(p.seed, j, episode, tick, 0)
            self.target = lo + (hi - lo) * draw
            self.explored += 1
        exploring = not math.isnan(self.target)
        if exploring:
            move = _clip(self.target - qj, -ms, ms)
            self.idle = 0
            if abs(self.target - qj) <= ms and not (p.sync and busy):  # arrived (once no joint travels: ``sync``)
                self.target, self.mark, self.step = NAN, INF, p.step0 * ms

        # fall back (_fall_back), then hold on the goal
        spent = self.explored >= p.max_explorations and not exploring and self.idle > p.patience and d0 > self.best
        if spent:
            move = _clip(self.best_q - qj, -ms, ms)
        if d0 <= p.hold_m and not moved:
            move = 0.0
        self.velocity = move
        return move


class ScalarPolicy(ScalarModelAgent):
    """The twin behind the agent host's face (``agents/host.py``): a fixed-base arm's joint sees the blackboard only,
    so what the host hands a mobile arm's or a blind agent's policy besides is not its concern."""

    def act(self, goal: Sequence[float], episode: int, tick: int, q=None, **more) -> float:
        return super().act(goal, episode, tick, q)

    def telemetry(self) -> dict:
        return {"step": self.step, "explored": self.explored}
