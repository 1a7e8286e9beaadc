"""A real swarm for a test: ``arph up`` as its own OS process on a free loopback port."""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import time
import uuid

import numpy as np
import psutil
import pytest

from arph.bus.client import SwarmError, call
from arph.bus.session import free_port


class Swarm:
    """``arph up ARGS``; with ``endpoint``, the swarm joins (``--connect``) and is asked there instead."""

    def __init__(self, *args: str, endpoint: str | None = None):
        self.endpoint = endpoint or f"tcp/127.0.0.1:{free_port()}"
        self.name = f"t{uuid.uuid4().hex[:8]}"
        where = [] if endpoint else ["--listen", self.endpoint]
        argv = [sys.executable, "-m", "arph.cli.app", "up", "--headless", *where, "--swarm", self.name, *args]
        out = None if os.environ.get("ARPH_TEST_LOG") else subprocess.DEVNULL  # ARPH_TEST_LOG=1 shows the swarm's log
        self.proc = subprocess.Popen(argv, stdout=out, stderr=out)
        try:
            self.wait_until(
                lambda s: all(a["state"] == "running" for a in s["agents"] if a.get("managed", True)),
                timeout=30, what="every process it started running",
            )  # fmt: skip
        except BaseException:  # no swarm left behind by a start that failed
            self.close()
            raise

    def call(self, verb: str, **args) -> dict:
        return call(verb, args, self.endpoint, self.name)

    def status(self) -> dict:
        return self.call("status")

    def wait_until(self, predicate, timeout: float, what: str, period: float = 0.02) -> dict:
        deadline = time.monotonic() + timeout
        last = None
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                raise AssertionError(f"arph up exited with {self.proc.returncode} while waiting for {what}")
            try:
                last = self.status()
                if predicate(last):
                    return last
            except SwarmError:
                pass
            time.sleep(period)
        raise AssertionError(f"timed out after {timeout} s waiting for {what}; last status: {last}")

    def reach(self, goal, timeout: float = 90.0, tolerance: float = 1e-3) -> dict:
        self.call("goal", p=[float(v) for v in goal])
        return self.wait_until(
            lambda s: s["goal"] is not None and np.allclose(s["goal"], goal) and s["distance"] is not None
            and s["distance"] < tolerance,
            timeout, f"goal {goal} reached",
        )  # fmt: skip

    def agent(self, status: dict, name: str) -> dict:
        return next(a for a in status["agents"] if a["name"] == name)

    def pids(self) -> list[int]:
        try:
            return [c.pid for c in psutil.Process(self.proc.pid).children(recursive=True)]
        except psutil.Error:
            return []

    def close(self) -> None:
        children = self.pids()
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        for pid in children:  # only processes this test started
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, signal.SIGKILL)


@pytest.fixture
def swarm_factory():
    made: list[Swarm] = []

    def make(*args: str) -> Swarm:
        s = Swarm(*args)
        made.append(s)
        return s

    yield make
    for s in made:
        s.close()
