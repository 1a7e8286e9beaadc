"""Episodes of the mobile manipulator in a room (``arph bench room``): from random start poses to the scene's goals.

The batch: every episode at once, vectorised, the swarm's agents as the swarm runs them (the base agent answers
first, the joint agents are shown its command and decide in turn, ``benchmarks/track.py``), the belt read and the
contact rule enforced each tick as the simulator does (``sim/belt.py``, ``sim/contact.py``).  An episode starts
with the arm at the robot's home posture (a broken joint locked at its angle) and the platform anywhere in the
scene's start area, any heading, clear of everything by ``START_CLEAR_M``; its goal is one of the scene's, in turn.
It ends when the gripper is within ``tolerance`` of the goal, or after ``max_seconds``.  Reported per episode:
reached, the contacts the rule stopped (a run of ticks pushing into one counts once), the least clearance of the
arm and of the platform, the seconds to reach, the base's path length.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from arph.agents.base import BaseAgent, BaseParams
from arph.agents.msma import MsmaParams
from arph.agents.policy import Observation
from arph.agents.team import msma_team
from arph.sim.belt import ranges
from arph.sim.contact import Room
from arph.sim.joints import advance
from arph.sim.mobile import MobileArm
from arph.sim.scene import Scene

DT = 0.01
START_CLEAR_M = 0.3  # a start pose is at least this far from everything (the platform) ...
START_ARM_CLEAR_M = 0.05  # ... and its arm at least this
MAX_SECONDS = 90.0
TRAIL_TICKS = 10


@dataclass
class Episodes:
    """The batch's per-episode figures (arrays of B)."""

    start: np.ndarray  # (B, 3) x, y, heading
    goal: np.ndarray  # (B, 3)
    reached: np.ndarray
    seconds: np.ndarray  # to reach (nan where not reached)
    collisions: np.ndarray
    min_clearance_arm: np.ndarray
    min_clearance_base: np.ndarray
    path_m: np.ndarray
    distance: np.ndarray  # at the end
    trail: np.ndarray  # (B, T, 2) the base's x, y every ``TRAIL_TICKS`` ticks (nan after its end)
    wall_s: float = 0.0
    arm_collisions: np.ndarray | None = None  # the contacts of ``collisions`` that stopped the arm's motion ...
    base_collisions: np.ndarray | None = None  # ... and the platform's (its arm carried into something counts here)

    def as_json(self, scene: str) -> dict:
        least = np.minimum(self.min_clearance_arm, self.min_clearance_base)
        rows = [
            {"start": [round(float(x), 4) for x in s], "goal": [float(x) for x in g], "reached": bool(r),
             "collisions": int(c), "min_clearance_m": round(float(m), 4), "seconds": None if np.isnan(t) else round(float(t), 2),
             "min_arm_clearance_m": round(float(a), 4), "min_base_clearance_m": round(float(b), 4),
             "path_m": round(float(p), 3), "distance_m": float(d)}
            for s, g, r, c, m, t, a, b, p, d in zip(self.start, self.goal, self.reached, self.collisions, least, self.seconds,
                                                   self.min_clearance_arm, self.min_clearance_base, self.path_m, self.distance,
                                                   strict=True)
        ]  # fmt: skip
        return {"scene": scene, "summary": self.summary(), "episodes": rows}

    def summary(self) -> dict:
        least = np.minimum(self.min_clearance_arm, self.min_clearance_base)
        t = self.seconds[self.reached]
        return {
            "episodes": len(self.reached),
            "reached": int(self.reached.sum()),
            "collisions": int(self.collisions.sum()),
            "arm_collisions": None if self.arm_collisions is None else int(self.arm_collisions.sum()),
            "base_collisions": None if self.base_collisions is None else int(self.base_collisions.sum()),
            "min_clearance_m": round(float(least.min()), 4) if len(least) else None,
            "min_arm_clearance_m": round(float(self.min_clearance_arm.min()), 4) if len(least) else None,
            "min_base_clearance_m": round(float(self.min_clearance_base.min()), 4) if len(least) else None,
            "median_s": round(float(np.median(t)), 2) if len(t) else None,
            "max_s": round(float(t.max()), 2) if len(t) else None,
            "median_path_m": round(float(np.median(self.path_m)), 2) if len(least) else None,
            "wall_s": round(self.wall_s, 1),
        }


def start_poses(body: MobileArm, room: Room, n: int, rng: np.random.Generator, q: np.ndarray) -> np.ndarray:
    """``n`` base poses drawn uniformly over the scene's start area and headings, clear of everything."""
    scene = room.scene
    if scene.start_area is None:
        raise ValueError(f"scene {scene.name} has no start area ([start] x, y)")
    (x0, x1), (y0, y1) = scene.start_area
    out: list[np.ndarray] = []
    for _ in range(1000):
        cand = np.stack([rng.uniform(x0, x1, 4 * n), rng.uniform(y0, y1, 4 * n), rng.uniform(-np.pi, np.pi, 4 * n)], -1)
        qs = np.broadcast_to(q, (len(cand), len(q)))
        ok = (room.base_clearance(cand) >= START_CLEAR_M) & (room.arm_clearance(qs, cand) >= START_ARM_CLEAR_M)
        out.extend(cand[ok])
        if len(out) >= n:
            return np.array(out[:n])
    raise ValueError(f"scene {scene.name}: its start area has no pose {START_CLEAR_M} m clear of everything")


