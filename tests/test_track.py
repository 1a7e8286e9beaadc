"""The paper's straight-line task for the mobile MANUS, in the batch harness."""

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from arph.agents.base import BaseParams
from arph.bench.track import SHIFT, STEPS, TrackResult, run_goal, run_path, run_track, start
from arph.cli.app import app
from arph.sim.mobile import to_world
from arph.sim.robots import load_mobile

BODY = load_mobile("mobile-manus")


def test_start_pose_matches_the_papers_table_1():
    q, base = start(BODY, {})
    ee = BODY.fk(q, base)
    # 18 cm right of, 35 cm ahead of and 79 cm above the platform's reference point (0, -0.15).
    np.testing.assert_allclose(ee - [0, -0.15, 0], [0.18, 0.35, 0.79], atol=0.01)


def test_unicycle_drive_is_exact_on_an_arc():
    base = np.array([0.0, 0.0, 0.0])
    quarter = BODY.drive(base, np.float64(np.pi / 2), np.float64(np.pi / 2), 1.0)  # radius 1 m
    np.testing.assert_allclose(quarter, [1.0, 1.0, np.pi / 2], atol=1e-12)


@pytest.mark.parametrize(
    "broken", [{}, *({0: np.radians(a)} for a in (-60, -30, 30, 60)), {1: np.radians(120)}], ids=repr
)
def test_msma_follows_the_line_forward_only_without_stretching(broken):
    r = run_track(BODY, "msma", broken)
    s = r.summary()
    assert len(r.t) == STEPS
    np.testing.assert_allclose(r.target[-1] - r.target[0], SHIFT * (STEPS - 1), atol=1e-12)
    assert s["base_backward_m"] == 0.0  # never backwards: the obstacle sensors face the front
    assert s["base_forward_m"] > 1.0
    assert s["j23_deg_min"] > 20.0  # the arm is never stretched
    assert s["max_error_m"] < (0.003 if broken else 0.001)  # the paper's figure; issue 4's without a fault
    assert s["rms_error_m"] < 0.0015
    for j, angle in broken.items():
        assert np.all(r.q[:, j] == angle)
    if 0 not in broken:
        assert s["final_alignment_deg"] < 10.0  # the platform ends aligned with the arm


def _beyond(q_prev, q, engaged_before=True, agent=None):
    from arph.agents.base import BaseAgent
    from arph.agents.policy import Observation

    _, base = start(BODY, {})
    if agent is None:
        agent = BaseAgent(BODY, 0.06)
        agent.reset(1)
    agent.prev_q, agent.was_engaged = q_prev[None].copy(), np.array([engaged_before])
    obs = Observation(goal=np.zeros((1, 3)), episode=np.zeros(1, int), tick=np.ones(1, int), q=q[None], base=base[None])
    err = np.array([[0.003, -0.002, 0.0]])
    return err[0], agent._beyond_arm(obs, err, np.array([True]))[0], base


def test_the_base_takes_up_what_the_moving_joints_cannot():
    """A shoulder that stood still while the joints had work cannot move the gripper across the arm's plane:
    that part of the error is the base's. Every position joint moving, or no work last tick: nothing is."""
    q, _ = start(BODY, {})
    moved = q.copy()
    moved[[0, 1, 2]] += 0.01
    err, beyond, _ = _beyond(q, moved)
    np.testing.assert_array_equal(beyond, 0.0)
    err, beyond, _ = _beyond(q, q, engaged_before=False)  # nothing to do last tick: standing still says nothing
    np.testing.assert_array_equal(beyond, 0.0)

    shoulder_still = q.copy()
    shoulder_still[[1, 2]] += 0.01
    err, beyond, base = _beyond(q, shoulder_still)
    ee = BODY.fk(shoulder_still, base)
    for j in (1, 2):  # the moving joints carry the gripper in the arm's plane: none of that is left to the base
        nudged = shoulder_still.copy()
        nudged[j] += 1e-6
        column = BODY.fk(nudged, base) - ee
        assert abs(np.dot(beyond, column)) < 1e-9 * np.linalg.norm(column)
    assert np.linalg.norm(beyond) > 0.3 * np.linalg.norm(err)  # and the part across it is
    np.testing.assert_allclose(np.dot(err - beyond, beyond), 0.0, atol=1e-12)  # a projection: the rest is in the plane


