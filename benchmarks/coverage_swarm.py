"""Goals of ``arph bench coverage`` through a real swarm (``--swarm --sample N``).

``arph up`` runs on a free loopback port in real time; the broken joints are locked through the ``break``
verb and driven to their angles; then the sampled goals are set one after another, each from wherever the
last one left the arm (as a user sets them, where the batch starts every goal from the start pose), and each
is timed from its ``goal`` call to the first status within the tolerance: the seconds a user waits.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np

RATE_HZ = 100.0  # the swarm's own default: what `arph up` runs
SETTLE_S = 30.0  # broken joints driven to their angles


def sample(goals: np.ndarray, n: int, seed: int) -> np.ndarray:
    """The indices of ``n`` of ``goals`` drawn without replacement (all of them if fewer), in order."""
    rng = np.random.default_rng([seed, 0x5A4D])  # its own stream: the batch's goals and agents draw elsewhere
    return np.sort(rng.choice(len(goals), size=min(n, len(goals)), replace=False))


def run_coverage_swarm(arm: str, mode: str, joints: tuple[str, ...], locked: dict[int, float], goals: np.ndarray,
                       seed: int, tolerance: float, timeout: float,
                       on_goal: Callable[[int, float | None], None] | None = None,
                       angle_tolerance_deg: float = 1.0) -> list[float | None]:  # fmt: skip
    """Seconds to reach each of ``goals`` in a fresh swarm of ``arm`` (None: not within ``timeout`` s); a pose
    goal (7 numbers) within ``tolerance`` and ``angle_tolerance_deg``."""
    from arph.bench.launcher import (  # the swarm's modules only for a swarm: `bench coverage` starts lean
        START_S,
        LocalSwarm,
    )

    out: list[float | None] = []
    with LocalSwarm("--arm", arm, "--mode", mode, "--rate", str(RATE_HZ), "--seed", str(seed), timeout=START_S) as swarm:
        swarm.lock({joints[j]: angle for j, angle in locked.items()}, SETTLE_S)
        for goal in goals:
            started = time.monotonic()
            try:
                swarm.reach(goal, timeout=timeout, tolerance=tolerance, angle_tolerance_deg=angle_tolerance_deg)
                out.append(time.monotonic() - started)
            except TimeoutError:
                out.append(None)
            if on_goal is not None:
                on_goal(len(out), out[-1])
    return out


def summary(seconds: list[float | None]) -> dict:
    """How many were reached and, of those, the median, p99 and maximum seconds (None when none was)."""
    got = np.array([s for s in seconds if s is not None], dtype=float)
    figures = {"median_s": np.median, "p99_s": lambda a: np.percentile(a, 99), "max_s": np.max}
    return {"n": len(seconds), "reached": len(got)} | {
        k: (round(float(f(got)), 3) if len(got) else None) for k, f in figures.items()
    }
