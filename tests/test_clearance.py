"""Joint agents keep the arm clear in a room (issue 21, item 4): the rule (agents/clearance.py) and the arm reaching
over a table's edge (benchmarks/room_arm.py)."""

import numpy as np
import pytest

import arph.bench.room as room_bench
from arph.agents.blind import BlindJointAgent
from arph.agents.clearance import WITHIN_M, KeepClear, judged, within
from arph.agents.msma import ModelJointAgent, MsmaParams
from arph.agents.policy import Observation
from arph.agents.team import msma_team
from arph.bench.room_arm import arm_table, run_arm_table
from arph.sim.contact import Room
from arph.sim.robots import load_robot
from arph.sim.scene import Scene

ARM, BODY = load_robot("mobile-manus")
MARGIN = MsmaParams().clear_m
RNG = np.random.default_rng(21)


def test_a_trial_within_the_margin_loses_to_any_outside_it_and_the_clearer_within_wins():
    d = RNG.uniform(0.0, 5.0, (2, 10_000))  # distances to the goal, the first row's against the second's
    c = RNG.uniform(-0.05, 0.08, (2, 10_000))
    reserve = RNG.uniform(0.0, 0.02, 10_000)
    s = judged(d, c, MARGIN, reserve)
    keep = np.minimum(MARGIN, np.maximum(d, reserve))
    inside = c < keep
    assert np.array_equal(within(s), inside)
    one_in = inside[0] & ~inside[1]
    assert one_in.any() and np.all(s[0, one_in] > s[1, one_in])
    both = inside.all(axis=0) & (keep[0] == keep[1])
    assert both.any() and np.array_equal(s[0, both] < s[1, both], c[0, both] > c[1, both])
    assert np.all(s[~inside] < WITHIN_M)


def test_clear_by_more_than_the_margin_and_its_band_a_trial_is_judged_by_its_distance_alone():
    d = RNG.uniform(0.0, 5.0, 1000)
    c = 2 * MARGIN + RNG.uniform(0.0, 1.0, 1000)
    assert np.array_equal(judged(d, c, MARGIN), d)
    # Within the band (outside the margin) the nearer to the margin, the worse; never as bad as within it.
    band = judged(np.full(50, 1.0), np.linspace(MARGIN, 2 * MARGIN, 50), MARGIN)
    assert np.all(np.diff(band) < 0) and band[-1] == 1.0 and band[0] < WITHIN_M


def test_the_margin_gives_way_near_the_goal_and_never_to_contact():
    """A gripper on a goal a centimetre above a table is within a 2 cm margin: the closer to the goal, the less margin,
    but in contact (negative clearance) a trial is within it wherever it is."""
    assert not within(judged(np.array(0.004), np.array(0.006), MARGIN))
    assert within(judged(np.array(0.5), np.array(0.006), MARGIN))
    assert within(judged(np.array(0.0), np.array(-1e-4), MARGIN))
    assert within(judged(np.array(0.004), np.array(0.006), MARGIN, reserve=0.008))


def test_a_ticks_trials_are_judged_in_one_measure_as_each_alone():
    scene = arm_table(BODY, 1)
    room, base = Room(BODY, scene), np.tile(scene.start, (5, 1))
    keep = KeepClear(room, MARGIN)
    configs = np.tile(BODY.home()[0], (3, 5, 1)) + RNG.uniform(-1.0, 1.0, (3, 5, ARM.n))
    goal = np.array(scene.goals * 5)
    d = [RNG.uniform(0, 1, 5) for _ in configs]
    alone = [
        judged(x, room.arm_clearance(q, base), MARGIN, keep.reserve(goal)) for x, q in zip(d, configs, strict=True)
    ]
    for seen in (
        None,
        room.arm_clearance(configs[0], base),
    ):  # not shown the clearance, or shown it where configs[0] is
        obs = Observation(goal=goal, episode=np.arange(5), tick=np.zeros(5), q=configs[0], base=base, clearance=seen)
        np.testing.assert_allclose(keep.judge(obs, configs, base, d), alone, rtol=0, atol=1e-12)


def test_the_measure_is_skipped_only_where_no_trial_can_come_within_the_margin_and_its_band():
    """Random trials about random postures in the table's room: wherever the measure was skipped, every trial's
    clearance is beyond the margin and its band (the bound on how far a trial moves the arm holds)."""
    scene = arm_table(BODY, 1)
    room, keep = Room(BODY, scene), KeepClear(Room(BODY, scene), MARGIN)
    base = np.tile(scene.start, (1, 1))
    skipped = 0
    for _ in range(300):
        q = ARM.clip(BODY.home()[0] + RNG.uniform(-2.0, 2.0, ARM.n))[None]
        configs = q + RNG.uniform(-0.05, 0.05, (3, 1, ARM.n)) * (RNG.uniform(size=(3, 1, ARM.n)) < 0.3)
        ahead = base + RNG.uniform(-0.01, 0.01, 3)
        obs = Observation(goal=np.array(scene.goals), episode=np.zeros(1), tick=np.zeros(1), q=q, base=base,
                          clearance=room.arm_clearance(q, base))  # fmt: skip
        d = [np.ones(1) for _ in configs]
        if keep.judge(obs, configs, ahead, d) is d:
            skipped += 1
            assert room.arm_clearance(configs, ahead).min() > 2 * MARGIN
    assert skipped > 10


