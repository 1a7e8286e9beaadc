"""Checking what people type before a command starts: numbers within their bounds, files that can be read or
written, an arm's name or model file (goals as an arm takes them: ``cli/goals.py``).

Every function raises ``ValueError`` with a one-line message naming what is wrong
and, where there is a closed set, the valid choices.
"""

from __future__ import annotations

import math
import os
import stat
from pathlib import Path

from arph.bus import limits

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
    from arph.sim.robots import split_spec  # an arm's modules (numpy): only for the commands that take one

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
    from arph.sim.robots import chain_spec, split_spec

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
