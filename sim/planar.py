"""A planar arm in plain Python floats: what a planar arm's model-mode agent process needs, without numpy.

An agent process asks about one configuration at a time, where numpy's cost per call is most of the work and
its import a third of the process's memory.  ``PlanarFloats`` is a planar chain's forward kinematics on floats,
the same IEEE operations in the same order as ``kinematics.PlanarChain``'s (which hands its one-configuration
questions to it), so bit for bit the batch's row (numpy's float64 cos and sin are libm's, as ``math``'s are;
``tests/test_kinematics.py`` checks it).  ``PlanarModel`` is a planar arm file read and checked as
``sim/model_files.py`` reads it (``model_text.read_arm_table``: the same numbers, the same refusals).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

from arph.sim.model_text import (
    MODELS,
    ArmError,
    arm_table,
    builtin_arms,
    check_joint,
    check_link,
    check_names,
    check_position_joints,
    parse_toml,
    read_model,
)  # fmt: skip


@dataclass(frozen=True)
class PlanarFloats:
    """N revolute joints in a plane, angles relative to the previous link, the zero pose along +x from ``origin``."""

    lengths: tuple[float, ...]
    origin: tuple[float, float] = (0.0, 0.0)

    def fk_one(self, q: Sequence[float]) -> tuple[float, float]:
        """The end effector of one configuration."""
        ex, ey, _, _ = self.sums_one(q, 0)
        return ex, ey

    def sums_one(self, q: Sequence[float], joint: int) -> tuple[float, float, float, float]:
        """The end effector and ``joint``'s position: ``PlanarChain._joints``' sums in floats."""
        lengths, (ox, oy) = self.lengths, self.origin
        px, py = 0.0 + ox, 0.0 + oy
        theta = q[0]
        x, y = math.cos(theta) * lengths[0], math.sin(theta) * lengths[0]
        for i in range(1, len(lengths)):
            if i == joint:
                px, py = x + ox, y + oy
            theta += q[i]
            x += math.cos(theta) * lengths[i]
            y += math.sin(theta) * lengths[i]
        return x + ox, y + oy, px, py

    def hinge_one(self, q: Sequence[float], joint: int) -> tuple[tuple[float, float], Callable]:
        """``PlanarChain.hinges`` and ``swing`` of one configuration and one joint: the end effector, and a
        function that gives it with ``joint`` turned by a delta."""
        ex, ey, px, py = self.sums_one(q, joint)
        rx, ry = ex - px, ey - py

        def turned(delta: float) -> tuple[float, float]:
            c, s = math.cos(delta), math.sin(delta)
            return px + (c * rx - s * ry), py + (s * rx + c * ry)

        return (ex, ey), turned


@dataclass(frozen=True)
class PlanarModel:
    """A planar arm as floats: ``sim.arm.Arm``'s face where a model agent reads it (radians, rad/s)."""

    name: str
    joints: tuple[str, ...]
    chain: PlanarFloats
    lower: tuple[float, ...]
    upper: tuple[float, ...]
    max_speed: tuple[float, ...]
    position_joints: tuple[str, ...] = ()

    dim = 2

    @property
    def n(self) -> int:
        return len(self.joints)

    def forward_model(self) -> Callable[[Sequence[float]], tuple[float, float]]:
        return self.chain.fk_one

    def hinge_model(self) -> Callable[[Sequence[float], int], tuple[tuple[float, float], Callable]]:
        return self.chain.hinge_one

    def positions(self) -> tuple[int, ...]:
        return tuple(self.joints.index(j) for j in self.position_joints) or tuple(range(self.n))

    def index(self, joint: str) -> int:
        try:
            return self.joints.index(joint)
        except ValueError:
            raise ArmError(f"unknown joint {joint!r} for arm {self.name}; valid: {', '.join(self.joints)}") from None


def planar_from_toml(text: str, name: str, source: str | None = None) -> PlanarModel | None:
    """The planar arm a TOML model file describes, checked as ``model_files.check_arm`` checks it; None for a file
    of another kind (spatial, mobile: ``sim/robots.py`` reads those)."""
    source = source or f"arm {name}"  # as read_arm_table names it
    data = parse_toml(text, source)
    if data.raw.get("kind", "planar") != "planar":
        return None
    table = arm_table(data, name, source)
    links = table.links()
    check_names(table.name, table.names, table.source)
    for i, joint in enumerate(table.names):
        where = f"{table.source}: joint {joint!r}"
        check_joint(table.lower[i], table.upper[i], table.speed[i], where)
        check_link(links[i], where)
    check_position_joints(table.position, table.names, table.source)
    return PlanarModel(table.name, table.names, PlanarFloats(links), table.lower, table.upper, table.speed,
                       table.position)  # fmt: skip


def load_planar(arm: str) -> PlanarModel | None:
    """A planar arm by name (built-in) or TOML file, as ``robots.load_arm`` finds it; None for any other arm (or
    none: ``load_arm`` says why)."""
    path = Path(arm)
    if path.suffix == ".toml" and path.exists():
        return planar_from_toml(read_model(path), path.stem, source=str(path))
    if path.suffix or arm not in builtin_arms():
        return None
    return planar_from_toml((MODELS / f"{arm}.toml").read_text(), arm)
