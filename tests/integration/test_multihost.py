"""The swarm split across two hosts (network namespaces), each with its own router, meshed.

Robot host: ``arph up --except joint4 --except joint5`` (router, simulator, supervisor,
joints 1-3). Operator host: ``arph router --connect <robot router>`` and ``arph agent
joint4``/``joint5`` on it. The goal is reached; the link is cut (veth down): the robot's
deadman stops the far joints, the operator side reports the loss; the link comes back:
the same processes resume, no restart, and the next goal is reached.
"""

from __future__ import annotations

import json
import time
import uuid

import numpy as np
import pytest

from .netns import two_hosts, why_not

pytestmark = [pytest.mark.integration, pytest.mark.slow]
REASON = why_not()
FAR = ("joint4", "joint5")


def status(host, endpoint: str, swarm: str) -> dict | None:
    done = host.run("status", "--json", "--connect", endpoint, "--swarm", swarm)
    return json.loads(done.stdout) if done.returncode == 0 else None


def wait_status(host, endpoint, swarm, predicate, timeout: float, what: str) -> dict:
    deadline, last = time.monotonic() + timeout, None
    while time.monotonic() < deadline:
        last = status(host, endpoint, swarm)
        if last is not None and predicate(last):
            return last
        time.sleep(0.1)
    raise AssertionError(f"timed out after {timeout} s waiting for {what}; last status: {last}")


def agents(s: dict) -> dict[str, dict]:
    return {a["name"]: a for a in s["agents"]}


def far_joined(s: dict) -> bool:
    a = agents(s)
    return all(a[j]["detail"] == "external" and a[j]["pid"] for j in FAR) and all(
        a[n]["state"] == "running" for n in a if n not in FAR
    )


def reached(goal):
    return lambda s: s["goal"] is not None and np.allclose(s["goal"], goal) and (s["distance"] or 1) < 1e-3


def read_trace(path) -> list[dict]:
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


def last_move(trace: list[dict], joint: str, after: float, until: float) -> float | None:
    """Receipt time of the last change of ``joint`` in (after, until], or None if it never moved."""
    rows = [r for r in trace if r["key"] == joint and r["recv"] <= until]
    moved = [b["recv"] for a, b in zip(rows, rows[1:], strict=False) if b["value"] != a["value"] and b["recv"] > after]
    return moved[-1] if moved else None


def first_move(trace: list[dict], joint: str, after: float) -> float | None:
    rows = [r for r in trace if r["key"] == joint]
    moved = [b["recv"] for a, b in zip(rows, rows[1:], strict=False) if b["value"] != a["value"] and a["recv"] > after]
    return moved[0] if moved else None


