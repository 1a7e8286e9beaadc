"""How the joints move when commanded: speed limits, position limits, and motor faults.

One pure function shared by the batch harness and the simulator process, so a
scenario gives the same joint values in both.
"""

from __future__ import annotations

import numpy as np

from arph.sim.arm import Arm, clip


def advance(
    arm: Arm,
    q: np.ndarray,
    dq: np.ndarray,
    dt: float,
    locked: np.ndarray | None = None,
    locked_at: np.ndarray | None = None,
    noise: np.ndarray | None = None,
) -> np.ndarray:
    """Joint values one tick later.

    ``dq`` (..., n) is the commanded step in radians for this tick; it is clipped to
    ``max_speed * dt``.  A locked joint ignores its command and is driven toward
    ``locked_at`` at its maximum speed, then held there.  ``noise`` (rad) is motion a
    noisy motor adds on top of its command.  The result is always within the limits.
    """
    limit = arm.max_speed * dt
    dq = np.asarray(dq)  # nan_to_num only when needed: it is half of a tick's cost at one arm
    step = clip(dq if np.isfinite(dq).all() else np.nan_to_num(dq), -limit, limit)
    if noise is not None:
        step = step + noise
    if locked is not None and locked.any():
        toward = clip(locked_at - q, -limit, limit)
        step = np.where(locked, toward, step)
    return arm.clip(q + step)
