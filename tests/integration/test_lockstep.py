"""The lockstep swarm gives the batch harness's result: same ticks, same joint values."""

from __future__ import annotations

import queue

import numpy as np
import pytest

from arph.agents.msma import MsmaParams
from arph.agents.team import msma_team
from arph.bench.harness import run_batch
from arph.bus import keys
from arph.bus.messages import Blackboard, Command, EePose, Goal, decode
from arph.bus.session import config, open_session
from arph.sim.robots import load_arm
from arph.sim.workspace import random_reachable_goals

pytestmark = [pytest.mark.integration, pytest.mark.slow]
ARM = load_arm("planar5")


@pytest.mark.parametrize("mode", ["model", "blind"])
def test_lockstep_swarm_matches_batch_harness(swarm_factory, mode):
    swarm = swarm_factory("--mode", mode, "--lockstep", "--deadline", "2.0", "--seed", "7")
    goal = random_reachable_goals(ARM, {}, 1, seed=11)[0]
    poses: queue.SimpleQueue = queue.SimpleQueue()
    boards: dict[int, dict[str, float]] = {}
    session = open_session(config("client", connect=[swarm.endpoint]))
    try:
        session.declare_subscriber(keys.ee(swarm.name), lambda s: poses.put(decode(EePose, s.payload.to_bytes())))

        def on_board(sample):
            m = decode(Blackboard, sample.payload.to_bytes())
            boards.setdefault(m.tick, {})[keys.last(sample.key_expr)] = m.q

        session.declare_subscriber(keys.blackboard(swarm.name), on_board)
        answers: dict[int, set[str]] = {}
        session.declare_subscriber(
            keys.cmd(swarm.name),
            lambda s: answers.setdefault(decode(Command, s.payload.to_bytes()).tick, set()).add(keys.last(s.key_expr)),
        )
        swarm.call("goal", p=goal.tolist())
        reached_at = None
        while reached_at is None:
            pose = poses.get(timeout=60)
            if pose.seq and np.linalg.norm(np.array(pose.p) - goal) < 1e-3:
                reached_at = pose
        replies = [r.ok for r in session.get(keys.goal(swarm.name), timeout=2.0) if r.ok is not None]
        adopted = decode(Goal, replies[0].payload.to_bytes())
    finally:
        session.close()
    assert adopted.seq == reached_at.seq
    swarm_ticks = reached_at.tick - adopted.since
    # The premise of lockstep: every agent answered every tick of the episode.
    missing = {k: sorted(set(ARM.joints) - answers.get(k, set())) for k in range(adopted.since, reached_at.tick)}
    assert not any(missing.values()), f"ticks not answered by every agent: { {k: v for k, v in missing.items() if v} }"
    swarm_q = np.array([boards[reached_at.tick][j] for j in ARM.joints])

    team = msma_team(ARM, mode, 0.01, MsmaParams(seed=7))
    batch = run_batch(ARM, team, goal[None], sensing=mode, episodes=np.array([adopted.seq]))
    print(f"\n[{mode}] swarm {swarm_ticks} ticks, batch {batch.ticks[0]} ticks")
    assert batch.reached[0]
    assert swarm_ticks == batch.ticks[0]
    np.testing.assert_allclose(swarm_q, batch.final_q[0], atol=1e-12)
