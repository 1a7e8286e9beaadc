"""Goals as people give them, in an arm's terms: a gripper's orientation from ``--rpy`` or ``--quat``, a CSV of
goals for a batch.  Each function raises ``ValueError`` with a one-line message naming what is wrong."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np

from arph.bus import limits
from arph.cli.parse import MAX_GOALS, finite, input_file
from arph.sim import pose
from arph.sim.arm import Arm


def orientation(rpy: tuple[float, float, float] | None, quat: tuple[float, ...] | None, dim: int) -> list[float]:
    """A goal's orientation from ``--rpy`` (degrees) or ``--quat`` (W X Y Z), as a unit quaternion; [] for none."""
    if rpy is not None and quat is not None:
        raise ValueError("--rpy and --quat both give the orientation: give one")
    if rpy is None and quat is None:
        return []
    if dim != 3:
        raise ValueError("--rpy and --quat orient a spatial arm's gripper: give X Y Z too")
    if rpy is not None:
        for v in rpy:
            finite(v, "--rpy")
        quat = tuple(pose.quat_from_rpy(*np.radians(rpy)).tolist())
    return limits.check_orientation(quat, True)


def out_of_reach(arm: Arm, goal: np.ndarray) -> float:
    """How far (m) beyond the arm's full reach a goal lies; 0 when within it."""
    base = np.zeros(arm.dim)
    return max(0.0, float(np.linalg.norm(goal - base)) - arm.reach())


POSE_HEADER = ["x", "y", "z", "qw", "qx", "qy", "qz"]


def goals_file(arm: Arm, path: Path) -> np.ndarray:
    """A CSV with a header ``x,y`` (planar), ``x,y,z`` or, for full poses, ``x,y,z,qw,qx,qy,qz`` (the
    quaternion made unit); every row a reachable-looking goal, at most MAX_GOALS."""
    want = ["x", "y"] if arm.dim == 2 else ["x", "y", "z"]
    try:
        input_file(path, "cannot read goals file")
        with path.open(newline="") as f:
            rows = _rows(csv.reader(f), path)
    except OSError as exc:
        raise ValueError(f"cannot read goals file {path}: {exc.strerror or exc}") from None
    except UnicodeDecodeError:
        raise ValueError(f"goals file {path} is not text") from None
    header = [c.strip().lower() for c in rows[0]] if rows else []
    if arm.dim == 3 and header == POSE_HEADER:
        want = POSE_HEADER
    if header != want:
        also = f" (or {','.join(POSE_HEADER)})" if arm.dim == 3 else ""
        raise ValueError(f"goals file {path}: the first line must be the header {','.join(want)}{also}")
    goals = []
    for number, row in enumerate(rows[1:], start=2):
        if not any(c.strip() for c in row):
            continue
        if len(row) != len(want):
            raise ValueError(f"goals file {path} line {number}: expected {len(want)} values, got {len(row)}")
        try:
            values = [float(c) for c in row]
        except ValueError:
            raise ValueError(f"goals file {path} line {number}: not a number in {','.join(row)!r:.80}") from None
        if not all(math.isfinite(v) for v in values):
            raise ValueError(f"goals file {path} line {number}: NaN or infinite value")
        beyond = out_of_reach(arm, np.array(values[:3] if want is POSE_HEADER else values))
        if beyond > 0:
            raise ValueError(f"goals file {path} line {number}: goal is {beyond:.3f} m beyond the reach of {arm.name}")
        if want is POSE_HEADER:
            try:
                values[3:] = limits.check_orientation(values[3:], True)
            except ValueError as exc:
                raise ValueError(f"goals file {path} line {number}: {exc}") from None
        goals.append(values)
    if not goals:
        raise ValueError(f"goals file {path} holds no goals")
    return np.array(goals)


def _rows(reader, path: Path) -> list[list[str]]:
    """The rows of a goals file, at most MAX_GOALS of them (and the header); csv's own refusals (a field
    over its size limit) as a ValueError naming the line."""
    rows = []
    try:
        for row in reader:
            rows.append(row)
            if len(rows) > MAX_GOALS + 1:
                raise ValueError(f"goals file {path}: more than {MAX_GOALS:,} goals")
    except csv.Error as exc:
        raise ValueError(f"goals file {path} line {reader.line_num}: {exc}") from None
    return rows
