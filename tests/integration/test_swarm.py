"""The swarm as real processes over real zenoh on loopback: goals, faults, kills, freezes, down."""

from __future__ import annotations

import os
import subprocess
import sys
import threading
import time

import numpy as np
import psutil
import pytest

from arph.bus import realtime
from arph.sim.robots import load_arm
from arph.sim.workspace import random_reachable_goals

pytestmark = pytest.mark.integration
ARM = load_arm("planar5")


def _loads_numpy(pid: int) -> bool:
    """Whether process ``pid`` has numpy's compiled core mapped: it imported numpy."""
    with open(f"/proc/{pid}/maps") as f:
        return "_multiarray_umath" in f.read()


def _goal(locked: dict[int, float], seed: int) -> np.ndarray:
    """A goal reachable with these joints locked, from random values of the others."""
    return random_reachable_goals(ARM, locked, 1, seed=seed)[0]


@pytest.mark.slow
@pytest.mark.parametrize("mode", ["model", "blind"])
def test_goal_break_kill_freeze_down(swarm_factory, mode):
    swarm = swarm_factory("--mode", mode, "--lockstep")
    s = swarm.reach(_goal({}, seed=1))
    # A planar arm's agents run their rule's scalar twin, without numpy (the simulator has it: the check sees it).
    assert not any(_loads_numpy(swarm.agent(s, j)["pid"]) for j in ARM.joints)
    assert _loads_numpy(swarm.processes()["simulator"].pid)

    # Break joint2 at 60 deg: it goes there and stays, and a goal reachable without it is reached.
    swarm.call("break", joint="joint2", kind="locked", deg=60.0)
    s = swarm.reach(_goal({1: np.radians(60)}, seed=2))
    assert s["q"][1] == pytest.approx(np.radians(60), abs=1e-12)
    assert s["faults"]["joint2"]["kind"] == "locked"

    # kill -9 an agent: detected, restarted, running again.
    old = swarm.agent(s, "joint3")["pid"]
    t0 = time.monotonic()
    swarm.call("kill", agent="joint3")
    swarm.wait_until(lambda st: swarm.agent(st, "joint3")["state"] != "running", 2, "kill detected", period=0.005)
    detected = time.monotonic() - t0
    s = swarm.wait_until(
        lambda st: swarm.agent(st, "joint3")["state"] == "running" and swarm.agent(st, "joint3")["pid"] != old,
        10, "joint3 back", period=0.01,
    )  # fmt: skip
    back = time.monotonic() - t0
    assert swarm.agent(s, "joint3")["restarts"] == 1 and not _loads_numpy(swarm.agent(s, "joint3")["pid"])
    assert not psutil.pid_exists(old) or psutil.Process(old).status() == psutil.STATUS_ZOMBIE
    print(f"\n[{mode}] kill -9 detected in {detected * 1000:.0f} ms, back in {back * 1000:.0f} ms")

    # Freeze joint4: reported frozen, the simulator keeps ticking, a goal without joint4 is reached.
    q4 = s["q"][3]
    t0 = time.monotonic()
    swarm.call("freeze", agent="joint4")
    s = swarm.wait_until(lambda st: swarm.agent(st, "joint4")["state"] == "frozen", 5, "freeze reported")
    tick = s["tick"]
    s = swarm.reach(_goal({1: np.radians(60), 3: q4}, seed=3))
    assert s["tick"] > tick
    assert s["q"][3] == pytest.approx(q4, abs=1e-9)  # deadman: a silent agent's joint does not move
    swarm.call("thaw", agent="joint4")
    swarm.wait_until(lambda st: swarm.agent(st, "joint4")["state"] == "running", 5, "thawed")

    # Down: every process ends, none is left behind.
    pids = swarm.pids()
    assert len(pids) == 6
    swarm.call("down")
    assert swarm.proc.wait(10) == 0
    time.sleep(0.2)
    assert not [p for p in pids if psutil.pid_exists(p) and psutil.Process(p).status() != psutil.STATUS_ZOMBIE]


@pytest.mark.slow
def test_real_time_frozen_agent_does_not_slow_the_simulator(swarm_factory):
    swarm = swarm_factory("--mode", "model", "--rate", "100")
    swarm.reach(_goal({}, seed=4))
    time.sleep(1.0)
    before = swarm.status()["rate_hz"]
    swarm.call("freeze", agent="joint5")
    swarm.wait_until(lambda st: swarm.agent(st, "joint5")["state"] == "frozen", 5, "freeze reported")
    time.sleep(1.2)
    after = swarm.status()["rate_hz"]
    print(f"\nsimulator rate {before} Hz normal, {after} Hz with joint5 frozen")
    assert after == pytest.approx(before, rel=0.10)


