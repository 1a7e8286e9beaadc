"""A swarm on a router mesh, on loopback: deploy/'s robot and operator routers (``arph router
--config``), the swarm joining the robot's, ``arph agent joint5`` on the operator's; every
command goes through the mesh. The same set-up across namespaces: ``test_multihost.py``."""

from __future__ import annotations

import contextlib
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
from typer.testing import CliRunner

from arph.bus.session import free_port
from arph.cli.app import app

from .conftest import Swarm

pytestmark = pytest.mark.integration
ZENOHD = Path(__file__).parents[2] / "deploy" / "zenohd"
runner = CliRunner()


def arph(*args: str, log: Path) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "arph.cli.app", *args], stdin=subprocess.DEVNULL,
                            stdout=log.open("wb"), stderr=subprocess.STDOUT)  # fmt: skip


def _accepts(host: str, port: int) -> bool:
    try:
        with socket.create_connection((host, port), timeout=0.2):
            return True
    except OSError:
        return False


@pytest.fixture
def mesh(tmp_path):
    robot, operator = f"tcp/127.0.0.1:{free_port()}", f"tcp/127.0.0.1:{free_port()}"
    procs = [arph("router", "--config", str(ZENOHD / "robot.json5"), "--listen", robot, log=tmp_path / "r.log"),
             arph("router", "--config", str(ZENOHD / "operator.json5"), "--listen", operator, "--connect", robot,
                  log=tmp_path / "o.log")]  # fmt: skip
    try:
        for ep in (robot, operator):  # listening before anything dials them
            host, port = ep.removeprefix("tcp/").split(":")
            deadline = time.monotonic() + 20
            while not _accepts(host, int(port)):
                assert time.monotonic() < deadline, f"no router listening at {ep}"
                time.sleep(0.05)
        yield robot, operator, procs
    finally:
        for proc in procs:
            proc.send_signal(signal.SIGINT)
        for proc in procs:
            with contextlib.suppress(subprocess.TimeoutExpired):
                proc.wait(10)
            if proc.poll() is None:
                proc.kill()
                proc.wait()


def test_agent_on_the_far_router_joins_and_leaves(mesh, tmp_path):
    robot, operator, procs = mesh
    swarm = Swarm("--connect", robot, "--lockstep", "--except", "joint5", endpoint=operator)
    try:
        status = swarm.status()
        far = swarm.agent(status, "joint5")
        assert (far["state"], far["detail"], far["managed"], far["pid"]) == ("dead", "absent", False, None)
        dup = runner.invoke(app, ["agent", "joint2", "--connect", operator, "--swarm", swarm.name])
        assert dup.exit_code != 0 and "joint2 runs under its supervisor" in dup.output
        wrong = runner.invoke(app, ["agent", "joint7", "--connect", operator, "--swarm", swarm.name])
        assert wrong.exit_code != 0 and "valid: joint1, joint2, joint3, joint4, joint5" in wrong.output

        agent = arph("agent", "joint5", "--connect", operator, "--swarm", swarm.name, log=tmp_path / "a.log")
        procs.append(agent)
        joined = swarm.wait_until(  # its liveliness token says it is there, its first heartbeat who it is
            lambda s: swarm.agent(s, "joint5")["detail"] == "external" and swarm.agent(s, "joint5")["pid"], 30, "joint5"
        )
        assert swarm.agent(joined, "joint5")["pid"] == agent.pid
        again = runner.invoke(app, ["agent", "joint5", "--connect", operator, "--swarm", swarm.name])
        assert again.exit_code != 0 and "joint5 runs already (external)" in again.output
        refused = runner.invoke(app, ["freeze", "joint5", "--connect", operator, "--swarm", swarm.name])
        assert refused.exit_code == 1 and "runs outside this supervisor" in refused.output

        # Lockstep waits for the far agent too: its commands reach the simulator through both routers.
        swarm.call("break", joint="joint1", kind="locked", deg=30.0)
        status = swarm.reach([0.2, 0.6])
        assert abs(status["q"][4]) > 1e-3  # joint5, commanded from the far router, moved

        agent.send_signal(signal.SIGINT)
        agent.wait(10)
        status = swarm.wait_until(lambda s: swarm.agent(s, "joint5")["detail"] == "left", 10, "joint5 left")
        assert swarm.agent(status, "joint5")["restarts"] == 0  # not ours to restart
        assert "joint5: stopped" in (tmp_path / "a.log").read_text()
    finally:
        swarm.close()
