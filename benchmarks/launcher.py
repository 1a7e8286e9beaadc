"""A local swarm for a benchmark or a test: ``arph up ARGS`` as its own OS process on a free loopback port,
under a unique swarm name, waited for until every process it started runs, and always taken down (SIGINT,
then SIGKILL of whatever it left), so that no run leaves processes behind.  ``wait_for`` is the one polling
loop every waiter here shares.
"""

from __future__ import annotations

import contextlib
import signal
import subprocess
import sys
import time
import uuid
from collections.abc import Callable
from typing import Any, TypeVar

import numpy as np
import psutil

from arph.bus.client import Client, SwarmError
from arph.bus.session import free_port

START_S = 60.0  # every process of a swarm running, on a loaded 2-core machine
T = TypeVar("T")


def wait_for(check: Callable[[], T | None], timeout: float, what: str, period: float = 0.02,
             alive: Callable[[], str | None] | None = None) -> T:  # fmt: skip
    """What ``check()`` gives once it gives something (not None or False), within ``timeout`` s; a
    ``SwarmError`` (a query nobody answered yet) is a retry.  ``alive()`` says why waiting is pointless."""
    deadline = time.monotonic() + timeout
    last_error = ""
    while True:
        if alive is not None and (gone := alive()):
            raise RuntimeError(f"{gone} while waiting for {what}")
        try:
            found = check()
            if found is not None and found is not False:
                return found
        except SwarmError as exc:
            last_error = f" ({exc})"
        if time.monotonic() >= deadline:
            raise TimeoutError(f"no {what} within {timeout:g} s{last_error}")
        time.sleep(period)


class LocalSwarm:
    """``arph up ARGS`` on loopback: ``with LocalSwarm("--lockstep") as swarm: swarm.reach(goal)``."""

    def __init__(self, *args: str, endpoint: str | None = None, log: bool = False, timeout: float = START_S):
        self.endpoint = endpoint or f"tcp/127.0.0.1:{free_port()}"
        self.name = f"t{uuid.uuid4().hex[:8]}"
        where = [] if endpoint else ["--listen", self.endpoint]
        self.argv = [sys.executable, "-m", "arph.cli.app", "up", "--headless", *where, "--swarm", self.name, *args]
        self.log, self.timeout = log, timeout
        self.proc: subprocess.Popen | None = None
        self._client: Client | None = None

    def __enter__(self) -> LocalSwarm:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()

    def start(self) -> LocalSwarm:
        return self.launch().ready()

    def launch(self) -> LocalSwarm:
        """Start ``arph up`` without waiting for it: several swarms start at once, then ``ready`` each."""
        out = None if self.log else subprocess.DEVNULL
        self.proc = subprocess.Popen(self.argv, stdin=subprocess.DEVNULL, stdout=out, stderr=out)
        return self

    def ready(self) -> LocalSwarm:
        """Wait until every process it started runs (a start that failed leaves no swarm behind)."""
        try:
            self.wait_until(lambda s: all(a["state"] == "running" for a in s["agents"] if a.get("managed", True)),
                            self.timeout, "every process it started running")  # fmt: skip
        except BaseException:  # no swarm left behind by a start that failed
            self.close()
            raise
        return self

    # --- asking it ---------------------------------------------------------------------------------------------

    def client(self) -> Client:
        """One client session to it, kept for every call (opened at the first)."""
        if self._client is None:
            self._client = Client(self.endpoint, self.name)
        return self._client

    def call(self, verb: str, **args: Any) -> dict:
        return self.client().call(verb, args)

    def status(self) -> dict:
        return self.call("status")

    def gone(self) -> str | None:
        if self.proc is not None and self.proc.poll() is not None:
            return f"arph up exited with {self.proc.returncode}"
        return None

    def wait_until(self, predicate: Callable[[dict], bool], timeout: float, what: str, period: float = 0.02) -> dict:
        """The first status for which ``predicate`` holds."""
        return wait_for(lambda: (s := self._status_or_none()) is not None and predicate(s) and s, timeout, what,
                        period, self.gone)  # fmt: skip

    def _status_or_none(self) -> dict | None:
        try:
            return self.status()
        except SwarmError:
            self._drop_client()  # a session refused or gone (the router not up yet): a fresh one next time
            return None

    def lock(self, angles: dict[str, float], timeout: float = 30.0) -> dict:
        """Lock each joint of ``angles`` (name -> radians) through the ``break`` verb and wait until every one
        is at its angle (the simulator drives a locked joint there at its speed)."""
        for name, angle in angles.items():
            self.call("break", joint=name, kind="locked", deg=float(np.degrees(angle)))
        joints = self.status()["joints"] if angles else []
        index = {name: joints.index(name) for name in angles}
        return self.wait_until(lambda s: all(abs(s["q"][index[n]] - a) < 1e-6 for n, a in angles.items()), timeout,
                               "the locked joints at their angles")  # fmt: skip

    def reach(self, goal, timeout: float = 90.0, tolerance: float = 1e-3, angle_tolerance_deg: float = 1.0) -> dict:
        """Set ``goal`` and wait until the end effector is within ``tolerance`` of it (a pose goal, 7 numbers:
        and within ``angle_tolerance_deg`` of its orientation)."""
        p, quat = [float(v) for v in goal[: 3 if len(goal) == 7 else len(goal)]], [float(v) for v in goal[3:7]]
        self.call("goal", p=p, **({"quat": quat} if len(goal) == 7 else {}))

        def there(s: dict) -> bool:
            turned = not quat or (s.get("angle_deg") is not None and s["angle_deg"] < angle_tolerance_deg)
            return (s["goal"] is not None and np.allclose(s["goal"], p) and s["distance"] is not None
                    and s["distance"] < tolerance and turned)  # fmt: skip

        return self.wait_until(there, timeout, f"goal {list(goal)} reached")

    @staticmethod
    def agent(status: dict, name: str) -> dict:
        return next(a for a in status["agents"] if a["name"] == name)

    def descendants(self) -> list[psutil.Process]:
        """Every process it started (the supervisor's children, recursively)."""
        try:
            return psutil.Process(self.proc.pid).children(recursive=True)
        except (psutil.Error, AttributeError):
            return []

    def pids(self) -> list[int]:
        return [p.pid for p in self.descendants()]

    def processes(self) -> dict[str, psutil.Process]:
        """Its processes by role: ``supervisor`` (arph up, with the router), ``simulator``, one per agent."""
        out = {"supervisor": psutil.Process(self.proc.pid)}
        for child in out["supervisor"].children(recursive=True):
            with contextlib.suppress(psutil.Error):
                argv = child.cmdline()
                if "arph.sim.simulator" in argv:
                    out["simulator"] = child
                elif "arph.agents.host" in argv:
                    out[argv[argv.index("arph.agents.host") + 1]] = child
        return out

    # --- taking it down ------------------------------------------------------------------------------------------

    def _drop_client(self) -> None:
        if self._client is not None:
            with contextlib.suppress(Exception):
                self._client.close()
            self._client = None

    def close(self) -> None:
        """SIGINT, a bounded wait, then SIGKILL; then SIGKILL of whatever it started and left (only those)."""
        self._drop_client()
        if self.proc is None:
            return
        children = self.descendants()
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        for child in children:  # psutil checks it is still the same process, not a reused pid
            with contextlib.suppress(psutil.Error):
                child.kill()
