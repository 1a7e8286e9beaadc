"""``arph track line DX DY [DZ] --speed V``: drive the gripper along a straight line.

The goal moves from where the end effector is now by (DX, DY[, DZ]) metres at V m/s of the
world's time: the first point starts an episode, every next one is a ``follow`` goal (the goal
of the same episode moves: agents keep going, as in the paper's tracking task).  Each point is
put ahead for the simulator's tick it is due at (``Goal.since``, ``LEAD_S`` ahead), so the line
keeps the simulator's clock, not this host's: a pause here does not bend it.  The tracking error
is read from ``pose/ee``, whose samples carry the goal in effect at their tick, so ``error`` is
what the simulator saw, not what this host sent.
"""

from __future__ import annotations

import math
import threading
from typing import Annotated

import numpy as np
import typer
from rich.console import Console

from arph.bus import keys, limits
from arph.bus.client import SwarmError
from arph.bus.messages import DropCounter, EePose, Goal, decode_or_drop, encode
from arph.bus.node import stop_on_signals
from arph.cli import parse
from arph.cli.errors import fail
from arph.cli.options import NUMBERS, SwarmAddress, client_options

app = typer.Typer(help="Move the goal along a path while the swarm follows it.", no_args_is_help=True)
console = Console(highlight=False, emoji=False)
SETTLE_S = 2.0  # after the last point: how long the gripper gets to arrive
MAX_LINE_S = 3600.0  # a line takes at most an hour: its goals are computed up front, --rate of them a second
LEAD_S = 0.5  # world time: each point is put this long before its tick (within the simulator's 1024 held goals)
LOST_S = 10.0  # no tick for this long while the line runs: the swarm stopped


def line_points(start: np.ndarray, delta: np.ndarray, speed: float, rate: float) -> np.ndarray:
    """The goals, one per 1/rate s, from ``start`` to ``start + delta`` at ``speed`` (pure, for tests)."""
    length = float(np.linalg.norm(delta))
    n = max(1, math.ceil(length / speed * rate))
    return start + np.outer(np.arange(1, n + 1) / n, delta)


def due_ticks(n: int, rate: float, tick_rate: float) -> np.ndarray:
    """Point i's tick after the line's start, --rate points a second on a ``tick_rate`` Hz clock (pure)."""
    return np.maximum(1, np.round(np.arange(1, n + 1) * tick_rate / rate)).astype(int)


class Errors:
    """The tracking error's count, largest and sum of squares: a line of an hour keeps no list of them."""

    def __init__(self) -> None:
        self.n, self.max, self.squares = 0, 0.0, 0.0

    def add(self, error: float) -> None:
        self.n, self.max, self.squares = self.n + 1, max(self.max, error), self.squares + error * error

    def rms(self) -> float:
        return math.sqrt(self.squares / self.n)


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
        tick_rate = float(status.get("rate") or 100.0)
        due, lead = due_ticks(len(points), rate, tick_rate), max(1, round(LEAD_S * tick_rate))
        ticked, drops, stop = threading.Condition(), DropCounter(), threading.Event()
        now = [-1]  # the simulator's latest tick seen
        window = [math.inf, math.inf]  # the ticks whose errors are the line's: (first, last]
        moving = Errors()
        final: list[float] = []  # the error last seen after the window

        def on_pose(sample) -> None:
            m = decode_or_drop(EePose, sample.payload.to_bytes(), drops, str(sample.key_expr))
            if m is None:
                return
            error = float(np.linalg.norm(np.subtract(m.p, m.goal))) if len(m.goal) == len(m.p) else None
            with ticked:
                if error is not None and window[0] < m.tick <= window[1]:
                    moving.add(error)
                elif error is not None and m.tick > window[1]:
                    final[:] = [error]
                now[0] = max(now[0], m.tick)
                ticked.notify_all()

        def wait_tick(tick: int) -> None:
            """Until the simulator is at ``tick`` (or stopped); SwarmError when its ticks stop coming."""
            with ticked:
                while now[0] < tick and not stop.is_set():
                    seen = now[0]
                    ticked.wait(LOST_S)
                    if now[0] == seen and not stop.is_set():
                        raise SwarmError(f"the swarm's ticks stopped at {seen}")

        stop_on_signals(stop)
        sub = client.session.declare_subscriber(keys.ee(swarm), on_pose)
        goal = client.session.declare_publisher(keys.goal(swarm))
        try:
            wait_tick(0)
            s0 = now[0] + lead  # the line starts here: a new episode at the gripper
            with ticked:
                window[:] = [s0, s0 + int(due[-1])]
            goal.put(encode(Goal(p=tuple(start), since=s0)))
            over = len(points) / rate
            console.print(f"line {delta.tolist()} m at {speed:g} m/s: {len(points)} goals over {over:.1f} s")
            for p, k in zip(points, due, strict=True):
                wait_tick(s0 + k - lead)
                if stop.is_set():
                    break
                goal.put(encode(Goal(p=tuple(p), follow=True, since=s0 + int(k))))
            wait_tick(int(window[1]) + round(SETTLE_S * tick_rate))
        except SwarmError as exc:
            raise fail(str(exc), code=1) from None
        finally:
            sub.undeclare()
            goal.undeclare()
    if not moving.n:
        raise fail("no end-effector samples with their goal arrived while the goal moved", code=1)
    console.print(
        f"tracking error while moving: max {moving.max * 1e3:.2f} mm, rms {moving.rms() * 1e3:.2f} mm "
        f"({moving.n} samples); {SETTLE_S:g} s after the end: {f'{final[0] * 1e3:.2f} mm' if final else '-'}"
    )