@pytest.mark.skipif(REASON is not None, reason=REASON or "")
def test_split_swarm_survives_a_cut_link(tmp_path):
    swarm = f"m{uuid.uuid4().hex[:6]}"
    with two_hosts(tmp_path) as (robot, operator):
        r_ep, o_ep = robot.endpoint(), operator.endpoint()
        robot.start("up", "up", "--headless", "--listen", r_ep, "--insecure", "--swarm", swarm,
                    *[arg for j in FAR for arg in ("--except", j)])  # fmt: skip
        operator.start("router", "router", "--listen", o_ep, "--connect", r_ep, "--insecure")
        wait_status(operator, o_ep, swarm, lambda s: True, 60, "the swarm seen through the operator's router")
        for j in FAR:
            operator.start(j, "agent", j, "--connect", o_ep, "--swarm", swarm)
        before = wait_status(robot, r_ep, swarm, far_joined, 60, "joint4 and joint5 joined from the operator host")
        pids = {a["name"]: a["pid"] for a in before["agents"]}

        # 1. The goal, set from the operator host, is reached with the agents split across hosts.
        goal_a = [0.3, 0.5]
        assert operator.run("goal", *map(str, goal_a), "--connect", o_ep, "--swarm", swarm).returncode == 0
        wait_status(robot, r_ep, swarm, reached(goal_a), 90, f"goal {goal_a}")

        # The extra latency of the operator's router hop (and the link): sample age on each side.
        hops = {}
        for name, host, ep in (("robot", robot, r_ep), ("operator", operator, o_ep)):
            out = tmp_path / f"lag-{name}.json"
            done = host.run("bench", "lag", "--seconds", "2", "--json", str(out), "--connect", ep, "--swarm", swarm)
            assert done.returncode == 0, done.stdout + done.stderr
            hops[name] = json.loads(out.read_text())
        extra = hops["operator"]["median_ms"] - hops["robot"]["median_ms"]
        print(f"sample age: robot router {hops['robot']['median_ms']:.2f} ms, "
              f"operator router {hops['operator']['median_ms']:.2f} ms (p99 {hops['operator']['p99_ms']:.2f}); "
              f"extra per hop {extra:.2f} ms")  # fmt: skip

        # 2. Cut the link while the far joints move toward a new goal.
        trace, far_trace = tmp_path / "robot-trace.jsonl", tmp_path / "operator-trace.jsonl"
        for host, ep, out in ((robot, r_ep, trace), (operator, o_ep, far_trace)):
            host.start(f"trace-{host.ns}", "bench", "lag", "--seconds", "0", "--trace", str(out), "--connect", ep,
                       "--swarm", swarm)  # fmt: skip
        time.sleep(2.5)  # the tracers are listening
        goal_b = [-0.5, 0.4]
        t_goal = time.time()
        assert operator.run("goal", *map(str, goal_b), "--connect", o_ep, "--swarm", swarm).returncode == 0
        time.sleep(0.05)
        t_cut = time.time()
        operator.link(up=False)
        wait_status(robot, r_ep, swarm, lambda s: all(agents(s)[j]["detail"] == "left" for j in FAR), 20,
                          "the robot side to see the far agents leave")  # fmt: skip
        t_left = time.time()
        lost = operator.run("status", "--connect", o_ep, "--swarm", swarm)
        assert lost.returncode == 1 and "no swarm" in lost.stderr + lost.stdout, lost
        time.sleep(2.0)

        # 3. The link comes back: the same processes resume, nobody restarted.
        t_up = time.time()
        operator.link(up=True)
        wait_status(robot, r_ep, swarm, far_joined, 20, "joint4 and joint5 back after the link")
        t_back = time.time()
        goal_c = [0.2, -0.6]
        assert operator.run("goal", *map(str, goal_c), "--connect", o_ep, "--swarm", swarm).returncode == 0
        done = wait_status(robot, r_ep, swarm, reached(goal_c), 90, f"goal {goal_c} after the link came back")
        assert {a["name"]: a["pid"] for a in done["agents"]} == pids
        assert all(a["restarts"] == 0 for a in done["agents"])

        rows = read_trace(trace)
        moving = [last_move(rows, j, t_goal, t_cut) for j in FAR]
        assert any(m is not None for m in moving), "premise: a far joint was moving when the link was cut"
        stops = [last_move(rows, j, t_cut, t_up) for j in FAR]
        stopped_after = max((s - t_cut for s in stops if s is not None), default=0.0)
        resumed = [first_move(rows, j, t_up) for j in FAR]
        assert any(r is not None for r in resumed), "the far joints move again once the link is back"
        moving_after = min(r - t_up for r in resumed if r is not None)
        back_rows = [r["recv"] for r in read_trace(far_trace) if r["recv"] > t_up]
        assert back_rows, "the operator's host receives the swarm's data again"
        data_back = back_rows[0] - t_up
        print(f"cut: far joints stopped {stopped_after * 1e3:.0f} ms after the cut, robot side saw them leave "
              f"{t_left - t_cut:.2f} s after; link back: data at the operator's host {data_back:.2f} s after, "
              f"far agents in status {t_back - t_up:.2f} s, far joints moving {moving_after:.2f} s (next goal set "
              "first)")  # fmt: skip
        assert stopped_after < 0.1, f"the deadman held the far joints only {stopped_after:.3f} s after the cut"
        for j in FAR:
            log = (tmp_path / f"{j}.log").read_text()
            assert "lost the simulator" in log and "ticks back after" in log, log
