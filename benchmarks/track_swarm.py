"""The paper's straight-line task through real processes (``arph bench track --swarm``).

``arph up --arm mobile-manus --rate 16.67`` (one tick = the paper's 60 ms step) runs on a
free loopback port; broken joints are locked through the ``break`` verb and driven to their
angles first; then, tick by tick from the ``state`` samples, the target of step k is put as
a ``follow`` goal for the next tick, and the gripper, base and encoders of the tick after it
are the sample, as in the batch harness (``arph.bench.track``).
"""

from __future__ import annotations

import threading

import numpy as np

from arph.bench.launcher import START_S, LocalSwarm
from arph.bench.track import DT, STEPS, TrackResult
from arph.bus import keys, realtime
from arph.bus.client import Client
from arph.bus.messages import DropCounter, Goal, State, decode_or_drop, encode
from arph.bus.session import fast_publisher
from arph.sim.mobile import MobileArm

SETTLE_S = 30.0  # broken joints driven to their angles


def run_track_swarm(body: MobileArm, locked: dict[int, float], shift: np.ndarray, seed: int = 0,
                    steps: int = STEPS) -> TrackResult:  # fmt: skip
    with LocalSwarm("--arm", body.name, "--rate", str(1 / DT), "--seed", str(seed), timeout=START_S) as swarm:
        swarm.lock({body.joints[j]: angle for j, angle in locked.items()}, SETTLE_S)
        return _follow(swarm.client(), swarm.name, shift, steps)


def _follow(client: Client, swarm: str, shift: np.ndarray, steps: int) -> TrackResult:
    """Put the line's first point (the gripper) on the tick after the first state, the target of step k
    on the tick after that, as the batch does (``run_track``'s lead tick); keep the states."""
    states: dict[int, State] = {}
    start: list[int] = []
    origin: list[np.ndarray] = []
    done, drops = threading.Event(), DropCounter()
    goal = fast_publisher(client.session, keys.goal(swarm))

    def on_state(sample) -> None:
        m = decode_or_drop(State, sample.payload.to_bytes(), drops, str(sample.key_expr))
        if m is None or done.is_set():
            return
        if not start:
            start.append(m.tick)
            origin.append(np.array(m.ee))
        j = m.tick - start[0]  # the target of step j (j = 0: the gripper) is in effect from the next tick on
        states[m.tick] = m
        if j <= steps:
            goal.put(encode(Goal(p=tuple(origin[0] + j * shift), follow=j > 0)))
        elif j >= steps + 2:
            done.set()

    realtime.freeze_heap()  # each goal is due within a tick of its state: no full collection of a test runner's heap
    sub = client.session.declare_subscriber(keys.state(swarm), on_state)
    if not done.wait(steps * DT * 3 + 10):
        raise RuntimeError(f"the swarm's ticks stopped (got {len(states)} of {steps + 3})")
    sub.undeclare()
    goal.undeclare()
    t0 = start[0]
    missing = [t for t in range(t0 + 3, t0 + steps + 3) if t not in states]
    if missing:
        raise RuntimeError(f"{len(missing)} ticks' state samples were lost (first: {missing[0]})")
    rows = [states[t0 + k + 2] for k in range(1, steps + 1)]  # step k's result: the tick after its goal
    base = np.array([r.base for r in rows])
    moved = np.diff(np.vstack([base[:1], base])[:, :2], axis=0)
    heading = np.stack([np.cos(base[:, 2]), np.sin(base[:, 2])], axis=1)
    return TrackResult(
        t=np.arange(1, steps + 1) * DT, ee=np.array([r.ee for r in rows]),
        target=origin[0] + np.arange(1, steps + 1)[:, None] * shift, base=base, q=np.array([r.q for r in rows]),
        v=np.einsum("ij,ij->i", moved, heading) / DT,
    )  # fmt: skip
