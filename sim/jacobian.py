"""Joint axes in the world frame, the positional Jacobian and one damped-least-squares step.

Used by the central comparators (DLS, MD) and to certify that a goal is reachable
(a witness configuration found by DLS).  The MSMA joint agents never call it: they have
no inverse model.  The hybrid base agent does, to tell which directions the arm's moving
joints can carry the gripper in (``BaseAgent._beyond_arm``).
"""

from __future__ import annotations

import numpy as np

from arph.sim.arm import Arm
from arph.sim.kinematics import PlanarChain


def joint_axes(arm: Arm, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """World positions ``(..., n, 3)`` and unit axes ``(..., n, 3)`` of every joint, and the
    end effector ``(..., 3)``; a planar arm lies in z = 0 with every axis along +z."""
    q = np.asarray(q, dtype=float)
    if isinstance(arm.chain, PlanarChain):
        pts = arm.points(q)
        pts = np.concatenate([pts, np.zeros(pts.shape[:-1] + (1,))], axis=-1)
        axes = np.broadcast_to(np.array([0.0, 0.0, 1.0]), pts[..., :-1, :].shape)
        return pts[..., :-1, :], axes, pts[..., -1, :]
    hinges = arm.chain.hinges(q)  # its pivots, world axes and end effector, coordinates first
    return tuple(np.moveaxis(x, 0, -1) for x in (hinges.pivot, hinges.axis, hinges.ee))


def jacobian(arm: Arm, q: np.ndarray) -> np.ndarray:
    """d(end effector)/dq: ``(..., dim, n)`` for revolute joints (axis x lever)."""
    pos, axes, ee = joint_axes(arm, q)
    cols = np.cross(axes, ee[..., None, :] - pos)  # (..., n, 3)
    return np.swapaxes(cols[..., : arm.dim], -1, -2)


def dls_step(arm: Arm, q: np.ndarray, goal: np.ndarray, free: np.ndarray, damping: float = 0.05) -> np.ndarray:
    """The damped-least-squares joint step toward ``goal`` using only the ``free`` joints:
    dq = J^T (J J^T + lambda^2 I)^-1 e."""
    jac = jacobian(arm, q) * free  # (..., dim, n), locked columns zeroed
    err = goal - arm.fk(q)
    jjt = jac @ np.swapaxes(jac, -1, -2) + damping**2 * np.eye(arm.dim)
    return np.einsum("...ji,...j->...i", jac, np.linalg.solve(jjt, err[..., None])[..., 0])
