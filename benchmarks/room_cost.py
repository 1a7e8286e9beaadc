"""What a room costs the simulator a tick (``python -m arph.bench.room_cost [--swarm]``): the belt and the clearance
checks against the whole of the world's tick, and (``--swarm``) against the simulator's tick in a live swarm, the
mobile MANUS driving through each built-in scene.

In this process: each scene's world stepped ``TICKS`` ticks (the base driving a slow arc, the arm moving), its tick
timed whole (``World.step``, ``reading``, ``belt``) and the room's part of it (the contact rule and the belt) timed
alone on the same poses; best of ``TURNS`` turns, interleaved.  With ``--swarm``, in the same run, a 100 Hz swarm in
each scene drives toward the scene's first goal (the empty one: a goal ahead) and the simulator's CPU per tick is
read from the scheduler's account over ``SWARM_S``: the tick as the swarm pays it, publishing included, which is
what the issue's share is of.
"""

from __future__ import annotations

import sys
import time

import numpy as np

from arph.bench.launcher import LocalSwarm
from arph.bench.loop import START_TIMEOUT_S, cpu_ns
from arph.sim.belt import ranges
from arph.sim.robots import load_robot
from arph.sim.scene import BUILTIN, load_scene
from arph.sim.world import World

TICKS = 300
TURNS = 5
SWARM_S = 4.0  # the window over which a live swarm's simulator is measured ...
SETTLE_S = 1.0  # ... after this long driving


def _world(name: str, arm, body) -> World:
    scene = load_scene(name)
    return World(arm, 0.01, body=body, scene=scene, base=None if scene.start is None else np.array(scene.start))


def measure() -> dict[str, dict[str, float]]:
    arm, body = load_robot("mobile-manus")
    dq = np.full(arm.n, 0.002)
    vw = np.array([0.2, 0.1])
    best: dict[str, dict[str, float]] = {}
    for _ in range(TURNS):
        for name in BUILTIN:
            w = _world(name, arm, body)
            poses = []
            t0 = time.perf_counter()
            for i in range(TICKS):
                poses.append((w.q.copy(), w.base.copy(), w.clear))
                w.step(dq * (1 if i % 50 < 25 else -1), vw)
                w.reading()
                w.belt()
            whole = (time.perf_counter() - t0) / TICKS
            room, rng = w.room, np.random.default_rng(0)
            t0 = time.perf_counter()
            for (q, base, clear), (q1, base1, _) in zip(poses[:-1], poses[1:], strict=True):
                room.focus(base)
                room.step(clear, q, base, q1, base1)
                ranges(body.belt, room.belt_scene, base1, rng)
            part = (time.perf_counter() - t0) / (len(poses) - 1)
            b = best.setdefault(name, {"tick_us": np.inf, "room_us": np.inf})
            b["tick_us"], b["room_us"] = min(b["tick_us"], whole * 1e6), min(b["room_us"], part * 1e6)
    for b in best.values():
        b["share"] = b["room_us"] / b["tick_us"]
    return best


def swarm_tick_us(name: str) -> float:
    """The simulator's CPU per tick (us) in a live 100 Hz mobile MANUS swarm in scene ``name``, its base driving."""
    arm, body = load_robot("mobile-manus")
    scene = load_scene(name)
    if scene.goals:
        goal = list(scene.goals[0])
    else:  # two metres ahead of where the platform starts
        x, y, heading = body.home()[1]
        goal = [x + 2.0 * np.cos(heading), y + 2.0 * np.sin(heading), 0.6]
    with LocalSwarm("--arm", "mobile-manus", "--scene", name, "--rate", "100", timeout=START_TIMEOUT_S) as swarm:
        pid = swarm.processes()["simulator"].pid
        swarm.call("goal", p=goal)
        time.sleep(SETTLE_S)
        tick0, cpu0 = swarm.status()["tick"], cpu_ns(pid)
        time.sleep(SWARM_S)
        tick1, cpu1 = swarm.status()["tick"], cpu_ns(pid)
    if cpu0 is None or cpu1 is None or tick1 <= tick0:
        return float("nan")
    return (cpu1 - cpu0) / 1e3 / (tick1 - tick0)


def main(argv: list[str] | None = None) -> None:
    swarm = "--swarm" in (sys.argv[1:] if argv is None else argv)
    for name, b in measure().items():
        line = f"{name:14s} world tick {b['tick_us']:7.0f} us   room's part {b['room_us']:7.0f} us   share {b['share']:.0%}"
        if swarm:
            tick = swarm_tick_us(name)
            line += f"   swarm's simulator tick {tick:7.0f} us   share {b['room_us'] / tick:.0%}"
        print(line, flush=True)


if __name__ == "__main__":
    main()
