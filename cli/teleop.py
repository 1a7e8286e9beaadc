"""``arph teleop``: drive the gripper with one set of keys (``arph.cli.drive``), the paper's one-button HMI.

The driven goal goes out as ``follow`` goals of one episode, at the swarm's rate, while it moves: the agents
keep going as in the tracking task, and a mobile arm's base follows on its own.  This module is the thin
part: the terminal (cbreak mode, keys read with ``select``), the bus (the swarm's ``state``, the goal key) and
a rich ``Live`` of a pure ``render``.  A swarm whose ticks stop arriving is shown as "waiting for swarm", and
nothing is sent until it is back: then a new episode starts where its gripper is.
"""

from __future__ import annotations

import contextlib
import math
import os
import select
import sys
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Annotated

import numpy as np
import typer
from rich.console import Console, Group
from rich.live import Live
from rich.panel import Panel
from rich.text import Text

from arph.bus import keys
from arph.bus.client import Client, SwarmError
from arph.bus.feed import StateFeed
from arph.bus.messages import Goal, encode
from arph.bus.node import stop_on_signals
from arph.bus.session import fast_publisher
from arph.cli.drive import SPEEDS, START_SPEED, Drive, reach_of
from arph.cli.errors import fail
from arph.cli.keyboard import KEY_EVENTS, KEY_EVENTS_OFF, KeyReader
from arph.cli.options import SwarmAddress, client_options
from arph.sim.arm import ArmError
from arph.sim.robots import load_robot

STALE_S = 0.5  # no tick for this long: the swarm is gone (or stopped), send nothing
MAX_RATE = 200.0  # goals per second at most (a lockstep swarm ticks as fast as its agents answer)
REDRAW_S = 0.1
HELP = "arrows/WASD move · r/f up/down · +/- speed · space hold · h home · t frame · q quit"


@dataclass(frozen=True)
class View:
    """What the teleop screen shows (plain data: ``render`` is pure)."""

    swarm: str
    arm: str = ""
    connected: bool = False
    goal: tuple[float, ...] | None = None
    ee: tuple[float, ...] | None = None
    base: tuple[float, ...] | None = None
    speed: float = 0.0
    frame: str = "world"
    moving: bool = False
    note: str = ""
    sent: int = 0
    planar: bool = False


def _fmt(p: tuple[float, ...] | None) -> str:
    return "-" if p is None else "(" + ", ".join(f"{v:+.3f}" for v in p) + ") m"


def render(v: View) -> Panel:
    """The teleop screen of a ``View``."""
    if not v.connected:
        body = Text(f"waiting for swarm {v.swarm}: nothing is sent", style="yellow")
        return Panel(Group(body, Text(HELP, style="dim")), title="arph teleop")
    error = None if v.goal is None or v.ee is None else math.dist(v.goal, v.ee)
    lines = [
        Text(f"{v.arm}  speed {v.speed * 100:g} cm/s  frame {v.frame}  {'moving' if v.moving else 'still'}"),
        Text(f"goal     {_fmt(v.goal)}"),
        Text(f"gripper  {_fmt(v.ee)}"),
        Text(f"error    {'-' if error is None else f'{error * 1000:.1f} mm'}"),
    ]
    if v.base is not None:
        x, y, h = v.base
        lines.append(Text(f"base     ({x:+.3f}, {y:+.3f}) m, heading {math.degrees(h):+.1f} deg"))
    lines.append(Text(v.note or " ", style="bold yellow"))
    lines.append(Text(f"{v.sent} goals sent · {HELP if not v.planar else HELP.replace(' · r/f up/down', '')}",
                      style="dim"))  # fmt: skip
    return Panel(Group(*lines), title=f"arph teleop · {v.swarm}")


@contextlib.contextmanager
def cbreak(fd: int) -> Iterator[None]:
    """Keys without Enter and without echo (Ctrl-C still interrupts), the terminal restored on the way out."""
    import termios
    import tty

    saved = termios.tcgetattr(fd)
    tty.setcbreak(fd)
    try:
        yield
    finally:
        termios.tcflush(fd, termios.TCIFLUSH)  # keys typed after the last read are not the shell's
        termios.tcsetattr(fd, termios.TCSADRAIN, saved)


