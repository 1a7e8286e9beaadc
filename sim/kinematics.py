"""Forward kinematics of serial chains, vectorised over any batch of configurations.

A chain is data: an ordered list of joints, each a fixed transform followed by one
rotation.  ``fk(q)`` takes ``q`` of shape ``(..., n)`` and returns end-effector
positions of shape ``(..., 2)`` (planar) or ``(..., 3)`` (spatial); ``points(q)``
returns every joint position too, for drawing.  ``hinges(q)`` and ``swing`` answer
"where is the end effector if joint j alone turns by delta" in O(1) per question
after one forward kinematics (a rotation about the joint), which is what a model
agent asks 2-3 times a tick.  No I/O, no clocks: the same code runs in the batch
harness over thousands of goals and inside one agent process.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import cached_property
from typing import NamedTuple

import numpy as np

from arph.sim.planar import PlanarFloats
from arph.sim.pose import quat_from_matrix

# From about this many rows (the size over the last axis) on, ``scan``'s loop over the columns beats
# one numpy call along them (planar5, as benchmarked): for every running sum, and for the total alone.
SCAN_LOOP_ROWS, TOTAL_LOOP_ROWS = 384, 128


def _loops(x: np.ndarray, total: bool) -> bool:
    return x.size >= (TOTAL_LOOP_ROWS if total else SCAN_LOOP_ROWS) * x.shape[-1]


def scan(x: np.ndarray, total: bool = False) -> np.ndarray:
    """Running sums along the last axis, left to right (``total``: only the last), as np.add.accumulate
    adds them: ``s[i] = s[i - 1] + x[i]``, the same additions in the same order, so the same bits either
    way.  np.add.accumulate runs its inner loop along that short axis (5 joints), a few ns per element;
    over many rows one add per column, each over all the rows at once, is faster, but costs a call
    per column, which counts at a small batch (the swarm's one configuration, the batch's last goals)."""
    x = np.asarray(x)
    if not _loops(x, total):
        s = np.add.accumulate(x, axis=-1)
        return s[..., -1] if total else s
    if total:
        s = x[..., 0].copy()
        for i in range(1, x.shape[-1]):
            s += x[..., i]
        return s
    s = np.empty(x.shape, dtype=np.result_type(x, 0.0))
    s[..., 0] = x[..., 0]
    for i in range(1, x.shape[-1]):
        np.add(s[..., i - 1], x[..., i], out=s[..., i])
    return s


def distance(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``np.linalg.norm(a - b, axis=-1)`` for points (2 or 3 coordinates): the squares summed left to
    right, the scalar twin's order and np.add.reduce's below 8 terms; over many rows by ``scan``'s loop,
    faster than np.add.reduce along so short an axis."""
    diff = a - b
    square = diff * diff
    return np.sqrt(scan(square, total=True) if _loops(square, True) else np.add.reduce(square, axis=-1))


def distance_of(coords: Sequence[np.ndarray], goal: Sequence[np.ndarray]) -> np.ndarray:
    """``distance`` of points given as one array per coordinate (``swing``'s), to ``goal`` likewise: the same
    operations, so the same bits, on long contiguous arrays instead of many rows of 2 or 3."""
    total = None
    for c, g in zip(coords, goal, strict=True):
        diff = c - g
        total = diff * diff if total is None else np.add(total, diff * diff, out=total)
    return np.sqrt(total)


class Hinges(NamedTuple):
    """A configuration's joints as hinges: turning joint j alone turns the chain beyond it rigidly about
    j's axis through j's pivot, neither of which depends on q_j.  So one forward kinematics of a
    configuration gives, per trial value of one joint, the end effector in O(1) (``swing``: one cos and
    sin), where a forward kinematics of each trial configuration costs O(n) (a model agent's trials).
    Coordinates come first in ``pivot``, ``lever`` and ``axis``: numpy's loops then run along the batch,
    not along rows of 2 or 3 (several times faster at a large batch)."""

    ee: np.ndarray  # (d, ...) the end effector: ``fk(q)``, bit for bit
    pivot: np.ndarray  # (d, ..., n) a point of each joint's axis
    lever: np.ndarray  # (d, ..., n) from the pivot to the end effector
    axis: np.ndarray | None  # (3, ..., n) each joint's unit axis in the world (spatial; planar: None, the normal)
    turn: np.ndarray | None = None  # (..., 3, 3) the end effector's rotation (spatial, when asked)


