"""Process faults on a real swarm: the simulator killed, an agent crash-looping, a short chaos run."""

from __future__ import annotations

import json
import subprocess
import sys
import time

import numpy as np
import pytest

from arph.sim.robots import load_arm
from arph.sim.workspace import random_reachable_goals

pytestmark = [pytest.mark.integration, pytest.mark.slow]
ARM = load_arm("planar5")


def test_killed_simulator_comes_back_with_its_state(swarm_factory):
    swarm = swarm_factory("--mode", "model", "--lockstep")
    swarm.call("break", joint="joint2", kind="locked", deg=60.0)
    goal = random_reachable_goals(ARM, {1: np.radians(60)}, 1, seed=8)[0]
    before = swarm.reach(goal)
    old = swarm.agent(before, "simulator")["pid"]
    t0 = time.monotonic()
    swarm.call("kill", agent="simulator")
    after = swarm.wait_until(
        lambda s: swarm.agent(s, "simulator")["pid"] != old and swarm.agent(s, "simulator")["state"] == "running"
        and s["tick"] > before["tick"],
        10, "simulator back",
    )  # fmt: skip
    back = time.monotonic() - t0
    print(f"\nsimulator killed: back in {back * 1000:.0f} ms")
    # Nothing lost: joint values, the fault and the goal are where they were.
    np.testing.assert_allclose(after["q"], before["q"], atol=2e-3)
    assert after["q"][1] == pytest.approx(np.radians(60), abs=1e-12)
    assert after["faults"]["joint2"]["kind"] == "locked"
    assert after["goal"] == pytest.approx(list(goal))
    assert after["distance"] < 2e-3
    swarm.reach(random_reachable_goals(ARM, {1: np.radians(60)}, 1, seed=9)[0])


def test_crash_looping_agent_is_given_up_and_the_rest_keeps_working(swarm_factory):
    swarm = swarm_factory("--mode", "model", "--lockstep")
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:  # kill -9 it each time it is back, until the supervisor gives up
        agent = swarm.agent(swarm.status(), "joint5")
        if agent["detail"] == "gave-up":
            break
        if agent["state"] == "running":
            swarm.call("kill", agent="joint5")
        time.sleep(0.05)
    s = swarm.wait_until(lambda st: swarm.agent(st, "joint5")["detail"] == "gave-up", 5, "gave up")
    assert swarm.agent(s, "joint5")["state"] == "dead"
    assert 1 <= swarm.agent(s, "joint5")["restarts"] <= 5
    q5 = s["q"][4]
    swarm.reach(random_reachable_goals(ARM, {4: q5}, 1, seed=10)[0])


def test_short_chaos_run(swarm_factory, tmp_path):
    swarm = swarm_factory("--mode", "model", "--lockstep")
    out = tmp_path / "chaos.json"
    done = subprocess.run(
        [sys.executable, "-m", "arph.cli.app", "chaos", "--duration", "25s", "--seed", "3", "--period", "0.7",
         "--connect", swarm.endpoint, "--swarm", swarm.name, "--json", str(out)],
        capture_output=True, text=True, timeout=180,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    report = json.loads(out.read_text())
    print("\nchaos:", {k: report[k] for k in ("goals_set", "goals_reached", "goals_missed", "faults_injected",
                                             "worst_kill_detection_s", "worst_kill_recovery_s", "deadlocks")})  # fmt: skip
    assert report["goals_set"] >= 3
    assert report["goals_missed"] == []
    assert report["deadlocks"] == 0 and report["errors"] == []
    assert swarm.proc.poll() is None  # the supervisor survived


def test_hung_agent_is_detected_killed_and_restarted(swarm_factory):
    """Heartbeat silent, process alive and not stopped: hung; after 2 s the policy kills and restarts it."""
    swarm = swarm_factory("--mode", "model", "--lockstep")
    old = swarm.agent(swarm.status(), "joint3")["pid"]
    t0 = time.monotonic()
    swarm.call("hang", agent="joint3")
    swarm.wait_until(lambda s: swarm.agent(s, "joint3")["detail"] == "hung", 5, "hung reported")
    detected = time.monotonic() - t0
    s = swarm.wait_until(
        lambda st: swarm.agent(st, "joint3")["pid"] != old and swarm.agent(st, "joint3")["state"] == "running",
        10, "restarted after the hang",
    )  # fmt: skip
    print(f"\nhung agent: detected in {detected:.2f} s, running again after {time.monotonic() - t0:.2f} s")
    assert swarm.agent(s, "joint3")["restarts"] == 1
    swarm.reach(random_reachable_goals(ARM, {}, 1, seed=12)[0])
