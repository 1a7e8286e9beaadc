"""Each defect of the red-team pass (issue 16) replayed against real processes: nothing a client sends
takes a process down, crash-loops it, stops the swarm, or leaves a goal answered and never applied.

A raw zenoh client session plays the hostile client; ``identity`` is every process's pid and restart
count, which must not change unless the test kills something on purpose."""

from __future__ import annotations

import contextlib
import subprocess
import sys
import time

import msgpack
import pytest

from arph.bench.hostile import identity
from arph.bus import keys
from arph.bus.client import SwarmError
from arph.bus.messages import VERSION, Command, Goal, Reply, Request, Status, decode, encode
from arph.bus.session import config, free_port, open_session
from arph.sim.robots import load_arm

from .conftest import Swarm

pytestmark = [pytest.mark.integration]
ARM = load_arm("planar5")


@contextlib.contextmanager
def client(swarm: Swarm):
    session = open_session(config("client", connect=[swarm.endpoint]))
    try:
        yield session
    finally:
        session.close()


def heartbeat_of(session, swarm: Swarm, name: str, timeout: float = 5.0) -> Status:
    """The next heartbeat of ``name``, as anyone on the bus sees it (pid and session id included)."""
    sub = session.declare_subscriber(keys.status(swarm.name, name))
    try:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            sample = sub.try_recv()
            if sample is not None:
                return decode(Status, sample.payload.to_bytes())
            time.sleep(0.01)
    finally:
        sub.undeclare()
    raise AssertionError(f"no heartbeat of {name}")


def forge(status: Status, **info) -> bytes:
    """That heartbeat again, its pid and session id kept, its telemetry poisoned."""
    fields = {"v": VERSION, "name": status.name, "role": status.role, "pid": status.pid, "tick": status.tick,
              "t": status.t, "state": "running", "zid": status.zid, "info": dict(status.info) | info}  # fmt: skip
    return msgpack.packb(fields)


@pytest.fixture(scope="class")
def planar():
    """One lockstep planar5 swarm for the checks that leave it as they found it."""
    swarm = Swarm("--mode", "model", "--lockstep")
    yield swarm
    swarm.close()


