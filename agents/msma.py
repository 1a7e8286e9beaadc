"""MSMA joint agents: every joint an independent reactive agent (the paper's rule, made complete).

The paper's rule, per joint: *step my joint; if the end effector got closer to the
goal keep going, otherwise reverse.*  Taken literally it fails in two ways, and the
two fixes below stay local, reactive and per agent: no agent knows the others, no
agent is told about faults, and no inverse model exists anywhere.

**Blind mode** (external localisation: the agent sees only the measured end-effector
position).  If every agent reverses whenever the shared distance grew, the team only
ever moves along one fixed direction in joint space, forwards or backwards, and
oscillates.  Our agent instead treats each tick as a probe: it keeps an *accepted*
distance; if the new distance is below it the probe is kept and the agent goes on in
the same direction with a longer step (the paper's "keep going"); if not, the agent
*returns* its own joint to where it was and sets off again in a direction it draws
at random, with a shorter step (the paper's "reverse", taken with probability 1/2).
Because each agent draws its own sign, the team's probe direction is a fresh random
direction after every failure, so the team performs a (1+1) evolution strategy in
joint space that no one coordinates; the grow/shrink factors are the 1/5-success
rule, which keeps the step matched to the distance left.  A locked joint's agent
does the same and simply has no effect.

**Model mode** (blackboard: the agent reads every joint value and has the forward
model).  The agent evaluates its own joint at +step and -step with the others held,
moves the better way if it beats staying, else holds.  Its step grows while it keeps
its direction and halves when it reverses or holds (as in Rprop), which damps the
overshoot of many agents moving at once toward the same target.  On a planar arm on a
fixed base a trial (and staying) is judged *aimed*: by the distance once the nearest joint
before mine seen to move on the blackboard has turned the chain towards the goal, by up to
``aim`` ticks of its speed and within its limits (``_aimed``); judged as it is, the joints
crawl along curved valleys coordinate by coordinate.

**Stuck -> explore** (both modes).  The distance function has local minima: with
locked joints, near the workspace boundary, and above all where the arm has wrapped
the wrong way round and a joint is pinned at its limit while the goal needs it on
the other side.  Each agent watches the same shared distance: when it has not
improved by 1% for ``patience`` ticks while the goal is not reached, the agent
explores (on a fixed base a model agent counts no tick while some joint moves at nearly
its full speed, ``busy``: another agent travelling to its set-point; and, at its set-point, it
waits until no joint travels, ``sync``, so the descent starts from the whole restart).  A
model agent drives its joint to a set-point drawn uniformly over its own range (it knows
its joint and limits); a blind agent, which has neither, sweeps its joint in a random
direction for a random number of ticks at full speed: against a stop first, then back by
a random share of its range.  Having homed so, it knows where its joint stands from its
own steps since (dead reckoning), and its later sweeps head straight for a set-point
uniform over its range, a third of it on average rather than the range and half of it
again.  Then descent resumes from wherever the arm is.  Together these are random
restarts of the free joints, so the team escapes any basin with a probability that does
not shrink, and the chance of never finding the goal's basin falls geometrically with each
exploration.  Explorations per goal are capped (``max_explorations``); when the budget is
spent a model agent returns to its joint value at the best distance seen, so an
unreachable goal ends as close as the team got, not mid-sweep.

**Blind exploration spends its ticks where the distance falls**, from the shared distance
and the agent's own state alone.  A sweep ends where the arm comes nearer the goal
than ever this goal (a joint come round to the far side of a local minimum: the rest of the
sweep would take the arm away again) and descent starts afresh there.  And once a descent
has cut the distance below ``closing`` of where it began, a collapsed step is no sign of a
local minimum: the 1/5-rule step shrinks with the distance left, so a few millimetres from
the goal it collapses while the team still converges; there only the crawl's patience starts
an exploration, which would otherwise throw a nearly finished goal away.  Stuck against a stop,
the blind team's step does not collapse at all (a probe into a stop moves the joint less than
the return undoes, so the team wanders along it); the crawl's patience is then all the wait.
Every agent sees such a wander in the shared distance (a return that does not come back to the
distance its probe left from), and while more than ``wall`` of the recent returns miss, a blind
agent's patience is ``blind_patience``, half the model agent's; a clean crawl keeps the whole.

Every agent moves at once at a step of the same size, so the motion is spread over all joints
rather than done link by link (contrast ``agents/md.py``); on a mobile base they decide in turn
(``agents/team.py``).  A pose goal (``sim/pose.py``) changes only what a trial is judged by.
"""