def test_the_whole_arm_still_for_one_tick_is_a_missed_tick_for_two_it_is_held():
    from arph.agents.base import BaseAgent

    q, _ = start(BODY, {})
    agent = BaseAgent(BODY, 0.06)
    agent.reset(1)
    err, beyond, _ = _beyond(q, q, agent=agent)  # the swarm missed a tick: nobody moved
    np.testing.assert_array_equal(beyond, 0.0)
    err, beyond, _ = _beyond(q, q, agent=agent)  # still again: the arm is held, the error is the base's
    np.testing.assert_allclose(beyond, err, atol=1e-15)


def test_mim_tracks_without_a_one_tick_lead():
    s = run_track(BODY, "mim").summary()
    assert s["rms_error_m"] < 0.0005  # the target passed is the one for the end of the tick


def test_base_agent_carries_a_held_arm_at_the_goals_velocity():
    """Arm held still, goal moving straight ahead: the base alone matches its speed, never backwards."""
    from arph.agents.base import BaseAgent
    from arph.agents.policy import Observation

    dt, speed = 0.06, 0.05
    q, base = start(BODY, {})
    agent = BaseAgent(BODY, dt)
    agent.reset(1)
    origin = BODY.fk(q, base)
    v_prev = w_prev = 0.0
    for k in range(1, 200):
        goal = origin + [0.0, speed * dt * k, 0.0]  # +y: the platform's heading
        obs = Observation(goal=goal[None], episode=np.zeros(1, int), tick=np.array([k]), q=q[None], base=base[None])
        v, w = BODY.limit(*agent.act(obs)[0], v_prev, w_prev, dt)
        assert v >= 0.0
        base = BODY.drive(base, np.float64(v), np.float64(w), dt)
        v_prev, w_prev = v, w
    assert abs(v - speed) < 0.005
    assert np.linalg.norm(BODY.fk(q, base) - goal) < 0.005


def test_track_cli_json_contract(tmp_path):
    out = tmp_path / "t.json"
    result = CliRunner().invoke(
        app, ["bench", "track", "--scenario", "paper", "--broken", "joint1=-60", "--json", str(out)]
    )
    assert result.exit_code == 0, result.output
    data = json.loads(out.read_text())
    assert len(data["samples"]) == STEPS
    sample = data["samples"][0]
    assert set(sample) == {"t", "ee", "target", "base", "q"} and len(sample["q"]) == 6 and len(sample["base"]) == 3
    assert {"max_error_m", "rms_error_m", "base_backward_m", "final_alignment_deg", "j23_deg_final"} <= set(
        data["summary"]
    )


@pytest.mark.parametrize("args, message", [(["--scenario", "moon"], "valid: paper"), (["--method", "ik"], "valid: msma, mim"),
                                           (["--broken", "joint9=1"], "valid: joint1")])  # fmt: skip
def test_track_bad_input(args, message):
    result = CliRunner().invoke(app, ["bench", "track", *args])
    assert result.exit_code != 0 and message in result.output


def test_base_asks_an_align_turn_only_of_a_shoulder_that_moves():
    from arph.agents.base import BaseAgent
    from arph.agents.policy import Observation

    q, base = start(BODY, {})
    agent = BaseAgent(BODY, 0.06)
    agent.reset(1)
    q = q.copy()
    q[0] = 0.3
    ee = BODY.fk(q, base)[None]
    obs = Observation(goal=ee, episode=np.zeros(1, int), tick=np.zeros(1, int), q=q[None], base=base[None])
    agent.prev_q1 = np.array([0.3])  # the shoulder stood still: nothing asked
    still = np.zeros((1, 3))  # a goal that stands still: no turn toward where it goes
    np.testing.assert_allclose(agent._align_turn(obs, ee, still), 0.0)
    agent.prev_q1 = np.array([0.29])  # it moves: a turn to the left (joint1 > 0), swinging the gripper
    swing = agent._align_turn(obs, ee, still)[0]
    rel = ee[0] - base
    np.testing.assert_allclose(swing, 0.3 / agent.params.align_s * np.array([-rel[1], rel[0], 0.0]))


