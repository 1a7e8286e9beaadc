"""What a room costs the simulator a tick (``python -m arph.bench.room_cost``): the belt and the clearance checks
against the whole of the world's tick, the mobile MANUS driving through each built-in scene.

One process, the same run: each scene's world stepped ``TICKS`` ticks (the base driving a slow arc, the arm moving),
its tick timed whole (``World.step``, ``reading``, ``belt``) and the room's part of it (the contact rule and the
belt) timed alone on the same poses; best of ``TURNS`` turns, interleaved.  The share is the room's part of the
world's tick; the simulator's tick also publishes, so its share of that is less.
"""

from __future__ import annotations

import time

import numpy as np

from arph.sim.belt import ranges
from arph.sim.robots import load_robot
from arph.sim.scene import BUILTIN, load_scene
from arph.sim.world import World

TICKS = 300
TURNS = 5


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


def main() -> None:
    for name, b in measure().items():
        print(
            f"{name:14s} world tick {b['tick_us']:7.0f} us   room's part {b['room_us']:7.0f} us   share {b['share']:.0%}"
        )


if __name__ == "__main__":
    main()