def _fifo_granted() -> bool:
    """Whether this system grants SCHED_FIFO, asked on a thread of its own (the test's threads stay as they are)."""
    seen: list[bool] = []
    worker = threading.Thread(target=lambda: seen.append(realtime.request(1, "test")))
    worker.start()
    worker.join()
    return seen[0]


def test_rt_priority_runs_the_loop_processes_real_time(swarm_factory):
    """``arph up --rt-priority``: the simulator and the agents under SCHED_FIFO, the router's zenoh threads too,
    the supervisor's own loop not; the lockstep swarm (the tightest loop) still reaches its goal."""
    if not hasattr(os, "sched_getscheduler") or not _fifo_granted():
        pytest.skip("SCHED_FIFO is not granted here")
    swarm = swarm_factory("--mode", "model", "--lockstep", "--rt-priority", "5")
    swarm.reach(_goal({}, seed=6))
    loop = swarm.pids()
    assert len(loop) == 1 + ARM.n and all(realtime.is_fifo(pid) for pid in loop)
    assert os.sched_getparam(loop[0]).sched_priority == 5
    router = [int(t) for t in os.listdir(f"/proc/{swarm.proc.pid}/task")]
    assert not realtime.is_fifo(swarm.proc.pid)  # the supervisor's main thread
    assert any(realtime.is_fifo(tid) for tid in router)  # its zenoh threads


def test_no_swarm_clear_message_nonzero_fast():
    started = time.monotonic()
    done = subprocess.run(
        [sys.executable, "-m", "arph.cli.app", "status", "--connect", "tcp/127.0.0.1:1"],
        capture_output=True, text=True, timeout=10,
    )  # fmt: skip
    assert done.returncode != 0
    assert "no swarm answering at tcp/127.0.0.1:1" in done.stderr
    assert "Traceback" not in done.stderr
    print(f"\nno-swarm answer in {time.monotonic() - started:.2f} s (process start included)")


def test_wrong_swarm_name_and_bad_names(swarm_factory):
    swarm = swarm_factory("--mode", "model")
    from arph.bus.client import SwarmError, call

    with pytest.raises(SwarmError, match="no swarm 'other' answering"):
        call("status", {}, swarm.endpoint, "other")
    with pytest.raises(SwarmError, match="valid: joint1, joint2, joint3, joint4, joint5"):
        swarm.call("break", joint="joint7", kind="locked", deg=10.0)
    with pytest.raises(SwarmError, match="valid: simulator, joint1"):
        swarm.call("freeze", agent="elbow")
    with pytest.raises(SwarmError, match="valid: locked, noisy, encoder"):
        swarm.call("break", joint="joint1", kind="melted")
    with pytest.raises(SwarmError, match="outside its limits"):
        swarm.call("break", joint="joint1", kind="locked", deg=400.0)
    data = swarm.call("goal", p=[3.0, 0.0])
    assert data["beyond_m"] == pytest.approx(2.0)


def test_malformed_messages_are_dropped_and_counted(swarm_factory):
    swarm = swarm_factory("--mode", "model")
    from arph.bus import keys
    from arph.bus.session import config, open_session

    junk = [
        b"",
        b"\xc1",
        b"not msgpack at all",
        b"\x81\xa1v\x02",
        b"\x84\xa1v\x01\xa1q\xcb\x7f\xf8\x00\x00\x00\x00\x00\x00\xa4tick\x00\xa1t\x00",
    ]
    session = open_session(config("client", connect=[swarm.endpoint]))
    try:
        for key in (keys.cmd(swarm.name, "joint1"), keys.blackboard(swarm.name, "joint2"), keys.goal(swarm.name),
                    keys.ee(swarm.name), keys.state(swarm.name), keys.fault(swarm.name, "joint3"),
                    keys.status(swarm.name, "joint4")):  # fmt: skip
            for payload in junk:
                session.put(key, payload)
    finally:
        session.close()
    s = swarm.wait_until(
        lambda st: st["dropped"]["simulator"] > 0 and st["dropped"]["joint1"] > 0,
        5,
        "drops counted by simulator and agent",
    )
    assert all(a["state"] == "running" for a in s["agents"])
    assert s["dropped"]["simulator"] > 0 and s["dropped"]["joint1"] > 0
    swarm.reach(_goal({}, seed=5))