from __future__ import annotations

import numpy as np

from arph.agents import chance
from arph.agents.ahead import Foresight
from arph.agents.clearance import KeepClear, within
from arph.agents.params import UNSEEN, MsmaParams
from arph.agents.policy import Observation, StateArrays
from arph.sim import pose
from arph.sim.arctan import atan2_of
from arph.sim.arm import Arm, clip
from arph.sim.kinematics import distance, distance_of


def _as_slice(joints: np.ndarray) -> slice | np.ndarray:
    """Consecutive joints as a slice: indexing by it is a view, not a copy."""
    run = np.arange(joints[0], joints[0] + len(joints))
    return slice(int(run[0]), int(run[-1]) + 1) if np.array_equal(joints, run) else joints


class JointAgent(StateArrays):
    """What both modes share: identity, per-tick step limit, the stuck watch."""

    def __init__(self, arm: Arm, joint: int, dt: float, params: MsmaParams, body=None, room=None):
        self.arm = arm
        self.body, self.room = body, room  # a MobileArm on a base (model mode predicts through it), its room
        self.group = np.ndim(joint) == 1  # model mode: several joints' agents in one pass (ModelTeam)
        self.joint = np.asarray(joint) if self.group else joint
        self.params = params
        self.dt = dt
        self.max_step = arm.max_speed[self.joint] * dt if self.group else float(arm.max_speed[joint] * dt)
        self.collapsed_below = params.collapse * self.max_step
        self.lo, self.hi = arm.lower[self.joint], arm.upper[self.joint]
        self.columns = _as_slice(self.joint) if self.group else joint  # my joints' columns of q, a view if it can
        self.reset(0)

    def _mine(self, x: np.ndarray) -> np.ndarray:
        """A per-episode array shaped to broadcast against my state: (B,) alone, (B, 1, ...) in a group."""
        return x[:, None] if self.group else x

    def _goal_moved(self, obs: Observation) -> np.ndarray:
        """True where the goal differs from last tick's (a tracked, moving goal)."""
        if self.seen.shape != obs.goal.shape:
            self.seen = obs.goal.copy()
        moved = (obs.goal != self.seen).any(axis=-1)
        self.seen = obs.goal.copy()
        return moved

    def _watch(
        self,
        d: np.ndarray,
        moved: np.ndarray,
        closing: np.ndarray | bool = False,
        patience: int | None = None,
        wander: np.ndarray | bool = True,
        busy: np.ndarray | bool = False,
    ) -> np.ndarray:
        """Update the stuck watch with the shared distance; True where stuck: no 1%
        progress for ``patience`` ticks while my step has collapsed (a crawl along a
        narrow valley still makes progress and keeps a step; a local minimum does not).
        Where ``closing``, a collapsed step is no sign of a local minimum (the blind agent's
        step shrinks with the distance left): only the crawl's longer patience applies.  A given ``patience``
        (the blind agent's) holds only where ``wander``; elsewhere the params' own."""
        p = self.params
        better = (d < self.mark * p.progress) | moved  # a moving goal restarts the watch: no exploring while tracking
        self.mark = np.where(better, d, self.mark)
        self.idle = np.where(better, 0, self.idle + 1 if busy is False else np.where(busy, self.idle, self.idle + 1))
        patience = p.patience if patience is None else np.where(wander, patience, p.patience)
        waiting = self.idle > patience
        if not waiting.any():  # the common case, decided in one call instead of six
            return waiting
        collapsed = (self.step < self.collapsed_below) & np.logical_not(closing)  # ~False is -1: an integer mask
        return (
            waiting
            & (collapsed | (self.idle > patience * p.crawl))
            & (d > p.hold_m)
            & (self.explored < p.max_explorations)
        )

    def _draw(self, obs: Observation, draw: int) -> np.ndarray:
        return chance.uniform(self.params.seed, self.joint, self._mine(obs.episode), self._mine(obs.tick), draw)


