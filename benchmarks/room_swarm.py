"""``arph bench room --swarm``: a scene's episodes in a live lockstep swarm of the mobile MANUS, one swarm an episode
(a swarm starts at one pose: ``arph up --start``), from random start poses in the scene's start area to its goals.

Each episode starts ``arph up --arm mobile-manus --lockstep --scene NAME --start X Y HEADING`` (``LocalSwarm``),
locks the broken joints, sets the goal and follows the simulator's ``state`` until the gripper is within 1 mm of it
or the episode's time is up.  It reports what the simulator saw: its collisions (``State.collisions``), the least
clearance of the arm or the platform since the swarm started (its status telemetry), and the simulated seconds from
the goal to the reach (ticks of ``DT``).  The result has the shape of the batch's (``benchmarks/room.py``).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

import numpy as np

from arph.bench.launcher import LocalSwarm
from arph.bench.room import start_poses
from arph.bus.feed import StateFeed
from arph.bus.process import Clock
from arph.sim.contact import Room
from arph.sim.placement import scene_for
from arph.sim.robots import load_robot

ROBOT = "mobile-manus"
REACHED_M = 1e-3
DT = Clock(lockstep=True).dt  # the swarm's tick in the world's time
WALL_S = 60.0  # wall-clock seconds a swarm is given beyond its episode's simulated time (start-up, a slow machine)


def run_swarm_episodes(scene: str, episodes: int, broken: dict[str, float], seed: int, mode: str = "model",
                       max_seconds: float = 90.0, log: Callable[[str], None] | None = None) -> dict:  # fmt: skip
    """The scene's episodes in a live swarm: ``broken`` joint name -> locked angle in degrees (as ``--broken J=DEG``),
    an episode not reached within ``max_seconds`` of simulated time a miss, as in the batch; the JSON of ``arph bench
    room`` (``{"scene", "summary", "episodes"}``; a start is x, y, heading in radians)."""
    arm, body = load_robot(ROBOT)
    room = Room(body, scene_for(scene, arm, body))
    if not room.scene.goals:
        raise ValueError(f"scene {room.scene.name} has no goals to reach")
    for name in broken:
        arm.index(name)
    home = body.home()[0]
    for name, deg in broken.items():
        home[arm.index(name)] = math.radians(deg)
    starts = start_poses(body, room, episodes, np.random.default_rng(seed), arm.clip(home))
    goals = [room.scene.goals[i % len(room.scene.goals)] for i in range(episodes)]
    rows = []
    for i, (start, goal) in enumerate(zip(starts, goals, strict=True)):
        rows.append(episode(scene, start, goal, broken, seed + i, mode, max_seconds))
        if log is not None:
            r = rows[-1]
            log(f"episode {i + 1}/{episodes}: {'reached' if r['reached'] else 'not reached'}, "
                f"{r['collisions']} collisions, least clearance {r['min_clearance_m']} m, {r['seconds']:.1f} s"
                f"{' (cut short by the wall clock)' if r['cut_short'] else ''}")  # fmt: skip
    return {"scene": room.scene.name, "summary": summary(rows), "episodes": rows}


def episode(scene: str, start: np.ndarray, goal: tuple[float, ...], broken: dict[str, float], seed: int, mode: str,
            max_seconds: float) -> dict:  # fmt: skip
    """One episode in a swarm of its own, followed until the reach or ``max_seconds`` of the simulator's ticks."""
    x, y, heading = (float(v) for v in start)
    args = ["--arm", ROBOT, "--lockstep", "--mode", mode, "--scene", scene, "--seed", str(seed),
            "--start", repr(x), repr(y), repr(math.degrees(heading))]  # fmt: skip
    with LocalSwarm(*args) as swarm:
        if broken:
            swarm.lock({name: math.radians(deg) for name, deg in broken.items()})
        feed = StateFeed(swarm.client().session, swarm.name)
        try:
            swarm.call("goal", p=list(goal))
            reached, spent, state = False, 0.0, None
            deadline = time.monotonic() + WALL_S + max_seconds
            while time.monotonic() < deadline and not reached and spent < max_seconds:
                feed.wait(feed.count, 0.2)
                state, _ = feed.latest()
                mine = state is not None and tuple(state.goal) == tuple(goal)
                reached = mine and _distance(state, goal) < REACHED_M
                spent = (state.tick - state.since) * DT if mine else 0.0
            status = swarm.status()
        finally:
            feed.close()
    sim = swarm.agent(status, "simulator")["info"]
    least = sim.get("min_clearance_m")
    since = state.since if state is not None and state.seq else 0
    return {
        "start": [x, y, heading], "goal": list(goal), "reached": reached,
        "collisions": int(state.collisions if state is not None else sim.get("collisions", 0)),
        "min_clearance_m": float(least) if least is not None else None,
        "seconds": (state.tick - since) * DT if state is not None else 0.0,
        "cut_short": not reached and spent < max_seconds,  # the wall clock ended it first (a slow or stalled swarm)
    }  # fmt: skip


def summary(rows: list[dict]) -> dict:
    return {"episodes": len(rows), "reached": sum(r["reached"] for r in rows),
            "collisions": sum(r["collisions"] for r in rows),
            "min_clearance_m": min((r["min_clearance_m"] for r in rows if r["min_clearance_m"] is not None),
                                   default=None)}  # fmt: skip


def _distance(state, goal) -> float:
    return math.dist(state.ee, goal) if len(state.ee) == len(goal) else math.inf
