"""``arph track line DX DY [DZ] --speed V``: drive the gripper along a straight line.

The goal moves from where the end effector is now by (DX, DY[, DZ]) metres at V m/s: the
first point starts an episode, every next one is a ``follow`` goal (the goal of the same
episode moves: agents keep going, as in the paper's tracking task). The tracking error is
read from ``pose/ee``, whose samples carry the goal in effect at their tick, so ``error``
is what the simulator saw, not what this host sent.
"""

from __future__ import annotations

import math
import threading
import time
from typing import Annotated

import numpy as np
import typer
from rich.console import Console

from arph.bus import keys, limits
from arph.bus.client import SwarmError
from arph.bus.messages import DropCounter, EePose, Goal, decode_or_drop, encode
from arph.bus.node import stop_on_signals
from arph.bus.session import fast_publisher
from arph.cli import parse
from arph.cli.errors import fail
from arph.cli.options import NUMBERS, SwarmAddress, client_options

app = typer.Typer(help="Move the goal along a path while the swarm follows it.", no_args_is_help=True)
console = Console(highlight=False, emoji=False)
SETTLE_S = 2.0  # after the last point: how long the gripper gets to arrive
MAX_LINE_S = 3600.0  # a line takes at most an hour: its goals are computed up front, --rate of them a second


def line_points(start: np.ndarray, delta: np.ndarray, speed: float, rate: float) -> np.ndarray:
    """The goals, one per 1/rate s, from ``start`` to ``start + delta`` at ``speed`` (pure, for tests)."""
    length = float(np.linalg.norm(delta))
    n = max(1, math.ceil(length / speed * rate))
    return start + np.outer(np.arange(1, n + 1) / n, delta)


def _length(delta: np.ndarray) -> float:
    """The line's length: finite, non-zero, within the goal bound (its end is a goal). NaN and infinite
    coordinates fail the same test (``hypot`` is NaN or infinite then)."""
    length = math.hypot(*delta)
    if not 0 < length <= limits.GOAL_BOUND_M:
        raise ValueError(f"the line is finite, non-zero metres, at most {limits.GOAL_BOUND_M:g} m long: DX DY [DZ]")
    return length


@app.command(context_settings=NUMBERS)
@client_options
def line(
    dx: Annotated[float, typer.Argument(help="metres")],
    dy: Annotated[float, typer.Argument(help="metres")],
    dz: Annotated[float | None, typer.Argument(help="metres (spatial arms)")] = None,
    speed: Annotated[float, typer.Option(help="Along the line, m/s.")] = 0.05,
    rate: Annotated[float, typer.Option(help="Goals sent per second.")] = 50.0,
    *,
    at: SwarmAddress,
) -> None:
    """Drive the gripper from where it is along (DX, DY[, DZ]) at --speed; print the tracking error."""
    swarm = at.swarm
    delta = np.array([dx, dy] if dz is None else [dx, dy, dz], dtype=float)
    try:
        length = _length(delta)
        if not (math.isfinite(speed) and 0 < speed <= 2.0):
            raise ValueError(f"--speed must be in (0, 2] m/s, not {speed}")
        if not length / speed <= MAX_LINE_S:
            raise ValueError(
                f"at --speed {speed:g} m/s the line takes {length / speed:.3g} s, more than {MAX_LINE_S:g} s"
            )
        parse.between(rate, "--rate", 1, 1000, " goals/s")
    except ValueError as exc:
        raise fail(str(exc)) from None
    try:
        client = at.client()
        status = client.call("status")
    except (SwarmError, ValueError) as exc:
        raise fail(str(exc), code=1) from None
    with client:
        if status.get("ee") is None:
            raise fail("the swarm has not reported its end effector yet: try again in a moment", code=1)
        start = np.array(status["ee"], dtype=float)
        if len(delta) != len(start):
            raise fail(f"{status['arm']} moves in {len(start)}-D: give {len(start)} coordinates, not {len(delta)}")
        try:
            limits.check_goal(start + delta, len(start))
        except ValueError as exc:
            raise fail(f"the line ends out of bounds: {exc}") from None
        points = line_points(start, delta, speed, rate)
        errors: list[float] = []
        lock, drops, stop = threading.Lock(), DropCounter(), threading.Event()

        def on_pose(sample) -> None:
            m = decode_or_drop(EePose, sample.payload.to_bytes(), drops, str(sample.key_expr))
            if m is not None and len(m.goal) == len(m.p):
                with lock:
                    errors.append(float(np.linalg.norm(np.subtract(m.p, m.goal))))

        stop_on_signals(stop)
        sub = client.session.declare_subscriber(keys.ee(swarm), on_pose)
        goal = fast_publisher(client.session, keys.goal(swarm))
        goal.put(encode(Goal(p=tuple(start))))  # a new episode at the gripper: the line starts here
        time.sleep(0.2)
        with lock:
            errors.clear()
        console.print(f"line {delta.tolist()} m at {speed:g} m/s: {len(points)} goals over {len(points) / rate:.1f} s")
        t0 = time.monotonic()
        for i, p in enumerate(points):
            if stop.is_set():
                break
            goal.put(encode(Goal(p=tuple(p), follow=True)))
            pause = t0 + (i + 1) / rate - time.monotonic()
            if pause > 0:
                stop.wait(pause)
        with lock:
            moving = list(errors)
        stop.wait(SETTLE_S)
        with lock:
            final = errors[-1] if errors else None
        sub.undeclare()
        goal.undeclare()
    if not moving:
        raise fail("no end-effector samples with their goal arrived while the goal moved", code=1)
    e = np.array(moving) * 1e3
    console.print(
        f"tracking error while moving: max {e.max():.2f} mm, rms {math.sqrt(float(np.mean(e**2))):.2f} mm "
        f"({len(e)} samples); {SETTLE_S:g} s after the end: {'-' if final is None else f'{final * 1e3:.2f} mm'}"
    )