@contextlib.contextmanager
def key_events(out: int) -> Iterator[None]:
    """Ask the terminal on ``out`` for key releases (the kitty keyboard protocol) and give back its keyboard
    after: a terminal that speaks it reports every key with its event, one that does not ignores the ask."""
    os.write(out, KEY_EVENTS.encode())
    try:
        yield
    finally:
        with contextlib.suppress(OSError):  # the terminal already gone
            os.write(out, KEY_EVENTS_OFF.encode())


class Teleop:
    """The loop: keys -> ``Drive`` -> follow goals, while the swarm's ticks arrive."""

    def __init__(self, swarm: str, drive: Drive, feed: StateFeed, publisher, arm: str, rate: float):
        self.swarm, self.drive, self.feed, self.publisher, self.arm = swarm, drive, feed, publisher, arm
        self.period, self.sent, self.connected = 1.0 / rate, 0, False
        self.reader = KeyReader()

    def put(self, p: np.ndarray, follow: bool) -> None:
        self.publisher.put(encode(Goal(p=tuple(float(x) for x in p), follow=follow)))
        self.sent += 1

    def tick(self, typed: str, now: float) -> bool:
        """One pass: the keys typed since the last, the goal moved and sent; True to leave."""
        typed_keys = self.reader.feed(typed)
        state = self.feed.fresh(STALE_S)
        if state is not None and len(state.ee) != self.drive.dim:  # another robot under this swarm's name
            state = None
        base = tuple(state.base) if state is not None and state.base else None
        if state is None:
            self.connected = False
            self.drive.goal = None  # back: a new episode at the gripper
            return "q" in typed_keys
        if not self.connected or self.drive.goal is None:
            self.connected = True
            self.drive.start(state.ee, base, now)
            self.put(self.drive.goal, follow=False)
        for key in typed_keys:
            if self.drive.press(key, now, state.ee, base):
                return True
            if key == "space":
                self.put(self.drive.goal, follow=True)
        if self.drive.advance(now, base):
            self.put(self.drive.goal, follow=True)
        return False

    def view(self) -> View:
        state = self.feed.fresh(STALE_S)
        d = self.drive
        return View(
            swarm=self.swarm, arm=self.arm, connected=self.connected and state is not None,
            goal=None if d.goal is None else tuple(d.goal), ee=None if state is None else tuple(state.ee),
            base=tuple(state.base) if state is not None and state.base else None, speed=d.speed, frame=d.frame,
            moving=d.moving(time.monotonic()), note=d.note, sent=self.sent, planar=d.dim == 2,
        )  # fmt: skip

    def run(self, fd: int, stop: threading.Event, live: Live) -> None:
        due = redraw = time.monotonic()
        while not stop.is_set():
            now = time.monotonic()
            ready = select.select([fd], [], [], max(0.0, min(due, redraw) - now))[0]
            typed = os.read(fd, 256).decode(errors="replace") if ready else ""
            if ready and not typed:  # the terminal closed
                return
            now = time.monotonic()
            if typed or now >= due:
                if self.tick(typed, now):
                    return
                due = max(due + self.period, now) if now >= due else due
            if now >= redraw:
                live.update(render(self.view()), refresh=True)
                redraw = now + REDRAW_S


def driving(status: dict, speed: int = START_SPEED, frame: str = "world") -> tuple[Drive, float]:
    """The ``Drive`` of the robot a status reply names, and the rate to send goals at (the swarm's)."""
    try:
        arm, body = load_robot(str(status.get("arm")))
    except ArmError as exc:
        raise ArmError(f"cannot drive {status.get('arm')!r}: {exc}") from None
    drive = Drive(reach_of(arm, body), mobile=body is not None, speed=speed)
    if body is not None:
        drive.frame = frame
    rate = status.get("rate")
    ok = isinstance(rate, int | float) and not isinstance(rate, bool) and 1 <= rate < math.inf
    return drive, min(MAX_RATE, float(rate)) if ok else 100.0


