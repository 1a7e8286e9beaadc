"""The paper's straight-line task through real processes (``arph bench track --swarm``).

``arph up --arm mobile-manus --rate 16.67`` (one tick = the paper's 60 ms step; with ``lockstep`` each tick
waits for every agent's answer, still 60 ms of the world's time) runs on a free loopback port; broken joints
are locked through the ``break`` verb and driven to their angles first.  Then the whole line is put ahead
(``Goal.since``): the gripper as a new episode at tick S, the target of step j as a ``follow`` goal at tick
S + j, so every target takes effect on its tick however late this process runs; step k's result is tick
S + k + 1, as in the batch harness (``arph.bench.track``), whose agents see the gripper a tick before step 1.
"""

from __future__ import annotations

import math
import threading

import numpy as np

from arph.bench.launcher import START_S, LocalSwarm
from arph.bench.track import DT, STEPS, TrackResult
from arph.bus import keys
from arph.bus.client import Client
from arph.bus.messages import DropCounter, Goal, State, decode_or_drop, encode
from arph.sim.mobile import MobileArm

SETTLE_S = 30.0  # broken joints driven to their angles
LEAD_S = 1.0  # real time: the line starts this long after the first state (every goal put by then)
LOCKSTEP_LEAD = 2000  # lockstep: ticks before the line starts (idle ones are fast)
LOCKSTEP_DEADLINE_S = 2.0  # lockstep: every agent is waited for on a loaded machine, not skipped


def run_track_swarm(body: MobileArm, locked: dict[int, float], shift: np.ndarray, seed: int = 0,
                    steps: int = STEPS, lockstep: bool = False) -> TrackResult:  # fmt: skip
    clock = ["--lockstep", "--deadline", str(LOCKSTEP_DEADLINE_S)] if lockstep else []
    lead = LOCKSTEP_LEAD if lockstep else math.ceil(LEAD_S / DT)
    with LocalSwarm("--arm", body.name, "--rate", str(1 / DT), "--seed", str(seed), *clock, timeout=START_S) as swarm:
        swarm.lock({body.joints[j]: angle for j, angle in locked.items()}, SETTLE_S)
        return _follow(swarm.client(), swarm.name, shift, steps, lead)


def _follow(client: Client, swarm: str, shift: np.ndarray, steps: int, lead: int) -> TrackResult:
    """Put the line ``lead`` ticks after the first state, from the gripper there; keep the states to its end."""
    states: dict[int, State] = {}
    first, done, drops = threading.Event(), threading.Event(), DropCounter()
    seen = {"first": -1, "last": -1}  # ticks
    end: list[int] = []

    def on_state(sample) -> None:
        m = decode_or_drop(State, sample.payload.to_bytes(), drops, str(sample.key_expr))
        if m is None or done.is_set():
            return
        states[m.tick] = m
        seen["last"] = m.tick
        if not first.is_set():
            seen["first"] = m.tick
            first.set()
        if end and m.tick >= end[0]:
            done.set()

    sub = client.session.declare_subscriber(keys.state(swarm), on_state)
    timeout = steps * DT * 3 + lead * DT + 10
    if not first.wait(timeout):
        raise RuntimeError("the swarm published no state")
    k0 = seen["first"]
    origin, s = np.array(states[k0].ee), k0 + lead
    targets = [origin + j * shift for j in range(steps + 1)]
    goal = client.session.declare_publisher(keys.goal(swarm))
    for j, p in enumerate(targets):
        goal.put(encode(Goal(p=tuple(p), follow=j > 0, since=s + j)))
    end.append(s + steps + 1)
    if seen["last"] >= end[0]:
        done.set()
    if not done.wait(timeout):
        raise RuntimeError(f"the swarm's ticks stopped (got {len(states)} states, up to tick {seen['last']})")
    sub.undeclare()
    goal.undeclare()
    missing = [t for t in range(s, end[0] + 1) if t not in states]
    if missing:
        raise RuntimeError(f"{len(missing)} ticks' state samples were lost (first: {missing[0]})")
    late = [j for j, p in enumerate(targets) if not np.array_equal(states[s + j].goal, p)]
    if late:
        raise RuntimeError(f"{len(late)} of the line's targets were not in effect on their tick "
                           f"(first: step {late[0]})")
    rows = [states[s + k + 1] for k in range(1, steps + 1)]
    base = np.array([r.base for r in rows])
    moved = np.diff(np.vstack([base[:1], base])[:, :2], axis=0)
    heading = np.stack([np.cos(base[:, 2]), np.sin(base[:, 2])], axis=1)
    return TrackResult(
        t=np.arange(1, steps + 1) * DT, ee=np.array([r.ee for r in rows]),
        target=origin + np.arange(1, steps + 1)[:, None] * shift, base=base, q=np.array([r.q for r in rows]),
        v=np.einsum("ij,ij->i", moved, heading) / DT,
    )  # fmt: skip
