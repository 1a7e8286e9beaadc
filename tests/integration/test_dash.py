"""`arph dash` against a real swarm: one-shot print, two live dashboards at once under real ptys, the
in-process entry point `arph up` will use, and a clear refusal when nothing answers."""

from __future__ import annotations

import contextlib
import fcntl
import os
import select
import struct
import subprocess
import sys
import termios
import threading
import time

import pytest

from arph.bus.session import free_port
from arph.cli.dashboard.live import run_dashboard

pytestmark = pytest.mark.integration
DASH = [sys.executable, "-m", "arph.cli.app", "dash"]


def test_dash_once_prints_the_running_swarm(swarm_factory):
    swarm = swarm_factory()
    done = subprocess.run(
        [*DASH, "--once", "--connect", swarm.endpoint, "--swarm", swarm.name],
        capture_output=True,
        text=True,
        timeout=20,
    )
    assert done.returncode == 0, done.stderr
    for joint in ("joint1", "joint2", "joint3", "joint4", "joint5"):
        assert joint in done.stdout
    assert "running" in done.stdout
    assert any(0x2801 <= ord(c) <= 0x28FF for c in done.stdout)  # the top view


def test_dash_once_without_a_swarm_exits_1_quickly():
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    t0 = time.monotonic()
    done = subprocess.run([*DASH, "--once", "--connect", endpoint], capture_output=True, text=True, timeout=20)
    assert done.returncode == 1
    assert f"no swarm answering at {endpoint}" in done.stderr
    assert time.monotonic() - t0 < 8  # interpreter start-up included


class Pty:
    """A dashboard on its own pseudo-terminal (controlling it, so ^C is a real SIGINT), 120x40."""

    def __init__(self, *args: str):
        self.master, slave = os.openpty()
        fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 40, 120, 0, 0))
        self.modes = termios.tcgetattr(slave)
        self.slave = slave

        def own_terminal() -> None:
            os.setsid()
            fcntl.ioctl(0, termios.TIOCSCTTY, 0)

        self.proc = subprocess.Popen([*DASH, *args], stdin=slave, stdout=slave, stderr=slave, preexec_fn=own_terminal)
        self.out = b""

    def read_for(self, seconds: float) -> None:
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            if select.select([self.master], [], [], 0.05)[0]:
                with contextlib.suppress(OSError):
                    self.out += os.read(self.master, 1 << 16)

    def read_until(self, needle: bytes, timeout: float) -> bool:
        deadline = time.monotonic() + timeout
        while needle not in self.out and time.monotonic() < deadline and self.proc.poll() is None:
            self.read_for(0.05)
        return needle in self.out

    def close(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()
        os.close(self.master)
        os.close(self.slave)


def test_two_live_dashboards_redraw_at_a_fixed_rate_and_quit_on_q_or_ctrl_c(swarm_factory):
    swarm = swarm_factory()
    args = ("--connect", swarm.endpoint, "--swarm", swarm.name, "--refresh", "5")
    dashes = [Pty(*args), Pty(*args)]
    try:
        for d in dashes:  # both up and showing the swarm (interpreter start-up may be slow on a busy machine)
            assert d.read_until(b"joint5", timeout=15), d.out[-2000:]
        marks = [len(d.out) for d in dashes]
        t0 = time.monotonic()
        while time.monotonic() - t0 < 2.0:
            for d in dashes:
                d.read_for(0.05)
        for d, mark in zip(dashes, marks, strict=True):
            frames = d.out[mark:].count(b"\x1b[H")  # each redraw homes the cursor of the alternate screen
            assert 3 <= frames <= 14, frames  # ~5 Hz for 2 s (10), never once per message (~700 messages/s here)
        for d, key in zip(dashes, (b"q", b"\x03"), strict=True):
            os.write(d.master, key)
        for d in dashes:  # keep draining the terminal: a full pty would block the dashboard's last frames
            deadline = time.monotonic() + 15
            while d.proc.poll() is None and time.monotonic() < deadline:
                for other in dashes:
                    other.read_for(0.05)
            assert d.proc.wait(1) == 0
            assert b"running" in d.out
            assert termios.tcgetattr(d.slave) == d.modes  # cbreak undone: the terminal is as it was
    finally:
        for d in dashes:
            d.close()


def test_run_dashboard_returns_when_stop_is_set(swarm_factory):
    """The entry point for `arph up`: the caller owns the swarm and ends the dashboard with an event."""
    swarm = swarm_factory()
    stop = threading.Event()
    threading.Timer(1.0, stop.set).start()
    t0 = time.monotonic()
    run_dashboard(swarm.endpoint, swarm.name, refresh=10.0, stop=stop)
    assert time.monotonic() - t0 < 3.0  # a status call in flight finishes, the session closes
    assert not [t for t in threading.enumerate() if t.name in ("dash-store", "dash-keys")]


def test_a_closed_store_leaves_none_of_its_threads_running():
    """zenoh runs each subscriber's callback on a thread of its own, a daemon when the store's daemon thread
    subscribed: one still alive when the interpreter finalizes dies inside zenoh and aborts the process
    (SIGABRT at a dashboard's q). Closing the store must leave none behind, even with samples pouring in."""
    from arph.bus import keys
    from arph.bus.session import config, open_session
    from arph.cli.dashboard.store import DashStore

    endpoint, swarm = f"tcp/127.0.0.1:{free_port()}", "tclose"
    router = open_session(config("router", listen=[endpoint]))
    flood = threading.Event()

    def pour() -> None:
        pubs = [router.declare_publisher(key) for key in (keys.ee(swarm), keys.status(swarm, "x"))]
        while not flood.is_set():
            for pub in pubs:
                pub.put(b"not a message")  # dropped and counted by the store, after its callback ran

    pourer = threading.Thread(target=pour)
    pourer.start()
    try:
        for _ in range(10):  # a thread outliving the close is a race: give it a few chances
            before = set(threading.enumerate())
            store = DashStore(endpoint, swarm, period=0.1)
            store.start()
            deadline = time.monotonic() + 10
            while store.snapshot().dropped["dash"] < 100 and time.monotonic() < deadline:
                time.sleep(0.02)
            assert store.snapshot().dropped["dash"] >= 100  # subscribed, its callbacks busy
            store.close()
            assert [t.name for t in threading.enumerate() if t not in before] == []
    finally:
        flood.set()
        pourer.join()
        router.close()