class ModelJointAgent(Foresight, JointAgent):
    """Reads the blackboard, tries its own joint at +-step with the forward model.

    On a fixed base one forward kinematics and one rotation a trial give every trial (``_distances``).

    ``joint`` may be a tuple of joints (fixed base only): then this is that many agents run side by
    side in one pass, state (B, K), column k the agent of ``joint[k]``.  Each column still decides
    from its own state and the shared observation alone, bit for bit as K separate agents would
    (the forward model sums each row on its own, the trials are elementwise); it only spares the
    batch K times numpy's cost per call, which is most of a tick once few goals are left
    (``ModelTeam``)."""

    _fields = (
        "step", "last", "velocity", "mark", "idle", "explored", "target", "best", "best_q", "seen", "base_prev", "q_prev",
        "follows", "unmoved", "q_seen", "stirred",
    )  # fmt: skip

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.keep_clear = None if self.room is None else KeepClear(self.room, self.params.clear_m)

    def reset(self, batch: int) -> None:
        shape = (batch, len(self.joint)) if self.group else batch
        self.step = np.full(shape, self.params.step0 * self.max_step)
        self.last = np.zeros(shape)
        self.velocity = np.zeros(shape)  # my last step (rad per tick)
        self.mark = np.full(shape, np.inf)
        self.idle = np.zeros(shape, dtype=int)
        self.explored = np.zeros(shape, dtype=int)
        self.target = np.full(shape, np.nan)  # exploration set-point, nan when descending
        self.best = np.full(shape, np.inf)
        self.best_q = np.zeros(shape)
        self.seen = np.zeros((batch, 0))
        self.base_prev = np.zeros((batch, 0))
        self.q_prev = np.zeros((batch, 0))
        self.follows = np.zeros((batch, 0))  # how far each joint has been seen to carry out its command
        self.unmoved = np.full(batch, UNSEEN)  # ticks since the goal last moved
        self.q_seen = np.zeros((batch, 0))  # the blackboard last tick (``_aimed``)
        self.stirred = np.zeros((batch, 0), dtype=bool)  # the joints seen to move since my reset (``_aimed``)
        self.goal_rot = (None, None)  # pose goals: the goals array seen last and its rotations

    def _distances(self, obs: Observation, ahead: np.ndarray, values: list[np.ndarray], base) -> list[np.ndarray]:
        """The distance now, then with my joint at each of ``values`` in turn and the others as in
        ``ahead``.  Alone: (B,) each.  In a group, the distance now (B, 1), then (B, K) per value, column
        k the agent of ``joint[k]``.  On a fixed base, from one forward kinematics of ``ahead`` (of ``q``
        too, where they differ: a moving goal): changing my joint alone swings the chain beyond it about
        my joint, so each trial is one rotation of the end effector (``Hinges``), not a forward
        kinematics of its own; the numbers of each agent's trials are its own alone (elementwise), as
        the group promises.  On a mobile base, a forward kinematics through the base per trial and, in a room, each
        judged by its clearance too (``agents/clearance.py``), all of them in one measure."""
        if self.body is not None:
            goal = self._mine(obs.goal)
            trial = np.repeat(ahead[None], len(values), axis=0)
            for t, v in zip(trial, values, strict=True):
                t[:, self.joint] = v
            d = [distance(self.body.fk(obs.q, base), goal), *distance(self.body.fk(trial, base), goal)]
            if self.keep_clear is None:
                return d
            return self.keep_clear.judge(obs, np.concatenate([obs.q[None], trial]), base, d)
        chain, at = self.arm.chain, self.columns
        if pose.is_pose(obs.goal):
            return self._pose_distances(obs, ahead, values)
        hinges = chain.hinges(ahead)
        goal = obs.goal.T  # per coordinate
        now = distance_of(hinges.ee, goal) if ahead is obs.q else distance(chain.fk(obs.q), obs.goal)
        delta = np.empty((len(values),) + np.shape(values[0]))
        for t, v in zip(delta, values, strict=True):
            np.subtract(v, ahead[:, at], out=t)  # my joint's turn from where it is in ``ahead``
        swung = chain.swing(hinges, at, delta)
        if self._aims(obs):
            return [self._mine(now), *self._aimed(obs, hinges, swung)]
        trials = distance_of(swung, goal[..., None] if self.group else goal)
        return [self._mine(now), *trials]

    def _see(self, q: np.ndarray) -> np.ndarray | bool:
        """Note which joints the blackboard shows moving (``stirred``, for ``_aimed``); (B,) True where a joint
        moved by more than ``busy`` of its tick's speed since last tick (fixed base only; False elsewhere)."""
        if self.body is not None or not (self.params.busy or self.params.aim):
            return False
        if self.q_seen.shape != q.shape:
            self.q_seen, self.stirred = q.copy(), np.zeros(q.shape, dtype=bool)
        step = q - self.q_seen
        self.stirred = self.stirred | (step != 0)
        self.q_seen = q.copy()
        if not self.params.busy:
            return False
        speed = self.arm.max_speed * self.dt
        size = np.abs(step)
        return ((size > self.params.busy * speed) & (size <= speed * (1 + 1e-9))).any(axis=1)

    def _aims(self, obs: Observation) -> bool:
        """Whether my trials are judged aimed (``_aimed``): a planar arm on a fixed base, a position goal."""
        return self.params.aim > 0 and self.body is None and self.arm.chain.dim == 2 and not pose.is_pose(obs.goal)

    def _aimed(self, obs: Observation, hinges, swung) -> list[np.ndarray]:
        """Each trial's distance once the nearest joint before mine that has been seen to move (since my reset:
        nobody is told which joints are broken, the blackboard shows which ones move) turns the chain beyond
        it, mine included, towards the goal, by up to ``aim`` ticks of its speed and within its limits.  A step
        of mine that mends the reach but spoils the aim is then judged by the reach, which the joint before me
        sets right after: judged as it is, each joint crawls along a curved valley, coordinate by coordinate
        (near the edge of the workspace above all), for the aim it spoils outweighs the reach it mends.  The
        first joint seen to move judges by the distance as it is.  Planar: the turn about a pivot is one
        angle, ``atan2`` of the cross and dot products of the lever and the way to the goal."""
        q = obs.q
        n = q.shape[1]
        seen = np.maximum.accumulate(np.where(self.stirred, np.arange(n), -1), axis=1)  # (B, n): last stirred up to j
        gx, gy = self._mine(obs.goal[:, 0]), self._mine(obs.goal[:, 1])
        pivot = self._pivot(seen, np.atleast_1d(self.joint) - 1)
        return [self._turned(q, hinges, pivot, x, y, gx, gy) for x, y in zip(*swung, strict=True)]

    def _pivot(self, seen: np.ndarray, before: np.ndarray) -> np.ndarray:
        """The nearest joint at or before ``before`` (mine: (K,) or (1,); or per episode) seen to move: -1 where none."""
        b = np.broadcast_to(before, (len(seen), len(self.joint)) if self.group else (len(seen),))
        at = np.maximum(b, 0)
        idx = np.take_along_axis(seen, at, axis=1) if self.group else np.take_along_axis(seen, at[:, None], axis=1)[:, 0]
        return np.where(b >= 0, idx, -1)

    def _turned(self, q, hinges, pivot, x, y, gx, gy) -> np.ndarray:
        """The distance of the trial end effector (x, y) once joint ``pivot`` turns it towards the goal within
        ``aim`` ticks of its speed and its limits (as it is where ``pivot`` is -1)."""
        k = np.maximum(pivot, 0)
        kk = k if self.group else k[:, None]
        px, py, qk = (np.take_along_axis(c, kk, axis=1) for c in (hinges.pivot[0], hinges.pivot[1], q))
        if not self.group:
            px, py, qk = px[:, 0], py[:, 0], qk[:, 0]
        reach = self.params.aim * self.arm.max_speed[k] * self.dt
        below, above = self.arm.lower[k] - qk, self.arm.upper[k] - qk
        wx, wy = gx - px, gy - py
        rx, ry = x - px, y - py
        want = atan2_of(rx * wy - ry * wx, rx * wx + ry * wy)  # the scalar twin's atan2, bit for bit (sim/arctan.py)
        turn = np.where(pivot >= 0, np.minimum(np.maximum(want, np.maximum(below, -reach)), np.minimum(above, reach)), 0.0)
        c, s = np.cos(turn), np.sin(turn)
        ax, ay = px + c * rx - s * ry - gx, py + s * rx + c * ry - gy
        return np.sqrt(ax * ax + ay * ay)

    def _pose_distances(self, obs: Observation, ahead: np.ndarray, values: list[np.ndarray]) -> list[np.ndarray]:
        """``_distances`` of a pose goal, each the ``pose.weighed`` error: turning my joint turns the end effector's
        orientation about my axis too, one cos/sin pair a trial for both (``pose.turned_angle``)."""
        chain, at = self.arm.chain, self.columns
        hinges = chain.hinges(ahead, turn=True)
        goal = obs.goal.T
        if self.goal_rot[0] is not obs.goal:  # the goal's rotation, transposed, once per goal array
            self.goal_rot = (obs.goal, np.swapaxes(pose.matrix_of(obs.goal[:, 3:]), -1, -2))
        m = hinges.turn @ self.goal_rot[1]  # (B, 3, 3)
        if ahead is obs.q:
            now = pose.weighed(distance_of(hinges.ee, goal[:3]), pose.angle_of_trace(m[:, 0, 0] + m[:, 1, 1] + m[:, 2, 2]))
        else:
            now = pose.distance(self.arm.pose(obs.q), obs.goal)
        delta = np.stack([v - ahead[:, at] for v in values])
        position = distance_of(chain.swing(hinges, at, delta), goal[:3, ..., None] if self.group else goal[:3])
        angle = pose.turned_angle([[self._mine(m[:, i, j]) for j in range(3)] for i in range(3)], hinges.axis[..., at], delta)
        return [self._mine(now), *pose.weighed(position, angle)]

    def act(self, obs: Observation) -> np.ndarray:
        if obs.dq_cmd is not None:  # a sequential team may ask again (``again``): keep my state as it is now
            self._before = [getattr(self, name) for name in self._fields]
        return self._decide(obs)

    def again(self, obs: Observation) -> np.ndarray:
        """A revised answer to the tick I answered last (a sequential team's later round, shown the other
        joints' newer steps): decided afresh from my state as it was before that answer.  (Every update
        of my state assigns a new array, so the one kept is untouched.)"""
        for name, value in zip(self._fields, self._before, strict=True):
            setattr(self, name, value)
        return self._decide(obs)

    def _decide(self, obs: Observation) -> np.ndarray:
        """One tick of the rule, in its steps: try a step either side of where I would go (``_trials``),
        take the better side or the parabola's vertex between them (``_choose``), adapt my step
        (``_rprop``), explore when stuck (``_explore``), go back to my best once the exploration budget is
        spent (``_fall_back``), and hold on the goal."""
        qj = obs.q[:, self.columns]
        busy = self._see(obs.q)
        # A moving goal (tracking): keep going at the speed that worked, and correct that by
        # +-step (the paper's "keep going", a velocity rather than a position to hold).  A goal that
        # stops (``stopped_ticks``) is a new task: my step starts afresh, for tracking had shrunk it to the corrections of a
        # speed, and the speed to undo now (the base still braking carries the gripper on) is a whole one.
        moved_ep = self._goal_moved(obs)
        moved = self._mine(moved_ep)
        self.unmoved = np.where(moved_ep, 0, self.unmoved + 1)
        stopped = self._mine(self.unmoved == self.params.stopped_ticks)
        if stopped.any():
            self.step = np.where(stopped, np.maximum(self.step, self.params.step0 * self.max_step), self.step)
        tracking = moved.any()  # the centre needs its own trial only where the goal moved
        if tracking:
            self._leave_exploration(moved)
        center, up, down, d0, d_plus, d_minus, d_center, d_explore = self._trials(obs, qj, moved, moved_ep, tracking)
        move, better, side = self._choose(obs, qj, center, up, down, d_plus, d_minus, d_center)
        self._rprop(center, side, better, moved, tracking)
        move, exploring = self._explore(obs, qj, d0, moved, move, d_explore, busy)
        move = self._fall_back(qj, d0, exploring, move)
        if self.body is not None:  # the platform turning in place to a still goal away from my foot: it brings it round
            waits = self._turning_to_far_goal(obs, self.unmoved >= self.params.stopped_ticks)
            move = np.where(self._mine(waits), 0.0, move)
        hold = (d0 <= self.params.hold_m) & ~moved if tracking else d0 <= self.params.hold_m
        move = np.where(hold, 0.0, move)
        self.velocity = move
        return move

    def _leave_exploration(self, moved: np.ndarray) -> None:
        """A goal that moves is a new task: an exploration under way (its set-point drawn for the still goal the team
        was stuck on) ends where the goal moved, and I take the moving goal up from where my joint is, at rest with a
        fresh step.  Carried on, it swung the arm about through the whole of a line that followed a stall."""
        left = moved & (self.target == self.target)
        if left.any():
            self.target = np.where(left, np.nan, self.target)
            self.velocity = np.where(left, 0.0, self.velocity)
            self.step = np.where(left, self.params.step0 * self.max_step, self.step)
            self.mark = np.where(left, np.inf, self.mark)

    def _trials(self, obs: Observation, qj, moved, moved_ep, tracking: bool) -> tuple[np.ndarray, ...]:
        """The distances where I am, a step either side of where keeping going puts me (the centre), and
        at the centre itself where the goal moved; the best distance seen and my joint value there.  In a room, an
        exploration's next step too (``_explore``; None if nobody explores)."""
        lo, hi = self.lo, self.hi
        base = self._base_ahead(obs)
        center = clip(qj + (np.where(moved, self.velocity, 0.0) if tracking else 0.0), lo, hi)
        up, down = np.minimum(center + self.step, hi), np.maximum(center - self.step, lo)
        ahead = self._others_ahead(obs, moved_ep, tracking)
        aims = self._aims(obs)  # the centre then judged aimed too, as the sides
        judged = tracking or aims
        values = [up, down, center] if judged else [up, down]
        roaming = self.keep_clear is not None and (self.target == self.target).any()
        if roaming:
            ms = self.max_step
            values.append(np.where(self.target == self.target, qj + clip(self.target - qj, -ms, ms), center))
        d0, d_plus, d_minus, *d_moved = self._distances(obs, ahead, values, base)
        d_explore = d_moved.pop() if roaming else None
        self.best_q = np.where(d0 < self.best, qj, self.best_q)
        self.best = np.minimum(self.best, d0)
        d_center = (d_moved[0] if aims else np.where(moved, d_moved[0], d0)) if judged else d0
        return center, up, down, d0, d_plus, d_minus, d_center, d_explore

    def _choose(self, obs: Observation, qj, center, up, down, d_plus, d_minus, d_center) -> tuple[np.ndarray, ...]:
        """My move: to the better side where it beats the centre, else part way to the vertex."""
        side = np.where(d_plus <= d_minus, up, down)
        better = np.minimum(d_plus, d_minus) < d_center
        # Both sides worse: the best value of my joint lies within +-step; go part way to the
        # vertex of the parabola through the three distances (damped: the others move too).  Shown
        # the steps of the joints before me (a sequential team), I take the whole way, and the ones
        # after me see it; the parabola is then through the squared distances, exact where the arm
        # is locally linear in my joint (the distances themselves make a V there, whose vertex
        # falls short, a damping the team that decides at once needs: exact, it tracks worse).
        seen = obs.dq_cmd is not None
        f_plus, f_center, f_minus = (
            (d * d for d in (d_plus, d_center, d_minus)) if seen else (d_plus, d_center, d_minus)
        )
        curve = f_plus - 2 * f_center + f_minus
        vertex = clip(0.5 * self.step * (f_minus - f_plus) / np.where(curve > 0, curve, np.inf), -self.step, self.step)
        settle = self.params.settle_seen if seen else self.params.settle
        inside = clip(center + settle * vertex, self.lo, self.hi)
        # Shown the joints before me, I take the vertex wherever the parabola has one within my bracket:
        # a side can beat staying while the vertex beats the side (my best value a little past half my
        # step), and taking the side overshot it, which the next round's agents then chased.
        jump = better & (curve <= 0) if seen else better
        ms = self.max_step
        return clip(np.where(jump, side, inside) - qj, -ms, ms), better, side

    def _rprop(self, center, side, better, moved, tracking: bool) -> None:
        """Rprop on my correction (the side I took relative to where keeping going would put me): the same
        side again means my speed is still off the same way, a longer step; a reversal or a hold, a shorter
        one.  While the goal moves, a side taken after a hold or a reversal keeps its step: tracking, the
        correction swings about the speed that works as the goal and the base change pace, and shortening
        the step at each swing (and again after the hold) collapsed it while the error grew.  A hold still
        shortens it.  For a goal that stands still the centre is where I am."""
        p = self.params
        direction = np.where(better, np.sign(side - center), 0.0)
        kept = better & (direction == self.last)
        held = better & moved if tracking else False  # while the goal moves, a reversal or a side after a hold
        factor = np.where(kept, p.grow, np.where(held, 1.0, p.shrink))
        self.step = clip(self.step * factor, p.min_step, self.max_step)
        self.last = direction

    def _explore(self, obs: Observation, qj, d0, moved, move, d_explore=None, busy=False) -> tuple[np.ndarray, np.ndarray]:
        """Stuck (the stuck watch): head for a random value of my range, then take up the rule there.
        Each ``if`` only skips work that would change nothing (most ticks nobody starts or explores):
        numpy's cost per call is most of a tick at small B.  In a room, an exploration whose next step
        (``d_explore``) would bring the arm within the margin ends there, and a new one takes its first
        step once that has been judged with the next tick's trials."""
        p, ms, lo, hi = self.params, self.max_step, self.lo, self.hi
        drives = [x for x in (obs.base_cmd, obs.vw) if x is not None]  # what the base is commanded, and does
        carried = self._mine(np.any(np.concatenate(drives, axis=-1) != 0, axis=-1)) if drives else False
        # a base that moves carries me: no exploring, as while the goal moves
        stuck = self._watch(d0, moved | carried, busy=self._mine(busy) if np.ndim(busy) else busy)
        start = stuck & np.isnan(self.target) if stuck.any() else stuck
        if start.any():  # counter-based: drawing only when needed changes no draw
            self.target = np.where(start, lo + (hi - lo) * self._draw(obs, 0), self.target)
            self.explored = self.explored + start
        exploring = self.target == self.target  # not nan
        if d_explore is not None:
            blocked = exploring & ~start & within(d_explore)
            self.target = np.where(blocked, np.nan, self.target)
            self.mark = np.where(blocked, np.inf, self.mark)
        if self.keep_clear is not None:
            exploring = (self.target == self.target) & ~start
        if exploring.any():
            away = self.target - qj
            arrived = np.abs(away) <= ms  # False where not exploring (nan)
            if p.sync and np.ndim(busy):  # at my set-point, I wait for the joints still travelling to theirs
                arrived = arrived & ~self._mine(busy)
            move = np.where(exploring, clip(away, -ms, ms), move)
            self.idle = np.where(exploring, 0, self.idle)
            if arrived.any():
                self.target = np.where(arrived, np.nan, self.target)
                self.mark = np.where(arrived, np.inf, self.mark)
                self.step = np.where(arrived, p.step0 * ms, self.step)
        return move, exploring

    def _fall_back(self, qj, d0, exploring, move) -> np.ndarray:
        """Budget spent: go back to my joint value at the best distance seen."""
        p = self.params
        spent = self.explored >= p.max_explorations
        if spent.any():
            spent &= ~exploring & (self.idle > p.patience) & (d0 > self.best)
            move = np.where(spent, clip(self.best_q - qj, -self.max_step, self.max_step), move)
        return move
