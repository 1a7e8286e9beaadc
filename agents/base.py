"""The base agent: a hybrid agent driving the differential-drive platform with (v, w).

Reactive core, the same rule as the joint agents': try a little more or less forward
speed and turn rate, predict with its own model of the platform (the arm held as the
blackboard says) how fast that carries the end effector, and take what comes closest to
the velocity the gripper needs.  That velocity is the goal's own, as the base has seen the
goal move (feed-forward), plus the position error taken up slowly (over ``horizon_s``,
and an error that lasts over ``integral_s`` more): the base carries the gripper along
with the goal and leaves the quick corrections to the arm's agents, instead of both
correcting the same error at once.  An error the arm cannot take up (a broken joint,
which nobody is told about) lasts, and so the base takes it up.  The part of the error
that no joint seen moving can take up (across the arm's plane, with the shoulder broken:
the blackboard shows a joint that stood still while the goal moved) is the base's alone,
and it takes that up at once, as fast as its limits allow: the arm cannot fight it there,
and over the horizon the gripper fell 4 mm behind the line before the base caught up.
Ranked behaviours on top (paper, sections 4.1 and 5), each only choosing among what the
ones above it leave equal:

1. *reach the goal*: candidates within ``band_m`` (over one horizon) of the best;
2. *move forward*: never backwards (its obstacle sensors face the front), and among the
   remaining candidates keep the goal within a comfortable reach of the shoulder, as a
   person walks toward a book rather than stretching the arm;
3. *align*: turn the platform toward the arm's direction (joint1 toward 0 within a horizon).
   As a tie-break alone this has almost no authority: matching the gripper's velocity pins
   both v and w, so the ties are a fraction of a degree per second, while the arm, taking up
   what the base leaves (the backward pull of the elbow lifting the gripper, a lasting error
   the base only takes up slowly), can swing joint1 by several degrees a second.  So the
   align turn is also asked of the reach (``align_s``): the wanted gripper velocity includes
   the swing of the turn that brings joint1 to 0, which the shoulder then turns back; only
   while joint1 is seen to move (a broken shoulder never does, and could not turn back).
   Asked of the reach the same way: the turn toward a goal that moves behind the platform (``face_deg``),
   and the platform never crowding the arm (``near_m``, ``_stand_off``).

Approach: a goal that stands still beyond the arm's comfortable reach is not one the gripper can be
carried at (the error is metres, the platform's speed a third of a metre a second: the lasting error winds
up and the platform circles).  The base turns to face it and drives forward as the heading allows, each at
a speed from which it can stop with the arm's foot ``comfort_m`` from the goal, or the gripper on it, and
stays once the gripper has been on it (``_approach``).

A still goal the arm does not reach alone: where the gripper has come no closer for ``lasting_ticks`` and the
shoulder has stood still all that while (broken, which nobody is told; the blackboard shows it), the base turns
in place until the gripper's plane, not its heading, passes through the goal (``_face_with_arm``), and within
the arm's comfort takes up the lasting error as it does a moving goal's (``_lasting``).

Real time: the base accelerates from its own last command, and takes the platform's (v, w) from the
state only where the two parted by more than a few ticks of latency explain (its commands went unheard).

Deadlock: when the platform and the shoulder (joint1) turn against each other, so the
gripper's direction does not change, and the gripper, away from the goal, makes no
progress for ``patience`` ticks, the agent stops turning for ``wait`` ticks (leaving the
arm priority; it keeps its forward speed, as braking would throw the gripper off a moving
goal), then tries again.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from arph.agents.clearway import ClearParams, Clearway
from arph.agents.echo_map import EchoMap, MapParams
from arph.agents.go_round import GoRound, RoundParams
from arph.agents.policy import Observation, StateArrays
from arph.sim.jacobian import jacobian
from arph.sim.mobile import MobileArm, bearing, off_heading, to_world


@dataclass(frozen=True)
class BaseParams:
    horizon_s: float = 1.0  # the base takes up a position error over this time (the arm, within a tick or two)
    band_m: float = 0.002  # velocity misses within this much over one horizon count as reaching the goal
    comfort_m: float = 0.45  # horizontal shoulder-to-goal distance the arm is comfortable with
    integral_s: float = 1.0  # an error that lasts (the arm cannot take it up) is taken up over this
    smooth: float = 0.5  # share of each new sighting in the estimate of the goal's velocity
    jump_m: float = 0.05  # a goal that moved more than this in one tick was set anew, it is not moving
    patience: int = 5
    wait: int = 3
    progress_m: float = 0.0002
    reached_m: float = 0.001  # a gripper this close to the goal is tracking it, not deadlocked
    align_s: float = 1.0  # the platform turns the arm round to its front over this time, while the shoulder follows
    still_m_s: float = 0.001  # a goal seen moving slower than this stands still
    approach_s: float = 0.5  # approaching a goal that stands still: the heading error taken up over this
    brake: float = 0.8  # ... and the share of the acceleration limits planned on when slowing down
    gap_brake: float = 0.3  # ... slowing down for the gripper's gap at this share of that (the arm must fold)
    arrived_m: float = 0.0004  # ... and the gripper this close to it: the arm reaches it, the platform stops there
    lasting_ticks: int = 200  # a still goal the gripper came no closer to in this long is the base's too
    facing_m: float = 0.0005  # ... and its shoulder standing still, the base turns its plane to pass this near the goal
    resync_ticks: int = 4  # the platform's (v, w) this many ticks' acceleration off my command: mine went unheard
    face_deg: float = 90.0  # a goal that moves more than this off the heading is turned to ...
    face_s: float = 1.0  # ... over this time, asked of the reach as the align turn is
    near_m: float = 0.25  # the arm's foot kept at least this far from the gripper (horizontally) ...
    near_s: float = 1.0  # ... taken back over this time, asked of the reach as the align turn is
    posture_deg: float | None = None  # opt-in: the j2-j3 angle the platform brings the arm to (``_posture``) ...
    posture_s: float = 2.0  # ... over this time, asked of the reach as the align turn is
    clear: ClearParams = ClearParams()  # in a room: the margin kept from what the belt heard ...
    arm_keep_m: float = 0.003  # ... the arm it carries able to stop this short of what the simulator says it is near ...
    round: RoundParams = RoundParams()  # ... how the platform goes round what it cannot pass ...
    map: MapParams = MapParams()  # ... and the way round what it has mapped
    # the ranked behaviours, highest first: each chooses only among what the ones before it leave equal
    priorities: tuple[str, ...] = ("clear", "reach", "forward", "align")


# Shares of the acceleration limit tried each tick: a geometric ladder, so the base can both
# change its speed quickly and hold it finely (a coarse step would shake the gripper every tick).
STEPS = (-1.0, -1 / 3, -1 / 9, -1 / 27, 0.0, 1 / 27, 1 / 9, 1 / 3, 1.0)
STEPS2 = np.array([(a, b) for a in STEPS for b in STEPS])  # (C, 2) changes of (v, w)
FINEST = min(abs(s) for s in STEPS if s)


class BaseAgent(StateArrays):
    _fields = (
        "v", "w", "prev_q1", "last_d", "against", "waiting", "seen", "goal_v", "held", "prev_q", "was_engaged", "still_for",
        "turning", "arrived", "best", "idle", "lasting", "still1", "facing",
    )  # fmt: skip

    def __init__(self, body: MobileArm, dt: float, params: BaseParams = BaseParams()):
        self.body, self.dt, self.params = body, dt, params
        self.way = Clearway(body, dt, params.clear)
        self.round = GoRound(body, dt, params.round)
        self.map = EchoMap(body, dt, params.map)
        if params.posture_deg is not None:
            self._posture_geometry(params.posture_deg)
        # the farthest the gripper gets from the shoulder yaw's top (the arm's links beyond it, stretched or not)
        zero = body.arm.zero()[None]
        links = np.concatenate([body.arm.points(zero)[0, 1:], body.arm.fk(zero)], axis=0)
        self.shoulder_reach = float(np.linalg.norm(np.diff(links, axis=0), axis=-1).sum())
        self.reset(0)

    def keep(self, mask: np.ndarray) -> None:
        super().keep(mask)
        self.way.keep(mask)
        self.round.keep(mask)
        self.map.keep(mask)

    def _posture_geometry(self, angle_deg: float) -> None:
        """The arm's pitch plane at the wanted elbow angle: the shoulder's height on the deck, the
        shoulder-to-gripper distance there (the elbow fixes it, the shoulder pitch only turns it) and the
        gripper's offset across the plane from the column's axis (the pitch axes are across it)."""
        arm = self.body.arm
        q = arm.zero()[None].copy()
        q[0, 2] = -np.radians(angle_deg)  # the elbow folds the forearm down, as at the paper's start
        pts, ee = arm.points(q)[0] + self.body.mount, arm.fk(q)[0] + self.body.mount
        self.shoulder_z = pts[2, 2]
        self.reach_at = float(np.hypot(ee[0] - pts[2, 0], ee[2] - pts[2, 2]))
        self.across = float(ee[1] - pts[1, 1])

    def reset(self, batch: int) -> None:
        self.v = np.zeros(batch)
        self.w = np.zeros(batch)
        self.prev_q1 = np.full(batch, np.nan)
        self.last_d = np.full(batch, np.inf)
        self.against = np.zeros(batch, dtype=int)
        self.waiting = np.zeros(batch, dtype=int)
        self.seen = np.zeros((batch, 0))  # the goal last tick
        self.goal_v = np.zeros((batch, 0))  # the goal's velocity as the base has seen it move
        self.held = np.zeros((batch, 0))  # the speed a lasting error has called for
        self.prev_q = np.zeros((batch, 0))  # the blackboard last tick
        self.was_engaged = np.zeros(batch, dtype=bool)  # the base was engaged last tick (the joints had work)
        self.still_for = np.zeros((batch, 0), dtype=int)  # ticks each position joint has stood still with work to do
        self.turning = np.zeros(batch)  # approaching: the way (+1 left, -1 right) it turns round to a goal behind
        self.arrived = np.zeros(batch, dtype=bool)  # approaching: the gripper was on the goal (the arm reaches it)
        self.best = np.full(batch, np.inf)  # the gripper's least distance to this goal ...
        self.idle = np.zeros(batch, dtype=int)  # ... ticks since it last fell by ``progress_m`` ...
        self.lasting = np.zeros(batch, dtype=bool)  # ... and whether the arm is taken as unable to reach it alone
        self.still1 = np.zeros(batch, dtype=int)  # ticks the shoulder (joint1) has stood still
        self.facing = np.zeros(batch, dtype=bool)  # turning the shoulder's direction onto the goal
        self.way.reset(batch)
        self.round.reset(batch)
        self.map.reset(batch)

    def _goal_velocity(self, goal: np.ndarray) -> np.ndarray:
        """The goal's velocity as the base has seen it move (a goal set anew is not moving)."""
        p = self.params
        if self.seen.shape != goal.shape:
            self.seen, self.goal_v = goal.copy(), np.zeros_like(goal)
        moved = goal - self.seen
        jumped = np.linalg.norm(moved, axis=-1, keepdims=True) > p.jump_m
        # The first motion seen is the estimate (averaging it with the "still" it started from would only
        # halve it); later sightings are smoothed into it.
        first = ~np.any(self.goal_v != 0, axis=-1, keepdims=True)
        share = np.where(first, 1.0, p.smooth)
        self.goal_v = np.where(jumped, 0.0, (1 - share) * self.goal_v + share * moved / self.dt)
        self.seen = goal.copy()
        return self.goal_v

    def _lasting(self, goal: np.ndarray, aimed: np.ndarray, d_now: np.ndarray, q1: np.ndarray) -> np.ndarray:
        """Whether the gripper came no closer to this goal for ``lasting_ticks``: an arm that cannot reach a still
        goal within its comfort alone (a broken joint, which nobody is told about, leaves it beyond the arm's
        reach from where the platform stands), so the base takes up the error as it does a moving goal's, until
        the goal is set anew (the platform would otherwise stand there for ever)."""
        p = self.params
        if len(self.best) != len(d_now):
            self.best, self.idle = np.full(len(d_now), np.inf), np.zeros(len(d_now), dtype=int)
            self.lasting, self.facing = np.zeros(len(d_now), dtype=bool), np.zeros(len(d_now), dtype=bool)
            self.still1 = np.zeros(len(d_now), dtype=int)
        self.still1 = np.where(q1 == self.prev_q1, self.still1 + 1, 0)
        new = np.any(goal != aimed, axis=-1)
        closer = d_now < self.best - p.progress_m
        self.best = np.where(new, d_now, np.minimum(self.best, d_now))
        self.idle = np.where(new | closer, 0, self.idle + 1)
        self.lasting = ~new & (self.lasting | ((self.idle >= p.lasting_ticks) & (d_now > p.reached_m)))
        return self.lasting

    def _face_with_arm(self, obs: Observation, local: tuple[np.ndarray, np.ndarray], far: np.ndarray) -> np.ndarray:
        """(B,) the turn rate in place that brings the gripper's plane (the shoulder's direction, off the foot's axis
        by the arm's offset across it), not the platform's heading, onto the goal, where the arm has not come
        closer to a still goal for long (``_lasting``) and the shoulder has stood still all that while (the
        blackboard shows it; nobody says it is broken): the turn the shoulder cannot make.  Matching the gripper's
        error alone drove the platform onto the goal or turned the arm's plane onto it from behind, the shoulder
        pitched back over the top; the approach held back short of a table faced the goal with the heading.
        Only where the goal is within the links' reach of the shoulder.  Within the arm's comfort, once faced,
        the arm has the goal to itself again for ``lasting_ticks``; held back beyond it, the platform holds the
        plane on the goal.  Zero where it is not turning."""
        p, lim = self.params, self.body.limits
        if not self.lasting.any():  # the common case: no row is turning, and no geometry is needed
            self.facing = np.zeros(len(self.lasting), dtype=bool)
            return np.zeros(len(self.lasting))
        q1 = obs.q[:, 0]
        out = (local[0] - local[1][:, 0])[:, :2]
        across = np.cos(q1) * out[:, 1] - np.sin(q1) * out[:, 0]
        to = obs.goal[:, :2] - to_world(local[1][:, 0], obs.base)[:, :2]
        r = np.linalg.norm(to, axis=-1)
        within = np.linalg.norm(obs.goal - to_world(local[1][:, 1], obs.base), axis=-1) < self.shoulder_reach
        aim = np.arctan2(to[:, 1], to[:, 0]) - np.arcsin(np.clip(across / np.maximum(r, 1e-9), -1.0, 1.0))
        off = off_heading(aim - q1, obs.base)
        turning = self.lasting & (self.still1 >= p.lasting_ticks) & within
        apart = r * np.abs(np.sin(off)) > p.facing_m  # the goal's miss across the plane, not an angle
        faced = turning & self.facing & ~apart & ~far
        self.lasting &= ~faced
        self.idle = np.where(faced, 0, self.idle)
        self.facing = turning & ~faced & (self.facing | apart | far)
        rate = np.sign(off) * np.minimum(np.minimum(np.abs(off) / p.approach_s, lim.max_w),
                                         np.sqrt(2 * p.brake * lim.max_dw * np.abs(off)))  # fmt: skip
        rate = np.where(np.abs(rate) < FINEST * lim.max_dw * self.dt / 2, 0.0, rate)  # as ``_candidates``: none is none
        return np.where(self.facing, rate, 0.0)

    def _align_turn(self, obs: Observation, ee: np.ndarray, goal_v: np.ndarray) -> np.ndarray:
        """The gripper velocity of the turn that brings the arm round to the platform's front
        (joint1 toward 0 over ``align_s``), arm held: asking the reach for it makes the platform
        turn toward the arm while the shoulder turns back (the arm keeps the gripper on the goal).
        And of the turn toward where the goal goes, when it goes more than ``face_deg`` off the heading
        (over ``face_s``): the platform never backs, so it must face a goal that moves behind it before it
        can carry the gripper after it, and turning at once also takes the arm's foot away from the
        gripper the goal brings back over it (else the shoulder folds onto its limit).
        Only while the shoulder is seen to move on the blackboard: one that never moves (broken,
        which nobody is told) cannot turn back, and the turn would only throw the gripper off."""
        p = self.params
        follows = np.abs(np.nan_to_num(obs.q[:, 0] - self.prev_q1)) > 0
        off = off_heading(np.arctan2(goal_v[:, 1], goal_v[:, 0]), obs.base)
        behind = (np.linalg.norm(goal_v[:, :2], axis=-1) > p.still_m_s) & (np.abs(off) > np.radians(p.face_deg))
        rate = np.where(follows, obs.q[:, 0] / p.align_s + np.where(behind, off / p.face_s, 0.0), 0.0)
        return _swing(ee, obs.base, rate)

    def _stand_off(self, obs: Observation, ee: np.ndarray) -> np.ndarray:
        """The gripper velocity of the platform's move that takes the arm's foot back to ``near_m`` from the
        gripper where it came closer: carried round (a square driven by the keys), the platform crowded the
        arm lap by lap until the shoulder folded up against its limit and lost the goal.  Only ever farther
        (the approach and the comfortable reach bring it closer); asked of the reach as the align turn is, so
        only while the shoulder pitch and the elbow are seen moving (``_moving_pitch``)."""
        out, now = self._from_column(obs, ee)
        return np.where(self._moving_pitch(), out / np.maximum(now, 1e-9) * np.minimum(now - self.params.near_m, 0.0)
                        / self.params.near_s, 0.0)  # fmt: skip

    def _from_column(self, obs: Observation, ee: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The gripper's horizontal offset from the arm's foot (B, 3), and its length (B, 1)."""
        out = (ee - to_world(self.body.mount, obs.base)) * [1.0, 1.0, 0.0]
        return out, np.linalg.norm(out, axis=-1, keepdims=True)

    def _moving_pitch(self) -> np.ndarray | bool:
        """(B, 1) the shoulder pitch and the elbow both seen moving (``_beyond_arm``'s watch): they can take back a
        move of the platform (one broken cannot, and the move would only throw the gripper off)."""
        return (self.still_for[:, 1:3] == 0).all(axis=1, keepdims=True) if self.still_for.shape[1] > 2 else False

    def _posture(self, obs: Observation, ee: np.ndarray) -> np.ndarray:
        """Opt-in (``posture_deg``): the gripper velocity of the platform's move that brings the column to
        the distance from the gripper at which the arm, the gripper on the goal, has the wanted elbow angle
        (over ``posture_s``), or as near as the goal's height allows (the shoulder under it); only closer.
        Asked of the reach like the align turn: the elbow and the shoulder take it back, so it is asked only
        while both are seen moving (one broken cannot take it back, and the gripper would only be thrown off)."""
        out, now = self._from_column(obs, ee)
        rise = obs.goal[:, 2:3] - self.shoulder_z
        want = np.hypot(np.sqrt(np.maximum(self.reach_at**2 - rise**2, 0.0)), self.across)
        # only ever closer: the platform does not back away to unfold a folded arm (the reach does that)
        return np.where(
            self._moving_pitch(), out / np.maximum(now, 1e-9) * np.maximum(now - want, 0.0) / self.params.posture_s, 0.0
        )

    def _forget_arm(self, obs: Observation, engaged: np.ndarray) -> None:
        """``_beyond_arm``'s watch of the joints on a tick it is not asked: it starts afresh next time."""
        self.prev_q, self.was_engaged = obs.q.copy(), engaged.copy()
        self.still_for = np.zeros((len(obs.q), len(self.body.arm.positions())), dtype=int)

    def _beyond_arm(self, obs: Observation, err: np.ndarray, engaged: np.ndarray) -> np.ndarray:
        """The part of ``err`` that no position joint seen moving can take up: the part normal to the
        directions the moving joints carry the gripper in.  A joint that stood still last tick while the
        joints had work (the base was engaged: the goal moved, or stood beyond the arm's comfort) and the
        others moved, or two ticks running, is taken as unable to move; nobody is told of faults, the
        blackboard shows it.  (The whole arm still for one tick is a tick the swarm missed, not a fault.)
        Zero where every position joint moves (the arm spans every direction), so the arm and the base
        never correct the same error."""
        q = obs.q
        prev = q if self.prev_q.shape != q.shape else self.prev_q
        was, self.prev_q, self.was_engaged = self.was_engaged, q.copy(), engaged.copy()
        joints = list(self.body.arm.positions())
        stood = (q[:, joints] == prev[:, joints]) & was[:, None]  # (B, J)
        if self.still_for.shape != stood.shape:
            self.still_for = np.zeros(stood.shape, dtype=int)
        self.still_for = np.where(stood, self.still_for + 1, 0)
        still = (self.still_for >= 2) | (stood & ~stood.all(axis=1, keepdims=True))
        out = np.zeros_like(err)
        rows = np.flatnonzero(still.any(axis=1))
        if not len(rows):
            return out
        # The gripper's velocity per unit speed of each moving joint in the world, the still ones' zero: the
        # arm's Jacobian in the platform frame, turned by the heading (the mount only shifts it).
        turn = obs.base[rows] * [0.0, 0.0, 1.0]
        cols = to_world(np.swapaxes(jacobian(self.body.arm, q[rows]), -1, -2), turn[:, None, :])[:, joints]
        cols = np.where(still[rows][..., None], 0.0, cols)  # (R, J, 3)
        a = np.swapaxes(cols, 1, 2)  # (R, 3, J)
        reach = a @ (np.linalg.pinv(a) @ err[rows][..., None])  # err's part the moving joints can take
        out[rows] = err[rows] - reach[..., 0]
        return out

    def _approach(self, obs: Observation, column: np.ndarray, gap: np.ndarray,
                  via: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
        """(v, w) wanted to bring the arm's foot within a comfortable reach of a goal that stands still
        beyond it: turn to face the goal, and drive forward as the heading allows (not at all while the
        goal is abeam or behind; toward ``via`` instead where it is known, the way round what the belt has mapped:
        ``agents/echo_map.py``), each at a speed from which the platform can still stop where it
        should (the heading on the goal, the foot ``comfort_m`` from it, or the gripper, ``gap`` from the
        goal, on it: an arm that reaches the goal stretched is not pushed past it; once the gripper has been
        on it, the platform stays where it is).  A goal behind is turned to
        the way the platform already turns, so it does not turn back and forth over the goal's bearing."""
        p, lim = self.params, self.body.limits
        to_goal = bearing(obs.goal if via is None else np.where(np.isnan(via), obs.goal[:, :2], via), obs.base)
        behind = np.abs(to_goal) > 0.75 * np.pi
        way = np.where(self.turning != 0, self.turning, np.where(self.w != 0, np.sign(self.w), np.sign(to_goal)))
        self.turning = np.where(behind, way, 0.0)
        to_goal = np.where(behind & (np.sign(to_goal) != way), to_goal + 2 * np.pi * way, to_goal)
        foot = np.linalg.norm(obs.goal[:, :2] - column, axis=-1) - p.comfort_m
        if via is not None:  # the way's end: stop there (the axle on it)
            foot = np.where(self.map.ending & ~np.isnan(via[:, 0]), np.linalg.norm(via - obs.base[:, :2], axis=-1), foot)
        self.arrived |= gap <= p.arrived_m
        # the gripper's gap as a distance to brake over at gap_brake of the planned deceleration
        ahead = np.where(self.arrived, 0.0, np.maximum(np.minimum(foot, gap * p.gap_brake), 0.0))
        turn = np.minimum(np.minimum(np.abs(to_goal) / p.approach_s, lim.max_w),
                          np.sqrt(2 * p.brake * lim.max_dw * np.abs(to_goal)))  # fmt: skip
        speed = np.minimum(lim.max_v, np.sqrt(2 * p.brake * lim.max_dv * ahead))
        lined = np.maximum(np.cos(to_goal), 0.0)
        if via is not None:  # on the way round what the belt mapped: line up first (a door's mouth leaves no room to turn)
            lined = np.where(np.isnan(via[:, 0]), lined, lined**p.map.line_up)
        return speed * lined, np.sign(to_goal) * turn

    def _reach(self, obs: Observation, ee, err, goal_v, engaged, local, echoes, face) -> tuple[np.ndarray, np.ndarray]:
        """The reactive core and the ranked behaviours (the module's docstring): (v, w) for each row."""
        p, body, dt = self.params, self.body, self.dt
        lim = body.limits
        dv, dw = lim.max_dv * dt, lim.max_dw * dt
        v, w = self._candidates()
        # The part of the error the arm cannot take up (a broken joint) is the base's alone: taken up at once,
        # as fast as the platform's limits allow, not over the horizon that leaves the arm the quick part.
        beyond = self._beyond_arm(obs, err, engaged[:, 0]) * [1.0, 1.0, 0.0]
        take_up = (err - beyond) / p.horizon_s + beyond / dt
        lead = goal_v + take_up + self.held + self._align_turn(obs, ee, goal_v) + self._stand_off(obs, ee)
        if p.posture_deg is not None:
            lead = lead + self._posture(obs, ee)
        want = np.where(engaged, lead, 0.0)
        want = np.where(self.facing[:, None], _swing(ee, obs.base, face), want)
        # the arm held: the same gripper and shoulder in the platform's frame for every candidate
        ee_local, shoulder_local = local[0][:, None, :], local[1][:, None, 2, :]
        carried = (to_world(ee_local, body.drive(obs.base[:, None, :], v, w, dt)) - ee[:, None, :]) / dt
        d = np.linalg.norm((carried - want[:, None, :])[..., :2], axis=-1) * p.horizon_s  # m at the horizon
        base = body.drive(obs.base[:, None, :], v, w, p.horizon_s)  # (B, C, 3)
        goal = (obs.goal + self.goal_v * p.horizon_s)[:, None, :]

        # keep clear, reach the goal, comfortable reach (forward), alignment: lexicographic within bands.
        shoulder = to_world(shoulder_local, base)[..., :2]  # world x, y of the shoulder at the horizon
        excess = np.maximum(np.linalg.norm(goal[..., :2] - shoulder, axis=-1) - p.comfort_m, 0.0)
        misalign = np.abs(obs.q[:, None, 0] - w * p.horizon_s)  # turning so the arm comes round to the front
        costs = {"reach": (d, p.band_m), "forward": (excess, p.band_m), "align": (misalign, 0.0)}
        if echoes is not None:
            costs["clear"] = (self._too_close(obs, v, w, echoes), 0.0)
        choice = _ranked([costs[name] for name in p.priorities if name in costs])
        rows = np.arange(len(choice))
        v, w = v[rows, choice], w[rows, choice]
        still = ~engaged[:, 0]  # the arm's goal: stop, turning included (the platform's turn would move the gripper)
        v = np.where(still, np.maximum(self.v - dv, 0.0), v)
        w = np.where(still, self.w - np.clip(self.w, -dw, dw), w)
        return v, w

    def _candidates(self, least: np.ndarray | float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """(B, C) the (v, w) the platform can take next tick: the ladder of changes from its own last command, never
        slower than ``least`` (0: never backwards)."""
        lim, dt = self.body.limits, self.dt
        least = np.reshape(least, (-1, 1)) if np.ndim(least) else least
        v = np.clip(self.v[:, None] + STEPS2[:, 0] * lim.max_dv * dt, least, lim.max_v)
        w = np.clip(self.w[:, None] + STEPS2[:, 1] * lim.max_dw * dt, -lim.max_w, lim.max_w)
        # a turn within half the ladder's finest step of none is none: the ladder could not otherwise come back to
        # standing still, and a residual turn of a few 1e-5 rad/s left the arm's agents carried, never exploring
        w = np.where(np.abs(w) < FINEST * lim.max_dw * dt / 2, 0.0, w)
        return v, w

    def _too_close(self, obs: Observation, v: np.ndarray, w: np.ndarray, echoes: np.ndarray) -> np.ndarray:
        """(B, C) how far each candidate brings the platform within the margin of an echo (0: it keeps clear)."""
        return np.maximum(self.params.clear.margin_m - self.way.clearance(obs.base, v, w, echoes), 0.0)

    def _nearest(self, cv: np.ndarray, cw: np.ndarray, v: np.ndarray, w: np.ndarray) -> np.ndarray:
        """(B, C) how far each candidate (v, w) is from the wanted ``v``, ``w`` (B,), each in shares of its limit."""
        lim = self.body.limits
        return ((cv - v[:, None]) / lim.max_v) ** 2 + ((cw - w[:, None]) / lim.max_w) ** 2

    def _clear_approach(self, obs, v, w, wanted, approach, column, gap, echoes, mapped) -> tuple[np.ndarray, np.ndarray]:
        """The approach's (v, w) under keep clear, the highest priority: the candidate nearest to what the approach
        wants (or, held back, to going round: ``agents/go_round.py``, where no way round is ``mapped``) among those
        that keep the platform clear."""
        cv, cw = self._candidates()
        too_close = self._too_close(obs, cv, cw, echoes)
        rows = np.arange(len(v))
        admitted = cv[rows, _ranked([(too_close, 0.0), (self._nearest(cv, cw, v, w), 0.0)])]
        dist, to_goal = np.linalg.norm(obs.goal[:, :2] - column, axis=-1), bearing(obs.goal, obs.base)
        face = self.way.facing(obs.base, echoes[:, : self.way.params.near])
        going, rv, rw = self.round.step(obs.belt, to_goal, dist, gap, wanted, admitted, approach & ~mapped, face)
        v, w = np.where(going, rv, v), np.where(going, rw, w)
        if (v < 0).any():  # squaring up, backing the little it may
            cv, cw = self._candidates(np.minimum(v, 0.0))
            too_close = self._too_close(obs, cv, cw, echoes)
        choice = _ranked([(too_close, 0.0), (self._nearest(cv, cw, v, w), 0.0)])
        cv, cw = cv[rows, choice], cw[rows, choice]
        # Wedged (it wants to move, and keep clear admits next to nothing: a corner against what it would turn from):
        # back up a little, over the ground it came over, turning as it wanted (``go_round``'s budget). Far from the
        # goal only standing still counts: there a crawl is the platform lining up in a door's mouth.
        rp = self.params.round
        near = dist < rp.reach_m
        crawl_v, crawl_w = np.where(near, rp.crawl_v, 1e-3), np.where(near, rp.crawl_w, 1e-3)
        wants = (np.abs(v) > crawl_v) | (np.abs(w) > crawl_w)
        wedged = approach & (np.abs(cv) < crawl_v) & (np.abs(cw) < crawl_w) & wants
        back = self.round.back(wedged)
        if back.any():
            bv, bw = self._candidates(np.where(back, -rp.back_v, 0.0))
            far = self._too_close(obs, bv, bw, echoes)
            pick = _ranked([(far, 0.0), (self._nearest(bv, bw, np.full(len(v), -rp.back_v), w), 0.0)])
            cv, cw = np.where(back, bv[rows, pick], cv), np.where(back, bw[rows, pick], cw)
        self.round.moved(np.minimum(cv, 0.0))
        return np.where(approach, cv, v), np.where(approach, cw, w)

    def _carry_clear(self, clearance: np.ndarray, local: tuple[np.ndarray, np.ndarray], v: np.ndarray, w: np.ndarray,
                     rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
        """(v, w) scaled down, together, so that the platform can stop before it carries any point of its arm as far
        as the arm's ``clearance`` (less ``arm_keep_m``): braking at ``brake`` of its limits, after a tick at (v, w);
        in ``rows``, the others as they were.
        A point ``r`` from the platform's centre is carried at most |v| + r |w|; ``r`` is the arm's farthest point's.
        Where the arm is clear, nothing changes; where it is not, the platform no longer sweeps it into something
        its joint agents are not moving it away from (they hold still while the platform turns in place)."""
        p, lim, dt = self.params, self.body.limits, self.dt
        r = np.maximum(np.linalg.norm(local[0][:, :2], axis=-1), np.linalg.norm(local[1][..., :2], axis=-1).max(axis=-1))
        r = r + self.body.footprint.link_radius
        a = (v * v) / (2 * p.brake * lim.max_dv) + r * (w * w) / (2 * p.brake * lim.max_dw)  # braking, at full (v, w)
        b = dt * (np.abs(v) + r * np.abs(w))  # the tick before the brakes
        c = np.maximum(clearance - p.arm_keep_m, 0.0)
        # the largest share s <= 1 with s^2 a + s b <= c
        den = b + np.sqrt(b * b + 4 * a * c)
        s = np.minimum(np.where(den > 0, 2 * c / np.maximum(den, 1e-300), 1.0), 1.0)
        dv, dw = lim.max_dv * dt, lim.max_dw * dt
        return (np.where(rows, np.clip(v * s, self.v - dv, self.v + dv), v),
                np.where(rows, np.clip(w * s, self.w - dw, self.w + dw), w))

    def act(self, obs: Observation) -> np.ndarray:
        """(B, 2): forward speed (m/s) and turn rate (rad/s) for the next tick."""
        p, body, dt = self.params, self.body, self.dt
        lim = body.limits
        if obs.vw is not None and len(obs.vw) == len(self.v):
            # The platform's speed as it is where it parted from my last command by more than a few ticks of
            # latency explain: in real time my commands can go unheard long enough for the platform to stop
            # (the deadman), and accelerating from a speed it does not have would leave it standing.
            lost = (np.abs(obs.vw[:, 0] - self.v) > p.resync_ticks * lim.max_dv * dt) | (
                np.abs(obs.vw[:, 1] - self.w) > p.resync_ticks * lim.max_dw * dt
            )
            self.v, self.w = np.where(lost, obs.vw[:, 0], self.v), np.where(lost, obs.vw[:, 1], self.w)
        # The gripper against the goal it was last sent toward (the goal may have moved on since).
        aimed = self.seen if self.seen.shape == obs.goal.shape else obs.goal
        local = body.arm.fk(obs.q) + body.mount, body.arm.points(obs.q) + body.mount  # gripper, joints: platform frame
        ee = to_world(local[0], obs.base)
        d_now = np.linalg.norm(ee - aimed, axis=-1)
        dv, dw = lim.max_dv * dt, lim.max_dw * dt
        # Reach: the velocity at which the platform should carry the gripper (arm held) is the goal's
        # plus the position error taken up over one horizon (and a lasting one over integral_s more).
        # The platform moves the gripper only in the floor's plane, so only that part counts.
        err = (aimed - ee) * [1.0, 1.0, 0.0]
        if self.held.shape != err.shape:
            self.held = np.zeros_like(err)
        lasting = self._lasting(obs.goal, aimed, d_now, obs.q[:, 0])
        goal_v = self._goal_velocity(obs.goal)
        # Engaged while the goal moves, or while it stands beyond the arm's comfortable reach; a goal
        # that stands still within it is the arm's to reach: the platform stops (both correcting the
        # same error at once would only make them overshoot each other) and forgets the lasting error.
        column = to_world(local[1][:, 0], obs.base)[:, :2]  # the arm's foot: where it stands, however it turns
        far = np.linalg.norm(obs.goal[:, :2] - column, axis=-1) > p.comfort_m
        moving = np.linalg.norm(goal_v, axis=-1) > p.still_m_s
        self.lasting &= ~moving
        face = self._face_with_arm(obs, local, far)
        engaged = (moving | far | lasting)[:, None]
        # A goal that stands still beyond the arm's comfort is approached (``_approach``): the base brings the
        # arm to it, rather than carrying the gripper at a velocity it cannot reach (the error is metres, the
        # speed a third of a metre a second), which left the platform circling and winding up a lasting error.
        approach = far & ~moving
        echoes = via = None
        if obs.belt is not None:
            self.way.see(obs.belt, obs.base)
            self.map.see(obs.belt, obs.base, obs.goal)
            echoes = np.concatenate([self.way.nearest(obs.base), self.map.held_near(obs.base)], axis=1)
            via = self.map.way(obs.base, obs.goal)
        self.held = np.where(engaged & ~approach[:, None], self.held + err * dt / (p.horizon_s * p.integral_s), 0.0)
        if approach.all():  # the swarm's one episode, approaching: no candidates to weigh (a cheaper tick)
            self._forget_arm(obs, engaged[:, 0])
            v, w = self._approach(obs, column, d_now, via)
        else:
            v, w = self._reach(obs, ee, err, goal_v, engaged, local, echoes, face)
            if approach.any():
                v = np.where(approach, (go := self._approach(obs, column, d_now, via))[0], v)
                w = np.where(approach, go[1], w)
            else:
                self.turning = np.zeros(len(v))
        self.arrived &= approach
        w = np.where(approach & self.facing, face, w)  # near the goal: the arm's plane onto it, not the heading
        # Within the comfort the plane's turn is taken as it is, in place, where it keeps clear: the reach, indifferent
        # between turns that hardly move a folded arm's gripper, left the choice to the align turn, which a shoulder
        # that never moves never satisfies (the platform spun round and round).
        turn = self.facing & ~approach
        if turn.any():
            tv, tw = np.maximum(self.v - dv, 0.0), np.clip(face, self.w - dw, self.w + dw)
            if echoes is not None:  # keep clear ranks first, as in the reach's choice
                turn &= self._too_close(obs, tv[:, None], tw[:, None], echoes)[:, 0] == 0.0
            v, w = np.where(turn, tv, v), np.where(turn, tw, w)
        if via is not None:  # come to a standpoint the belt's map gave (square on): no turn left for the arm to wait out
            square = self.map.at_standpoint(obs.goal) & (np.abs(bearing(obs.goal, obs.base)) < np.radians(p.map.square_deg))
            w = np.where(approach & square, 0.0, w)
        wanted = v  # what the approach wants ...
        # ... within the platform's limits (never backwards: only squaring up to what holds it back, ``go_round``)
        v = np.where(approach, np.clip(v, np.maximum(self.v - dv, 0.0), np.minimum(self.v + dv, lim.max_v)), v)
        w = np.where(approach, np.clip(w, np.maximum(self.w - dw, -lim.max_w), np.minimum(self.w + dw, lim.max_w)), w)
        if echoes is not None and approach.any():
            v, w = self._clear_approach(obs, v, w, wanted, approach, column, d_now, echoes, ~np.isnan(via[:, 0]))
        if obs.clearance is not None and echoes is not None and self.map.heard.any():  # in a room the belt heard
            v, w = self._carry_clear(obs.clearance, local, v, w, self.map.heard)

        # Deadlock: platform and shoulder turning against each other with no progress -> wait.
        q1 = obs.q[:, 0]
        dq1 = np.nan_to_num(q1 - self.prev_q1)
        opposed = (np.sign(self.w) * np.sign(dq1) < 0) & (np.abs(self.w * dt + dq1) < 0.25 * np.abs(dq1) + 1e-9)
        stalled = (d_now > self.last_d - p.progress_m) & (d_now > p.reached_m)
        self.against = np.where(opposed & stalled & ~approach, self.against + 1, 0)
        start = (self.against >= p.patience) & (self.waiting == 0)
        self.waiting = np.where(start, p.wait, self.waiting)
        hold = self.waiting > 0
        v = np.where(hold, self.v, v)
        w = np.where(hold, 0.0, w)
        self.waiting = np.maximum(self.waiting - 1, 0)
        self.against = np.where(start, 0, self.against)

        self.prev_q1, self.last_d = q1, d_now
        self.v, self.w = v, w
        return np.stack([v, w], axis=-1)


def _swing(ee: np.ndarray, base: np.ndarray, rate: np.ndarray) -> np.ndarray:
    """(B, 3) the gripper's velocity when the platform turns in place at ``rate`` (B,), the arm held."""
    arm = ee - base  # axle to gripper (the heading's slot is unused)
    return rate[:, None] * np.stack([-arm[:, 1], arm[:, 0], np.zeros_like(rate)], axis=-1)


def _ranked(costs: list[tuple[np.ndarray, float]]) -> np.ndarray:
    """(B,) the candidate each row chooses by ranked behaviours: each (cost (B, C), band) keeps the candidates within
    its band of its best among those the ones before it kept; the last chooses its best."""
    *filters, (last, _) = costs
    kept = np.ones(last.shape, dtype=bool)
    for cost, band in filters:
        cost = np.where(kept, cost, np.inf)
        kept = cost <= cost.min(axis=1, keepdims=True) + band
    return np.argmin(np.where(kept, last, np.inf), axis=1)