class DriveMode:
    """A dashboard's drive mode (``g``): ``arph teleop``'s loop on a thread of its own, in its own session, fed
    the keys the dashboard reads; ``q`` ends it (the dashboard goes on)."""

    def __init__(self, endpoint: str, swarm: str, security: dict | None = None):
        self.endpoint, self.swarm, self.security = endpoint, swarm, dict(security or {})
        self._typed, self._lock, self._wake, self._done = "", threading.Lock(), threading.Event(), threading.Event()
        self._thread: threading.Thread | None = None
        self.loop: Teleop | None = None
        self.error = ""

    @property
    def active(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def start(self) -> None:
        if not self.active:
            self._done.clear()
            self._thread = threading.Thread(target=self._run, name="drive", daemon=True)
            self._thread.start()

    def keys(self, text: str) -> None:
        with self._lock:
            self._typed += text
        self._wake.set()

    def stop(self, timeout: float = 3.0) -> None:
        self._done.set()
        self._wake.set()
        if self._thread is not None:
            self._thread.join(timeout)

    def panel(self) -> Panel:
        if self.loop is None:
            return Panel(Text(self.error or "starting drive mode...", style="yellow"), title="drive")
        return render(self.loop.view())

    def _run(self) -> None:
        try:
            with Client(self.endpoint, self.swarm, **self.security) as client:
                status = client.call("status")
                drive, rate = driving(status)
                feed = StateFeed(client.session, self.swarm)
                publisher = fast_publisher(client.session, keys.goal(self.swarm))
                try:
                    self.loop = Teleop(self.swarm, drive, feed, publisher, str(status.get("arm")), rate)
                    self._drive(self.loop)
                finally:
                    feed.close()
                    publisher.undeclare()
        except (SwarmError, ArmError, ValueError) as exc:
            self.error = f"drive mode: {exc}"
        finally:
            self.loop = None

    def _drive(self, loop: Teleop) -> None:
        due = time.monotonic()
        while not self._done.is_set():
            self._wake.wait(max(0.0, due - time.monotonic()))
            self._wake.clear()
            with self._lock:
                typed, self._typed = self._typed, ""
            now = time.monotonic()
            if loop.tick(typed, now):
                return
            if now >= due:
                due = max(due + loop.period, now)


def teleop_command(at: SwarmAddress, speed: float, frame: str) -> None:
    if not sys.stdin.isatty():
        raise fail("arph teleop reads keys from a terminal: run it in one (stdin is not a tty)")
    steps = [round(s * 100, 6) for s in SPEEDS]
    if speed not in steps:
        raise fail(f"--speed is one of {', '.join(f'{s:g}' for s in steps)} cm/s, not {speed:g}")
    if frame not in ("world", "platform"):
        raise fail(f"--frame is world or platform, not {frame!r:.40}")
    status = at.call("status")
    try:
        drive, rate = driving(status, steps.index(speed), frame)
    except ArmError as exc:
        raise fail(str(exc), code=1) from None
    stop = threading.Event()
    restore = stop_on_signals(stop)
    try:
        client = at.client()
    except (SwarmError, ValueError) as exc:
        raise fail(str(exc), code=1) from None
    fd = sys.stdin.fileno()
    with client, contextlib.suppress(KeyboardInterrupt), cbreak(fd):
        feed = StateFeed(client.session, at.swarm)
        publisher = fast_publisher(client.session, keys.goal(at.swarm))
        loop = Teleop(at.swarm, drive, feed, publisher, str(status.get("arm")), rate)
        try:
            with Live(render(loop.view()), console=Console(highlight=False, emoji=False), auto_refresh=False,
                      transient=False) as live, key_events(sys.stdout.fileno()):  # fmt: skip
                loop.run(fd, stop, live)
        finally:
            feed.close()
            publisher.undeclare()
            restore()


def register(app: typer.Typer) -> None:
    @app.command()
    @client_options
    def teleop(
        speed: Annotated[float, typer.Option(help="Start speed, cm/s: " + ", ".join(f"{s * 100:g}" for s in SPEEDS))] = 5,
        frame: Annotated[str, typer.Option(help="Mobile arms: drive in the world or the platform frame.")] = "world",
        *,
        at: SwarmAddress,
    ) -> None:
        """Drive the gripper with the keys: its goal moves as follow goals; q leaves."""
        teleop_command(at, speed, frame)
