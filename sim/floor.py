"""Where a platform can take its arm in a scene: the floor it can drive over from where it stands, and the
points its gripper can get near from there.

A goal beyond the walls of a room is not one any controller can reach, and a swarm given one drives at the wall
for ever; ``placement`` refuses it in one line instead.  The test is a coarse one that never refuses a goal the
robot could reach: the floor is a grid of ``CELL_M`` cells; a cell is open where nothing the platform runs into
stands within its half width of the cell's centre, less a cell (a platform square on to a gap passes where its
half width fits); the cells open and joined to the platform's, 4-neighbour, are where its axle can go.  A goal
is within reach where one of them lies within the gripper's farthest horizontal reach of the axle
(``MobileArm.horizontal_reach``), plus a cell.  Beyond the grid (the shapes' extent, and that reach) the floor
is open.  Worked out once per scene (the clearance of every cell) and once per floor the platform is found on
(a breadth-first search from its cell, then the reach's disk swept row by row).
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from arph.sim.mobile import MobileArm
from arph.sim.scene import Scene

CELL_M = 0.05
MAX_CELLS = 250_000  # a scene larger than this many cells of CELL_M is gridded more coarsely


class Floor:
    """The floor of ``scene`` for ``body`` (the module's docstring)."""

    def __init__(self, body: MobileArm, scene: Scene):
        self.reach = body.horizontal_reach()
        self._floors: list[tuple[np.ndarray, np.ndarray]] = []  # per floor joined up: its cells, and the cells near it
        shapes = [s for s in scene.shapes if s.bottom < body.footprint.height]
        if not shapes:
            self.cells = None
            return
        lo, hi = Scene(scene.name, tuple(shapes)).extents()
        margin = self.reach + 2 * CELL_M
        self.origin = lo[:, :2].min(axis=0) - margin
        span = hi[:, :2].max(axis=0) + margin - self.origin
        self.cell = max(CELL_M, math.sqrt(span[0] * span[1] / MAX_CELLS))
        self.shape = tuple(int(n) for n in np.ceil(span / self.cell))
        ix, iy = np.meshgrid(np.arange(self.shape[0]), np.arange(self.shape[1]), indexing="ij")
        self.cells = self.origin + (np.stack([ix, iy], axis=-1) + 0.5) * self.cell  # (X, Y, 2) centres
        clear = scene.distance_2d(self.cells, body.footprint.height)
        self.open = clear >= body.footprint.half_width - self.cell

    def within_reach(self, base: np.ndarray, p: np.ndarray) -> bool:
        """Can the platform, driving from ``base`` (x, y, ...), bring the gripper near floor point ``p`` (x, y, ...)?"""
        if self.cells is None:
            return True
        start = self._index(base)
        if start is None or not self.open[start]:
            return True  # off the grid, or where the grid cannot tell: nothing is refused
        reached, near = self._floor(start)
        at = self._index(p)
        if at is None:  # beyond the grid: reachable where the platform's floor runs out to the grid's border
            return bool(reached[0].any() or reached[-1].any() or reached[:, 0].any() or reached[:, -1].any())
        return bool(near[at])

    def _index(self, xy) -> tuple[int, int] | None:
        i = np.floor((np.asarray(xy[:2], dtype=float) - self.origin) / self.cell).astype(int)
        if (i < 0).any() or i[0] >= self.shape[0] or i[1] >= self.shape[1]:
            return None
        return int(i[0]), int(i[1])

    def _reached(self, start: tuple[int, int]) -> np.ndarray:
        """(X, Y) the open cells joined to ``start``."""
        seen = np.zeros(self.shape, dtype=bool)
        seen[start] = True
        todo, (nx, ny) = deque([start]), self.shape
        while todo:
            x, y = todo.popleft()
            for a, b in ((x + 1, y), (x - 1, y), (x, y + 1), (x, y - 1)):
                if 0 <= a < nx and 0 <= b < ny and self.open[a, b] and not seen[a, b]:
                    seen[a, b] = True
                    todo.append((a, b))
        return seen

    def _floor(self, start: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
        """(X, Y) the cells joined to ``start``, and the cells within the gripper's reach of one of them."""
        for reached, near in self._floors:
            if reached[start]:
                return reached, near
        reached = self._reached(start)
        r = (self.reach + self.cell) / self.cell  # the reach in cells: the floor dilated by a disk of it, row by row
        counts = np.concatenate([np.zeros((1, self.shape[1]), dtype=int), np.cumsum(reached, axis=0)])
        near = np.zeros(self.shape, dtype=bool)
        x = np.arange(self.shape[0])
        for dy in range(-int(r), int(r) + 1):
            w = int(math.sqrt(r * r - dy * dy))
            lo, hi = np.clip(x - w, 0, self.shape[0]), np.clip(x + w + 1, 0, self.shape[0])
            row = (counts[hi] - counts[lo]) > 0  # (X, Y): a reached cell within w along x
            if dy >= 0:
                near[:, dy:] |= row[:, : self.shape[1] - dy]
            else:
                near[:, :dy] |= row[:, -dy:]
        self._floors.append((reached, near))
        return self._floors[-1]