class TestOneSwarm:
    """Checks that leave the swarm as they found it share one (torn down after the last of them: an idle
    lockstep swarm still ticks as fast as it can)."""

    def test_an_absurd_finite_goal_is_refused_by_the_verb_and_dropped_on_the_bus(self, planar):
        before = identity(planar.status())
        with pytest.raises(SwarmError, match="beyond the 1000 m bound"):
            planar.call("goal", p=[1e308, -1e308])
        with pytest.raises(SwarmError, match="beyond the 1000 m bound"):
            planar.call("goal", p=[1e200, 0.0])
        with client(planar) as session:
            session.put(keys.goal(planar.name), encode(Goal(p=(1e308, -1e308))))
            session.put(keys.goal(planar.name), encode(Goal(p=(0.1, 0.2, 0.3))))  # a 3-D goal on a planar arm
            time.sleep(0.5)
        status = planar.status()
        assert identity(status) == before
        assert status["goal"] is None or max(map(abs, status["goal"])) <= 1.0
        assert status["dropped"]["simulator"] >= 2 and status["dropped"]["supervisor"] >= 2
        planar.reach([0.3, 0.5], timeout=30)

    @pytest.mark.parametrize("selector", ["arph/**", "arph/{s}/**", "arph/{s}/control/*", "arph/*/control/down"])
    def test_a_wildcard_query_runs_nothing(self, planar, selector):
        before = identity(planar.status())
        with client(planar) as session:
            replies = list(session.get(selector.format(s=planar.name), timeout=0.5))
            assert not [r for r in replies if r.ok is not None and "/control/" in str(r.ok.key_expr)]
        time.sleep(0.2)
        assert identity(planar.status()) == before  # down would have ended it, kill restarted one

    def test_a_verb_without_its_request_is_refused_and_every_query_gets_a_reply(self, planar):
        with client(planar) as session:
            for verb, payload in [("down", None), ("goal", None), ("status", b"\xc1"), ("goal", b"")]:
                replies = [r.ok for r in session.get(keys.control(planar.name, verb), payload=payload, timeout=1.0)]
                assert len(replies) == 1 and not decode(Reply, replies[0].payload.to_bytes()).ok
        planar.status()

    def test_commands_from_the_future_do_not_stop_the_lockstep_clock(self, planar):
        with client(planar) as session:
            for joint in ARM.joints:
                session.put(keys.cmd(planar.name, joint), encode(Command(dq=0.0, tick=2**63 - 1)))
            time.sleep(0.3)
        start = planar.status()["tick"]
        planar.reach([-0.2, 0.6], timeout=30)
        status = planar.status()
        assert status["tick"] > start and status["dropped"]["simulator"] >= len(ARM.joints)

    def test_a_status_reply_is_sent_whatever_the_heartbeats_carried(self, planar):
        """A forged agent heartbeat with a large telemetry map: not copied, and status still answers."""
        with client(planar) as session:
            real = heartbeat_of(session, planar, "joint3")
            big = {f"k{i}": "x" * 250 for i in range(200)}
            session.put(keys.status(planar.name, "joint3"), forge(real, **big))
            time.sleep(0.3)
        status = planar.status()
        assert not any(k.startswith("k") for k in planar.agent(status, "joint3")["info"])

    def test_a_forged_heartbeat_with_a_uint64_in_its_telemetry_does_not_break_status(self, planar):
        """Found by the 30-minute soak: an int beyond int64 in a heartbeat's telemetry was copied into the
        status reply, which could then not be sent.  The codec drops such a heartbeat."""
        with client(planar) as session:
            real = heartbeat_of(session, planar, "joint3")
            session.put(keys.status(planar.name, "joint3"), forge(real, step=2**64 - 1))
            time.sleep(0.2)
        status = planar.status()
        assert planar.agent(status, "joint3")["info"].get("step") != 2**64 - 1

    def test_a_second_swarm_of_the_same_name_on_one_router_is_refused(self, planar):
        up = subprocess.run(
            [sys.executable, "-m", "arph.cli.app", "up", "--headless", "--connect", planar.endpoint, "--swarm",
             planar.name, "--lockstep"],
            capture_output=True, text=True, timeout=60,
        )  # fmt: skip
        assert up.returncode == 1 and "already runs" in up.stderr and "Traceback" not in up.stderr
        assert planar.status()["swarm"] == planar.name

    def test_an_invalid_request_to_each_verb_gets_one_line(self, planar):
        with client(planar) as session:
            for verb in keys.VERBS:
                if verb in ("down", "status"):  # they take no arguments: nothing to refuse
                    continue
                payload = encode(Request(args={"agent": "x" * 200, "joint": "joint9", "p": "nope", "deg": "60"}))
                (reply,) = [r.ok for r in session.get(keys.control(planar.name, verb), payload=payload, timeout=1.0)]
                answer = decode(Reply, reply.payload.to_bytes())
                assert not answer.ok and answer.reason and "\n" not in answer.reason
        planar.status()


def test_a_forged_simulator_heartbeat_is_not_copied_nor_restored(swarm_factory):
    """The real pid and session id, copied off the bus, with poisoned telemetry: checked, dropped; the
    simulator killed afterwards resumes what it really was."""
    swarm = swarm_factory("--mode", "model", "--lockstep")
    swarm.reach([0.4, 0.4], timeout=30)
    with client(swarm) as session:
        real = heartbeat_of(session, swarm, "simulator")
        for poison in ({"goal_seq": "x"}, {"q": [0.1, 0.2]}, {"goal": [0.1, 0.2, 0.3]}, {"q": [1e308] * 5}):
            session.put(keys.status(swarm.name, "simulator"), forge(real, **poison))
        time.sleep(0.3)
    old = swarm.agent(swarm.status(), "simulator")["pid"]
    swarm.call("kill", agent="simulator")
    back = swarm.wait_until(
        lambda s: swarm.agent(s, "simulator")["pid"] != old and swarm.agent(s, "simulator")["state"] == "running"
        and s["distance"] is not None,
        15, "simulator back",
    )  # fmt: skip
    assert back["distance"] < 2e-3 and back["goal"] == pytest.approx([0.4, 0.4])
    assert back["agents"][0]["restarts"] == 1 and not back["alarms"]