@dataclass(frozen=True)
class PlanarChain:
    """N revolute joints in a plane, angles relative to the previous link.

    The zero pose is stretched along +x with the base at ``origin``.
    """

    lengths: np.ndarray  # (n,) metres
    origin: tuple[float, float] = (0.0, 0.0)

    dim = 2

    @property
    def n(self) -> int:
        return len(self.lengths)

    def _steps(self, q: np.ndarray) -> np.ndarray:
        """(2, ..., n): each link's x and y extent, the terms that ``fk`` and ``points`` sum."""
        theta = scan(q)
        # cos and sin side by side in one array: one multiply and one sum for both (half the time of two
        # at a large batch).  Each row summed on its own, left to right, by a scan: a matmul's BLAS kernel
        # adds in an order that depends on how many rows it is given, so one goal's run would depend on the
        # batch beside it; np.add.reduce sums rows of 8 or more in pairwise blocks of its own, which
        # ``fk_one``, the same sums in Python floats, could not follow.
        trig = np.empty((2,) + np.shape(theta), dtype=np.result_type(theta, 0.0))
        np.cos(theta, out=trig[0])
        np.sin(theta, out=trig[1])
        trig *= self.lengths
        return trig

    def fk(self, q: np.ndarray) -> np.ndarray:
        x, y = scan(self._steps(q), total=True)
        out = np.empty(np.shape(x) + (2,), dtype=x.dtype)  # np.stack costs a third of fk at B = 1
        out[..., 0] = x + self.origin[0]
        out[..., 1] = y + self.origin[1]
        return out

    @cached_property
    def floats(self) -> PlanarFloats:
        """This chain in Python floats, for one configuration at a time (``sim/planar.py``: bit for bit ``fk``'s row)."""
        return PlanarFloats(tuple(float(v) for v in self.lengths), (float(self.origin[0]), float(self.origin[1])))

    def fk_one(self, q: Sequence[float]) -> tuple[float, float]:
        return self.floats.fk_one(q)

    def points(self, q: np.ndarray) -> np.ndarray:
        """Base, every joint and the end effector: shape ``(..., n + 1, 2)``."""
        return np.moveaxis(self._joints(np.asarray(q, dtype=float)), 0, -1)

    def _joints(self, q: np.ndarray) -> np.ndarray:
        """(2, ..., n + 1): x and y of the base, every joint and the end effector, the last ``fk(q)`` bit for
        bit (the same products, summed left to right by ``scan``)."""
        steps = scan(self._steps(q))
        out = np.empty(steps.shape[:-1] + (self.n + 1,))
        out[..., 0] = 0.0
        out[..., 1:] = steps
        out += self._origin.reshape((2,) + (1,) * (out.ndim - 1))
        return out

    @cached_property
    def _origin(self) -> np.ndarray:
        return np.array(self.origin, dtype=float)

    def hinges(self, q: np.ndarray) -> Hinges:
        """Every joint of ``q`` as a hinge (its position, and the lever from it to the end effector)."""
        pts = self._joints(q)
        ee, pivot = pts[..., -1], pts[..., :-1]
        return Hinges(ee, pivot, ee[..., None] - pivot, None)

    def swing(self, hinges: Hinges, joint, delta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The end effector (x, y) with ``joint`` (an index, a slice or K indices) turned by ``delta`` from
        ``hinges``' configuration: ``delta`` has the batch's shape (``(..., K)`` for K joints), with any
        leading axes more (several trials at once).  Elementwise only, so a trial's bits depend on its own
        numbers alone (as ``hinge_one``'s)."""
        (px, py), (rx, ry) = hinges.pivot[..., joint], hinges.lever[..., joint]
        c, s = np.cos(delta), np.sin(delta)
        return px + (c * rx - s * ry), py + (s * rx + c * ry)

    def hinge_one(self, q: Sequence[float], joint: int) -> tuple[tuple[float, float], Callable]:
        return self.floats.hinge_one(q, joint)

    def reach(self) -> float:
        return float(np.sum(self.lengths))


def rotation(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Rodrigues' rotation matrices about a unit ``axis``: ``(...,)`` angles -> ``(..., 3, 3)``."""
    x, y, z = axis
    k = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    s = np.sin(angle)[..., None, None]
    c = np.cos(angle)[..., None, None]
    return np.eye(3) + s * k + (1.0 - c) * (k @ k)


@dataclass(frozen=True)
class SpatialChain:
    """A serial chain in 3-D: joint i is ``offsets[i]`` (a 4x4 fixed transform from the
    previous joint frame) then a rotation about ``axes[i]``; ``tool`` is the fixed
    transform from the last joint frame to the end effector."""

    offsets: np.ndarray  # (n, 4, 4)
    axes: np.ndarray  # (n, 3) unit vectors in each joint's own frame
    tool: np.ndarray  # (4, 4)

    dim = 3

    @property
    def n(self) -> int:
        return len(self.axes)

    @cached_property
    def _turns(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Each joint's fixed rotation O and, for Rodrigues' R(q) = I + sin q K + (1 - cos q) K^2 (K the axis's
        cross-product matrix), O K and O K^2: then O R(q) = O + sin q O K + (1 - cos q) O K^2, for every joint
        at once."""
        x, y, z = self.axes.T
        zero = np.zeros_like(x)
        k = np.stack([np.stack([zero, -z, y], -1), np.stack([z, zero, -x], -1), np.stack([-y, x, zero], -1)], -2)
        o = self.offsets[:, :3, :3]
        return o, o @ k, o @ k @ k

    def frames(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Rotations ``(..., n + 1, 3, 3)`` and origins ``(..., n + 1, 3)`` of every joint
        frame after its rotation, the last entry being the tool."""
        return self._frames(np.asarray(q, dtype=float), 0)

    def _frames(self, q: np.ndarray, lead: int) -> tuple[np.ndarray, np.ndarray]:
        """``frames``, written into arrays with ``lead`` zero origins before the first (``points``' base): each
        frame in place, not a list stacked after (numpy's cost per call is most of the work for one arm)."""
        o, ok, okk = self._turns
        local = o + np.sin(q)[..., None, None] * ok + (1.0 - np.cos(q))[..., None, None] * okk  # (..., n, 3, 3)
        shift = self.offsets[:, :3, 3]
        rots = np.empty(q.shape[:-1] + (self.n + 1, 3, 3))
        poss = np.empty(q.shape[:-1] + (lead + self.n + 1, 3))
        poss[..., :lead, :] = 0.0
        rot = rots[..., 0, :, :] = local[..., 0, :, :]
        pos = poss[..., lead, :] = shift[0]
        for i in range(1, self.n):
            pos = poss[..., lead + i, :] = pos + rot @ shift[i]
            rot = rots[..., i, :, :] = rot @ local[..., i, :, :]
        poss[..., -1, :] = pos + rot @ self.tool[:3, 3]
        rots[..., -1, :, :] = rot @ self.tool[:3, :3]
        return rots, poss

    def fk(self, q: np.ndarray) -> np.ndarray:
        return self.frames(q)[1][..., -1, :]

    def pose(self, q: np.ndarray) -> np.ndarray:
        """(..., 7): the end effector's position and orientation (``sim/pose.py``)."""
        rots, poss = self.frames(q)
        return np.concatenate([poss[..., -1, :], quat_from_matrix(rots[..., -1, :, :])], axis=-1)

    def hinges(self, q: np.ndarray, turn: bool = False) -> Hinges:
        """Every joint of ``q`` as a hinge: its frame's origin, the lever from there to the end effector,
        and its axis in the world (the joint's own rotation leaves its axis where it is); with ``turn``,
        the end effector's orientation too."""
        rots, poss = self.frames(q)
        ee, pivot = np.moveaxis(poss[..., -1, :], -1, 0), np.moveaxis(poss[..., :-1, :], -1, 0)
        r = np.moveaxis(rots[..., :-1, :, :], -2, 0)  # (3, ..., n, 3): row i of every joint's rotation
        a = self.axes
        axis = r[..., 0] * a[:, 0] + r[..., 1] * a[:, 1] + r[..., 2] * a[:, 2]
        return Hinges(ee, pivot, ee[..., None] - pivot, axis, rots[..., -1, :, :] if turn else None)

    def swing(self, hinges: Hinges, joint, delta: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """As ``PlanarChain.swing``, by Rodrigues' formula: the lever r turned about the unit axis k is
        ``r cos + (k x r) sin + k (k . r)(1 - cos)``, written out elementwise (no matmul, whose order of
        additions may depend on the batch)."""
        (px, py, pz), (rx, ry, rz), (kx, ky, kz) = (x[..., joint] for x in (hinges.pivot, hinges.lever, hinges.axis))
        c, s = np.cos(delta), np.sin(delta)
        along = (kx * rx + ky * ry + kz * rz) * (1.0 - c)
        return (
            px + (rx * c + (ky * rz - kz * ry) * s + kx * along),
            py + (ry * c + (kz * rx - kx * rz) * s + ky * along),
            pz + (rz * c + (kx * ry - ky * rx) * s + kz * along),
        )

    def points(self, q: np.ndarray) -> np.ndarray:
        """Base, every joint origin and the end effector: ``(..., n + 2, 3)``."""
        return self._frames(np.asarray(q, dtype=float), 1)[1]

    def reach(self) -> float:
        return float(np.sum(np.linalg.norm(self.offsets[:, :3, 3], axis=-1)) + np.linalg.norm(self.tool[:3, 3]))
