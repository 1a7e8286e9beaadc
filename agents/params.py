"""MSMA's tuning, shared by every agent of a team: apart from ``agents/msma.py``'s rule, so that a process that
runs the rule without numpy (``agents/scalar.py``) reads the same numbers."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class MsmaParams:
    """Tuning shared by every agent of a team; steps are fractions of the joint's
    per-tick speed limit ``max_speed * dt``."""

    hold_m: float = 0.0004  # below this distance the agent holds still (the goal is reached)
    step0: float = 0.5  # first step
    min_step: float = 1e-5
    grow: float = 1.5
    shrink: float = 0.5  # model mode: on reversal or hold
    settle: float = 0.5  # model mode: the share of the way to the bracketed best value taken ...
    settle_seen: float = 1.0  # ... when the joints before me this tick are shown to me (a sequential team)
    follow: float = 0.5  # model mode: share of each new sighting in the estimate of how far a joint follows its command
    blind_grow: float = 1.5  # blind mode: on success ...
    blind_shrink: float = 0.85  # ... and on failure (the 1/5 rule)
    spread: float = 2.0  # blind mode: each probe's length is my step times 2**U(-spread, spread)
    blind_reckon: bool = True  # blind mode: once homed, an agent reckons its joint, and its next sweeps head straight for their set-point
    learn: float = 0.3  # blind mode: how fast an agent learns which way tends to help
    patience: int = 40  # ticks without a 1% improvement before exploring
    wall_learn: float = 0.1  # blind mode: the share of each return in the estimate of how often a return misses
    wall: float = 0.2  # blind mode: returns missing more often than this: the team wanders along a stop
    blind_patience: int = 20  # blind mode: the patience while the team wanders along a stop (``wall``)
    progress: float = 0.99
    collapse: float = 0.01  # a step below this fraction of the speed limit has collapsed
    crawl: int = 10  # a crawl without collapse is given this many times the patience
    max_explorations: int = 100
    closing: float = 0.01  # blind mode: a descent below this share of the distance it began at is closing in
    stopped_ticks: int = 3  # model mode: a goal that moved, then stood still this long, has stopped (less: a late goal)
    clear_m: float = 0.02  # in a room: the margin every link keeps from everything (agents/clearance.py)
    wait_m: float = 0.45  # mobile arms: a still goal farther than this from the arm's foot waits out a turn in place ...
    abeam_deg: float = 60.0  # ... or a turn toward it while it lies more than this off the heading
    # model mode, planar arm on a fixed base, position goals: my trial is judged as if the nearest joint before mine seen
    # to move turned the chain beyond it towards the goal, by up to this many ticks of its speed (0: judged as it is)
    aim: float = 30.0
    # model mode, fixed base: while a joint moves at more than this share of its speed (and not faster than its speed: a
    # noisy motor's jolts are not a joint travelling), no tick counts as stuck, and (``sync``) no exploration ends
    busy: float = 0.9
    sync: bool = True
    seed: int = 0


UNSEEN = 1 << 40  # ticks since the goal last moved, before it has moved at all