@pytest.mark.parametrize("goal", [(0.25, 0.45, 0.7), (-0.1, 0.5, 0.5)])
def test_a_near_goal_is_the_arms_the_base_stays(goal):
    body = load_mobile("mobile-manus")
    r = run_goal(body, goal, ticks=1500, held=500)
    err = np.linalg.norm(r.ee - r.target, axis=1)
    assert err[-1] < 1e-3 and err[-500:].max() < 1e-3  # reached and held 5 s
    assert np.linalg.norm(r.base[-1, :2] - r.base[0, :2]) < 0.01


@pytest.mark.parametrize("goal", [(1.5, 2.0, 0.6), (-1.0, 1.2, 0.4)])
def test_a_far_goal_the_base_brings_within_reach(goal):
    body = load_mobile("mobile-manus")
    r = run_goal(body, goal, ticks=4000, held=500)
    err = np.linalg.norm(r.ee - r.target, axis=1)
    assert err[-1] < 1e-3 and err[-500:].max() < 1e-3  # reached and held 5 s
    assert r.summary()["base_backward_m"] == 0.0 and r.summary()["base_forward_m"] > 0.5
    assert body.beyond_reach(*body.home(), np.asarray(goal)) > 0.05  # it was beyond the arm's reach


def test_swarm_track_is_msma_only():
    result = CliRunner().invoke(app, ["bench", "track", "--swarm", "--method", "mim"])
    assert result.exit_code != 0 and "MIM is a central controller" in result.output


def test_joint_agents_counter_the_motion_of_the_base_they_are_shown():
    """A still goal at the gripper and the base's command for this tick driving forward: the joint agents,
    shown it, move to keep the gripper there; not shown it (the base at rest so far), they hold."""
    from arph.agents.msma import MsmaParams
    from arph.agents.policy import Observation
    from arph.agents.team import msma_team
    from arph.sim.joints import advance

    dt = 0.06
    q, base = start(BODY, {})
    ee = BODY.fk(q, base)
    vw = np.array([0.03, -0.05])
    after = BODY.drive(base, *vw, dt)

    def one_tick(base_cmd):
        team = msma_team(BODY.arm, "model", dt, MsmaParams(), body=BODY)
        team.reset(1)
        obs = Observation(goal=ee[None], episode=np.zeros(1, int), tick=np.zeros(1, int), q=q[None],
                          base=base[None], base_cmd=base_cmd)  # fmt: skip
        return advance(BODY.arm, q, team.act(obs)[0], dt)

    np.testing.assert_array_equal(one_tick(None), q)
    countered = one_tick(vw[None])
    assert np.linalg.norm(BODY.fk(countered, after) - ee) < np.linalg.norm(BODY.fk(q, after) - ee)


def test_the_batch_shows_the_joint_agents_where_the_platform_goes(monkeypatch):
    """In the batch, as in the swarm, the base answers first and every joint agent's view of the base next
    tick is where the platform really ends the tick (its command within the platform's limits)."""
    from arph.agents.msma import ModelJointAgent
    from arph.agents.team import ROUNDS

    seen = []
    ahead = ModelJointAgent._base_ahead

    def record(self, obs):
        out = ahead(self, obs)
        if self.joint == 0:
            seen.append(out[0].copy())
        return out

    monkeypatch.setattr(ModelJointAgent, "_base_ahead", record)
    r = run_track(BODY, "msma", {0: np.radians(-30)}, steps=40)
    assert len(seen) == 41 * ROUNDS  # the lead tick, then one per step; each round
    np.testing.assert_allclose(np.array(seen[ROUNDS::ROUNDS]), r.base, atol=1e-12)
    np.testing.assert_array_equal(np.array(seen[ROUNDS - 1 :: ROUNDS]), np.array(seen[::ROUNDS]))
    assert np.ptp(r.base[:, 2]) > 0.01  # the platform did turn


