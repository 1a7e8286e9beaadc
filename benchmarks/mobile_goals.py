"""Far goals in every direction for the mobile manipulator in a real-time swarm (``arph bench mobile``).

``arph up --arm mobile-manus`` (100 Hz real time by default) runs on a free loopback port, once per
fresh run.  Each run sets one goal per direction around the platform (ahead, ahead-left, left, ...,
behind, ..., right, ahead-right: relative to the platform's heading when the goal is set), a random
1-3 m (horizontally) from the arm's foot and 0.3-1.0 m high, one after the other from wherever the
last one left the robot.  From the simulator's ``state`` samples, tick by tick, it measures the
seconds until the gripper is within 1 mm, against the budget (distance beyond the arm's reach) /
(the base's top speed) + ``SLACK_S``; how far the base went backwards; how much it turned in all
against how much it needed to (circling: more than a full turn, or a turn back and forth of more
than ``SWING_RAD``); and how many explorations the joint agents started.
"""

from __future__ import annotations

import threading
import time
from dataclasses import asdict, dataclass

import numpy as np

from arph.bench.launcher import LocalSwarm
from arph.bus import keys
from arph.bus.messages import DropCounter, State, decode_or_drop
from arph.sim.mobile import MobileArm
from arph.sim.robots import load_robot

DIRECTIONS = {"ahead": 0, "ahead-left": 45, "left": 90, "behind-left": 135, "behind": 180,
              "behind-right": -135, "right": -90, "ahead-right": -45}  # fmt: skip
SLACK_S = 5.0
SWING_RAD = 1.0  # turning more than this beyond the net turn is oscillating
TOLERANCE_M = 1e-3
EXTRA_S = 20.0  # how long past its budget a goal is waited for before it counts as not reached


@dataclass
class GoalRun:
    run: int
    direction: str
    goal: list[float]
    distance_m: float  # horizontal, arm's foot to the goal, when set
    beyond_m: float  # beyond the arm's reach, when set
    budget_s: float
    seconds: float | None  # None: not reached within the budget plus EXTRA_S
    backwards_m: float  # the base's largest backward travel in one stretch
    turned_rad: float  # the sum of |heading change|
    net_rad: float  # |the heading's net change|
    explored: int  # explorations the joint agents started for this goal

    @property
    def circling(self) -> bool:
        return self.turned_rad > 2 * np.pi or self.turned_rad > self.net_rad + SWING_RAD

    @property
    def ok(self) -> bool:
        return (self.seconds is not None and self.seconds <= self.budget_s and self.backwards_m < 0.01
                and not self.circling and self.explored == 0)  # fmt: skip


class _States:
    """Every state sample of the swarm, as they come, with the time each came."""

    def __init__(self, swarm: LocalSwarm):
        self.rows: list[tuple[float, State]] = []
        self.lock = threading.Lock()
        self.drops = DropCounter()
        self.new = threading.Event()
        self.sub = swarm.client().session.declare_subscriber(keys.state(swarm.name), self._on)

    def _on(self, sample) -> None:
        m = decode_or_drop(State, sample.payload.to_bytes(), self.drops, str(sample.key_expr))
        if m is not None:
            with self.lock:
                self.rows.append((time.monotonic(), m))
            self.new.set()

    def latest(self) -> State | None:
        with self.lock:
            return self.rows[-1][1] if self.rows else None

    def since(self, t0: float) -> list[tuple[float, State]]:
        with self.lock:
            return [r for r in self.rows if r[0] >= t0]


def goal_for(body: MobileArm, q, base, direction_deg: float, rng: np.random.Generator) -> tuple[np.ndarray, float]:
    foot = body.points(np.asarray(q), np.asarray(base))[0]
    r = rng.uniform(1.0, 3.0)
    a = base[2] + np.radians(direction_deg)
    return np.array([foot[0] + r * np.cos(a), foot[1] + r * np.sin(a), rng.uniform(0.3, 1.0)]), r


def _measure(rows: list[tuple[float, State]], t0: float, goal: np.ndarray) -> tuple[float | None, float, float, float]:
    mine = [(t, m) for t, m in rows if m.goal and np.allclose(m.goal, goal)]
    seconds = next((t - t0 for t, m in mine if np.linalg.norm(np.subtract(m.ee, goal)) < TOLERANCE_M), None)
    if seconds is not None:
        mine = [(t, m) for t, m in mine if t - t0 <= seconds]
    base = np.array([m.base for _, m in mine]) if mine else np.zeros((0, 3))
    if len(base) < 2:
        return seconds, 0.0, 0.0, 0.0
    step = np.diff(base, axis=0)
    along = step[:, 0] * np.cos(base[:-1, 2]) + step[:, 1] * np.sin(base[:-1, 2])
    back, worst = 0.0, 0.0
    for s in along:  # the longest stretch of backward travel
        back = back - s if s < 0 else 0.0
        worst = max(worst, back)
    turns = np.diff(base[:, 2])
    return seconds, worst, float(np.abs(turns).sum()), float(abs(turns.sum()))


