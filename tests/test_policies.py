"""MSMA agents and the comparators, run through the batch harness with plain arrays (no bus)."""

import itertools

import numpy as np
import pytest

from arph.agents.blind import BlindJointAgent
from arph.agents.methods import MethodError, controller
from arph.agents.msma import ModelJointAgent, MsmaParams
from arph.agents.policy import Observation, Team
from arph.agents.team import SCALAR_BELOW, ModelTeam, agent_for, msma_team
from arph.bench.harness import DT, run_batch, start_pose
from arph.sim.joints import advance
from arph.sim.robots import load_arm
from arph.sim.workspace import random_reachable_goals

ARM = load_arm("planar5")
MODES = ["model", "blind"]


@pytest.mark.parametrize("mode", MODES)
def test_one_agent_alone_reduces_the_distance(mode):
    """Four joints locked: joint3's agent alone must bring the end effector closer."""
    locked = {j: 0.3 for j in (0, 1, 3, 4)}
    goals = random_reachable_goals(ARM, locked, 50, seed=3)
    result = run_batch(ARM, msma_team(ARM, mode, DT), goals, sensing=mode, locked=locked, max_ticks=3000)
    start = np.linalg.norm(ARM.fk(start_pose(ARM, locked)) - goals, axis=-1)
    assert np.all(result.distance <= start + 1e-12)
    assert result.reached.mean() == 1.0


@pytest.mark.parametrize("mode", MODES)
def test_locked_joints_never_move_and_limits_hold(mode):
    locked = {1: np.radians(120), 3: np.radians(-60)}
    goals = random_reachable_goals(ARM, locked, 100, seed=4)
    result = run_batch(ARM, msma_team(ARM, mode, DT), goals, sensing=mode, locked=locked)
    assert np.all(result.final_q[:, 1] == np.radians(120))
    assert np.all(result.final_q[:, 3] == np.radians(-60))
    assert np.all(result.final_q >= ARM.lower) and np.all(result.final_q <= ARM.upper)
    np.testing.assert_array_equal(result.reached, np.linalg.norm(ARM.fk(result.final_q) - goals, axis=-1) < 1e-3)


PAIRS = list(itertools.combinations(range(5), 2))


@pytest.mark.slow
@pytest.mark.parametrize("mode", MODES)
def test_any_two_locked_joints_every_random_reachable_goal_is_reached(mode):
    """Every pair, at angles drawn afresh per pair (seeded for reproducibility, never tuned),
    150 goals each, all in one batch with per-episode locks."""
    rng = np.random.default_rng(20261213)
    goals, locks = [], {j: [] for j in range(5)}
    for pair in PAIRS:
        locked = {j: float(rng.uniform(ARM.lower[j], ARM.upper[j])) for j in pair}
        goals.append(random_reachable_goals(ARM, locked, 150, seed=int(rng.integers(1 << 30))))
        for j in range(5):
            locks[j] += [locked.get(j, np.nan)] * 150
    goals = np.concatenate(goals)
    locks = {j: np.array(v) for j, v in locks.items()}
    result = run_batch(ARM, msma_team(ARM, mode, DT), goals, sensing=mode, locked=locks)
    assert result.reached.all(), f"{(~result.reached).sum()} of {len(goals)} missed"


@pytest.mark.parametrize("mode", MODES)
def test_batch_equals_one_episode_at_a_time(mode):
    """Counter-based randomness: a goal's run does not depend on the goals beside it."""
    locked = {0: 0.5, 2: -1.0}
    goals = random_reachable_goals(ARM, locked, 6, seed=5)
    batch = run_batch(ARM, msma_team(ARM, mode, DT), goals, sensing=mode, locked=locked)
    for b in range(len(goals)):
        alone = run_batch(
            ARM, msma_team(ARM, mode, DT), goals[b : b + 1], sensing=mode, locked=locked, episodes=np.array([b])
        )
        assert alone.ticks[0] == batch.ticks[b]
        assert np.array_equal(alone.final_q[0], batch.final_q[b])  # bit for bit: fk sums each row on its own


def test_seed_changes_the_choices_not_the_outcome():
    goals = random_reachable_goals(ARM, {}, 40, seed=6)
    a = run_batch(ARM, msma_team(ARM, "blind", DT, MsmaParams(seed=1)), goals, sensing="blind")
    b = run_batch(ARM, msma_team(ARM, "blind", DT, MsmaParams(seed=2)), goals, sensing="blind")
    assert a.reached.all() and b.reached.all()
    assert not np.array_equal(a.ticks, b.ticks)