def test_a_joint_agent_waits_for_the_bases_command_of_its_tick():
    """Waited for while the base keeps up; after a wait in vain, not again until it is on time.  The commands
    that arrive during a wait are put once the joint waits (no timers): the test holds on a loaded machine."""
    import threading
    import time

    from arph.agents.watches import BaseWatch
    from arph.bus.messages import BaseCommand

    class Bus:
        swarm = "s"

        def subscribe(self, key, cls, handler):
            assert key.endswith("cmd/base") and cls is BaseCommand
            self.put = handler

    bus, dt, wait = Bus(), 0.06, 0.5
    watch = BaseWatch(bus, BODY, dt, wait)

    def during_the_wait(tick: int, vw=(1.0, 0.0)) -> threading.Thread:
        def put() -> None:
            while watch.asked[0][0] != tick:  # the joint has asked: it waits, or is about to (under the lock)
                time.sleep(0.001)
            bus.put(BaseCommand(vw=vw, tick=tick), "cmd/base")

        thread = threading.Thread(target=put)
        thread.start()
        return thread

    def timed(tick: int) -> tuple[object, float]:
        started = time.monotonic()
        return watch.drive(tick, (0.0, 0.0)), time.monotonic() - started

    assert watch.drive(0, (0.0, 0.0)) is None  # nothing heard from the base: no command, no wait
    bus.put(BaseCommand(vw=(1.0, 0.0), tick=0), "cmd/base")
    assert watch.drive(0, (0.0, 0.0)) == pytest.approx(BODY.limit(1.0, 0.0, 0.0, 0.0, dt))  # within the limits
    during_the_wait(1, (0.0, 0.5))
    assert watch.drive(1, (0.03, 0.0)) == pytest.approx(BODY.limit(0.0, 0.5, 0.03, 0.0, dt))  # waited for it
    got, took = timed(2)
    assert got is None and took >= wait * 0.9  # it answered the tick before: waited, in vain
    got, took = timed(4)
    assert got is None and took < wait / 2  # it fell behind (dead, frozen): no wait
    time.sleep(wait * 1.2)
    bus.put(BaseCommand(vw=(0.0, 0.0), tick=4), "cmd/base")  # a slow base: it answers, but after the wait
    got, took = timed(5)
    assert got is None and took < wait / 2  # the last wait was in vain: not again, though it answered 4
    bus.put(BaseCommand(vw=(1.0, 0.0), tick=6), "cmd/base")  # on time again: here before the joint asks
    assert watch.drive(6, (0.0, 0.0)) is not None
    during_the_wait(7)
    assert watch.drive(7, (0.0, 0.0)) is not None  # and waited for once more
    bus.put(BaseCommand(vw=(1.0, 0.0), tick=0), "cmd/base")  # the simulator restarted: ticks go back
    assert watch.drive(0, (0.0, 0.0)) is not None
    assert watch.drive(1, (0.0, 0.0)) is None  # waited in vain: lagging
    assert watch.drive(2, (0.0, 0.0)) is None  # not waited for ...
    bus.put(BaseCommand(vw=(1.0, 0.0), tick=2), "cmd/base")  # ... but it came within the wait it would have had
    during_the_wait(3)
    assert watch.drive(3, (0.0, 0.0)) is not None  # on time again: waited for


def _first_step(sequential: bool, rounds: int = 1) -> float:
    """The gripper's distance to a goal moved one step along the line, after one tick of the model team."""
    from arph.agents.msma import MsmaParams
    from arph.agents.policy import Observation, Team
    from arph.agents.team import agent_for
    from arph.sim.joints import advance

    dt = 0.06
    q, base = start(BODY, {})
    goal = BODY.fk(q, base) + SHIFT
    agents = [agent_for(BODY.arm, j, "model", dt, MsmaParams(), BODY) for j in range(BODY.arm.n)]
    team = Team(agents, sequential, rounds)
    team.reset(1)
    obs = Observation(goal=goal[None], episode=np.zeros(1, int), tick=np.zeros(1, int), q=q[None], base=base[None])
    return float(np.linalg.norm(BODY.fk(advance(BODY.arm, q, team.act(obs)[0], dt), base) - goal))


def test_joint_agents_deciding_in_turn_take_up_more_of_a_jump_than_deciding_at_once():
    """Each shown the steps of the joints before it, an agent corrects what they leave instead of the whole
    error again (so it takes the whole way to its best value), and the gripper lands closer."""
    assert _first_step(True) < 0.8 * _first_step(False)


