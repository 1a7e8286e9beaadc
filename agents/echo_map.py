"""What the base agent has mapped of a room, and its way through it: the belt's echoes on a grid, a wavefront to the goal.

Each reading of the belt (``sim/belt.py``: per sensor the nearest surface in its cone) is evidence on a grid of the
floor, in log-odds (the certainty grid of ultrasonic belts, after Moravec and Elfes): the cells inside the cone
nearer than the range are free, the arc at the range holds something somewhere on it, the more surely the
narrower the arc.  Readings from many poses sharpen it: a doorway that a cone aimed at a post shadowed is carved
open by the cones that read through it.  Cells nothing has been heard of count as free.

The way: where the straight line from the platform to the goal crosses what the grid holds farther from the goal
than ``region_m`` (not the table the goal stands on: the arm reaches over that), the approach heads instead for a
point on the way round.  The way is a cost-to-go field over the grid, the obstacles grown by the platform's half
width and dearer to pass near, from every free cell within ``region_m`` of the goal; the point is the farthest
along the field's descent that the platform sees straight from where it stands, clear by its margin.  Each
episode alone, vectorised over a batch.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from arph.agents.policy import StateArrays
from arph.sim.mobile import MobileArm

BIG = 1e9  # keeps a sweep's running minimum within one stretch of free cells


@dataclass(frozen=True)
class MapParams:
    cell_m: float = 0.05
    border_m: float = 2.0  # the grid reaches this far beyond the platform and the goal it was laid out for
    free: float = 0.4  # log-odds taken off a cell a reading passed through ...
    occupied: float = 0.9  # ... and added to the cells of its arc, times ``arc_m`` over the arc's length (at most 1)
    arc_m: float = 0.15
    least: float = -2.0  # log-odds are held within these bounds (the map forgets what stopped being true) ...
    most: float = 4.0
    held: float = 0.5  # ... and above this a cell holds something
    free_max_m: float = 2.0  # a reading with no echo frees its cone this far (a dropout reads like one)
    inner_deg: float = 24.0  # the cone's part taken as read through (its rim is where a surface may hide)
    every: int = 5  # ticks between readings taken into the map
    grow_m: float = 0.30  # the platform's centre keeps this far from what is held (its half width and a little) ...
    sight_m: float = 0.36  # ... and a straight way to the point it heads for this far (its margin besides)
    dear_m: float = 0.5  # within this of what is held a cell costs more to cross ...
    dear: float = 4.0  # ... up to this much more, so the way keeps to the middle of a door
    region_m: float = 1.0  # the way ends within this of the goal (horizontally): the approach brings the arm there
    replan: int = 25  # ticks between fresh fields
    look: int = 40  # cells of the descent looked along for the point to head for


class EchoMap(StateArrays):
    """The certainty grids of a batch of platforms, and their ways to the goal."""

    _fields = ("odds", "near", "origin", "field", "grown", "ticks", "blocked")

    def __init__(self, body: MobileArm, dt: float, params: MapParams = MapParams()):
        self.body, self.dt, self.params = body, dt, params
        belt, p = body.belt, params
        self._origins = belt.origins()
        half = np.radians(belt.cone_deg) / 2
        inner = np.radians(p.inner_deg) / 2
        self._inner = np.linspace(-inner, inner, max(3, int(np.ceil(2 * inner * belt.max_m / p.cell_m)) // 4))
        self._arc = np.linspace(-half, half, max(5, int(np.ceil(2 * half * belt.max_m / p.cell_m))))
        self._radii = np.arange(belt.min_m, belt.max_m, p.cell_m)
        self.shape = (0, 0)
        self.reset(0)

    def reset(self, batch: int) -> None:
        h, w = self.shape
        self.odds = np.zeros((batch, h, w), dtype=np.float32)
        self.near = np.zeros((batch, h, w), dtype=bool)  # within ``grow_m`` of what is held
        self.origin = np.zeros((batch, 2))  # world x, y of the grid's corner
        self.field = np.full((batch, h, w), np.inf)  # cost to go, in cells
        self.grown = np.zeros((batch, h, w), dtype=bool)  # what the platform's centre keeps ``sight_m`` from
        self.ticks = np.zeros(batch, dtype=int)
        self.blocked = np.zeros(batch, dtype=bool)  # the straight way was blocked: this episode has a field

    def _fit(self, base: np.ndarray, goal: np.ndarray) -> None:
        """Each grid laid out afresh where its platform or goal came within ``border_m / 2`` of its edge (what it had
        mapped is forgotten): about both, ``border_m`` beyond; all of them, larger, where one would not fit."""
        p = self.params
        lo = np.minimum(base[:, :2], goal[:, :2]) - p.border_m
        hi = np.maximum(base[:, :2], goal[:, :2]) + p.border_m
        h, w = self.shape
        if len(self.origin) == len(base):
            span = np.array([w, h]) * p.cell_m
            out = ((lo + p.border_m / 2 < self.origin) | (hi - p.border_m / 2 > self.origin + span)).any(axis=1)
        else:
            out = np.ones(len(base), dtype=bool)
        if not out.any():
            return
        size = np.ceil((hi - lo)[out].max(axis=0) / p.cell_m).astype(int) + 1
        if len(self.origin) != len(base) or size[0] > w or size[1] > h:
            self.shape = (int(size[1]), int(size[0]))
            self.reset(len(base))
            out[:] = True
        rows = np.flatnonzero(out)
        h, w = self.shape
        self.origin[rows] = (lo[rows] + hi[rows]) / 2 - np.array([w, h]) * p.cell_m / 2
        self.odds[rows], self.near[rows], self.grown[rows] = 0.0, False, False
        self.field[rows], self.blocked[rows] = np.inf, False

    def _cells(self, x: np.ndarray, y: np.ndarray, rows: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Flat cell indices of world points (B, ...) of each episode (``rows``: which), and whether each is on the grid."""
        h, w = self.shape
        o = self.origin if rows is None else self.origin[rows]
        ex = (slice(None),) + (None,) * (x.ndim - 1)
        j = np.floor((x - o[:, 0][ex]) / self.params.cell_m).astype(int)
        i = np.floor((y - o[:, 1][ex]) / self.params.cell_m).astype(int)
        on = (i >= 0) & (i < h) & (j >= 0) & (j < w)
        b = np.arange(len(x)) if rows is None else rows
        return (b[ex] * h + np.clip(i, 0, h - 1)) * w + np.clip(j, 0, w - 1), on

    def see(self, belt: np.ndarray, base: np.ndarray, goal: np.ndarray) -> None:
        """Take this tick's readings (B, S) at the platforms' poses (B, 3), toward their goals (B, 3), into the grids."""
        p, g = self.params, self.body.belt
        self._fit(base, goal)
        take = (self.ticks % p.every) == 0
        self.ticks = self.ticks + 1
        rows = np.flatnonzero(take)
        if not len(rows):
            return
        belt, at = belt[rows], base[rows]
        c, s = np.cos(at[:, 2:3]), np.sin(at[:, 2:3])
        ox = c * self._origins[:, 0] - s * self._origins[:, 1] + at[:, 0:1]  # (R, S)
        oy = s * self._origins[:, 0] + c * self._origins[:, 1] + at[:, 1:2]
        look = at[:, 2:3] + g.angles()  # (R, S)
        heard = belt < g.max_m
        reach = np.where(heard, belt - 2 * p.cell_m, p.free_max_m)
        # the cone's inside, nearer than the range: free
        a = look[..., None, None] + self._inner[:, None]  # (R, S, A, 1)
        r = self._radii  # (M,)
        fx, fy = ox[..., None, None] + r * np.cos(a), oy[..., None, None] + r * np.sin(a)  # (R, S, A, M)
        free, on = self._cells(fx, fy, rows)
        inside = on & (r < reach[..., None, None])
        # the arc at the range: something, spread over the arc
        a = look[..., None] + self._arc  # (R, S, K)
        hx = ox[..., None] + belt[..., None] * np.cos(a)
        hy = oy[..., None] + belt[..., None] * np.sin(a)
        hit, on = self._cells(hx, hy, rows)
        arc = on & heard[..., None]
        weight = np.minimum(1.0, p.arc_m / np.maximum(belt * np.radians(g.cone_deg), 1e-9))
        flat = self.odds.reshape(-1)
        freed = np.zeros(flat.shape, dtype=bool)
        freed[free[inside]] = True
        gain = np.zeros(flat.shape, dtype=np.float32)
        np.maximum.at(gain, hit[arc], np.broadcast_to((p.occupied * weight)[..., None], hit.shape)[arc].astype(np.float32))
        touched = np.flatnonzero(freed | (gain > 0))
        flat[touched] = np.clip(
            flat[touched] + np.where(gain[touched] > 0, gain[touched], -p.free), p.least, p.most
        )
        self.near[rows] = self._near(self.odds[rows] > p.held, p.grow_m)

    def way(self, base: np.ndarray, goal: np.ndarray) -> np.ndarray:
        """(B, 2) the point each platform heads for instead of its goal (nan: the straight way is open, or no way
        is known yet)."""
        p = self.params
        out = np.full((len(base), 2), np.nan)
        if self.odds.shape[0] != len(base) or not self.odds.size:
            return out
        if not self.near.any():
            return out
        # the straight way, short of the goal's region: blocked by what is held?
        to = goal[:, :2] - base[:, :2]
        length = np.linalg.norm(to, axis=-1)
        short = np.maximum(length - p.region_m, 0.0)
        t = np.linspace(0.0, 1.0, int(np.ceil(short.max() / p.cell_m)) + 2 if short.max() > 0 else 2)
        along = to / np.maximum(length, 1e-9)[:, None]
        sx = base[:, 0:1] + along[:, 0:1] * short[:, None] * t
        sy = base[:, 1:2] + along[:, 1:2] * short[:, None] * t
        cells, on = self._cells(sx, sy)
        blocked = (self.near.reshape(-1)[cells] & on).any(axis=1) & (short > 0)
        self.blocked |= blocked
        rows = np.flatnonzero(blocked)
        if not len(rows):
            return out
        due = rows[(self.ticks[rows] - 1) % p.replan == 0]
        stale = rows[~np.isfinite(self.field[rows]).any(axis=(1, 2))]
        fresh = np.union1d(due, stale)
        if len(fresh):
            self._plan(fresh, self.odds[fresh] > p.held, goal[fresh])
        out[rows] = self._head_for(rows, base[rows])
        return out

    def _near(self, held: np.ndarray, radius_m: float) -> np.ndarray:
        """Cells within about ``radius_m`` of what is held: an octagon grown a cell at a time."""
        grown = held.copy()
        for k in range(int(round(radius_m / self.params.cell_m))):
            grown = _grow(grown, square=k % 2 == 1)
        return grown

    def _plan(self, rows: np.ndarray, held: np.ndarray, goal: np.ndarray) -> None:
        """Fresh fields for episodes ``rows``: cost to go to the free cells within ``region_m`` of their goals."""
        p = self.params
        layers = int(round(p.dear_m / p.cell_m))
        depth = np.zeros(held.shape)
        grown = held.copy()
        wall = int(round(p.grow_m / p.cell_m))
        for k in range(layers):
            depth += ~grown
            grown = _grow(grown, square=k % 2 == 1)
            if k + 1 == wall:
                blocked = grown.copy()
        if layers < wall:
            blocked = self._near(held, p.grow_m)
        cost = 1.0 + p.dear * np.clip(1.0 - depth / max(layers, 1), 0.0, 1.0)
        h, w = self.shape
        ys = self.origin[rows, 1, None, None] + (np.arange(h)[:, None] + 0.5) * p.cell_m
        xs = self.origin[rows, 0, None, None] + (np.arange(w) + 0.5) * p.cell_m
        region = np.hypot(xs - goal[:, 0, None, None], ys - goal[:, 1, None, None]) < p.region_m
        field = np.where(region & ~blocked, 0.0, np.inf)
        cost = np.where(blocked, np.inf, cost)
        for _ in range(8):
            before = field
            for axis in (2, 1):
                field = _sweep(field, cost, axis, reverse=False)
                field = _sweep(field, cost, axis, reverse=True)
            if np.array_equal(before, field):
                break
        self.field[rows] = field
        self.grown[rows] = self._near(held, p.sight_m)

    def _head_for(self, rows: np.ndarray, base: np.ndarray) -> np.ndarray:
        """(R, 2) the farthest point along the field's descent from each platform that it sees straight, clear."""
        p = self.params
        h, w = self.shape
        field = self.field[rows].reshape(len(rows), -1)
        j0 = np.floor((base[:, 0] - self.origin[rows, 0]) / p.cell_m).astype(int)
        i0 = np.floor((base[:, 1] - self.origin[rows, 1]) / p.cell_m).astype(int)
        # the first step from the least cell round the platform (its own may be within the grown obstacles)
        reach = int(round(p.grow_m / p.cell_m))
        di, dj = np.meshgrid(np.arange(-reach, reach + 1), np.arange(-reach, reach + 1), indexing="ij")
        ci, cj = np.clip(i0[:, None] + di.ravel(), 0, h - 1), np.clip(j0[:, None] + dj.ravel(), 0, w - 1)
        vals = np.take_along_axis(field, ci * w + cj, axis=1) + np.hypot(di, dj).ravel()
        pick = np.argmin(vals, axis=1)
        i, j = ci[np.arange(len(rows)), pick], cj[np.arange(len(rows)), pick]
        known = np.isfinite(vals.min(axis=1))
        steps = [(a, b) for a in (-1, 0, 1) for b in (-1, 0, 1) if a or b]
        si, sj = np.array([s[0] for s in steps]), np.array([s[1] for s in steps])
        path_i, path_j = [i], [j]
        for _ in range(p.look):
            ni, nj = np.clip(i[:, None] + si, 0, h - 1), np.clip(j[:, None] + sj, 0, w - 1)
            nv = np.take_along_axis(field, ni * w + nj, axis=1)
            k = np.argmin(nv, axis=1)
            here = np.take_along_axis(field, (i * w + j)[:, None], axis=1)[:, 0]
            down = nv[np.arange(len(rows)), k] < here
            i, j = np.where(down, ni[np.arange(len(rows)), k], i), np.where(down, nj[np.arange(len(rows)), k], j)
            path_i.append(i)
            path_j.append(j)
        pi, pj = np.stack(path_i, 1), np.stack(path_j, 1)  # (R, L)
        px = self.origin[rows, 0, None] + (pj + 0.5) * p.cell_m
        py = self.origin[rows, 1, None] + (pi + 0.5) * p.cell_m
        # seen straight: every cell of the segment from the platform clear of the grown obstacles
        t = np.linspace(0.0, 1.0, 2 * p.look + 2)
        sx = base[:, 0, None, None] + (px - base[:, 0, None])[..., None] * t
        sy = base[:, 1, None, None] + (py - base[:, 1, None])[..., None] * t
        cells, _ = self._cells(sx, sy, rows)
        # the samples within ``sight_m`` of the platform do not count: it may stand that near a wall already
        away = t * np.hypot(px - base[:, 0, None], py - base[:, 1, None])[..., None] >= p.sight_m
        seen = ~(self.grown.reshape(-1)[cells] & away).any(axis=-1)
        seen[:, 0] = True
        far = pi.shape[1] - 1 - np.argmax(seen[:, ::-1], axis=1)
        rr = np.arange(len(rows))
        return np.where(known[:, None], np.stack([px[rr, far], py[rr, far]], -1), np.nan)


