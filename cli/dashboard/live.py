"""``arph dash``: a live terminal view of any running swarm, attached from outside it: store -> pure render
-> rich ``Live`` redrawn at a fixed rate; a one-shot print when not a terminal.  Any number of dashboards
can watch one swarm: each is just another zenoh client that subscribes and asks ``control/status``.
"""

from __future__ import annotations

import contextlib
import math
import os
import select
import signal
import sys
import threading
import time
from collections.abc import Iterator
from typing import Annotated

import typer
from rich.console import Console, Group, RenderableType
from rich.live import Live

from arph.cli.dashboard.render import natural_height, render
from arph.cli.dashboard.store import DashStore
from arph.cli.errors import fail
from arph.cli.keyboard import keys_of
from arph.cli.options import Scene, SwarmAddress, client_options
from arph.cli.teleop import REDRAW_S, DriveMode, key_events
from arph.sim.scene import Scene as Room
from arph.sim.scene import load_scene

DRIVE_ROWS = 10  # the drive panel's rows above the dashboard in drive mode
ONCE_SETTLE_S = 0.5  # --once: bus traffic to gather after the first reply (rates, joints, heartbeats)


@contextlib.contextmanager
def _quit_key(stop: threading.Event, drive: DriveMode | None = None) -> Iterator[None]:
    """Set ``stop`` when q is pressed: stdin in cbreak mode (keys without Enter, no echo), restored on exit.
    With ``drive``, g starts drive mode, whose keys go to it until its own q."""
    if not sys.stdin.isatty():
        yield
        return
    import termios
    import tty

    fd = sys.stdin.fileno()
    saved = termios.tcgetattr(fd)
    done = threading.Event()

    def read() -> None:
        while not done.is_set() and not stop.is_set():
            if select.select([fd], [], [], 0.1)[0]:
                data = os.read(fd, 64)
                text = data.decode(errors="replace")
                if data and drive is not None and drive.active:
                    drive.keys(text)
                    continue
                typed = keys_of(text)  # the keyboard protocol's too, as drive mode ends
                if data and drive is not None and "g" in typed:
                    drive.start()
                elif not data or "q" in typed:
                    stop.set()

    tty.setcbreak(fd)
    reader = threading.Thread(target=read, name="dash-keys", daemon=True)
    reader.start()
    try:
        yield
    finally:
        done.set()
        reader.join(0.5)
        termios.tcsetattr(fd, termios.TCSADRAIN, saved)


def run_dashboard(
    endpoint: str, swarm: str, refresh: float = 5.0, stop: threading.Event | None = None, security: dict | None = None,
    scene: Room | None = None,
) -> None:
    """Full-screen live dashboard until q, Ctrl-C or ``stop``; waits (and retries) while no swarm answers.

    ``security`` (user, password, tls_ca) is for a swarm run with access control; ``scene`` the room to draw
    (default: the one the swarm names, if this host knows it).
    """
    stop = stop if stop is not None else threading.Event()
    if threading.current_thread() is threading.main_thread():
        # Ctrl-C quits even when started with SIGINT ignored (e.g. from a background job):
        # Python keeps an inherited SIG_IGN, and a dashboard nobody can interrupt is a hang.
        signal.signal(signal.SIGINT, signal.default_int_handler)
    console = Console(highlight=False)
    period = 1.0 / refresh
    drive = DriveMode(endpoint, swarm, security)

    def picture() -> RenderableType:
        if not drive.active:
            return render(store.snapshot(), console.width, console.height, hint=f"q quits · g drives {drive.error}".rstrip())
        return Group(drive.panel(), render(store.snapshot(), console.width, max(3, console.height - DRIVE_ROWS),
                                           hint="drive mode: q back"))  # fmt: skip

    with (
        contextlib.suppress(KeyboardInterrupt),
        DashStore(endpoint, swarm, security=security, scene=scene) as store,
        _quit_key(stop, drive),
    ):
        store.start()
        store.answered.wait(0.5)  # a running swarm answers in milliseconds: no flash of "waiting"
        try:
            with (
                Live(picture(), console=console, screen=True, auto_refresh=False, refresh_per_second=refresh) as live,
                contextlib.ExitStack() as releases,  # key releases asked for while drive mode lasts, on this screen
            ):
                due, asked = time.monotonic(), False
                while not stop.is_set():
                    due = max(due + (min(period, REDRAW_S) if drive.active else period), time.monotonic())
                    if stop.wait(due - time.monotonic()):
                        break
                    if drive.active != asked:  # written between frames, by the thread that draws them
                        if drive.active:
                            releases.enter_context(key_events(sys.stdout.fileno()))
                        else:
                            releases.close()
                        asked = drive.active
                    live.update(picture(), refresh=True)
        finally:
            drive.stop()


def print_once(endpoint: str, swarm: str, security: dict | None = None, scene: Room | None = None) -> None:
    """One snapshot on stdout; exit 1 if no swarm answers (a status call waits at most ~1.5 s)."""
    with DashStore(endpoint, swarm, security=security, scene=scene) as store:
        store.connect()
        if not store.poll():
            raise fail(f"no swarm answering at {endpoint} (swarm {swarm})", code=1)
        time.sleep(ONCE_SETTLE_S)
        store.poll()
        snap = store.snapshot()
    console = Console(highlight=False, width=None if sys.stdout.isatty() else 120)
    height = natural_height(snap)
    console.print(render(snap, console.width, height, hint=""), height=height)


def register(app: typer.Typer) -> None:
    @app.command()
    @client_options
    def dash(
        once: Annotated[bool, typer.Option(help="Print one snapshot and exit (as when piped).")] = False,
        refresh: Annotated[float, typer.Option(help="Redraws per second.")] = 5.0,
        scene: Scene = None,
        *,
        at: SwarmAddress,
    ) -> None:
        """Watch a running swarm live: agents, joints, distance, bus rates, the room and a top view (q quits)."""
        try:
            if not (math.isfinite(refresh) and 0.5 <= refresh <= 60):
                raise ValueError(f"--refresh must be between 0.5 and 60 Hz, not {refresh}")
            security = at.security()
            room = None if scene is None else load_scene(scene)
        except ValueError as exc:
            raise fail(str(exc)) from None
        if once or not sys.stdout.isatty():
            print_once(at.connect, at.swarm, security, room)
        else:
            run_dashboard(at.connect, at.swarm, refresh, security=security, scene=room)
