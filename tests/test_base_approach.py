"""The base agent approaching a goal that stands still beyond the arm's comfort, in any direction: it
turns to face the goal and drives forward, never backwards and never circling, and the arm reaches the
goal and holds it; in real time, the platform keeps the base's (v, w) through a tick the base missed."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from arph.agents.base import BaseAgent
from arph.agents.msma import MsmaParams
from arph.agents.policy import Observation
from arph.agents.team import msma_team
from arph.bench.room import run_room
from arph.bench.track import run_goal
from arph.bus.messages import BaseCommand, Command
from arph.sim.clocks import STALE_TICKS
from arph.sim.inbox import Inbox
from arph.sim.robots import load_mobile
from arph.sim.scene import scene_from_toml

BODY = load_mobile("mobile-manus")


@pytest.mark.slow
@pytest.mark.parametrize("goal", [(1.32, -0.87, 0.82), (0.1, -2.0, 0.6), (-2.0, 0.3, 0.5)],
                         ids=["behind-right", "behind", "left"])  # fmt: skip
def test_a_far_goal_in_any_direction_is_approached_forward_without_circling(goal):
    q, base = BODY.home()
    beyond = BODY.beyond_reach(q, base, np.asarray(goal))
    r = run_goal(BODY, goal, ticks=1500, held=300)
    err = np.linalg.norm(r.ee - r.target, axis=1)
    reached = np.flatnonzero(err < 1e-3)
    assert len(reached) and reached[0] * 0.01 < beyond / BODY.limits.max_v + 8.0
    assert err[-300:].max() < 1e-3  # held 3 s
    assert r.summary()["base_backward_m"] == 0.0
    turns = np.diff(r.base[:, 2])
    assert np.abs(turns).sum() < abs(turns.sum()) + 0.05  # one way round, not back and forth
    assert np.abs(turns).sum() < np.pi + 0.3  # never more than the half turn to face a goal behind


@pytest.mark.slow
@pytest.mark.parametrize(("q_deg", "heading_deg", "goal"), [
    ((-11.4, -51.2, 43.0), 118.4, (-0.149, -1.937, 0.481)),  # the shoulder pitched back toward it: over the top
    ((-10.0, 21.6, 34.2), 158.7, (1.962, -1.212, 0.539)),  # joint1 the long way round to its limit
], ids=["pitched", "swung"])  # fmt: skip
def test_a_goal_behind_is_reached_without_the_arm_pinned_at_a_limit_by_the_turn(q_deg, heading_deg, goal):
    q = np.zeros(BODY.arm.n)
    q[:3] = np.radians(q_deg)
    base = np.array([0.0, 0.0, np.radians(heading_deg)])
    beyond = BODY.beyond_reach(q, base, np.asarray(goal))
    r = run_goal(BODY, goal, ticks=2000, held=1, start=(q, base))
    err = np.linalg.norm(r.ee - r.target, axis=1)
    assert err[-1] < 1e-3 and r.t[-1] < beyond / BODY.limits.max_v + 6.0
    in_place = (np.abs(r.v) < 1e-3) & (np.abs(np.diff(r.base[:, 2], prepend=base[2])) > 1e-5)
    assert in_place[:50].all()  # it turns in place first ...
    assert np.abs(np.degrees(r.q[:, :3])).max() < 178  # ... and the arm, waiting, never comes to a limit
    first = np.flatnonzero(~in_place)[0]
    np.testing.assert_array_equal(r.q[first - 1], q)  # no joint moved while it turned to the goal


def test_the_base_accelerates_from_the_platforms_speed_when_its_commands_went_unheard():
    agent = BaseAgent(BODY, 0.01)
    agent.reset(1)
    q, base = BODY.home()
    obs = Observation(goal=np.array([[0.1, 3.0, 0.6]]), episode=np.zeros(1, int), tick=np.zeros(1, int),
                      q=q[None], base=base[None], vw=np.array([[0.0, 0.0]]))  # fmt: skip
    agent.v[:] = 0.2  # it believes the platform drives; the platform stood (its commands were lost)
    v, _ = agent.act(obs)[0]
    assert v <= BODY.limits.max_dv * 0.01 + 1e-12
    agent.v[:] = 0.2
    obs.vw = np.array([[0.2 - 2 * BODY.limits.max_dv * 0.01, 0.0]])  # a tick or two of latency: its own command holds
    v, _ = agent.act(obs)[0]
    assert v > 0.2


def test_real_time_keeps_the_bases_velocity_through_a_missed_tick_until_the_deadman():
    inbox = Inbox(2, base=True)
    inbox.put(2, BaseCommand(vw=(0.2, 0.1), tick=10))
    inbox.put(0, Command(dq=0.01, tick=10, final=True))
    dq, vw = inbox.take(10, 10 - STALE_TICKS)
    assert dq.tolist() == [0.01, 0.0] and vw.tolist() == [0.2, 0.1]
    dq, vw = inbox.take(11, 11 - STALE_TICKS)  # nobody answered 11: a joint's step is not driven twice ...
    assert dq.tolist() == [0.0, 0.0] and vw.tolist() == [0.2, 0.1]  # ... the base's velocity holds
    assert inbox.take(10 + STALE_TICKS + 1, 11)[1] is None  # the deadman
    inbox.put(2, BaseCommand(vw=(0.2, 0.1), tick=20))
    assert inbox.take(20, 20)[1] is not None and inbox.take(21, 21)[1] is None  # lockstep: its own tick's only


def test_the_far_postures_benchmark_times_each_goal_against_its_budget():
    from arph.bench.far_postures import run_postures, summary

    rows = run_postures(goals=2, seed=5, sector=(60.0, 120.0))
    s = summary(rows)
    assert s["goals"] == 2 and s["reached"] == sum(r["seconds"] is not None for r in rows)
    assert all(r["budget_s"] >= 5.0 for r in rows) and s["median_s"] <= s["max_s"]



@settings(max_examples=60, deadline=None)
@given(st.floats(-1.0, 1.0))
def test_the_platform_can_always_come_back_to_standing_still(share):
    """From any turn, choosing each tick the candidate nearest to none stops the turn exactly, within the ticks its
    deceleration takes and a few: a residual turn of 1e-5 rad/s, which the ladder of changes alone can never take
    back, counted as the platform carrying the arm, whose agents then never explored."""
    agent = BaseAgent(BODY, 0.01)
    agent.reset(1)
    dw = BODY.limits.max_dw * 0.01
    agent.w = np.array([share * BODY.limits.max_w])
    for _ in range(int(BODY.limits.max_w / dw) + 5):
        _, w = agent._candidates()
        agent.w = w[:, np.argmin(np.abs(w[0]))]
    assert agent.w[0] == 0.0


# An open floor: the platform starts anywhere in a metre square, the goals 1.5 m round a point 2-4 m off.
OPEN = scene_from_toml("[start]\nx = [0, 1]\ny = [0, 1]\n" + "".join(
    f'[[goal]]\nname = "g{i}"\np = [{3 + 1.5 * np.cos(a):.3f}, {3 + 1.5 * np.sin(a):.3f}, 0.8]\n'
    for i, a in enumerate(np.radians([0, 90, 180, 270]))), "open")  # fmt: skip


@pytest.mark.slow
def test_a_broken_shoulder_is_made_up_by_the_platform_turning_the_arms_plane_onto_a_still_goal():
    """joint1 locked 60 deg off the platform's front, nobody told: the approach faces each goal with the heading, so
    the arm's plane misses it; the base, seeing the gripper come no closer while the shoulder stands still, turns
    the plane onto it (the base before this stood there for ever: none of 16 such episodes reached)."""
    r = run_room(BODY, OPEN, 4, locked={0: np.radians(60)}, seed=3, max_seconds=60)
    assert r.reached.all(), r.distance
    assert r.collisions.sum() == 0


@pytest.mark.parametrize("folded_deg", [(-25, -179), (30, -90), (60, 40)])
def test_the_plane_is_turned_onto_a_goal_near_the_foot_without_spinning(folded_deg):
    """joint1 locked 100 deg off the front and the arm held still in any posture, the goal within the comfort
    and off the arm's plane: the base turns in place until the plane passes through the goal, then stands still
    (the reach, indifferent between turns that hardly move a folded gripper, left the choice to an align turn a
    locked shoulder never satisfies: the platform spun round and round; a residual turn of 1e-14 rad/s would
    leave the arm's agents carried, never exploring)."""
    dt = 0.01
    q = np.radians([[-100.0, *folded_deg, 0.0, 0.0, 0.0]])
    base, vw = np.array([[1.6, 3.7, 1.43]]), np.zeros((1, 2))
    goal = np.array([[1.673, 4.216, 1.0]])
    agent = BaseAgent(BODY, dt)
    agent.reset(1)
    turned, heading = 0.0, base[0, 2]
    for tick in range(2500):
        ee = BODY.fk(q, base)
        obs = Observation(goal=goal, episode=np.zeros(1, dtype=int), tick=np.full(1, tick), ee=ee, q=q, base=base, vw=vw)
        v, w = BODY.limit(*agent.act(obs).T, vw[:, 0], vw[:, 1], dt)
        base, vw = BODY.drive(base, v, w, dt), np.stack([v, w], -1)
        turned += abs(base[0, 2] - heading)
        heading = base[0, 2]
    assert turned < 2 * np.pi
    # the gripper's plane through the goal: the goal as far across the shoulder's direction as the gripper is
    c, s = np.cos(base[0, 2] + q[0, 0]), np.sin(base[0, 2] + q[0, 0])

    def across(p: np.ndarray) -> float:
        return c * (p[1] - base[0, 1]) - s * (p[0] - base[0, 0])

    assert abs(across(goal[0]) - across(BODY.fk(q, base)[0])) < 1e-3
    assert np.all(vw == 0.0)


@pytest.mark.parametrize(("bearing_deg", "waits"), [(120.0, True), (-80.0, True), (20.0, False)])
def test_the_arm_waits_out_a_turn_toward_a_far_goal_abeam_even_while_the_platform_drives(bearing_deg, waits):
    """The platform turning toward a still goal 3 m off and more than 60° off its heading brings it round to its
    front: the model agents hold their joints (a joint chasing it would swing round to a limit after a goal the
    turn brings back), whether the platform drives as it turns or not; toward a goal ahead the arm reaches."""
    arm = BODY.arm
    team = msma_team(arm, "model", 0.01, MsmaParams(), body=BODY)
    team.reset(1)
    q, base = BODY.home()
    a = base[2] + np.radians(bearing_deg)
    goal = np.array([[base[0] + 3.0 * np.cos(a), base[1] + 3.0 * np.sin(a), 0.7]])
    moved = []
    for tick in range(5):
        obs = Observation(goal=goal, episode=np.zeros(1, int), tick=np.array([tick]), ee=BODY.fk(q, base)[None],
                          q=q[None], base=base[None], vw=np.array([[0.2, 0.4]]), base_cmd=np.array([[0.2, 0.4]]))  # fmt: skip
        moved.append(np.abs(team.act(obs)[0]).max())
    assert (max(moved) == 0.0) == waits
