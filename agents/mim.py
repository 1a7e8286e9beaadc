"""MIM, the paper's comparator (Nait-Chabane 2006, after Bayle 2001): a central
manipulability-based controller for the whole mobile manipulator.

The base's unicycle inputs (v, w) are stacked with the arm's position joints through
J_bar = [J_v  J_w  J_arm], where J_v, J_w map (v, w) to end-effector velocity through
the platform's pose (the unicycle map S(theta)).  Then
u = J_bar^+ x_dot + k (I - J_bar^+ J_bar) grad w,  w = sqrt(det(J_bar J_bar^T)),
with x_dot the target's velocity plus a proportional correction of the error now.  It knows the model
and every joint; it is not fault tolerant (a locked joint's share is simply lost).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from arph.sim.jacobian import jacobian
from arph.sim.mobile import MobileArm


@dataclass(frozen=True)
class MimParams:
    k_null: float = 0.5  # gain on the manipulability gradient in the null space
    k_p: float = 5.0  # 1/s, proportional correction of the tracking error
    eps: float = 1e-5  # rad, finite difference for grad w


class MimController:
    def __init__(self, body: MobileArm, dt: float, params: MimParams = MimParams()):
        self.body, self.dt, self.params = body, dt, params
        self.cols = body.arm.positions()

    def jbar(self, q: np.ndarray, base: np.ndarray) -> np.ndarray:
        """(3, 2 + m): end-effector velocity per (v, w, position joint rates)."""
        th = base[2]
        c, s = np.cos(th), np.sin(th)
        rot = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
        ee = self.body.fk(q, base)
        j_v = np.array([c, s, 0.0])
        j_w = np.cross([0, 0, 1.0], ee - np.array([base[0], base[1], 0.0]))
        j_arm = rot @ jacobian(self.body.arm, q)[:, list(self.cols)]
        return np.column_stack([j_v, j_w, j_arm])

    def manipulability(self, q: np.ndarray, base: np.ndarray) -> float:
        j = self.jbar(q, base)
        return float(np.sqrt(max(np.linalg.det(j @ j.T), 0.0)))

    def act(self, q: np.ndarray, base: np.ndarray, target: np.ndarray, target_velocity: np.ndarray):
        """(v, w, dq (n,)) for one tick."""
        p = self.params
        j = self.jbar(q, base)
        pinv = np.linalg.pinv(j)
        # ``target`` is where the gripper should be at the end of this tick; the error to correct is
        # against where the target is now (one tick earlier), or the feed-forward counts a tick twice.
        now = target - target_velocity * self.dt
        xdot = target_velocity + p.k_p * (now - self.body.fk(q, base))
        grad = np.zeros(j.shape[1])
        w0 = self.manipulability(q, base)
        for i, col in enumerate(self.cols):
            dq = np.zeros_like(q)
            dq[col] = p.eps
            grad[2 + i] = (self.manipulability(q + dq, base) - w0) / p.eps
        u = pinv @ xdot + p.k_null * (np.eye(j.shape[1]) - pinv @ j) @ grad
        qdot = np.zeros_like(q)
        qdot[list(self.cols)] = u[2:]
        return u[0], u[1], qdot * self.dt