def run_room(body: MobileArm, scene: Scene, episodes: int, *, mode: str = "model", locked: dict[int, float] | None = None,
             seed: int = 0, tolerance: float = 1e-3, max_seconds: float = MAX_SECONDS, dt: float = DT,
             base_params: BaseParams | None = None, starts: np.ndarray | None = None,
             fixed_base: bool = False) -> Episodes:  # fmt: skip
    """``episodes`` episodes in ``scene`` (the module's docstring); ``locked`` {joint index: angle (rad)}.  ``starts``
    (episodes, 3): the platform's start poses instead of drawn ones; ``fixed_base``: the platform stands still (the
    base agent is not asked), to measure the arm alone."""
    started = time.perf_counter()
    if not scene.goals:
        raise ValueError(f"scene {scene.name} has no goals ([[goal]])")
    arm, locked = body.arm, locked or {}
    room = Room(body, scene)
    rng = np.random.default_rng(seed)
    home = body.home()[0]
    for j, angle in locked.items():
        home[j] = angle
    home = arm.clip(home)
    b = episodes
    start = start_poses(body, room, b, rng, home) if starts is None else np.asarray(starts, dtype=float).reshape(b, 3)
    goals = np.array(scene.goals, dtype=float)[np.arange(b) % len(scene.goals)]
    lock_mask = np.zeros((b, arm.n), dtype=bool)
    lock_at = np.tile(home, (b, 1))
    for j in locked:
        lock_mask[:, j] = True

    team = msma_team(arm, mode, dt, MsmaParams(seed=seed), body=body, room=room)
    base_agent = BaseAgent(body, dt, base_params or BaseParams())
    team.reset(b)
    base_agent.reset(b)
    q, base, vw = np.tile(home, (b, 1)), start.copy(), np.zeros((b, 2))
    clear = room.clearance(q, base)
    active, episode = np.arange(b), np.arange(b)
    goal = goals
    reached = np.zeros(b, dtype=bool)
    seconds = np.full(b, np.nan)
    hits = np.zeros((b, 3), dtype=int)  # contacts: any, the arm's, the platform's (a run of ticks in one counts once)
    touching = np.zeros((b, 3), dtype=bool)
    least_arm, least_base = clear.arm.copy(), clear.base.copy()
    path = np.zeros(b)
    final = np.zeros(b)
    last = int(round(max_seconds / dt))
    trail = np.full((b, last // TRAIL_TICKS + 1, 2), np.nan)
    for tick in range(last + 1):
        ee = body.fk(q, base)
        d = np.linalg.norm(ee - goal, axis=-1)
        done = d < tolerance
        if done.any():
            reached[active[done]] = True
            seconds[active[done]] = tick * dt
            final[active[done]] = d[done]
            keep = ~done
            rows = np.flatnonzero(keep)
            active, episode, goal, q, base, vw, lock_mask, lock_at, touching = (
                x.take(rows, axis=0) for x in (active, episode, goal, q, base, vw, lock_mask, lock_at, touching)
            )
            clear = type(clear)(clear.arm[rows], clear.base[rows], tuple(x[rows] for x in clear.local))
            ee = ee[rows]
            team.keep(keep)
            base_agent.keep(keep)
        if not len(active):
            break
        final[active] = np.linalg.norm(ee - goal, axis=-1)
        if tick % TRAIL_TICKS == 0:
            trail[active, tick // TRAIL_TICKS] = base[:, :2]
        belt = ranges(body.belt, scene, base, rng)
        ticks = np.full(len(active), tick)
        seen = Observation(goal=goal, episode=episode, tick=ticks, ee=ee, q=q, base=base, vw=vw, belt=belt,
                           clearance=clear.arm)  # fmt: skip
        cmd = np.zeros((len(active), 2)) if fixed_base else base_agent.act(seen)
        v, w = body.limit(cmd[:, 0], cmd[:, 1], vw[:, 0], vw[:, 1], dt)
        joints = Observation(goal=goal, episode=episode, tick=ticks, ee=ee, q=q if mode == "model" else None, base=base,
                             vw=vw, base_cmd=np.stack([v, w], -1), belt=belt, clearance=clear.arm)  # fmt: skip
        q1 = advance(arm, q, team.act(joints), dt, lock_mask, lock_at)
        base1 = body.drive(base, v, w, dt)
        q, moved, contact, clear = room.step(clear, q, base, q1, base1)
        path[active] += np.linalg.norm(moved[:, :2] - base[:, :2], axis=-1)
        base = moved
        vw = np.where(contact.base[:, None], 0.0, np.stack([v, w], -1))
        now = np.stack([contact.any, contact.arm, contact.base], axis=-1)
        hits[active] += now & ~touching
        touching = now
        least_arm[active] = np.minimum(least_arm[active], clear.arm)
        least_base[active] = np.minimum(least_base[active], clear.base)
    return Episodes(start, goals, reached, seconds, hits[:, 0], least_arm, least_base, path, final, trail,
                    time.perf_counter() - started, hits[:, 1], hits[:, 2])  # fmt: skip
