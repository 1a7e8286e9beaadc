"""Robot arms as data: a kinematic chain plus joint names, position limits and speed limits.

Angles are radians inside; people give degrees (``angle_of``, ``locks``). Models are read from files
by ``sim/model_files.py`` (TOML) and ``sim/urdf.py`` (URDF), by name by ``sim/robots.py``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from arph.sim.kinematics import PlanarChain, SpatialChain
from arph.sim.model_text import ArmError


def clip(x, lo, hi) -> np.ndarray:
    """``np.clip`` without its Python layers, which cost more than the clip at a small batch
    (tens of calls a tick).  Equal values; only a zero on a zero bound may come out with the other sign."""
    return np.minimum(np.maximum(x, lo), hi)


@dataclass(frozen=True)
class Arm:
    name: str
    joints: tuple[str, ...]
    chain: PlanarChain | SpatialChain
    lower: np.ndarray  # (n,) rad
    upper: np.ndarray  # (n,) rad
    max_speed: np.ndarray  # (n,) rad/s
    position_joints: tuple[str, ...] = ()  # the joints that place the end effector; empty: all

    @property
    def n(self) -> int:
        return len(self.joints)

    @property
    def dim(self) -> int:
        return self.chain.dim

    def fk(self, q: np.ndarray) -> np.ndarray:
        return self.chain.fk(q)

    def pose(self, q: np.ndarray) -> np.ndarray:
        """(..., 7) the end effector's position and orientation (``sim/pose.py``): spatial arms only."""
        if self.dim != 3:
            raise ArmError(f"{self.name} is planar: its goals are positions, not poses")
        return self.chain.pose(q)

    def frame(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The end effector's position (..., 3) and rotation matrix (..., 3, 3): ``pose`` without the quaternion."""
        rots, poss = self.chain.frames(q)
        return poss[..., -1, :], rots[..., -1, :, :]

    def forward_model(self) -> Callable[[Sequence[float]], Sequence[float]]:
        """The end effector of one configuration of floats, for a process that asks about one at a time:
        a planar chain's ``fk_one`` (``fk``'s row bit for bit, without numpy's cost per call), else ``fk``
        on a (1, n) array."""
        floats = getattr(self.chain, "floats", None)
        return floats.fk_one if floats is not None else (lambda q: self.fk(np.array([q], dtype=float))[0].tolist())

    def hinge_model(self) -> Callable[[Sequence[float], int], tuple[Sequence[float], Callable]]:
        """``forward_model``'s counterpart for a model agent's trials (``chain.hinges`` and ``swing``): for one
        configuration of floats and one joint, the end effector and a function giving it with that joint
        turned by a delta.  A planar chain's ``hinge_one`` (the same bits, without numpy's cost per call),
        else the chain's own on a (1, n) array."""
        chain = self.chain
        floats = getattr(chain, "floats", None)
        if floats is not None:
            return floats.hinge_one

        def hinge(q: Sequence[float], joint: int) -> tuple[list[float], Callable]:
            h = chain.hinges(np.array([q], dtype=float))
            return h.ee[:, 0].tolist(), lambda delta: [float(c[0]) for c in chain.swing(h, joint, np.array([delta]))]

        return hinge

    def positions(self) -> tuple[int, ...]:
        """Indices of the joints that place the end effector (the others, e.g. a wrist, hold)."""
        return tuple(self.joints.index(j) for j in self.position_joints) or tuple(range(self.n))

    def points(self, q: np.ndarray) -> np.ndarray:
        return self.chain.points(q)

    def reach(self) -> float:
        return self.chain.reach()

    def index(self, joint: str) -> int:
        """The index of a joint by name; the error lists the valid names."""
        try:
            return self.joints.index(joint)
        except ValueError:
            raise ArmError(f"unknown joint {joint!r} for arm {self.name}; valid: {', '.join(self.joints)}") from None

    def angle_of(self, joint: str, degrees: float) -> tuple[int, float]:
        """A joint index and an angle in radians, as people give them (degrees), checked against its limits."""
        j = self.index(joint)
        if not math.isfinite(degrees):
            raise ArmError(f"the angle of {joint} must be a finite number, not {degrees}")
        lo, hi = np.degrees(self.lower[j]), np.degrees(self.upper[j])
        if not lo - 1e-9 <= degrees <= hi + 1e-9:
            raise ArmError(f"{joint} at {degrees:g} deg is outside its limits [{lo:g}, {hi:g}] deg")
        return j, math.radians(degrees)

    def locks(self, items: list[str]) -> dict[int, float]:
        """Locked joints as people write them, ``["joint2=30", ...]``, as ``{1: 0.5236, ...}``."""
        out: dict[int, float] = {}
        for item in items:
            name, sep, value = item.partition("=")
            if not sep:
                raise ArmError(f"--broken takes NAME=DEG (e.g. joint2=30), not {item!r:.80}")
            try:
                degrees = float(value)
            except ValueError:
                raise ArmError(f"--broken {item!r:.80}: {value!r:.40} is not a number of degrees") from None
            j, angle = self.angle_of(name.strip(), degrees)
            if j in out:
                raise ArmError(f"--broken names {name} twice")
            out[j] = angle
        if len(out) >= self.n:
            raise ArmError(f"every joint of {self.name} is broken: nothing can move")
        return out

    def clip(self, q: np.ndarray) -> np.ndarray:
        return clip(q, self.lower, self.upper)

    def zero(self) -> np.ndarray:
        """The start pose: every joint at 0, or at the nearest limit if 0 is outside."""
        return self.clip(np.zeros(self.n))
