"""The platform's ultrasonic belt: sensors along its front edge, each the nearest echo within its cone.

Pure: the scene, the base poses and a random generator in, ranges out.  Sensor ``i`` of ``count`` sits on the
front edge and looks ``angle(i)`` off the platform's heading (evenly over ``span_deg``, the outer ones sideways);
it reports the distance to the nearest surface within its ``cone_deg`` (cast as ``rays`` rays over the cone)
of what stands at its ``height``, with a real belt's faults: Gaussian noise growing with the range, and dropouts
(no echo: a glancing surface, cross-talk), which read as ``max_m`` like a range with nothing in it.  Readings
closer than ``min_m`` (the transducer's ring-down) read ``min_m``.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class BeltGeometry:
    count: int = 8
    span_deg: float = 180.0
    cone_deg: float = 30.0
    min_m: float = 0.05
    max_m: float = 3.0
    noise_m: float = 0.01  # standard deviation at 1 m; ``noise_m * (1 + range)`` at a range
    dropout: float = 0.02  # share of readings with no echo
    x: float = 0.45  # m, the front edge in the platform frame ...
    half_width: float = 0.28  # ... its half width (the outer sensors sit at its corners) ...
    height: float = 0.25  # ... and the sensors' height above the floor
    rays: int = 7

    def angles(self) -> np.ndarray:
        """(S,) each sensor's look off the heading (rad)."""
        return np.radians(np.linspace(-self.span_deg / 2, self.span_deg / 2, self.count))

    def origins(self) -> np.ndarray:
        """(S, 2) each sensor's place in the platform frame."""
        a = self.angles()
        return np.stack([np.full_like(a, self.x), self.half_width * np.sin(a)], axis=-1)


def true_ranges(belt: BeltGeometry, scene, base: np.ndarray) -> np.ndarray:
    """(B, S) the nearest surface within each sensor's cone (inf: none), for base poses (B, 3)."""
    base = np.asarray(base, dtype=float).reshape(-1, 3)
    boxes, circles = _heard(scene, belt.height)
    if not len(boxes[0]) and not len(circles[0]):
        return np.full((len(base), belt.count), np.inf)
    looks, local = _rays(belt)
    look = base[:, 2, None, None] + looks  # (B, S, R)
    dx, dy = np.cos(look), np.sin(look)
    c, s = np.cos(base[:, 2:3]), np.sin(base[:, 2:3])
    ox = (c * local[:, 0] - s * local[:, 1] + base[:, 0:1])[..., None]  # (B, S, 1): every ray of a sensor from it
    oy = (s * local[:, 0] + c * local[:, 1] + base[:, 1:2])[..., None]
    hits = [f(ox, oy, dx, dy, *shapes) for f, shapes in ((_ray_boxes, boxes), (_ray_circles, circles)) if len(shapes[0])]
    return (hits[0] if len(hits) == 1 else np.minimum(*hits)).min(axis=-1)


@functools.cache
def _rays(belt: BeltGeometry) -> tuple[np.ndarray, np.ndarray]:
    """(S, R) each ray's look off the heading (its sensor's, spread over the cone), and (S, 2) the sensors' places."""
    spread = np.radians(belt.cone_deg) * (np.linspace(-0.5, 0.5, belt.rays) if belt.rays > 1 else np.zeros(1))
    return belt.angles()[:, None] + spread, belt.origins()


def _heard(scene, height: float) -> tuple[tuple[np.ndarray, ...], tuple[np.ndarray, ...]]:
    """The boxes (centres, half sizes on the floor, cos and sin of their turn) and the circles (centres, radii) of
    what stands at the sensors' ``height``, kept with the scene."""

    def make():
        centres, half, yaw = scene.boxes
        at = (centres[:, 2] - half[:, 2] <= height) & (height <= centres[:, 2] + half[:, 2])
        cyl, r, hh = scene.cylinders
        up = (cyl[:, 2] - hh <= height) & (height <= cyl[:, 2] + hh)
        return (centres[at, :2], half[at, :2], np.cos(yaw[at]), np.sin(yaw[at])), (cyl[up, :2], r[up])

    return scene.cached(("heard", height), make)


def ranges(belt: BeltGeometry, scene, base: np.ndarray, rng: np.random.Generator, true: np.ndarray | None = None):
    """(B, S) what the belt reads: ``true_ranges`` (or ``true``, what it gave for these poses) with noise and
    dropouts, within [min_m, max_m]."""
    true = true_ranges(belt, scene, base) if true is None else true
    echo = (true <= belt.max_m) & (rng.random(true.shape) >= belt.dropout)  # none (inf) is beyond max_m
    noisy = true + rng.normal(0.0, 1.0, true.shape) * belt.noise_m * (1 + np.where(echo, true, 0.0))
    return np.where(echo, np.minimum(np.maximum(noisy, belt.min_m), belt.max_m), belt.max_m)


def _ray_boxes(ox, oy, dx, dy, c: np.ndarray, half: np.ndarray, cos: np.ndarray, sin: np.ndarray) -> np.ndarray:
    """(...,) the nearest hit of rays from (ox, oy) along (dx, dy) on turned rectangles (slab method); 0 from
    inside; inf for none.  Each coordinate on its own: one array per axis, no stacking."""
    rx, ry = ox[..., None] - c[:, 0], oy[..., None] - c[:, 1]  # (..., K)
    lx, ly = cos * rx + sin * ry, -sin * rx + cos * ry
    ux, uy = cos * dx[..., None] + sin * dy[..., None], -sin * dx[..., None] + cos * dy[..., None]
    ux = np.copysign(np.maximum(np.abs(ux), 1e-12), ux)  # parallel to a side: far beyond it, either way
    uy = np.copysign(np.maximum(np.abs(uy), 1e-12), uy)
    ax, bx = (-half[:, 0] - lx) / ux, (half[:, 0] - lx) / ux
    ay, by = (-half[:, 1] - ly) / uy, (half[:, 1] - ly) / uy
    near = np.maximum(np.minimum(ax, bx), np.minimum(ay, by))
    far = np.minimum(np.maximum(ax, bx), np.maximum(ay, by))
    return np.where(far >= np.maximum(near, 0.0), np.maximum(near, 0.0), np.inf).min(axis=-1)


def _ray_circles(ox, oy, dx, dy, c: np.ndarray, r: np.ndarray) -> np.ndarray:
    """(...,) the nearest hit of rays from (ox, oy) along (dx, dy) on circles; 0 from inside; inf for none."""
    rx, ry = ox[..., None] - c[:, 0], oy[..., None] - c[:, 1]
    b = rx * dx[..., None] + ry * dy[..., None]
    cc = rx * rx + ry * ry - r * r
    disc = b * b - cc
    t = np.where(cc <= 0, 0.0, -b - np.sqrt(np.maximum(disc, 0.0)))
    return np.where((disc >= 0) & ((cc <= 0) | (t >= 0)), t, np.inf).min(axis=-1)