def run_goals(runs: int = 1, seed: int = 0, arm: str = "mobile-manus", args: tuple[str, ...] = (),
              directions: tuple[str, ...] = tuple(DIRECTIONS), log=print) -> list[GoalRun]:  # fmt: skip
    _, body = load_robot(arm)
    out = []
    for run in range(runs):
        rng = np.random.default_rng([seed, run])
        order = list(directions)
        rng.shuffle(order)
        with LocalSwarm("--arm", arm, "--seed", str(seed * 1000 + run), *args) as swarm:
            states = _States(swarm)
            swarm.wait_until(lambda s: s["base"] is not None, 30, "a base pose")
            while states.latest() is None:
                states.new.wait(1.0)
            for name in order:
                m = states.latest()
                goal, r = goal_for(body, m.q, m.base, DIRECTIONS[name], rng)
                beyond = body.beyond_reach(np.asarray(m.q), np.asarray(m.base), goal)
                budget = beyond / body.limits.max_v + SLACK_S
                t0 = time.monotonic()
                swarm.call("goal", p=[float(x) for x in goal])
                reached = None
                while time.monotonic() - t0 < budget + EXTRA_S:
                    s = states.latest()
                    if s.goal and np.allclose(s.goal, goal) and np.linalg.norm(np.subtract(s.ee, goal)) < TOLERANCE_M:
                        reached = True
                        break
                    time.sleep(0.02)
                status = swarm.status()
                explored = sum(int(a.get("explored") or 0) for a in status["agents"] if a["name"] != keys.BASE)
                seconds, back, turned, net = _measure(states.since(t0), t0, goal)
                if not reached:
                    seconds = None
                g = GoalRun(run, name, goal.round(3).tolist(), round(r, 3), round(beyond, 3), round(budget, 2),
                            None if seconds is None else round(seconds, 2), round(back, 4), round(turned, 3),
                            round(net, 3), explored)  # fmt: skip
                log(_line(g))
                out.append(g)
            states.sub.undeclare()
    return out


def _line(g: GoalRun) -> str:
    took = "NOT REACHED" if g.seconds is None else f"{g.seconds:6.2f} s"
    flags = [f for f, bad in (("backwards", g.backwards_m >= 0.01), ("circling", g.circling),
                              ("explored", g.explored > 0), ("late", g.seconds is not None and g.seconds > g.budget_s))
             if bad]  # fmt: skip
    return (f"run {g.run:2d} {g.direction:>12s} {g.distance_m:4.2f} m (beyond {g.beyond_m:4.2f}): {took} "
            f"(budget {g.budget_s:5.2f}) back {g.backwards_m:.3f} m turned {g.turned_rad:5.2f}/{g.net_rad:4.2f} rad "
            f"explored {g.explored} {' '.join(flags) or 'ok'}")  # fmt: skip


def summary(goals: list[GoalRun]) -> dict:
    per = {}
    for name in DIRECTIONS:
        mine = [g for g in goals if g.direction == name]
        if not mine:
            continue
        took = [g.seconds for g in mine if g.seconds is not None]
        per[name] = {"goals": len(mine), "reached": len(took), "ok": sum(g.ok for g in mine),
                     "median_s": float(np.median(took)) if took else None, "max_s": max(took) if took else None,
                     "over_budget_s": max((g.seconds - g.budget_s for g in mine if g.seconds is not None), default=None),
                     "circling": sum(g.circling for g in mine), "backwards": sum(g.backwards_m >= 0.01 for g in mine),
                     "explored": sum(g.explored > 0 for g in mine)}  # fmt: skip
    return {"goals": len(goals), "ok": sum(g.ok for g in goals), "per_direction": per,
            "runs": [asdict(g) | {"circling": g.circling, "ok": g.ok} for g in goals]}  # fmt: skip


if __name__ == "__main__":
    import json
    import sys

    n = int(sys.argv[1]) if len(sys.argv) > 1 else 1
    res = run_goals(n, seed=int(sys.argv[2]) if len(sys.argv) > 2 else 0, args=tuple(sys.argv[3:]))
    s = summary(res)
    print(json.dumps(s["per_direction"], indent=1))
    print(f"ok {s['ok']} of {s['goals']}")