def test_a_second_and_third_round_of_turns_take_up_more_of_a_jump():
    """Going round again, each agent revises its step shown all the others' newer ones: coordinate descent
    sweep by sweep (taking a side that beat staying, where the vertex beat the side, did not converge: the
    agents chased each other's overshoot, and the third round ended farther than the first)."""
    one, two, three = (_first_step(True, rounds) for rounds in (1, 2, 3))
    assert two < 0.6 * one and three < 0.75 * two
    assert two < 0.001


def test_a_revised_answer_is_decided_from_the_state_before_the_first():
    """``again`` forgets the first answer: asked again with what it was first shown, an agent gives the same
    step and ends in the same state, however many times it is asked."""
    from arph.agents.msma import ModelJointAgent, MsmaParams
    from arph.agents.policy import Observation

    q, base = start(BODY, {})
    agent = ModelJointAgent(BODY.arm, 1, 0.06, MsmaParams(), BODY)
    agent.reset(1)
    states = []
    for tick in range(3):  # a goal that moves, a few ticks in
        obs = Observation(
            goal=(BODY.fk(q, base) + tick * SHIFT)[None], episode=np.zeros(1, int), tick=np.array([tick]),
            q=q[None], base=base[None], base_cmd=np.zeros((1, 2)), dq_cmd=np.full((1, BODY.arm.n), np.nan),
        )  # fmt: skip
        first = agent.act(obs)
        state = {name: getattr(agent, name).copy() for name in agent._fields}
        for _ in range(2):
            np.testing.assert_array_equal(agent.again(obs), first)
            for name, value in state.items():
                np.testing.assert_array_equal(getattr(agent, name), value, err_msg=name)
        states.append(state["step"])
        q = q + np.eye(BODY.arm.n)[1] * first[0]
    assert len({float(s[0]) for s in states}) > 1  # the state did move on from tick to tick


def test_a_joint_is_shown_the_steps_before_it_and_learns_that_a_broken_one_does_not_follow(monkeypatch):
    """In the batch, the mobile arm's agents decide in turn: joint k sees the steps of joints < k (nan after);
    a broken shoulder's commands are seen not to move it, so the others stop counting on them."""
    from arph.agents.msma import ModelJointAgent

    shown, follows = [], {}
    ahead = ModelJointAgent._others_ahead

    def record(self, obs, *args):
        out = ahead(self, obs, *args)
        shown.append((self.joint, np.isfinite(obs.dq_cmd[0]).copy()))
        follows[self.joint] = self.follows[0].copy()
        return out

    monkeypatch.setattr(ModelJointAgent, "_others_ahead", record)
    run_track(BODY, "msma", {0: np.radians(-60)}, steps=30)
    for joint, finite in shown[:3]:
        assert finite.tolist() == [k < joint for k in range(BODY.arm.n)]
    assert follows[2][0] < 0.1 and follows[2][1] > 0.9  # the broken shoulder, the free upper arm


def test_a_joint_agent_is_shown_the_commands_of_the_base_and_the_other_joints_round_by_round():
    """The swarm's side of deciding in turn: joint2 (index 1) waits, within one wait for the whole tick, for
    the base's command and joint1's step (first round), then for joint1's revised step and joint3's first
    (second round); a step that does not come in time is not shown, or its earlier round is; and it is shown
    each joint's final step of the tick before."""
    import threading

    from arph.agents.host import TurnWatch
    from arph.bus.messages import BaseCommand, Command

    class Bus:
        swarm = "s"
        handlers: dict = {}

        def subscribe(self, key, cls, handler):
            self.handlers[key.rsplit("/", 1)[-1]] = handler

    bus, dt = Bus(), 0.06
    watch = TurnWatch(bus, BODY, 1, dt, 0.5 * dt)
    assert sorted(bus.handlers) == ["base", "joint1", "joint3"]  # not itself, nor the wrist

    def put(name, dq, tick, round=0, final=False):
        bus.handlers[name](Command(dq=dq, tick=tick, round=round, final=final), name)

    bus.handlers["base"](BaseCommand(vw=(0.0, 0.0), tick=0), "base")
    put("joint1", 0.01, 0)
    base_cmd, dq_cmd, dq_last = watch.shown(0, (0.0, 0.0))
    assert base_cmd == (0.0, 0.0) and dq_cmd[0] == 0.01 and np.isnan(dq_cmd[1:]).all()
    assert np.isnan(dq_last).all()  # no tick before
    put("joint3", 0.04, 0)  # joint3's first round, after mine; joint1's second a little later
    threading.Timer(0.005, put, ("joint1", 0.015, 0, 1, True)).start()
    again = watch.again(0, 1)
    assert again.dq_cmd[0] == 0.015 and again.dq_cmd[2] == 0.04 and again.base_cmd == (0.0, 0.0)
    put("joint3", 0.05, 0, 1, True)

    bus.handlers["base"](BaseCommand(vw=(0.0, 0.0), tick=1), "base")
    put("joint1", 0.02, 1)
    _, dq_cmd, dq_last = watch.shown(1, (0.0, 0.0))
    assert dq_cmd[0] == 0.02 and dq_last[0] == 0.015 and dq_last[2] == 0.05  # the final steps of tick 0
    late = watch.again(1, 1).dq_cmd  # neither joint1's second round nor joint3's first came in time
    assert late[0] == 0.02 and np.isnan(late[1:]).all()  # joint1's first round is all there is of it


