"""The agent process's scalar fast paths (model and blind) are the batch rule, bit for bit.

Closed-loop episodes (each team's moves drive its own arm) from random starts and goals, with locked
joints and short patience so that the stuck watch, exploration, the spent budget and the hold all
happen, and with moving goals (tracking); every tick each agent's step must be *equal* to the batch
agent's at B = 1, not close: the lockstep swarm must give the batch harness's ticks.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from arph.agents.msma import ModelJointAgent, MsmaParams
from arph.agents.policy import Observation
from arph.agents.scalar import ScalarModelAgent
from arph.agents.scalar_blind import ScalarBlindAgent
from arph.agents.team import agent_for
from arph.sim.joints import advance
from arph.sim.planar import load_planar
from arph.sim.robots import load_arm

DT = 0.01
BRANCHY = MsmaParams(patience=5, crawl=2, max_explorations=3, seed=5)  # explores and spends its budget quickly


# Each mode's twin, what it is shown of a tick, and the state that must agree with its batch agent's.
TWINS = {
    "model": (ScalarModelAgent, lambda q, ee: q, ("step", "explored", "idle", "velocity")),
    "blind": (ScalarBlindAgent, lambda q, ee: ee, ("step", "explored", "idle", "sweep", "pos")),
}


def _episode(arm, params, rng, ticks=400, locked=(), moving=False, floats=False, mode="model", moving_from=0, goal=None):
    """Run a batch team and a scalar team side by side on one arm, the model team reading the blackboard, the blind
    one the end effector; every step and state must agree.  ``floats``: the scalar team reads the arm as an agent
    process of a planar arm does, as floats from its file (no numpy).  ``moving``: the goal moves from tick
    ``moving_from`` on (two ticks of three); ``goal``: this one instead of a drawn (reachable) one."""
    twin, shown, state = TWINS[mode]
    joints = arm.positions()
    batch = {j: agent_for(arm, j, mode, DT, params) for j in joints}
    model = load_planar(arm.name) if floats else None
    scalar = {j: twin(model, j, DT, params) if floats else twin.of(batch[j]) for j in joints}
    for j in joints:
        batch[j].reset(1)
    q = arm.clip(rng.uniform(arm.lower, arm.upper))
    drawn = arm.fk(arm.clip(rng.uniform(arm.lower, arm.upper)))
    goal = drawn if goal is None else np.asarray(goal, dtype=float)
    episode = int(rng.integers(1, 2**31))
    mask = np.isin(np.arange(arm.n), list(locked))
    velocity = rng.normal(0, 0.002, arm.dim)
    counts = {"explored": 0, "held": 0, "homed": 0, "explored_still": 0, "exploring_moved": 0}
    for tick in range(ticks):
        if moving and tick >= moving_from and tick % 3:
            goal = goal + velocity
        ee = arm.fk(q)
        obs = Observation(goal=goal[None], episode=np.array([episode]), tick=np.array([tick]),
                          **({"q": q[None]} if mode == "model" else {"ee": ee[None]}))  # fmt: skip
        dq = np.zeros(arm.n)
        for j in joints:
            want = batch[j].act(obs)[0]
            got = scalar[j].act(tuple(goal.tolist()), episode, tick, tuple(shown(q, ee).tolist()))
            assert type(got) is float
            assert got == want, f"joint {j} tick {tick}: scalar {got!r} != batch {want!r}"
            for name in state:  # nan (a blind agent not homed yet) equals nan here
                mine, theirs = getattr(scalar[j], name), getattr(batch[j], name)[0]
                assert mine == theirs or (np.isnan(mine) and np.isnan(theirs)), f"joint {j} tick {tick}: {name}"
            dq[j] = got
        counts["held"] += not dq.any()
        if tick == moving_from - 1:
            counts["explored_still"] = max(a.explored for a in scalar.values())
        if moving and tick >= moving_from and tick % 3:  # the goal moved this tick
            counts["exploring_moved"] += sum(not math.isnan(getattr(a, "target", math.nan)) for a in scalar.values())
        q = advance(arm, q, dq, DT, mask, q.copy())
    counts["explored"] = max(a.explored for a in scalar.values())
    counts["homed"] = sum(math.isfinite(getattr(a, "pos", math.nan)) for a in scalar.values())
    return counts


@pytest.mark.parametrize("floats", [False, True], ids=["batch-arm", "arm-as-floats"])
@pytest.mark.parametrize("seed", range(6))
def test_scalar_equals_batch_planar(seed, floats):
    rng = np.random.default_rng(seed)
    locked = tuple(rng.choice(5, size=seed % 3, replace=False))
    _episode(load_arm("planar5"), MsmaParams(seed=seed), rng, locked=locked, floats=floats)


def test_scalar_equals_batch_where_numpy_arctan2_parted_them():
    """These draws' third episode parted the twins (tick 50, joint3, in the 12th digit) on an AVX-512 CPU when the
    aimed trial took ``np.arctan2`` and the twin ``math.atan2``; both now take ``sim/arctan.py``'s (``_episode`` checks
    every tick).  Elsewhere the two atan2 may agree, and the test then passes either way."""
    rng = np.random.default_rng(300)
    for _ in range(3):
        _episode(load_arm("planar5"), BRANCHY, rng, ticks=400, locked=(1, 3))


def test_scalar_equals_batch_through_exploration_and_spent_budget():
    rng = np.random.default_rng(100)
    seen = {"explored": 0, "held": 0}
    for _ in range(6):
        counts = _episode(load_arm("planar5"), BRANCHY, rng, ticks=500, locked=(1, 3), floats=_ % 2 == 1)
        seen = {k: seen[k] + counts[k] for k in seen}
    assert seen["explored"] > 0 and seen["held"] > 0  # the branches under test were taken


@pytest.mark.parametrize("seed", range(3))
def test_scalar_equals_batch_tracking_a_moving_goal(seed):
    _episode(load_arm("planar5"), MsmaParams(seed=seed), np.random.default_rng(200 + seed), moving=True)


def test_a_goal_that_starts_moving_ends_an_exploration_in_scalar_and_batch_alike():
    """Stuck on a still goal the team explores; once the goal moves, no exploration is under way on a tick it moved
    (the set-point was drawn for the still goal), and the twin still equals the batch agent every tick."""
    rng = np.random.default_rng(300)
    seen = {"explored_still": 0, "exploring_moved": 0}
    for k in range(6):
        counts = _episode(load_arm("planar5"), BRANCHY, rng, ticks=300, moving=True, moving_from=120 + 7 * k,
                          goal=(1.2 + 0.05 * k, 0.3))  # beyond the arm's 1 m: the team is stuck, and explores
        seen = {key: seen[key] + counts[key] for key in seen}
    assert seen["explored_still"] > 0  # explorations were under way when the goal set off
    assert seen["exploring_moved"] == 0


@pytest.mark.parametrize("seed", range(2))
def test_scalar_equals_batch_spatial(seed):
    """A 3-D arm (the distance sums three squares) with its position joints."""
    _episode(load_arm("manus"), BRANCHY, np.random.default_rng(300 + seed), ticks=300, locked=(1,))


def test_reset_restarts_the_episode():
    arm = load_arm("planar5")
    agent = agent_for(arm, 2, "model", DT, MsmaParams())
    agent.reset(1)
    scalar = ScalarModelAgent.of(agent)
    goal, q = (0.5, 0.3), (0.1, 0.2, 0.3, 0.4, 0.5)
    for tick in range(5):
        scalar.act(goal, 1, tick, q)
    scalar.reset()
    agent.reset(1)
    obs = Observation(goal=np.array([goal]), episode=np.array([2]), tick=np.array([0]), q=np.array([q]))
    assert scalar.act(goal, 2, 0, q) == agent.act(obs)[0]


def test_only_the_fixed_base_model_agent_is_covered():
    arm = load_arm("planar5")
    assert ScalarModelAgent.covers(agent_for(arm, 0, "model", DT, MsmaParams()))
    assert not ScalarModelAgent.covers(agent_for(arm, 0, "blind", DT, MsmaParams()))
    with pytest.raises(TypeError):
        ScalarModelAgent.of(agent_for(arm, 0, "blind", DT, MsmaParams()))
    assert isinstance(agent_for(arm, 0, "model", DT, MsmaParams()), ModelJointAgent)


@pytest.mark.parametrize("floats", [False, True], ids=["batch-arm", "arm-as-floats"])
@pytest.mark.parametrize("seed", range(3))
def test_blind_scalar_equals_batch_planar(seed, floats):
    rng = np.random.default_rng(400 + seed)
    locked = tuple(rng.choice(5, size=1 + seed % 2, replace=False))
    _episode(load_arm("planar5"), MsmaParams(seed=seed), rng, ticks=800, locked=locked, floats=floats, mode="blind")


def test_blind_scalar_equals_batch_through_homing_and_reckoned_sweeps():
    rng = np.random.default_rng(500)
    counts = [_episode(load_arm("planar5"), BRANCHY, rng, ticks=1500, locked=(1, 3), mode="blind") for _ in range(3)]
    assert sum(c["explored"] for c in counts) > 0 and sum(c["homed"] for c in counts) > 0  # sweeps, homing, reckoning


def test_blind_scalar_equals_batch_tracking_and_spatial():
    _episode(load_arm("planar5"), MsmaParams(seed=3), np.random.default_rng(600), ticks=800, moving=True, mode="blind")
    _episode(load_arm("manus"), BRANCHY, np.random.default_rng(601), ticks=800, locked=(1,), mode="blind")


def test_only_the_fixed_base_blind_agent_is_covered():
    arm = load_arm("planar5")
    assert ScalarBlindAgent.covers(agent_for(arm, 0, "blind", DT, MsmaParams()))
    assert not ScalarBlindAgent.covers(agent_for(arm, 0, "model", DT, MsmaParams()))
    with pytest.raises(TypeError):
        ScalarBlindAgent.of(agent_for(arm, 0, "model", DT, MsmaParams()))
