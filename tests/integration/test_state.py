"""The state key carries what the contract keys carry, tick for tick: the agents see no other world.

Its joint values are the blackboard's readings (a dead encoder included), its end effector is
pose/ee's, its goal and start tick are the goal queryable's answer.
"""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest

from arph.bus import keys
from arph.bus.messages import Blackboard, EePose, Goal, State, decode
from arph.bus.session import config, open_session
from arph.sim.robots import load_arm

pytestmark = [pytest.mark.integration]
ARM = load_arm("planar5")


def test_state_matches_blackboard_pose_and_goal_with_a_dead_encoder(swarm_factory):
    swarm = swarm_factory("--mode", "model", "--lockstep")
    swarm.call("break", joint="joint2", kind="encoder", deg=40.0)
    swarm.call("goal", p=[0.3, 0.5])
    seen: dict[str, dict[int, object]] = {"state": {}, "board": {}, "ee": {}}
    lock = threading.Lock()

    def keep(kind, tick, value):
        with lock:
            seen[kind][tick] = value

    session = open_session(config("client", connect=[swarm.endpoint]))
    try:
        session.declare_subscriber(
            keys.state(swarm.name), lambda s: (m := decode(State, s.payload.to_bytes())) and keep("state", m.tick, m)
        )
        session.declare_subscriber(
            keys.blackboard(swarm.name),
            lambda s: (
                (m := decode(Blackboard, s.payload.to_bytes())) and keep("board", (m.tick, keys.last(s.key_expr)), m)
            ),
        )
        session.declare_subscriber(
            keys.ee(swarm.name), lambda s: (m := decode(EePose, s.payload.to_bytes())) and keep("ee", m.tick, m)
        )
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline:
            with lock:  # from the first tick every subscription was matched for (the simulator publishes a key
                # only once it knows someone listens: the first ticks after a subscription may lack it)
                whole = [k for k in seen["state"] if all((k, j) in seen["board"] for j in ARM.joints)]
                ticks = [k for k, m in seen["state"].items() if m.seq and k in seen["ee"] and whole and k >= whole[0]]
            if len(ticks) >= 50:
                break
            time.sleep(0.05)
        replies = [r.ok for r in session.get(keys.goal(swarm.name), timeout=2.0) if r.ok is not None]
        goal = decode(Goal, replies[0].payload.to_bytes())
    finally:
        session.close()

    with lock:
        assert len(ticks) >= 50, f"only {len(ticks)} ticks with a goal seen"
        for k in ticks:
            state, ee = seen["state"][k], seen["ee"][k]
            board = [seen["board"].get((k, j)) for j in ARM.joints]
            assert all(b is not None for b in board)
            assert state.q == tuple(b.q for b in board)
            assert state.ee == ee.p and state.seq == ee.seq == board[0].seq and state.t == ee.t
            assert state.q[1] == pytest.approx(np.radians(40.0))  # the dead encoder's reading, not the joint
            if state.seq == goal.seq:
                assert state.goal == goal.p and state.since == goal.since
    true_q = swarm.status()["q"]
    assert true_q[1] != pytest.approx(np.radians(40.0))  # the joint itself moved on