@pytest.mark.parametrize(
    ("arm", "locked", "moving", "left"),
    [("planar5", (1, 3), False, 30), ("planar5", (), True, 30), ("manus", (1,), False, 30),
     ("planar5", (1, 3), False, 1), ("planar5", (), True, 2), ("manus", (1,), False, 1)],
)  # fmt: skip
def test_model_team_in_one_pass_equals_one_agent_per_joint(arm, locked, moving, left):
    """ModelTeam (the batch's team, one ModelJointAgent over all joints) decides exactly what separate
    agents decide, episode by episode, through exploration and a spent budget (short patience); also
    when at tick 150 only ``left`` episodes stay and fewer than ``SCALAR_BELOW`` go on as scalar twins."""
    arm = load_arm(arm)
    params = MsmaParams(patience=5, crawl=2, max_explorations=3, seed=4)
    rng = np.random.default_rng(len(locked) + moving)
    b = 40
    fused = msma_team(arm, "model", DT, params)
    separate = Team([agent_for(arm, j, "model", DT, params) for j in range(arm.n)])
    assert isinstance(fused, ModelTeam)
    q = arm.clip(rng.uniform(arm.lower, arm.upper, (b, arm.n)))
    goal = arm.fk(arm.clip(rng.uniform(arm.lower, arm.upper, (b, arm.n))))
    mask = np.broadcast_to(np.isin(np.arange(arm.n), locked), q.shape)
    fused.reset(b), separate.reset(b)
    explored = 0
    for tick in range(300):
        if moving and tick % 3:
            goal = goal + 0.002
        obs = Observation(goal=goal, episode=np.arange(b) + 7, tick=np.full(b, tick), q=q)
        dq = fused.act(obs)
        assert dq.tobytes() == separate.act(obs).tobytes(), f"tick {tick}"  # bit for bit, the sign of 0 too
        if tick == 150:  # finished episodes leave the batch
            keep = np.isin(np.arange(b), np.linspace(0, b - 1, left).astype(int))
            fused.keep(keep), separate.keep(keep)
            q, goal, mask, dq, b = q[keep], goal[keep], mask[keep], dq[keep], int(keep.sum())
        q = advance(arm, q, dq, DT, mask, q.copy())
        explored = max(explored, *(int(a.explored.max()) for a in separate.agents))
    assert (fused.twins is not None) == (left < SCALAR_BELOW)
    for k, j in enumerate(arm.positions()):
        step = fused.agents.step[:, k] if fused.twins is None else [row[k].step for row in fused.twins]
        assert np.array_equal(step, separate.agents[j].step)
    assert explored > 0 or moving  # the exploration branch was taken


def _moving_joints_per_tick(method: str) -> np.ndarray:
    """How many joints move each tick while unfolding toward a goal behind the folded arm."""
    ctl = controller(method, ARM, "model", DT)
    ctl.reset(1)
    q = np.radians([[150, -150, 150, -150, 150]])
    goal = np.array([[0.3, 0.6]])
    counts = []
    for tick in range(150):
        dq = ctl.act(Observation(goal=goal, episode=np.zeros(1, int), tick=np.array([tick]), q=q, ee=ARM.fk(q)))
        counts.append(int((np.abs(dq) > 1e-9).sum()))
        q = advance(ARM, q, dq, DT)
    return np.array(counts)


def test_msma_spreads_the_motion_over_the_joints_md_goes_link_by_link():
    msma, md = _moving_joints_per_tick("msma"), _moving_joints_per_tick("md")
    assert np.median(msma[:50]) >= 4
    assert md.max() == 1


@pytest.mark.parametrize("method", ["md", "dls"])
def test_comparators_reach_goals_without_faults(method):
    goals = random_reachable_goals(ARM, {}, 100, seed=7)
    result = run_batch(ARM, controller(method, ARM, "model", DT), goals, sensing="model", max_ticks=5000)
    assert result.reached.mean() > 0.5


def test_blind_agents_never_see_the_blackboard():
    """The harness gives a blind agent no joint values; it must work from the end effector alone."""
    agent = BlindJointAgent(ARM, 0, DT, MsmaParams())
    agent.reset(1)
    obs = Observation(
        goal=np.array([[0.5, 0.5]]), episode=np.zeros(1, int), tick=np.zeros(1, int), ee=np.array([[1.0, 0]])
    )
    assert obs.q is None and agent.act(obs).shape == (1,)
    model = ModelJointAgent(ARM, 0, DT, MsmaParams())
    model.reset(1)
    with pytest.raises(TypeError):
        model.act(obs)


def test_method_mode_errors():
    with pytest.raises(MethodError, match="valid: msma, md, dls"):
        controller("ik", ARM, "model", DT)
    with pytest.raises(MethodError, match="needs the model"):
        controller("md", ARM, "blind", DT)


def test_model_agents_judge_their_step_against_the_others_continuing():
    """Tracking a moving goal, a model agent expects the other joints to keep their last motion."""
    arm = load_arm("planar5")
    agent = ModelJointAgent(arm, 0, 0.01, MsmaParams())
    agent.reset(1)
    q0 = np.zeros((1, arm.n))
    q1 = q0 + 0.01
    moved = np.array([True])
    agent._others_ahead(
        Observation(goal=np.zeros((1, 2)), episode=np.zeros(1, int), tick=np.zeros(1, int), q=q0), moved
    )
    ahead = agent._others_ahead(
        Observation(goal=np.zeros((1, 2)), episode=np.zeros(1, int), tick=np.ones(1, int), q=q1), moved
    )
    np.testing.assert_allclose(ahead, q0 + 0.02)
    still = agent._others_ahead(
        Observation(goal=np.zeros((1, 2)), episode=np.zeros(1, int), tick=np.ones(1, int), q=q1), ~moved
    )
    np.testing.assert_allclose(still, q1)  # a goal that stands still: the blackboard as it is