def test_a_forged_heartbeat_takes_no_external_slot(swarm_factory):
    """A heartbeat in joint5's name (pid 1) from a session without joint5's token does not make the
    swarm think joint5 runs: the real `arph agent joint5` may still join."""
    swarm = swarm_factory("--mode", "model", "--lockstep", "--except", "joint5")
    with client(swarm) as session:
        fake = Status(name="joint5", role="agent", pid=1, tick=0, t=0.0, state="running", zid="f" * 32)
        for _ in range(5):
            session.put(keys.status(swarm.name, "joint5"), encode(fake))
            time.sleep(0.05)
    five = swarm.agent(swarm.status(), "joint5")
    assert five["state"] == "dead" and five["pid"] is None
    agent = subprocess.Popen(
        [sys.executable, "-m", "arph.cli.app", "agent", "joint5", "--connect", swarm.endpoint, "--swarm", swarm.name],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )  # fmt: skip
    try:
        swarm.wait_until(lambda s: swarm.agent(s, "joint5")["pid"] == agent.pid, 20, "the real joint5 joined")
    finally:
        agent.terminate()
        agent.wait(10)


def test_a_goal_set_while_the_simulator_is_frozen_is_applied_once_it_thaws(swarm_factory):
    swarm = swarm_factory("--mode", "model", "--lockstep")
    swarm.call("freeze", agent="simulator")
    swarm.call("goal", p=[-0.3, 0.4])
    time.sleep(1.5)  # past the simulator's lease: its session is gone, and the goal put with it
    swarm.call("thaw", agent="simulator")
    swarm.wait_until(lambda s: s["goal"] == pytest.approx([-0.3, 0.4]) and s["distance"] is not None
                     and s["distance"] < 1e-3, 30, "the goal applied after the thaw")  # fmt: skip


def test_a_goal_set_while_the_simulator_restarts_is_applied(swarm_factory):
    swarm = swarm_factory("--mode", "model", "--lockstep")
    old = swarm.agent(swarm.status(), "simulator")["pid"]
    swarm.call("kill", agent="simulator")
    swarm.call("goal", p=[0.2, -0.5])  # while it is dead or starting: nobody listens on goal
    swarm.wait_until(lambda s: swarm.agent(s, "simulator")["pid"] != old and s["goal"] == pytest.approx([0.2, -0.5])
                     and s["distance"] is not None and s["distance"] < 1e-3, 30, "goal applied")  # fmt: skip


def test_a_simulator_that_gave_up_is_an_alarm_refuses_goals_and_comes_back_with_restart(swarm_factory):
    swarm = swarm_factory("--mode", "model", "--lockstep")
    swarm.call("goal", p=[0.5, 0.3])
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:  # kill it each time it is back, until the crash-loop cap gives up
        sim = swarm.agent(swarm.status(), "simulator")
        if sim["detail"] == "gave-up":
            break
        if sim["state"] == "running":
            with contextlib.suppress(SwarmError):
                swarm.call("kill", agent="simulator")
        time.sleep(0.05)
    status = swarm.status()
    assert swarm.agent(status, "simulator")["detail"] == "gave-up"
    assert status["alarms"] and "arph restart simulator" in status["alarms"][0]
    assert status["ee"] is None and status["distance"] is None  # nothing shown of a dead simulator's world
    with pytest.raises(SwarmError, match="gave up"):
        swarm.call("goal", p=[0.1, 0.6])
    for verb in ("freeze", "thaw", "kill"):
        with pytest.raises(SwarmError, match="restart"):
            swarm.call(verb, agent="simulator")
    swarm.call("restart", agent="simulator")
    swarm.wait_until(lambda s: swarm.agent(s, "simulator")["state"] == "running" and not s["alarms"], 20, "back")
    swarm.reach([0.1, 0.6], timeout=30)


def test_cli_goal_beyond_the_bound_is_one_line():
    """No swarm needed: refused before any session opens."""
    port = free_port()
    out = subprocess.run(
        [sys.executable, "-m", "arph.cli.app", "goal", "1e308", "-1e308", "--connect", f"tcp/127.0.0.1:{port}"],
        capture_output=True, text=True, timeout=30,
    )  # fmt: skip
    assert out.returncode == 2 and out.stderr.count("\n") == 1 and "Traceback" not in out.stderr
    assert "bound" in out.stderr
