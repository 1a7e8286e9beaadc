"""Parsing what people type (degrees, NAME=DEG pairs, goal files) into arm terms (radians, indices),
and checking what they name: numbers within their bounds, files that can be read or written.

Every function raises ``ValueError`` with a one-line message naming what is wrong
and, where there is a closed set, the valid choices.
"""

from __future__ import annotations

import csv
import math
import os
import stat
from pathlib import Path

import numpy as np

from arph.bus import limits
from arph.sim import pose
from arph.sim.arm import Arm
from arph.sim.robots import chain_spec, split_spec

MAX_GOALS = 1_000_000  # goals of one batch (--random, --grid-points, a goals file): tens of MB per array
MAX_TICKS = 1_000_000  # ticks a batch may give one goal (--max-ticks): 10,000 s of 10 ms ticks
MAX_INPUT_BYTES = 16 * 2**20  # a file read whole: a users file, a zenoh configuration, a PEM, an arm model


def finite(value: float, what: str) -> float:
    if not math.isfinite(value):
        raise ValueError(f"{what} must be a finite number, not {value}")
    return value


def between(value: float, what: str, lo: float, hi: float, unit: str = "") -> float:
    """``value`` if it is a number in [lo, hi] (NaN and infinities are not)."""
    if not (math.isfinite(value) and lo <= value <= hi):
        raise ValueError(f"{what} must be between {lo:g} and {hi:g}{unit}, not {value}")
    return value


def count(value: int, what: str, lo: int, hi: int) -> int:
    """``value`` if it is an integer in [lo, hi]: a count that sizes memory or time is bounded."""
    if not lo <= value <= hi:
        raise ValueError(f"{what} must be an integer from {lo:,} to {hi:,}, not {value}")
    return value


def start_pose(start: tuple[float, float, float] | None, body) -> tuple[float, float, float] | None:
    """``--start X Y HEADING`` (m, m, degrees) as a pose in radians, for a mobile arm (``body``) only."""
    if start is None:
        return None
    if body is None:
        raise ValueError("--start places a mobile platform: this arm has a fixed base (--arm mobile-manus)")
    x, y, heading = (finite(v, "--start") for v in start)
    if not math.hypot(x, y) <= limits.GOAL_BOUND_M:
        raise ValueError(f"--start {math.hypot(x, y):.3g} m from the origin is beyond the {limits.GOAL_BOUND_M:g} m bound")
    between(heading, "--start HEADING", -360, 360, " degrees")
    return x, y, math.radians(heading)


def input_file(path: Path, what: str, whole: bool = False) -> Path:
    """A file to read, refused in one line when it is missing, a folder or unreadable (a FIFO is not
    waited for: it is opened without blocking). ``whole``: a file read whole (a configuration, a key, a
    model) is a regular file of at most MAX_INPUT_BYTES: /dev/zero would never end."""
    try:
        if path.is_dir():
            raise ValueError(f"{what} {path}: a directory, not a file")
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK)
        try:
            info = os.fstat(fd)
        finally:
            os.close(fd)
    except FileNotFoundError:
        raise ValueError(f"{what} {path}: no such file") from None
    except OSError as exc:
        raise ValueError(f"{what} {path}: cannot read it ({exc.strerror or exc})") from None
    if whole and not stat.S_ISREG(info.st_mode):
        raise ValueError(f"{what} {path}: not a regular file")
    if whole and info.st_size > MAX_INPUT_BYTES:
        raise ValueError(
            f"{what} {path}: {info.st_size:,} bytes, more than the {MAX_INPUT_BYTES:,} such a file may hold"
        )
    return path


def whole_file(path: Path, what: str) -> Path:
    """``input_file`` of a file read whole."""
    return input_file(path, what, whole=True)


def model(name: str, what: str = "--arm") -> str:
    """A built-in arm's name, or a model file (.toml, .urdf, with its chain: ``robots.chain_spec``) that
    ``whole_file`` takes."""
    file, _ = split_spec(name)
    if Path(file).suffix.lower() in (".toml", ".urdf") and os.path.lexists(file):
        whole_file(Path(file), what)
    return name


def _is_file(name: str) -> bool:
    """``Path.is_file``, false for a name the system refuses (too long, a NUL) rather than an OSError."""
    try:
        return Path(name).is_file()
    except (OSError, ValueError):
        return False


def arm_spec(arm: str, base: str | None, tip: str | None, resolve: bool = False) -> str:
    """``--arm`` with ``--base``/``--tip`` as one spec (``robots.chain_spec``); ``resolve``: a model file by its
    absolute path, so processes started elsewhere (and a restarted one) find it."""
    file, ends = split_spec(arm)
    if resolve and Path(file).suffix.lower() in (".toml", ".urdf") and _is_file(file):  # a model file, not a name
        file = str(Path(file).resolve())
    ends.update({key: link for key, link in (("base", base), ("tip", tip)) if link is not None})
    return chain_spec(file, ends.get("base"), ends.get("tip"))


def output_file(path: Path, what: str) -> Path:
    """A file written when the work is done, checked before it starts: refused when it cannot be opened for
    writing (a folder, no such folder, no permission). An existing file is left as it is, a new one is not
    left behind; a FIFO nobody reads is refused rather than waited for."""
    flags = os.O_WRONLY | os.O_APPEND | os.O_NONBLOCK
    try:
        try:
            fd = os.open(path, flags | os.O_CREAT | os.O_EXCL, 0o644)
        except FileExistsError:
            os.close(os.open(path, flags))
        else:
            os.close(fd)
            os.unlink(path)
    except OSError as exc:
        raise ValueError(f"{what} {path}: cannot write it ({exc.strerror or exc})") from None
    return path


def output_dir(path: Path, what: str) -> Path:
    """A folder files are written into when the work is done, checked before it starts: it is, or can be
    made in, a writable folder. Nothing is created yet."""
    try:
        existing = path
        while not existing.exists():
            existing = existing.parent
        if not existing.is_dir():
            raise ValueError(f"{what} {path}: {existing} is not a directory")
        if not os.access(existing, os.W_OK | os.X_OK):
            raise ValueError(f"{what} {path}: cannot write into {existing} (permission denied)")
    except OSError as exc:
        raise ValueError(f"{what} {path}: cannot write there ({exc.strerror or exc})") from None
    return path


def goal(arm: Arm, values: list[float]) -> np.ndarray:
    """A goal position of the arm's dimension, finite."""
    if len(values) != arm.dim:
        axes = "X Y" if arm.dim == 2 else "X Y Z"
        raise ValueError(
            f"{arm.name} is {'planar' if arm.dim == 2 else 'spatial'}: a goal is {axes}, got {len(values)}"
        )
    for v in values:
        finite(v, "a goal coordinate")
    return np.array(values, dtype=float)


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
