"""The simulator's goal timeline through real processes: a goal put ahead (``Goal.since``) is held until its
tick, and a goal due at once drops the ones held for later (a new goal overrides a trajectory put ahead)."""

from __future__ import annotations

import threading

import pytest

from arph.bus import keys
from arph.bus.messages import Goal, State, decode, encode
from arph.sim.robots import load_arm
from arph.sim.workspace import random_reachable_goals

pytestmark = [pytest.mark.integration, pytest.mark.slow]
AHEAD = 1000  # lockstep ticks: far more than a burst of puts takes to arrive


def test_a_goal_put_ahead_holds_from_its_tick_and_one_due_at_once_drops_the_held(swarm_factory):
    swarm = swarm_factory("--mode", "model", "--lockstep")
    states: dict[int, State] = {}
    first, seen, last = threading.Event(), threading.Event(), [0]
    until: list[int] = []

    def on_state(sample) -> None:
        m = decode(State, sample.payload.to_bytes())
        states[m.tick] = m
        last[0] = m.tick
        first.set()
        if until and m.tick >= until[0]:
            seen.set()

    session = swarm.client().session
    sub = session.declare_subscriber(keys.state(swarm.name), on_state)
    assert first.wait(30)
    k, seq = last[0], states[last[0]].seq
    a, b, c, d = (tuple(float(x) for x in g) for g in random_reachable_goals(load_arm("planar5"), {}, 4, seed=3))
    until.append(k + 3 * AHEAD)
    put = session.declare_publisher(keys.goal(swarm.name))
    for p, since in ((a, k + AHEAD), (b, k + 2 * AHEAD), (c, 0), (d, k + 3 * AHEAD)):
        put.put(encode(Goal(p=p, since=since)))
    assert seen.wait(60), f"the swarm stopped at tick {last[0]}"
    sub.undeclare()
    put.undeclare()
    end = states[last[0]]
    # c came at once (the burst well before a's tick), then d on its tick: two episodes, a and b never one.
    assert (tuple(end.goal), end.seq, end.since) == (d, seq + 2, k + 3 * AHEAD)
    assert any(m.seq == seq + 1 and tuple(m.goal) == c and m.since < k + AHEAD for m in states.values())
    assert all(tuple(m.goal) != d for t, m in states.items() if t < k + 3 * AHEAD)
