"""The platform's ultrasonic belt: sensors along its front edge, each the nearest echo within its cone.

Pure: the scene, the base poses and a random generator in, ranges out.  Sensor ``i`` of ``count`` sits on the
front edge and looks ``angle(i)`` off the platform's heading (evenly over ``span_deg``, the outer ones sideways);
it reports the distance to the nearest surface within its ``cone_deg`` (cast as ``rays`` rays over the cone)
of what stands at its ``height``, with a real belt's faults: Gaussian noise growing with the range, and dropouts
(no echo: a glancing surface, cross-talk), which read as ``max_m`` like a range with nothing in it.  Readings
closer than ``min_m`` (the transducer's ring-down) read ``min_m``.
"""

from __future__ import annotations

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
    spread = np.radians(belt.cone_deg) * (np.linspace(-0.5, 0.5, belt.rays) if belt.rays > 1 else np.zeros(1))
    look = base[:, 2, None, None] + belt.angles()[None, :, None] + spread  # (B, S, R)
    d = np.stack([np.cos(look), np.sin(look)], axis=-1)
    local = belt.origins()
    c, s = np.cos(base[:, 2])[:, None], np.sin(base[:, 2])[:, None]
    o = np.stack(
        [c * local[:, 0] - s * local[:, 1] + base[:, 0:1], s * local[:, 0] + c * local[:, 1] + base[:, 1:2]], -1
    )
    o = np.broadcast_to(o[:, :, None, :], d.shape)  # (B, S, R, 2)
    best = np.full(d.shape[:-1], np.inf)
    centres, half, yaw = scene.boxes
    seen = (centres[:, 2] - half[:, 2] <= belt.height) & (belt.height <= centres[:, 2] + half[:, 2])
    if seen.any():
        best = np.minimum(best, _ray_boxes(o, d, centres[seen, :2], half[seen, :2], yaw[seen]))
    centres, r, hh = scene.cylinders
    seen = (centres[:, 2] - hh <= belt.height) & (belt.height <= centres[:, 2] + hh)
    if seen.any():
        best = np.minimum(best, _ray_circles(o, d, centres[seen, :2], r[seen]))
    return best.min(axis=-1)


def ranges(belt: BeltGeometry, scene, base: np.ndarray, rng: np.random.Generator, true: np.ndarray | None = None):
    """(B, S) what the belt reads: ``true_ranges`` (or ``true``, what it gave for these poses) with noise and
    dropouts, within [min_m, max_m]."""
    true = true_ranges(belt, scene, base) if true is None else true
    echo = np.isfinite(true) & (true <= belt.max_m) & (rng.random(true.shape) >= belt.dropout)
    noisy = true + rng.normal(0.0, 1.0, true.shape) * belt.noise_m * (1 + np.where(echo, true, 0.0))
    return np.where(echo, np.clip(noisy, belt.min_m, belt.max_m), belt.max_m)


def _ray_boxes(o: np.ndarray, d: np.ndarray, c: np.ndarray, half: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """(...,) the nearest hit of rays (..., 2) on turned rectangles (slab method); 0 from inside; inf for none."""
    cos, sin = np.cos(yaw), np.sin(yaw)
    rel = o[..., None, :] - c  # (..., K, 2)
    lo = np.stack([cos * rel[..., 0] + sin * rel[..., 1], -sin * rel[..., 0] + cos * rel[..., 1]], -1)
    ld = np.stack([cos * d[..., None, 0] + sin * d[..., None, 1], -sin * d[..., None, 0] + cos * d[..., None, 1]], -1)
    ld = np.where(np.abs(ld) < 1e-12, 1e-12, ld)
    t1, t2 = (-half - lo) / ld, (half - lo) / ld
    near = np.minimum(t1, t2).max(axis=-1)
    far = np.maximum(t1, t2).min(axis=-1)
    hit = far >= np.maximum(near, 0.0)
    return np.where(hit, np.maximum(near, 0.0), np.inf).min(axis=-1)


def _ray_circles(o: np.ndarray, d: np.ndarray, c: np.ndarray, r: np.ndarray) -> np.ndarray:
    """(...,) the nearest hit of rays (..., 2) on circles; 0 from inside; inf for none."""
    oc = o[..., None, :] - c
    b = (oc * d[..., None, :]).sum(axis=-1)
    cc = (oc * oc).sum(axis=-1) - r * r
    disc = b * b - cc
    root = np.sqrt(np.maximum(disc, 0.0))
    t = np.where(cc <= 0, 0.0, -b - root)
    hit = (disc >= 0) & ((cc <= 0) | (t >= 0))
    return np.where(hit, t, np.inf).min(axis=-1)
