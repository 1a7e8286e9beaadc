"""A mobile manipulator: a serial arm standing on a differential-drive (unicycle) base.

The base pose is (x, y, heading) of the wheel axle's midpoint in the world; the arm's
foot is at ``mount`` in the platform frame.  ``fk(q, base)`` is the end effector in the
world, vectorised like the arm's own; ``drive`` advances the base by the unicycle model
under speed and acceleration limits.  Pure: no I/O, no clock.  Robot files: ``sim/robots.py``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from arph.sim.arm import Arm
from arph.sim.belt import BeltGeometry


@dataclass(frozen=True)
class BaseLimits:
    max_v: float  # m/s, forward (the base may be commanded backwards; the MSMA base agent never is)
    max_w: float  # rad/s
    max_dv: float  # m/s per second
    max_dw: float  # rad/s per second


@dataclass(frozen=True)
class Footprint:
    """The platform's outline in its own frame (x forward from the wheel axle, y left), how tall it is (what it
    runs into), the deck's height (what the arm may not reach into) and the arm's links as capsules."""

    rear: float = -0.30  # m, x of the back edge (negative: behind the axle)
    front: float = 0.45  # m, x of the front edge
    half_width: float = 0.28  # m
    height: float = 0.5  # m: the platform runs into whatever stands lower than this
    deck: float = 0.06  # m: the top of the deck the arm stands on
    link_radius: float = 0.04  # m: every moving link is a capsule this thick about its axis
    column_radius: float = 0.05  # m: the arm's first link (its column), fixed to the deck

    def outline(self, spacing: float = 0.05) -> np.ndarray:
        """(K, 2) points along the outline, at most ``spacing`` apart, corners included."""
        x0, x1, h = self.rear, self.front, self.half_width
        corners = np.array([[x0, -h], [x1, -h], [x1, h], [x0, h], [x0, -h]])
        out = []
        for a, b in zip(corners[:-1], corners[1:], strict=True):
            n = max(1, int(np.ceil(np.linalg.norm(b - a) / spacing)))
            out.append(a + np.linspace(0, 1, n, endpoint=False)[:, None] * (b - a))
        return np.concatenate(out)

    def inside(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Signed distance (m) of platform-frame points, given by their coordinates, to the outline (negative within
        it): each coordinate on its own, no stacking (numpy's cost per call is most of it for one robot)."""
        qx = np.abs(x - (self.rear + self.front) / 2) - (self.front - self.rear) / 2
        qy = np.abs(y) - self.half_width
        ox, oy = np.maximum(qx, 0.0), np.maximum(qy, 0.0)
        return np.sqrt(ox * ox + oy * oy) + np.minimum(np.maximum(qx, qy), 0.0)


@dataclass(frozen=True)
class MobileArm:
    name: str
    arm: Arm
    mount: np.ndarray  # (3,) arm foot in the platform frame
    limits: BaseLimits
    home_q: np.ndarray | None = None  # (n,) rad: the start posture of a swarm (None: the arm's zero)
    home_base: np.ndarray | None = None  # (3,) x, y, heading (rad)
    footprint: Footprint = Footprint()
    belt: BeltGeometry = BeltGeometry()

    # The joint-facing interface is the arm's, so joint agents work unchanged.
    @property
    def joints(self) -> tuple[str, ...]:
        return self.arm.joints

    @property
    def n(self) -> int:
        return self.arm.n

    dim = 3

    def fk(self, q: np.ndarray, base: np.ndarray) -> np.ndarray:
        """End effector in the world: ``q`` (..., n), ``base`` (..., 3) -> (..., 3)."""
        return to_world(self.arm.fk(q) + self.mount, base)

    def points(self, q: np.ndarray, base: np.ndarray) -> np.ndarray:
        return to_world(self.arm.points(q) + self.mount, np.asarray(base)[..., None, :])

    def drive(self, base: np.ndarray, v: np.ndarray, w: np.ndarray, dt: float) -> np.ndarray:
        """The base pose after ``dt`` at forward speed ``v`` and turn rate ``w`` (exact arc)."""
        x, y, th = base[..., 0], base[..., 1], base[..., 2]
        th2 = th + w * dt
        small = np.abs(w) < 1e-9
        w_safe = np.where(small, 1.0, w)
        dx = np.where(small, v * dt * np.cos(th), v / w_safe * (np.sin(th2) - np.sin(th)))
        dy = np.where(small, v * dt * np.sin(th), -v / w_safe * (np.cos(th2) - np.cos(th)))
        return np.stack([x + dx, y + dy, th2], axis=-1)

    def home(self) -> tuple[np.ndarray, np.ndarray]:
        """Start posture and base pose (copies)."""
        q = self.arm.zero() if self.home_q is None else self.arm.clip(self.home_q)
        base = np.zeros(3) if self.home_base is None else self.home_base.copy()
        return q, base

    def beyond_reach(self, q: np.ndarray, base: np.ndarray, goal: np.ndarray) -> float:
        """How far ``goal`` lies beyond the arm's reach from its foot on the deck, in metres (0: within reach)."""
        foot = self.points(q, base)[..., 0, :]
        return max(0.0, float(np.linalg.norm(np.asarray(goal) - foot)) - self.arm.reach())

    def horizontal_reach(self) -> float:
        """The farthest the gripper gets from the wheel axle on the floor's plane (m): the arm's foot, then its reach."""
        return float(np.linalg.norm(self.mount[:2])) + self.arm.reach()

    def limit(self, v, w, v_prev, w_prev, dt: float):
        """Commanded (v, w) clipped to the speed and acceleration limits."""
        lim = self.limits
        v = np.clip(np.clip(v, v_prev - lim.max_dv * dt, v_prev + lim.max_dv * dt), -lim.max_v, lim.max_v)
        w = np.clip(np.clip(w, w_prev - lim.max_dw * dt, w_prev + lim.max_dw * dt), -lim.max_w, lim.max_w)
        return v, w


def to_world(p: np.ndarray, base: np.ndarray) -> np.ndarray:
    """Platform-frame points (..., 3), or (..., 2) on the floor, -> world, for base poses (x, y, heading): each
    coordinate written into the result, not stacked (numpy's cost per call is most of it for one robot)."""
    p, base = np.asarray(p), np.asarray(base)
    c, s = np.cos(base[..., 2]), np.sin(base[..., 2])
    px, py = p[..., 0], p[..., 1]
    x = c * px - s * py + base[..., 0]
    out = np.empty(x.shape + p.shape[-1:])
    out[..., 0] = x
    out[..., 1] = s * px + c * py + base[..., 1]
    if p.shape[-1] > 2:
        out[..., 2] = p[..., 2]
    return out


def off_heading(direction: np.ndarray, base: np.ndarray) -> np.ndarray:
    """How far the world ``direction`` (radians) is off the platform's heading, in [-pi, pi): left positive."""
    return (direction - base[..., 2] + np.pi) % (2 * np.pi) - np.pi


def bearing(point: np.ndarray, base: np.ndarray) -> np.ndarray:
    """The world ``point``'s (x, y) bearing from the platform, off its heading (``off_heading``)."""
    to = point[..., :2] - base[..., :2]
    return off_heading(np.arctan2(to[..., 1], to[..., 0]), base)
