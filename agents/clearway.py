"""What the base agent knows of a room: the echoes its belt heard, and how clear a motion keeps the platform.

The base sees obstacles only through its ultrasonic belt (``sim/belt.py``).  An echo comes from somewhere on its
cone's arc at the range read, so it is kept as points across that arc (a dropout or nothing in range: no echo), put in the world frame by the base's
own pose, so an obstacle seen ahead is still known once the platform has turned past it (the belt faces the front
only).  Echoes are remembered for ``memory`` snapshots a ``every`` ticks apart; a reading is noisy, so the platform
keeps clear of each by a margin.

``clearance`` is how close a candidate (v, w) brings the platform's outline to the echoes: the outline at the poses
along the path it would follow if it held (v, w) for one tick and then braked to a stop, so a command is judged by
where the platform can still stop, not only by where it is next tick.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from arph.agents.policy import StateArrays
from arph.sim.mobile import MobileArm, off_heading

ARC = 3  # points an echo is spread over, across its cone: the surface that returned it lies somewhere on that arc


@dataclass(frozen=True)
class ClearParams:
    margin_m: float = 0.04  # the platform's outline keeps at least this far from every echo (4 x the belt's noise)
    memory: int = 40  # snapshots of the belt remembered ...
    every: int = 5  # ... one every this many ticks
    near: int = 32  # the echoes nearest the platform that a candidate is judged against
    brake: float = 0.8  # share of the platform's deceleration planned on when stopping


class Clearway(StateArrays):
    """The remembered echoes of a batch of platforms, and the clearance of their candidate motions."""

    _fields = ("echoes", "ticks")

    def __init__(self, body: MobileArm, dt: float, params: ClearParams = ClearParams()):
        self.body, self.dt, self.params = body, dt, params
        belt = body.belt
        self._origins = belt.origins()
        half = np.radians(belt.cone_deg) / 2
        self._arc = (belt.angles()[:, None] + np.linspace(-half, half, ARC)).ravel()  # (S * ARC)
        self.reset(0)

    def reset(self, batch: int) -> None:
        self.echoes = np.full((batch, self.params.memory + 1, self.body.belt.count * ARC, 2), np.nan)  # slot 0: now
        self.ticks = np.zeros(batch, dtype=int)

    def see(self, belt: np.ndarray, base: np.ndarray) -> None:
        """Take this tick's readings (B, S) at the platforms' poses (B, 3) into the memory."""
        if self.echoes.shape[0] != len(belt):
            self.reset(len(belt))
        g = self.body.belt
        heard = np.repeat(belt < g.max_m, ARC, axis=1)
        c, s = np.cos(base[:, 2:3]), np.sin(base[:, 2:3])
        ox = c * self._origins[:, 0] - s * self._origins[:, 1] + base[:, 0:1]
        oy = s * self._origins[:, 0] + c * self._origins[:, 1] + base[:, 1:2]
        look = base[:, 2:3] + self._arc  # (B, S * ARC): each echo on its cone's arc
        r = np.repeat(belt, ARC, axis=1)
        pts = np.stack(
            [np.repeat(ox, ARC, axis=1) + r * np.cos(look), np.repeat(oy, ARC, axis=1) + r * np.sin(look)], -1
        )
        self.echoes[:, 0] = np.where(heard[..., None], pts, np.nan)
        slot = 1 + (self.ticks // self.params.every) % self.params.memory
        keep = (self.ticks % self.params.every) == 0
        rows = np.flatnonzero(keep)
        self.echoes[rows, slot[rows]] = self.echoes[rows, 0]
        self.ticks = self.ticks + 1

    def nearest(self, base: np.ndarray) -> np.ndarray:
        """(B, K, 2) the remembered echoes nearest each platform's outline (nan where fewer are known)."""
        pts = self.echoes.reshape(len(base), -1, 2)
        d = self._to_outline(base, pts)
        k = min(self.params.near, d.shape[1])
        idx = np.argpartition(d, k - 1, axis=1)[:, :k]
        return np.take_along_axis(pts, idx[..., None], axis=1)

    def _to_outline(self, base: np.ndarray, pts: np.ndarray) -> np.ndarray:
        """(B, P) each point's distance to the outline where the platform is (inf for no echo)."""
        d = self._distances(base[:, None, :], pts)[:, 0]
        return np.where(np.isnan(d), np.inf, d)

    def clearance(self, base: np.ndarray, v: np.ndarray, w: np.ndarray, points: np.ndarray) -> np.ndarray:
        """(B, C) the least distance from the platform's outline to ``points`` (B, K, 2) along the path of each
        candidate (v, w) (B, C): held for one tick, then braked to a stop; inf where no echo is known."""
        lim, dt = self.body.limits, self.dt
        stop = np.maximum(np.abs(v) / (self.params.brake * lim.max_dv), np.abs(w) / (self.params.brake * lim.max_dw))
        least = np.full(v.shape, np.inf)
        for t in (dt, dt + stop / 4, dt + stop / 2):  # braking evenly, it stops where half the time at speed takes it
            at = self.body.drive(base[:, None, :], v, w, t)
            least = np.minimum(least, self._outline_distance(at, points))
        return least

    def _outline_distance(self, at: np.ndarray, points: np.ndarray) -> np.ndarray:
        """(B, C) the least signed distance of ``points`` (B, K, 2) to the outline at poses ``at`` (B, C, 3)."""
        return np.fmin.reduce(self._distances(at, points), axis=-1, initial=np.inf)  # nan (no echo) is skipped

    def _distances(self, at: np.ndarray, points: np.ndarray) -> np.ndarray:
        """(B, C, K) the signed distance of each of ``points`` (B, K, 2) to the outline at poses ``at`` (B, C, 3)."""
        fp = self.body.footprint
        dx = points[:, None, :, 0] - at[..., 0:1]  # each coordinate on its own: no stacking
        dy = points[:, None, :, 1] - at[..., 1:2]
        c, s = np.cos(at[..., 2:3]), np.sin(at[..., 2:3])
        qx = np.abs(c * dx + s * dy - (fp.rear + fp.front) / 2) - (fp.front - fp.rear) / 2
        qy = np.abs(c * dy - s * dx) - fp.half_width
        return np.hypot(np.maximum(qx, 0.0), np.maximum(qy, 0.0)) + np.minimum(np.maximum(qx, qy), 0.0)

    def facing(self, base: np.ndarray, points: np.ndarray) -> np.ndarray:
        """(B,) the turn (rad) that faces the surface the echoes ``points`` (B, K, 2) lie on squarely: the normal of
        the line through them (their principal axis), toward them; 0 where fewer than three are known."""
        known = ~np.isnan(points[..., 0])
        n = known.sum(axis=1)
        p = np.where(known[..., None], points, 0.0)
        mean = p.sum(axis=1) / np.maximum(n, 1)[:, None]
        d = np.where(known[..., None], points - mean[:, None], 0.0)
        sxx, syy, sxy = (d[..., 0] ** 2).sum(1), (d[..., 1] ** 2).sum(1), (d[..., 0] * d[..., 1]).sum(1)
        along = 0.5 * np.arctan2(2 * sxy, sxx - syy)  # the principal axis' direction
        normal = along + np.pi / 2
        toward = mean - base[:, :2]
        flip = np.cos(normal) * toward[:, 0] + np.sin(normal) * toward[:, 1] < 0
        normal = np.where(flip, normal + np.pi, normal)
        return np.where(n >= 3, off_heading(normal, base), 0.0)
