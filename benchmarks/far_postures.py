"""Far goals from random arm postures, in the batch: how long the mobile manipulator takes to reach goals in a
sector around the platform when the arm does not start at home (as after an earlier goal), against the budget of
``arph bench mobile``.  ``python -m arph.bench.far_postures [--goals N] [--seed S] [--sector FROM,TO]`` (degrees off
the heading; 135,225: behind)."""

from __future__ import annotations

import argparse

import numpy as np

from arph.bench.mobile_goals import SLACK_S
from arph.bench.track import run_goal
from arph.sim.mobile import MobileArm
from arph.sim.robots import load_mobile

POSTURE_DEG = 60.0  # the posture's joints 1-3 drawn within this of 0


def start_and_goal(body: MobileArm, rng: np.random.Generator, sector: tuple[float, float],
                   distance: tuple[float, float] = (1.0, 3.0)):  # fmt: skip
    """A random posture (the position joints' first three within POSTURE_DEG), a random heading, and a goal in
    ``sector``, ``distance`` m from the arm's foot (horizontally), 0.3-1.0 m high."""
    arm, q = body.arm, body.arm.zero().copy()
    first = list(arm.positions())[:3]
    bound = np.radians(POSTURE_DEG)
    q[first] = rng.uniform(np.maximum(arm.lower[first], -bound), np.minimum(arm.upper[first], bound))
    base = np.array([0.0, 0.0, rng.uniform(-np.pi, np.pi)])
    foot = body.points(q, base)[0]
    a, r = base[2] + np.radians(rng.uniform(*sector)), rng.uniform(*distance)
    return q, base, np.array([foot[0] + r * np.cos(a), foot[1] + r * np.sin(a), rng.uniform(0.3, 1.0)])


def run_postures(goals: int = 30, seed: int = 5, sector: tuple[float, float] = (135.0, 225.0),
                 max_s: float = 40.0, distance: tuple[float, float] = (1.0, 3.0)) -> list[dict]:  # fmt: skip
    """Per goal: seconds to within 1 mm (None: not within ``max_s``) and the budget."""
    body, rng, out = load_mobile("mobile-manus"), np.random.default_rng(seed), []
    for k in range(goals):
        q, base, goal = start_and_goal(body, rng, sector, distance)
        budget = body.beyond_reach(q, base, goal) / body.limits.max_v + SLACK_S
        r = run_goal(body, goal, ticks=int(max_s / 0.01), seed=k, held=1, start=(q, base))
        reached = bool(np.linalg.norm(r.ee[-1] - goal) < 1e-3)
        out.append({"seconds": float(r.t[-1]) if reached else None, "budget_s": budget})
    return out


def summary(rows: list[dict], max_s: float = 40.0) -> dict:
    s = np.array([max_s if r["seconds"] is None else r["seconds"] for r in rows])
    b = np.array([r["budget_s"] for r in rows])
    return {"goals": len(rows), "reached": sum(r["seconds"] is not None for r in rows),
            "within_budget": int(((s <= b) & np.array([r["seconds"] is not None for r in rows])).sum()),
            "median_s": float(np.median(s)), "p90_s": float(np.percentile(s, 90)), "max_s": float(s.max()),
            "over_budget_s": float(np.maximum(s - b, 0).sum())}  # fmt: skip


def _count(text: str, lo: int, hi: int) -> int:
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"an integer, not {text!r:.40}") from None
    if not lo <= n <= hi:
        raise argparse.ArgumentTypeError(f"from {lo} to {hi}, not {n}")
    return n


def _pair(text: str, unit: str) -> tuple[float, float]:
    try:
        lo, hi = (float(x) for x in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"FROM,TO in {unit}, not {text!r:.40}") from None
    if not (np.isfinite(lo) and np.isfinite(hi) and lo <= hi):
        raise argparse.ArgumentTypeError(f"FROM,TO: two finite {unit}, FROM <= TO, not {text!r:.40}")
    return lo, hi


def _sector(text: str) -> tuple[float, float]:
    return _pair(text, "degrees")


def _distance(text: str) -> tuple[float, float]:
    lo, hi = _pair(text, "metres")
    if not 0 < lo <= hi <= 10:
        raise argparse.ArgumentTypeError(f"FROM,TO: metres, 0 < FROM <= TO <= 10, not {text!r:.40}")
    return lo, hi


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--goals", type=lambda t: _count(t, 1, 10_000), default=30)
    parser.add_argument("--seed", type=lambda t: _count(t, 0, 2**63 - 1), default=5)
    parser.add_argument("--sector", type=_sector, default=(135.0, 225.0), help="FROM,TO degrees off the heading")
    parser.add_argument("--distance", type=_distance, default=(1.0, 3.0), help="FROM,TO m from the arm's foot")
    args = parser.parse_args(argv)
    s = summary(run_postures(args.goals, args.seed, args.sector, distance=args.distance))
    print(" ".join(f"{k} {v:.2f}" if isinstance(v, float) else f"{k} {v}" for k, v in s.items()))


if __name__ == "__main__":
    main()
