"""Robot arms as data: a kinematic chain plus joint names, position limits and speed limits.

Built-in arms live in ``sim/models/*.toml`` and are loaded by name with ``load_arm``;
it also reads a ``.toml`` model file or a ``.urdf`` file (``sim/urdf.py``) by path.
Angles are radians inside; the model files say degrees because people write them.
"""

from __future__ import annotations

import tomllib
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np

from arph.sim.kinematics import PlanarChain, SpatialChain


def clip(x, lo, hi) -> np.ndarray:
    """``np.clip`` without its Python layers: ~1 µs a call instead of ~3, which counts at a small batch
    (tens of calls a tick).  Equal values; only a zero on a zero bound may come out with the other sign."""
    return np.minimum(np.maximum(x, lo), hi)


class ArmError(ValueError):
    """A robot model that cannot be used, with a message meant for people."""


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

    def forward_model(self) -> Callable[[Sequence[float]], Sequence[float]]:
        """The end effector of one configuration of floats, for a process that asks about one at a time:
        a planar chain's ``fk_one`` (``fk``'s row bit for bit, without numpy's cost per call), else ``fk``
        on a (1, n) array."""
        one = getattr(self.chain, "fk_one", None)
        return one if one is not None else (lambda q: self.fk(np.array([q], dtype=float))[0].tolist())

    def hinge_model(self) -> Callable[[Sequence[float], int], tuple[Sequence[float], Callable]]:
        """``forward_model``'s counterpart for a model agent's trials (``chain.hinges`` and ``swing``): for one
        configuration of floats and one joint, the end effector and a function giving it with that joint
        turned by a delta.  A planar chain's ``hinge_one`` (the same bits, without numpy's cost per call),
        else the chain's own on a (1, n) array."""
        chain = self.chain
        one = getattr(chain, "hinge_one", None)
        if one is not None:
            return one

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

    def clip(self, q: np.ndarray) -> np.ndarray:
        return clip(q, self.lower, self.upper)

    def zero(self) -> np.ndarray:
        """The start pose: every joint at 0, or at the nearest limit if 0 is outside."""
        return self.clip(np.zeros(self.n))


def builtin_arms() -> list[str]:
    folder = resources.files("arph.sim") / "models"
    return sorted(p.name.removesuffix(".toml") for p in folder.iterdir() if p.name.endswith(".toml"))


def load_arm(name: str) -> Arm:
    """A built-in arm by name (``planar5``, ...) or a model file (``.toml``, ``.urdf``) by path."""
    path = Path(name)
    if path.suffix.lower() == ".urdf":
        from arph.sim.urdf import arm_from_urdf  # lazily: yourdfpy is an optional extra

        return arm_from_urdf(path)
    if path.suffix == ".toml" and path.exists():
        return arm_from_toml(path.read_text(), path.stem)
    if name not in builtin_arms():
        raise ArmError(f"unknown arm {name!r}; valid: {', '.join(builtin_arms())}")
    text = (resources.files("arph.sim") / "models" / f"{name}.toml").read_text()
    return arm_from_toml(text, name)


def arm_from_toml(text: str, name: str) -> Arm:
    data = tomllib.loads(text)
    if data.get("kind") == "mobile":  # a robot file naming its arm, not an arm: say so, not "no joints"
        arm = data.get("arm", "an arm")
        raise ArmError(
            f"{name} is a mobile manipulator ({arm} on a base); this command takes a fixed-base arm:"
            f" {arm}, another built-in or a model file"
        )
    joints = data.get("joint", [])
    if not joints:
        raise ArmError(f"arm {name}: no [[joint]] entries")
    names = tuple(j["name"] for j in joints)
    lower = np.radians([j["lower_deg"] for j in joints])
    upper = np.radians([j["upper_deg"] for j in joints])
    speed = np.radians([j["max_speed_deg_s"] for j in joints])
    kind = data.get("kind", "planar")
    if kind == "mobile":
        raise ArmError(f"{name} is a mobile manipulator: load it with arph.sim.mobile.load_mobile")
    if kind == "planar":
        chain: PlanarChain | SpatialChain = PlanarChain(np.array([float(j["link"]) for j in joints]))
    elif kind == "spatial":
        offsets = np.stack([_transform(j.get("xyz", [0, 0, 0]), j.get("rpy_deg", [0, 0, 0])) for j in joints])
        axes = np.array([np.asarray(j["axis"], float) / np.linalg.norm(j["axis"]) for j in joints])
        tool = data.get("tool", {})
        chain = SpatialChain(offsets, axes, _transform(tool.get("xyz", [0, 0, 0]), tool.get("rpy_deg", [0, 0, 0])))
    else:
        raise ArmError(f"arm {name}: kind must be planar or spatial, not {kind!r}")
    position = tuple(data.get("position_joints", ()))
    for j in position:
        if j not in names:
            raise ArmError(f"arm {name}: position joint {j!r} is not one of {', '.join(names)}")
    return Arm(data.get("name", name), names, chain, lower, upper, speed, position)


def _transform(xyz, rpy_deg) -> np.ndarray:
    """A 4x4 transform from a translation and roll-pitch-yaw (URDF convention: R = Rz Ry Rx)."""
    r, p, y = np.radians(rpy_deg)
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    rot = np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )
    out = np.eye(4)
    out[:3, :3] = rot
    out[:3, 3] = xyz
    return out