def test_well_clear_of_everything_a_room_changes_no_joint_agents_step():
    """The empty room (its floor, the platform): a model team told of it steps as one told of nothing while the arm
    is clear by more than the margin and its band."""
    room = Room(BODY, Scene("empty"))
    q0, base = BODY.home()
    goals = BODY.fk(q0, base) + RNG.uniform(-0.1, 0.1, (6, 3))
    told, deaf = (msma_team(ARM, "model", 0.01, MsmaParams(), body=BODY, room=r) for r in (room, None))
    q, bases = np.tile(q0, (6, 1)), np.tile(base, (6, 1))
    for team in (told, deaf):
        team.reset(6)
    for tick in range(60):
        obs = Observation(goal=goals, episode=np.arange(6), tick=np.full(6, tick), ee=BODY.fk(q, bases), q=q, base=bases,
                          base_cmd=np.zeros((6, 2)), vw=np.zeros((6, 2)))  # fmt: skip
        assert room.arm_clearance(q, bases).min() > 2 * MARGIN
        dq = told.act(obs)
        np.testing.assert_array_equal(dq, deaf.act(obs))
        q = ARM.clip(q + dq)


def test_a_blind_probe_that_brought_the_arm_within_the_margin_is_returned_though_the_gripper_got_closer():
    agent = BlindJointAgent(ARM, 1, 0.01, MsmaParams())
    agent.reset(1)
    goal, ee = np.array([[1.0, 0.0, 0.8]]), np.array([[0.5, 0.0, 0.8]])

    def seen(tick, ee, clearance):
        return Observation(
            goal=goal, episode=np.zeros(1, int), tick=np.array([tick]), ee=ee, clearance=np.array([clearance])
        )

    probe = agent.act(seen(0, ee, 0.1))
    assert probe[0] != 0
    back = agent.act(seen(1, ee + [[0.01, 0, 0]], MARGIN / 2))  # closer to the goal, but within the margin
    assert back[0] == -probe[0]


class _Unseen:
    """A room no blind agent may look at."""

    def __getattr__(self, name):
        raise AssertionError(f"a blind agent read the room's {name}")


@pytest.mark.parametrize(("mode", "locked"), [("model", {}), ("model", {2: np.radians(-105)}), ("blind", {})])
def test_the_arm_reaches_over_the_tables_edge_without_touching_anything(mode, locked, monkeypatch):
    """Random goals on a table beside the standing platform: each reached within 1 mm and no contact, with a broken
    shoulder too; blind agents are handed a room they never look at (they see only the clearance published)."""
    if mode == "blind":
        team = room_bench.msma_team
        monkeypatch.setattr(
            room_bench, "msma_team", lambda *a, body=None, room=None: team(*a, body=body, room=_Unseen())
        )
    result = run_arm_table(BODY, 3, mode=mode, locked=locked, seed=5, max_seconds=20.0)
    assert result.reached.all(), result.distance
    assert result.arm_collisions.sum() == 0 and result.min_clearance_arm.min() >= 0.0
    assert result.base_collisions.sum() == 0


def test_an_exploration_whose_next_step_would_bring_the_arm_within_the_margin_ends():
    """Postures just outside the margin and a joint exploring toward it: its agent ends the exploration and takes the
    rule's step, which keeps the margin; an exploration whose step stays clear goes on."""
    scene = arm_table(BODY, 1)
    room, base = Room(BODY, scene), np.array([scene.start])
    ended = went_on = 0
    postures = ARM.clip(BODY.home()[0] + RNG.uniform(-1.5, 1.5, (8000, ARM.n)) * [1, 1, 1, 0, 0, 0])
    near = room.arm_clearance(postures, base)
    close = (near > MARGIN) & (near < MARGIN + 0.005)
    for q, c in zip(postures[close][:200, None], near[close][:200], strict=True):
        j = int(RNG.integers(0, 3))
        agent = ModelJointAgent(ARM, j, 0.01, MsmaParams(), body=BODY, room=room)
        agent.reset(1)
        toward = RNG.choice([-1.0, 1.0])
        agent.target = np.array([ARM.clip(q[0] + toward * 1.0 * np.eye(ARM.n)[j])[j]])
        step = q.copy()
        step[0, j] += np.clip(agent.target[0] - q[0, j], -agent.max_step, agent.max_step)
        obs = Observation(goal=np.array([scene.goals[0]]), episode=np.zeros(1, int), tick=np.ones(1, int), q=q, base=base,
                          base_cmd=np.zeros((1, 2)), vw=np.zeros((1, 2)), clearance=np.array([c]))  # fmt: skip
        move = agent.act(obs)
        moved = q.copy()
        moved[0, j] += move[0]
        if room.arm_clearance(step, base)[0] < MARGIN:
            ended += 1
            assert np.isnan(agent.target[0]) and room.arm_clearance(moved, base)[0] >= MARGIN
        else:
            went_on += 1
            assert agent.target[0] == agent.target[0] and move[0] == pytest.approx(step[0, j] - q[0, j], abs=1e-12)
    assert ended > 3 and went_on > 3
