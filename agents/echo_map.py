"""What the base agent has mapped of a room, and its way through it: the belt's echoes on a grid, a wavefront to the goal.

Each reading of the belt (``sim/belt.py``: per sensor the nearest surface in its cone) is evidence on a grid of the
floor, in log-odds (the certainty grid of ultrasonic belts, after Moravec and Elfes): the cells inside the cone
nearer than the range are free, and something stands somewhere on the arc at the range, on the part of it not
already known free, the more surely the shorter that part.  Readings from many poses sharpen it: a doorway that a
cone aimed at a post shadowed is carved open by the cones that read through it.  Cells nothing has been heard of
count as free; a reading with no echo frees nothing (a dropout reads the same).

The way: where the straight line from the platform to a goal more than ``region_m`` away crosses what the grid
holds, or the goal is nearer than that with something held beside it (a table: the straight line ends at whatever
corner faces the platform), the approach heads instead for a point on the way round.  The way is a cost-to-go
field over the grid, what is held grown by the platform's half width and dearer to pass near, down to the goal's
standpoints (where the platform, facing the goal, has the arm's foot nearest it and its whole outline on floor the
belt read free); the point is the farthest of the next few cells down the field that the platform sees straight,
clear by its margin (a pure pursuit).  Near the goal with no standpoint known yet the approach drives straight
while the map looks on; once blocked the way stays until the platform stands at a standpoint.  Each episode alone,
vectorised over a batch.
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
    border_m: float = 2.0  # the grid reaches this far beyond the platform and the goal it was laid out for ...
    span_m: float = 10.0  # ... a goal farther away taken as the point this far toward it (a grid of bounded size)
    free: float = 0.4  # log-odds taken off a cell an echo's reading passed through (one with none frees nothing: a
    # dropout reads the same, and the table it passed into was not free) ...
    occupied: float = 0.9  # ... and added to the cells of its arc, times ``arc_m`` over the arc's length (at most 1)
    arc_m: float = 0.15
    least: float = -2.0  # log-odds are held within these bounds (the map forgets what stopped being true) ...
    most: float = 4.0
    held: float = 0.5  # ... and above this a cell holds something
    inner_deg: float = 30.0  # the part of the cone taken as read through (all of it: a reading is the nearest echo in it)
    every: int = 5  # ticks between readings taken into the map
    grow_m: float = 0.22  # the platform's centre keeps this far from what is held (its half width and a little) ...
    sight_m: float = 0.28  # ... and a straight way to the point it heads for this far (its margin besides)
    dear_m: float = 0.8  # within this of what is held a cell costs more to cross ...
    dear: float = 8.0  # ... up to this much more, so the way keeps to the middle of a door
    region_m: float = 1.0  # the way ends within this of the goal (horizontally) where no standpoint is known ...
    stand_m: float = 0.85  # ... else where the arm's foot is this near it, facing it, ``margin_m`` clear
    margin_m: float = 0.06  # ... the platform's outline this clear of what is held ...
    best_m: float = 0.05  # ... the standpoints that bring it within this of the nearest one (square to a table)
    arrive_m: float = 0.15  # the way is done this near where it ends: the approach takes over ...
    square_deg: float = 10.0  # ... and, at a standpoint, turns no further than this short of facing the goal
    replan: int = 50  # ticks between fresh fields ...
    settle: float = 0.5  # ... swept until no cell's cost to go falls by more than this (cells)
    nearest: int = 32  # what is held nearest the platform, as points its keep-clear rule judges motions against ...
    around_m: float = 1.0  # ... looked for this far round it
    line_up: float = 8.0  # following the way, the forward speed goes as the cosine of the heading error to this power
    look: int = 6  # cells of the descent looked along for the point to head for (a pure pursuit's lookahead)


class EchoMap(StateArrays):
    """The certainty grids of a batch of platforms, and their ways to the goal."""

    _fields = ("odds", "near", "heard", "origin", "field", "grown", "ticks", "blocked", "standing", "stood", "ending",
               "planned")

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
        self.near = np.zeros((batch, h, w), dtype=bool)  # within ``grow_m`` of what is held ...
        self.heard = np.zeros(batch, dtype=bool)  # ... anywhere: the belt heard an obstacle
        self.origin = np.zeros((batch, 2))  # world x, y of the grid's corner
        self.field = np.full((batch, h, w), np.inf, dtype=np.float32)  # cost to go, in cells
        self.grown = np.zeros((batch, h, w), dtype=bool)  # what the platform's centre keeps ``sight_m`` from
        self.ticks = np.zeros(batch, dtype=int)
        self.blocked = np.zeros(batch, dtype=bool)  # the straight way was blocked: this episode has a field ...
        self.standing = np.zeros(batch, dtype=bool)  # ... to standpoints (not only to within ``region_m``)
        self.stood = np.full((batch, 2), np.nan)  # the goal the platform came to a standpoint of
        self.ending = np.zeros(batch, dtype=bool)  # the point headed for is where the way ends: stop there
        self.planned = np.full((batch, 2), np.nan)  # the goal the field leads to (another: plan afresh at once)

    def _fit(self, base: np.ndarray, goal: np.ndarray) -> None:
        """Each grid moved where its platform or goal came within ``border_m / 2`` of its edge, to cover both with
        ``border_m`` beyond, keeping what it had mapped there (all of them made larger where one would not fit)."""
        p = self.params
        lo = np.minimum(base[:, :2], goal[:, :2]) - p.border_m
        hi = np.maximum(base[:, :2], goal[:, :2]) + p.border_m
        h, w = self.shape
        same = len(self.origin) == len(base) and self.odds.size > 0
        if same:
            span = np.array([w, h]) * p.cell_m
            out = ((lo + p.border_m / 2 < self.origin) | (hi - p.border_m / 2 > self.origin + span)).any(axis=1)
        else:
            out = np.ones(len(base), dtype=bool)
        if not out.any():
            return
        size = np.ceil((hi - lo)[out].max(axis=0) / p.cell_m).astype(int) + 1
        old_odds, old_origin = self.odds, self.origin.copy()
        if not same or size[0] > w or size[1] > h:
            self.shape = (int(max(size[1], h if same else 0)), int(max(size[0], w if same else 0)))
            self.reset(len(base))
            out[:] = True
        rows = np.flatnonzero(out)
        h, w = self.shape
        want = (lo[rows] + hi[rows]) / 2 - np.array([w, h]) * p.cell_m / 2
        if not same:
            self.origin[rows] = want
            return
        shift = np.round((want - old_origin[rows]) / p.cell_m).astype(int)  # whole cells: the map moves, unchanged
        self.origin[rows] = old_origin[rows] + shift * p.cell_m
        oh, ow = old_odds.shape[1:]
        for r, (sj, si) in zip(rows, shift, strict=True):
            grid = np.zeros((h, w), dtype=np.float32)
            i0, i1, j0, j1 = max(0, -si), min(h, oh - si), max(0, -sj), min(w, ow - sj)
            if i1 > i0 and j1 > j0:
                grid[i0:i1, j0:j1] = old_odds[r, i0 + si : i1 + si, j0 + sj : j1 + sj]
            self.odds[r] = grid
        self._hold(rows)
        self.grown[rows], self.field[rows], self.standing[rows] = False, np.inf, False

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
        self._fit(base, self._toward(base, goal))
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
        reach = np.where(heard, belt - 2 * p.cell_m, 0.0)
        # the cone's inside, nearer than the range: free
        a = look[..., None, None] + self._inner[:, None]  # (R, S, A, 1)
        r = self._radii  # (M,)
        fx, fy = ox[..., None, None] + r * np.cos(a), oy[..., None, None] + r * np.sin(a)  # (R, S, A, M)
        free, on = self._cells(fx, fy, rows)
        inside = on & (r < reach[..., None, None])
        # the arc at the range: something, somewhere on the part of it not known to be free
        a = look[..., None] + self._arc  # (R, S, K)
        hx = ox[..., None] + belt[..., None] * np.cos(a)
        hy = oy[..., None] + belt[..., None] * np.sin(a)
        hit, on = self._cells(hx, hy, rows)
        flat = self.odds.reshape(-1)
        arc = on & heard[..., None]
        open_ = arc & (flat[hit] >= 0)
        n = open_.sum(axis=-1)
        open_ = np.where((n == 0)[..., None], arc, open_)  # all of it known free: something new, anywhere on it
        share = np.maximum(open_.sum(axis=-1), 1) / len(self._arc)
        weight = np.minimum(1.0, p.arc_m / np.maximum(belt * np.radians(g.cone_deg) * share, 1e-9))
        gain = np.zeros(flat.shape, dtype=np.float32)
        np.maximum.at(gain, hit[open_], np.broadcast_to((p.occupied * weight)[..., None], hit.shape)[open_].astype(np.float32))
        freed = np.zeros(flat.shape, dtype=bool)
        freed[free[inside]] = True
        touched = np.flatnonzero((gain > 0) | freed)
        flat[touched] = np.clip(flat[touched] + np.where(gain[touched] > 0, gain[touched], -p.free), p.least, p.most)
        self._hold(rows)

    def _hold(self, rows: np.ndarray) -> None:
        """What episodes ``rows`` hold, grown by ``grow_m``, after their grids changed."""
        self.near[rows] = self._near(self.odds[rows] > self.params.held, self.params.grow_m)
        self.heard[rows] = self.near[rows].reshape(len(rows), -1).any(axis=1)

    def at_standpoint(self, goal: np.ndarray) -> np.ndarray:
        """(B,) the platform came to a standpoint of this goal (the way to it is done)."""
        if len(self.stood) != len(goal):
            return np.zeros(len(goal), dtype=bool)
        return (self.stood == goal[:, :2]).all(axis=1)

    def _held_round(self, centre: np.ndarray, radius_m: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(B, N) the cells of the square of half side ``radius_m`` round each centre: held?, their x and y."""
        p = self.params
        h, w = self.shape
        k = int(np.ceil(radius_m / p.cell_m))
        d = np.arange(-k, k + 1)
        j0 = np.floor((centre[:, 0] - self.origin[:, 0]) / p.cell_m).astype(int)
        i0 = np.floor((centre[:, 1] - self.origin[:, 1]) / p.cell_m).astype(int)
        i = np.repeat(i0[:, None] + d, len(d), axis=1)
        j = np.tile(j0[:, None] + d, (1, len(d)))
        on = (i >= 0) & (i < h) & (j >= 0) & (j < w)
        cells = (np.arange(len(centre))[:, None] * h + np.clip(i, 0, h - 1)) * w + np.clip(j, 0, w - 1)
        held = on & (self.odds.reshape(-1)[cells] > p.held)
        return held, self.origin[:, 0, None] + (j + 0.5) * p.cell_m, self.origin[:, 1, None] + (i + 0.5) * p.cell_m

    def _held_within(self, centre: np.ndarray, radius_m: float) -> np.ndarray:
        """(B,) something is held within ``radius_m`` of each centre (a goal on a table, beside a wall)."""
        held, x, y = self._held_round(centre, radius_m)
        return (held & (np.hypot(x - centre[:, 0, None], y - centre[:, 1, None]) <= radius_m)).any(axis=1)

    def held_near(self, base: np.ndarray) -> np.ndarray:
        """(B, K, 2) the centres of the held cells nearest each platform's axle, within ``around_m`` (nan where fewer
        are held): beside and behind it too, where the belt, facing the front, hears nothing now."""
        p = self.params
        out = np.full((len(base), p.nearest, 2), np.nan)
        if self.odds.shape[0] != len(base) or not self.odds.size:
            return out
        held, x, y = self._held_round(base, p.around_m)
        dist = np.where(held, np.hypot(x - base[:, 0, None], y - base[:, 1, None]), np.inf)
        n = min(p.nearest, dist.shape[1])
        pick = np.argpartition(dist, n - 1, axis=1)[:, :n]
        near = np.take_along_axis(dist, pick, axis=1) <= p.around_m  # inf (nothing held there) is not
        out[:, :n, 0] = np.where(near, np.take_along_axis(x, pick, axis=1), np.nan)
        out[:, :n, 1] = np.where(near, np.take_along_axis(y, pick, axis=1), np.nan)
        return out

    def _toward(self, base: np.ndarray, goal: np.ndarray) -> np.ndarray:
        """(B, 2) each goal, or the point ``span_m`` toward it from a platform it is farther from."""
        to = goal[:, :2] - base[:, :2]
        far = np.hypot(to[:, 0], to[:, 1])
        scale = np.minimum(1.0, self.params.span_m / np.maximum(far, 1e-9))[:, None]
        return np.where(scale < 1.0, base[:, :2] + to * scale, goal[:, :2])

    def way(self, base: np.ndarray, goal: np.ndarray) -> np.ndarray:
        """(B, 2) the point each platform heads for instead of its goal (nan: the straight way is open, or no way
        is known yet)."""
        p = self.params
        asked, goal = goal[:, :2], self._toward(base, goal)
        out = np.full((len(base), 2), np.nan)
        if self.odds.shape[0] != len(base) or not self.odds.size:
            return out
        if not self.heard.any():
            return out
        # the straight way, short of the goal's region: blocked by what is held?
        to = goal[:, :2] - base[:, :2]
        length = np.linalg.norm(to, axis=-1)
        short = np.maximum(length - p.stand_m, 0.0)
        t = np.linspace(0.0, 1.0, int(np.ceil(short.max() / p.cell_m)) + 2 if short.max() > 0 else 2)
        along = to / np.maximum(length, 1e-9)[:, None]
        sx = base[:, 0:1] + along[:, 0:1] * short[:, None] * t
        sy = base[:, 1:2] + along[:, 1:2] * short[:, None] * t
        cells, on = self._cells(sx, sy)
        near = length <= p.region_m
        crowded = near & self._held_within(goal, p.stand_m) & ~self.at_standpoint(goal)
        crossing = (self.near.reshape(-1)[cells] & on).any(axis=1) & ~near
        self.blocked = (self.blocked & (~near | crowded)) | crossing | crowded
        rows = np.flatnonzero(self.blocked)
        if not len(rows):
            return out
        due = rows[(self.ticks[rows] - 1) % p.replan == 0]
        moved = (self.planned[rows] != asked[rows]).any(axis=1)  # a new goal (or none planned for yet)
        stale = rows[~np.isfinite(self.field[rows]).any(axis=(1, 2)) | moved]
        fresh = np.union1d(due, stale)
        if len(fresh):
            self._plan(fresh, self.odds[fresh] > p.held, goal[fresh])
            self.planned[fresh] = asked[fresh]
        out[rows], left = self._head_for(rows, base[rows])
        # near the goal with no standpoint known yet, the approach drives while the map looks on for one: the straight
        # way may end on the wrong side of a table
        looking = rows[(near[rows] | (left <= p.arrive_m)) & ~self.standing[rows]]
        done = rows[(left <= p.arrive_m) & self.standing[rows]]  # at a standpoint: the approach's from here
        self.blocked[done] = False
        self.stood[done] = goal[done, :2]
        out[done] = np.nan
        out[looking] = np.nan
        return out

    def _near(self, held: np.ndarray, radius_m: float) -> np.ndarray:
        """Cells within about ``radius_m`` of what is held: an octagon grown a cell at a time."""
        grown = held.copy()
        for k in range(int(round(radius_m / self.params.cell_m))):
            grown = _grow(grown, square=k % 2 == 1)
        return grown

    def _plan(self, rows: np.ndarray, held: np.ndarray, goal: np.ndarray) -> None:
        """Fresh fields for episodes ``rows``: cost to go to their goals' standpoints (or, none known, to the free
        cells within ``region_m`` of the goals)."""
        p = self.params
        layers = int(round(p.dear_m / p.cell_m))
        depth = np.zeros(held.shape)
        grown = held.copy()
        for k in range(layers):
            depth += ~grown
            grown = _grow(grown, square=k % 2 == 1)
        blocked = self.near[rows]
        cost = 1.0 + p.dear * np.clip(1.0 - depth / max(layers, 1), 0.0, 1.0)
        h, w = self.shape
        ys = self.origin[rows, 1, None, None] + (np.arange(h)[:, None] + 0.5) * p.cell_m
        xs = self.origin[rows, 0, None, None] + (np.arange(w) + 0.5) * p.cell_m
        off = np.hypot(xs - goal[:, 0, None, None], ys - goal[:, 1, None, None])
        region = self._standpoints(held, self.odds[rows] < 0, off, xs, ys, goal, self.origin[rows]) & ~blocked
        bare = ~region.any(axis=(1, 2))
        region[bare] = (off[bare] < p.region_m) & ~blocked[bare]
        self.standing[rows] = ~bare
        field = np.where(region, 0.0, np.inf)
        cost = np.where(blocked, np.inf, cost)
        for _ in range(8):
            before = field
            for axis in (2, 1):
                field = _sweep(field, cost, axis, reverse=False)
                field = _sweep(field, cost, axis, reverse=True)
            if not (field < before - p.settle).any():  # a sweep only lowers: no cell lowered by more is settled
                break
        self.field[rows] = field
        self.grown[rows] = self._near(held, p.sight_m)

    def _standpoints(self, held, seen, off, xs, ys, goal, origin) -> np.ndarray:
        """(R, H, W) the cells where the platform, facing the goal, has the arm's foot within ``stand_m`` of it, and
        within ``best_m`` of the nearest such, and its outline ``margin_m`` clear of what is held; only where the belt
        has read the floor free (the inside of a table is never heard, and it is not a place to stand)."""
        p, fp = self.params, self.body.footprint
        h, w = self.shape
        r, i, j = np.nonzero(off < p.stand_m + np.hypot(*self.body.mount[:2]) + p.cell_m)
        x, y = xs[r, 0, j], ys[r, i, 0]
        heading = np.arctan2(goal[r, 1] - y, goal[r, 0] - x)
        c, s = np.cos(heading), np.sin(heading)
        mx, my = self.body.mount[:2]
        foot = np.hypot(x + c * mx - s * my - goal[r, 0], y + s * mx + c * my - goal[r, 1])
        ol = fp.outline(spacing=p.cell_m * 2)
        ox = x[:, None] + c[:, None] * ol[:, 0] - s[:, None] * ol[:, 1]
        oy = y[:, None] + s[:, None] * ol[:, 0] + c[:, None] * ol[:, 1]
        oj = np.floor((ox - origin[r, 0, None]) / p.cell_m).astype(int)
        oi = np.floor((oy - origin[r, 1, None]) / p.cell_m).astype(int)
        inside = (oi >= 0) & (oi < h) & (oj >= 0) & (oj < w)
        bad = self._near(held, p.margin_m) | ~seen
        hit = bad[r[:, None], np.clip(oi, 0, h - 1), np.clip(oj, 0, w - 1)] | ~inside
        ok = (foot <= p.stand_m) & ~hit.any(axis=1) & seen[r, i, j]
        best = np.full(len(held), np.inf)
        np.minimum.at(best, r[ok], foot[ok])
        out = np.zeros(held.shape, dtype=bool)
        out[r, i, j] = ok & (foot <= best[r] + p.best_m)
        return out

    def _head_for(self, rows: np.ndarray, base: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(R, 2) the farthest point along the field's descent from each platform that it sees straight, clear, and
        (R,) how far it stands from where the way ends (inf: farther than ``grow_m``)."""
        p = self.params
        h, w = self.shape
        field = self.field[rows].reshape(len(rows), -1)
        j0 = np.floor((base[:, 0] - self.origin[rows, 0]) / p.cell_m).astype(int)
        i0 = np.floor((base[:, 1] - self.origin[rows, 1]) / p.cell_m).astype(int)
        # the first step from the least cell round the platform (its own may be within the grown obstacles)
        reach = int(round(p.grow_m / p.cell_m))
        di, dj = np.meshgrid(np.arange(-reach, reach + 1), np.arange(-reach, reach + 1), indexing="ij")
        ci, cj = np.clip(i0[:, None] + di.ravel(), 0, h - 1), np.clip(j0[:, None] + dj.ravel(), 0, w - 1)
        around = np.take_along_axis(field, ci * w + cj, axis=1)
        steps_off = np.hypot(di, dj).ravel()
        vals = around + steps_off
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
        end = np.where(around == 0, steps_off, np.inf).min(axis=1)
        self.ending[rows] = np.take_along_axis(field, (pi[rr, far] * w + pj[rr, far])[:, None], axis=1)[:, 0] == 0
        return np.where(known[:, None], np.stack([px[rr, far], py[rr, far]], -1), np.nan), end * p.cell_m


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