def _driven(legs, speed: float, pause: int = 50, dt: float = 0.01) -> tuple[list[np.ndarray], list[tuple[int, int]]]:
    """A goal driven from the home gripper along ``legs`` ((dx, dy) unit directions, metres each) at ``speed``, a
    pause after each leg; the path, and each leg's ticks."""
    q, base = BODY.home()
    goal, path, legs_at = BODY.fk(q, base), [], []
    for (dx, dy), metres in legs:
        begin = len(path)
        for _ in range(round(metres / speed / dt)):
            goal = goal + np.array([dx, dy, 0.0]) * speed * dt
            path.append(goal)
        legs_at.append((begin, len(path)))
        path += [goal] * pause
    return path, legs_at


def test_a_goal_that_stops_is_not_overrun_by_the_braking_base():
    path, [(_, stop)] = _driven([((0, 1), 0.15)], speed=0.05)
    r = run_path(BODY, path)
    error = np.linalg.norm(r.ee - r.target, axis=1)
    # the platform brakes for 9 ticks after the goal stops, the arm takes its travel back as it comes
    assert r.v[stop] > 0.0 and r.v[-1] == 0.0
    assert error[stop:].max() < 1e-3 and error[-1] < 4e-4


def test_a_goal_driven_behind_the_platform_is_turned_to_and_the_arm_not_folded():
    path, _ = _driven([((0, -1), 0.15)], speed=0.05, pause=0)  # the platform faces +y: straight back
    turned = {face: run_path(BODY, path, base_params=BaseParams(face_deg=face)) for face in (90.0, 180.0)}

    def reach(r: TrackResult) -> float:  # the gripper's horizontal distance from the arm's foot at the end
        return float(np.linalg.norm((r.ee[-1] - to_world(BODY.mount, r.base[-1]))[:2]))

    facing, never = turned[90.0], turned[180.0]
    assert abs(facing.base[199, 2] - np.pi / 2) > np.radians(45)  # turned toward where the goal goes, within 2 s
    assert np.linalg.norm(facing.ee - facing.target, axis=1).max() < 1e-3
    assert reach(facing) >= 0.24 > 0.2 > reach(never)  # kept off the column; without the turn the arm folds over it
    assert abs(never.base[-1, 2] - np.pi / 2) < np.radians(5)


def test_driven_round_a_square_the_arm_keeps_the_goal_and_off_its_shoulder_limit():
    path, legs = _driven([(d, 1.0) for d in ((0, 1), (-1, 0), (0, -1), (1, 0))], speed=0.2)
    r = run_path(BODY, path)
    error = np.linalg.norm(r.ee - r.target, axis=1)
    for begin, end in legs:  # each leg after its first 0.5 s (the goal's jump from still to 20 cm/s): never lost
        assert error[begin + 50 : end].max() < 5e-3  # (crowded onto joint2's limit, the arm lost it by 16 cm)
    assert np.degrees(r.q[:, 1].max()) < np.degrees(BODY.arm.upper[1]) - 15  # the shoulder pitch never folds onto it
