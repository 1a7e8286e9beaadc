"""The arm alone in a room: the platform stands beside a table and the arm reaches over its edge to random goals on it.

The room's batch (``benchmarks/room.py``) with the platform held still, so every contact is the arm's: the table's
edge lies between the gripper at the home posture and the goals, and a carton on the table stands among them.
Goals are where random postures put the gripper over the table top, kept where the posture is clear of everything
and the gripper far enough from the table and the carton to be on the goal without touching either.
"""

from __future__ import annotations

import numpy as np

from arph.bench.room import Episodes, run_room
from arph.sim.contact import Room
from arph.sim.mobile import MobileArm
from arph.sim.scene import Scene, scene_from_toml

SCENE = """
name = "arm-table"
[start]
base = [0.0, 0.0, 0.0]
[[box]]
name = "table"
center = [0.9, -0.15, 0.36]
size = [0.8, 1.2, 0.72]
[[box]]
name = "carton"
center = [0.68, -0.16, 0.82]
size = [0.06, 0.16, 0.2]
"""
TOP = ((0.53, 0.95), (-0.6, 0.3), (0.77, 0.9))  # m: x, y, z ranges of the goals, over the table (its edge at x = 0.5)
GOAL_CLEAR_M = 0.05  # a goal at least this far from the table and the carton (a gripper's capsule is 0.04 thick) ...
POSE_CLEAR_M = 0.01  # ... and the arm, there, at least this clear of everything


def arm_table(body: MobileArm, goals: int, seed: int = 0, locked: dict[int, float] | None = None) -> Scene:
    """The scene with ``goals`` goals on the table (the module's docstring), reachable clear of everything by
    construction: where random values of the joints that place the gripper put it (the others at home, a ``locked``
    one at its angle), kept where that is over the table top and the arm is clear there."""
    scene = scene_from_toml(SCENE, "arm-table")
    room, base, arm = Room(body, scene), np.array(scene.start), body.arm
    home = body.home()[0]
    for j, angle in (locked or {}).items():
        home[j] = angle
    free = [j for j in arm.positions() if j not in (locked or {})]
    rng = np.random.default_rng(seed)
    found: list[np.ndarray] = []
    for _ in range(1000):
        q = np.tile(home, (64 * goals, 1))
        q[:, free] = rng.uniform(arm.lower[free], arm.upper[free], (len(q), len(free)))
        p = body.fk(q, base)
        over = np.all([(p[:, k] >= lo) & (p[:, k] <= hi) for k, (lo, hi) in enumerate(TOP)], axis=0)
        ok = over & (scene.distance(p) >= GOAL_CLEAR_M) & (room.arm_clearance(q, base) >= POSE_CLEAR_M)
        found.extend(p[ok])
        if len(found) >= goals:
            chosen = tuple(tuple(float(x) for x in g) for g in found[:goals])
            return Scene(
                scene.name, scene.shapes, chosen, tuple(f"goal{i + 1}" for i in range(goals)), None, scene.start
            )
    raise ValueError(f"no clear pose puts the gripper over the table with joints {locked} locked")


def run_arm_table(body: MobileArm, episodes: int, *, mode: str = "model", locked: dict[int, float] | None = None,
                  seed: int = 0, max_seconds: float = 30.0) -> Episodes:  # fmt: skip
    """``episodes`` goals on the table, one an episode, from the home posture, the platform held still."""
    scene = arm_table(body, episodes, seed, locked)
    starts = np.tile(scene.start, (episodes, 1))
    return run_room(body, scene, episodes, mode=mode, locked=locked, seed=seed, max_seconds=max_seconds, starts=starts,
                    fixed_base=True)  # fmt: skip
