"""Two hosts on one machine for the multi-host test: network namespaces joined by a veth pair.

Created and removed by the test itself (root only); every process started inside one is
ours, ended by its pid. ``ip netns exec`` execs the command, so its pid is the process's.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import subprocess
import sys
import uuid
from pathlib import Path


def why_not() -> str | None:
    """Why namespaces cannot be made here, or None."""
    if os.geteuid() != 0:
        return "needs root to create network namespaces (ip netns add)"
    if shutil.which("ip") is None:
        return "needs iproute2's ip command"
    probe = f"arph-probe-{uuid.uuid4().hex[:6]}"
    made = subprocess.run(["ip", "netns", "add", probe], capture_output=True, text=True)
    if made.returncode != 0:
        return f"ip netns add failed: {made.stderr.strip()}"
    subprocess.run(["ip", "netns", "del", probe], capture_output=True)
    return None


def _ip(*args: str) -> None:
    subprocess.run(["ip", *args], check=True, capture_output=True, text=True)


class Host:
    """One namespace: an address on the veth link, and the processes started in it."""

    def __init__(self, ns: str, dev: str, address: str, logs: Path):
        self.ns, self.dev, self.address, self.logs = ns, dev, address, logs
        self.procs: list[subprocess.Popen] = []

    def endpoint(self, port: int = 7447) -> str:
        return f"tcp/{self.address}:{port}"

    def start(self, name: str, *arph_args: str) -> subprocess.Popen:
        """``arph ARGS`` in this namespace, its output in ``logs/name.log``."""
        log = (self.logs / f"{name}.log").open("wb")
        proc = subprocess.Popen(
            ["ip", "netns", "exec", self.ns, sys.executable, "-m", "arph.cli.app", *arph_args],
            stdin=subprocess.DEVNULL, stdout=log, stderr=subprocess.STDOUT,
        )  # fmt: skip
        self.procs.append(proc)
        return proc

    def run(self, *arph_args: str, timeout: float = 30) -> subprocess.CompletedProcess:
        """``arph ARGS`` in this namespace, to completion."""
        return subprocess.run(
            ["ip", "netns", "exec", self.ns, sys.executable, "-m", "arph.cli.app", *arph_args],
            capture_output=True, text=True, timeout=timeout,
        )  # fmt: skip

    def link(self, up: bool) -> None:
        _ip("-n", self.ns, "link", "set", self.dev, "up" if up else "down")

    def stop_all(self) -> None:
        for proc in self.procs:
            if proc.poll() is None:
                proc.send_signal(signal.SIGINT)
        for proc in self.procs:
            try:
                proc.wait(10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()


@contextlib.contextmanager
def two_hosts(logs: Path):
    """A robot and an operator namespace on one /24 of 10.x.y.0 (random, to keep parallel runs apart)."""
    tag = uuid.uuid4().hex[:6]
    net = f"10.{200 + int(tag[:2], 16) % 50}.{int(tag[2:4], 16)}"
    robot = Host(f"arph-{tag}-robot", f"vr{tag}", f"{net}.1", logs)
    operator = Host(f"arph-{tag}-op", f"vo{tag}", f"{net}.2", logs)
    try:
        for host in (robot, operator):
            _ip("netns", "add", host.ns)
            _ip("-n", host.ns, "link", "set", "lo", "up")
        _ip(
            "link",
            "add",
            robot.dev,
            "netns",
            robot.ns,
            "type",
            "veth",
            "peer",
            "name",
            operator.dev,
            "netns",
            operator.ns,
        )
        for host in (robot, operator):
            _ip("-n", host.ns, "addr", "add", f"{host.address}/24", "dev", host.dev)
            host.link(up=True)
        yield robot, operator
    finally:
        for host in (operator, robot):
            host.stop_all()
        for host in (robot, operator):
            subprocess.run(["ip", "netns", "del", host.ns], capture_output=True)