def _grow(cells: np.ndarray, square: bool) -> np.ndarray:
    """(B, H, W) cells and their neighbours: the four beside (a cross), or the eight round (a square)."""
    out = cells.copy()
    out[:, 1:] |= cells[:, :-1]
    out[:, :-1] |= cells[:, 1:]
    if square:
        out2 = out.copy()
        out2[:, :, 1:] |= out[:, :, :-1]
        out2[:, :, :-1] |= out[:, :, 1:]
        return out2
    out[:, :, 1:] |= cells[:, :, :-1]
    out[:, :, :-1] |= cells[:, :, 1:]
    return out


def _sweep(field: np.ndarray, cost: np.ndarray, axis: int, reverse: bool) -> np.ndarray:
    """One sweep of the cost-to-go along ``axis``: each cell takes the least over the cells before it in its stretch
    of passable cells of their value plus the cost of the cells between (a running minimum over prefix sums)."""
    if reverse:
        field, cost = np.flip(field, axis), np.flip(cost, axis)
    wall = ~np.isfinite(cost)
    stretch = np.cumsum(wall, axis=axis) * BIG
    total = np.cumsum(np.where(wall, 0.0, cost), axis=axis)
    key = np.minimum.accumulate(field - total - stretch, axis=axis) + total + stretch
    out = np.minimum(field, np.where(wall | (key >= BIG / 2), np.inf, key))
    return np.flip(out, axis) if reverse else out
