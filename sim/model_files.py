"""Arm model files (TOML), and the checks every model passes where it enters, whatever its format.

What passes reaches every process of a swarm: a loader returns a model whose every number is
finite and within these bounds, or raises ``ArmError`` with one line naming the file, the
joint and the problem:

- 1 to ``MAX_JOINTS`` joints, with unique names that are key chunks (``keys.check_name``);
- every offset (a planar link, a joint origin, the tool) at most ``MAX_OFFSET_M`` long;
- every axis non-zero (normalised on reading);
- position limits finite, lower <= upper, within one turn either way (``MAX_TURN_RAD``);
  a TOML file's beyond it are refused (a person wrote them: a typo), a URDF file's are
  clamped to it (an exporter wrote them: ``sim/urdf.py`` says why);
- speeds within ``MIN_SPEED_RAD_S``..``MAX_SPEED_RAD_S``; zero or absent: ``DEFAULT_SPEED``.

In a TOML file a missing key or a value of the wrong type is an ``ArmError`` too (``Fields``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from arph.sim.arm import Arm
from arph.sim.kinematics import PlanarChain, SpatialChain
from arph.sim.model_text import (  # the checks that need no arrays, and what the loaders share
    MAX_OFFSET_M,
    ArmError,
    Fields,
    check_joint,
    check_link,
    check_names,
    check_position_joints,
    read_arm_table,
)


def arm_from_toml(text: str, name: str, source: str | None = None) -> Arm:
    """The arm a TOML model file describes; ``name`` is its name if the file gives none, ``source`` names
    the file in errors (default: ``arm <name>``)."""
    t = read_arm_table(text, name, source)
    if t.kind == "planar":
        chain: PlanarChain | SpatialChain = PlanarChain(np.array(t.links()))
    else:
        offsets = np.stack([_pose(j) for j in t.joints])
        axes = np.array([unit_axis(j.numbers("axis", 3), j.where) for j in t.joints])
        chain = SpatialChain(offsets, axes, _pose(t.data.table("tool", {})))
    arm = Arm(t.name, t.names, chain, np.array(t.lower), np.array(t.upper), np.array(t.speed), t.position)
    return check_arm(arm, t.source)


def _pose(fields: Fields) -> np.ndarray:
    """A table's ``xyz`` (m) and ``rpy_deg`` as a transform; both default to zero."""
    return _transform(fields.numbers("xyz", 3, [0, 0, 0]), fields.numbers("rpy_deg", 3, [0, 0, 0]))


def unit_axis(axis: Sequence[float], where: str) -> np.ndarray:
    """``axis`` normalised.  An axis whose norm would underflow or overflow (1e-320, 1e308) is scaled by its
    largest component first; any other is divided by its norm alone, as it always was (the same bits).
    A non-finite or zero axis is an ArmError."""
    v = np.asarray(axis, float)
    if v.shape != (3,) or not np.isfinite(v).all() or not v.any():
        raise ArmError(f"{where} has no usable axis ({v.tolist()}: not a finite, non-zero 3-vector)")
    if not 1e-150 < np.abs(v).max() < 1e150:
        v = v / np.abs(v).max()
    return v / np.linalg.norm(v)


def check_transform(m: np.ndarray, where: str) -> None:
    """A fixed transform: finite, rigid (a rotation, no mirror) and at most ``MAX_OFFSET_M`` long."""
    m = np.asarray(m, float)
    if m.shape != (4, 4) or not np.isfinite(m).all():
        raise ArmError(f"{where} is not a finite 4x4 transform")
    length = math.hypot(*m[:3, 3])
    if not length <= MAX_OFFSET_M:
        raise ArmError(f"{where} is {length:g} m long, beyond the {MAX_OFFSET_M:g} m bound")
    rot = m[:3, :3]
    rigid = np.allclose(rot.T @ rot, np.eye(3), atol=1e-6) and np.linalg.det(rot) > 0
    if not (rigid and np.array_equal(m[3], [0, 0, 0, 1])):
        raise ArmError(f"{where} is not a rigid transform (a rotation and a translation)")


def check_arm(arm: Arm, source: str) -> Arm:
    """``arm`` if it keeps every rule of the module docstring, else ArmError naming ``source`` and the joint:
    the one check every loader ends in, whatever the format (and the URDF cache)."""
    check_names(arm.name, arm.joints, source)
    _check_shapes(arm, source)
    for i, joint in enumerate(arm.joints):
        where = f"{source}: joint {joint!r}"
        check_joint(float(arm.lower[i]), float(arm.upper[i]), float(arm.max_speed[i]), where)
        _check_link(arm.chain, i, where)
    if isinstance(arm.chain, SpatialChain):
        check_transform(arm.chain.tool, f"{source}: the tool offset")
    check_position_joints(arm.position_joints, arm.joints, source)
    return arm


def _check_shapes(arm: Arm, source: str) -> None:
    n, chain = arm.n, arm.chain
    shapes = [np.shape(arm.lower), np.shape(arm.upper), np.shape(arm.max_speed)]
    if isinstance(chain, PlanarChain):
        shapes += [np.shape(chain.lengths)]
        want = [(n,)] * 4
    else:
        shapes += [np.shape(chain.offsets), np.shape(chain.axes), np.shape(chain.tool)]
        want = [(n,)] * 3 + [(n, 4, 4), (n, 3), (4, 4)]
    if shapes != want:
        raise ArmError(f"{source}: the model's arrays do not match its {n} joints")


def _check_link(chain: PlanarChain | SpatialChain, i: int, where: str) -> None:
    if isinstance(chain, PlanarChain):
        check_link(float(chain.lengths[i]), where)
        return
    check_transform(chain.offsets[i], f"{where}: its offset")
    axis = chain.axes[i]
    if not (np.isfinite(axis).all() and abs(np.linalg.norm(axis) - 1) <= 1e-9):
        raise ArmError(f"{where}: axis {axis.tolist()} is not a unit vector")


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


