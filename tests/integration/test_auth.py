"""`arph up --auth` on real processes: the router admits only known users and itself drops what a role may not write.

The checks that matter are made against the router, not the CLI: a viewer's raw zenoh put on
``goal`` or ``cmd/<joint>``, and an operator's on the swarm's own telemetry or its liveliness token,
must never reach anyone, while an operator's goal does; an agent-role user runs a joint from outside.
"""

from __future__ import annotations

import contextlib
import os
import queue
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import psutil
import pytest
from typer.testing import CliRunner

from arph.bus import keys
from arph.bus.client import SwarmError, call
from arph.bus.messages import Blackboard, Command, EePose, Goal, State, Status, encode
from arph.bus.session import config, open_session
from arph.cli.app import app

from .conftest import Swarm

pytestmark = pytest.mark.integration
OPERATOR = ("op", "op-secret")
VIEWER = ("view", "view-secret")
AGENT = ("far", "far-secret")
runner = CliRunner()


class AuthSwarm(Swarm):
    """A swarm run with ``--auth``; the fixture's own calls (waiting, status) go as the operator."""

    def __init__(self, *args: str):
        try:
            super().__init__(*args)
        except BaseException:  # never came up: end what it started, which no fixture will close
            self.close()
            raise

    def call(self, verb: str, **args) -> dict:
        return self.call_as(OPERATOR, verb, **args)

    def call_as(self, who: tuple[str, str], verb: str, **args) -> dict:
        return call(verb, args, self.endpoint, self.name, user=who[0], password=who[1])

    def session(self, who: tuple[str, str]):
        return open_session(config("client", connect=[self.endpoint], user=who[0], password=who[1]))


def _start(folder: Path, *args: str) -> AuthSwarm:
    users = folder / "users.txt"
    roles = [(OPERATOR, "operator"), (VIEWER, "viewer"), (AGENT, "agent")]
    users.write_text("# test users\n" + "".join(f"{':'.join(who)}:{role}\n" for who, role in roles))
    return AuthSwarm("--auth", str(users), "--lockstep", *args)


@pytest.fixture(scope="module")
def swarm(tmp_path_factory):
    s = _start(tmp_path_factory.mktemp("auth"))
    try:
        yield s
    finally:
        s.close()


def test_operator_commands_viewer_reads(swarm):
    swarm.call("goal", p=[0.3, 0.4])
    assert swarm.call("break", joint="joint2", kind="locked", deg=10.0)["joint"] == "joint2"
    status = swarm.call_as(VIEWER, "status")
    assert status["goal"] == [0.3, 0.4] and status["faults"]["joint2"]["kind"] == "locked"
    pid = swarm.agent(status, "joint3")["pid"]

    for verb, args in [("goal", {"p": [0.1, 0.6]}), ("break", {"joint": "joint1"}), ("kill", {"agent": "joint3"}),
                       ("repair", {"joint": "joint2"}), ("down", {})]:  # fmt: skip
        t0 = time.monotonic()
        with pytest.raises(SwarmError, match=f"user 'view' may not use '{verb}'"):
            swarm.call_as(VIEWER, verb, **args)
        assert time.monotonic() - t0 < 2.0

    time.sleep(0.2)
    status = swarm.call_as(VIEWER, "status")  # none of it happened
    assert status["goal"] == [0.3, 0.4] and list(status["faults"]) == ["joint2"]
    assert swarm.agent(status, "joint3")["pid"] == pid and swarm.agent(status, "joint3")["restarts"] == 0
    assert swarm.call("repair", joint="joint2")["joint"] == "joint2"


def test_cli_takes_credentials_from_env_and_flags(swarm):
    where = ["--connect", swarm.endpoint, "--swarm", swarm.name]
    viewer = {"ARPH_USER": VIEWER[0], "ARPH_PASSWORD": VIEWER[1]}
    result = runner.invoke(app, ["status", "--json", *where], env=viewer)
    assert result.exit_code == 0, result.output
    result = runner.invoke(app, ["kill", "joint3", *where], env=viewer)
    assert result.exit_code == 1 and "may not use 'kill'" in result.output
    result = runner.invoke(app, ["status", "--json", *where, "--user", OPERATOR[0], "--password", OPERATOR[1]],
                           env={"ARPH_USER": None, "ARPH_PASSWORD": None})  # fmt: skip
    assert result.exit_code == 0, result.output


@pytest.mark.parametrize("who", [None, ("view", "wrong"), ("op", VIEWER[1]), ("mallory", "x")], ids=str)
def test_wrong_or_no_credentials_cannot_connect(swarm, who):
    creds = {} if who is None else {"user": who[0], "password": who[1]}
    with pytest.raises(Exception, match="Unable to connect"):
        open_session(config("client", connect=[swarm.endpoint], **creds)).close()
    args = ["status", "--connect", swarm.endpoint, "--swarm", swarm.name]
    env = {"ARPH_USER": None, "ARPH_PASSWORD": None} if who is None else {"ARPH_USER": who[0], "ARPH_PASSWORD": who[1]}
    t0 = time.monotonic()
    result = runner.invoke(app, args, env=env)
    assert time.monotonic() - t0 < 2.0
    assert result.exit_code == 1 and "authentication failed at" in result.output, result.output


@contextlib.contextmanager
def _listening(swarm: AuthSwarm, writer: tuple[str, str], listener: tuple[str, str], keys_: list[str]):
    """Sessions of ``writer`` and ``listener``, and the queue of (key, payload) the listener's subscribers on
    ``keys_`` get."""
    got: queue.SimpleQueue = queue.SimpleQueue()
    with contextlib.ExitStack() as stack:
        out, watch = swarm.session(writer), swarm.session(listener)
        stack.callback(out.close)
        stack.callback(watch.close)
        for key in keys_:
            watch.declare_subscriber(key, lambda sample: got.put((str(sample.key_expr), sample.payload.to_bytes())))
        time.sleep(0.3)  # let the router learn the subscriptions
        yield out, watch, got


def test_router_drops_a_viewers_raw_puts(swarm):
    """Subscribe as operator; the viewer's puts never arrive, the operator's do."""
    s = swarm.name
    targets = {keys.goal(s): encode(Goal(p=(0.123, 0.456))), keys.cmd(s, "joint1"): encode(Command(dq=0.0123, tick=-42)),
               keys.fault(s, "joint1"): b"\x01"}  # fmt: skip
    with _listening(swarm, VIEWER, OPERATOR, list(targets)) as (viewer, op, got):
        for key, data in targets.items():
            viewer.put(key, data)
        assert not _markers(got, targets, 1.0), "the router let a viewer's put through"
        viewer_pub = viewer.declare_publisher(keys.goal(s))  # a declared publisher is no way round it
        viewer_pub.put(targets[keys.goal(s)])
        assert not _markers(got, targets, 0.3)
        for key, data in targets.items():
            op.put(key, data)
        assert _markers(got, targets, 1.0) == set(targets)


def test_router_drops_an_operators_forged_telemetry(swarm):
    """An operator's raw puts on the swarm's own keys (a forged heartbeat, state, pose, blackboard), also
    through wildcard keys that reach them all, never arrive at a viewer subscribed there; its goal does."""
    s, root = swarm.name, keys.root(swarm.name)
    heartbeat = Status(name="simulator", role="simulator", pid=1, tick=-42, t=0.0, state="running", zid="forged")
    forged = {
        keys.status(s, "simulator"): encode(heartbeat),
        keys.state(s): encode(State(tick=-42, t=0.0, q=(0.0,) * 5, ee=(0.123, 0.456))),
        keys.ee(s): encode(EePose(p=(0.123, 0.456), tick=-42, t=0.0)),
        keys.blackboard(s, "joint1"): encode(Blackboard(q=0.0123, tick=-42, t=0.0)),
        f"{root}/**": b"\x02", f"{root}/*": b"\x03", f"{root}/st$*": b"\x04", keys.status(s): b"\x05",
    }  # fmt: skip
    goal = {keys.goal(s): encode(Goal(p=(0.123, 0.456)))}
    listened = [k for k in forged if "*" not in k]
    with _listening(swarm, OPERATOR, VIEWER, [*listened, *goal]) as (op, _, got):
        for key, data in forged.items():
            op.put(key, data)
        pub = op.declare_publisher(keys.state(s))  # nor a declared publisher
        pub.put(forged[keys.state(s)])
        assert not _markers(got, forged, 1.0), "the router let an operator forge the swarm's telemetry"
        op.put(keys.goal(s), goal[keys.goal(s)])
        assert _markers(got, goal, 1.0) == set(goal)
        heard = _markers(got, dict.fromkeys(listened), 2.0)  # the subscriptions were no sham
        assert heard == set(listened), "the swarm's own telemetry never reached the viewer"


def _markers(got: queue.SimpleQueue, wanted: dict[str, bytes | None], within: float) -> set[str]:
    """Keys on which one of our marker payloads arrived (the swarm's own traffic is ignored; None: any payload)."""
    seen: set[str] = set()
    deadline = time.monotonic() + within
    while time.monotonic() < deadline and seen != set(wanted):
        try:
            key, data = got.get(timeout=0.05)
        except queue.Empty:
            continue
        if key in wanted and wanted[key] in (None, data):
            seen.add(key)
    return seen


@pytest.fixture
def far_swarm(tmp_path):
    """A swarm run with ``--auth ... --except joint3``: joint3's agent is to join from outside."""
    s = _start(tmp_path, "--except", "joint3")
    try:
        yield s
    finally:
        s.close()


def test_an_agent_user_runs_a_joint_from_outside(far_swarm, tmp_path):
    """An operator's liveliness token for joint3 (or on a wildcard reaching it) is seen by no one and the
    supervisor does not take joint3 for joined; then `arph agent joint3` with an agent-role user's
    credentials joins the swarm and the goal is reached."""
    _forged_tokens_are_not_seen(far_swarm)
    where = ["--connect", far_swarm.endpoint, "--swarm", far_swarm.name]
    for verb, args in [("goal", {"p": [0.1, 0.6]}), ("kill", {"agent": "joint2"})]:
        with pytest.raises(SwarmError, match=f"user 'far' may not use '{verb}'"):
            far_swarm.call_as(AGENT, verb, **args)
    env = os.environ | {"ARPH_USER": AGENT[0], "ARPH_PASSWORD": AGENT[1]}
    log = tmp_path / "agent.log"
    agent = subprocess.Popen([sys.executable, "-m", "arph.cli.app", "agent", "joint3", *where], env=env,
                             stdin=subprocess.DEVNULL, stdout=log.open("wb"), stderr=subprocess.STDOUT)  # fmt: skip
    try:
        joined = far_swarm.wait_until(
            lambda s: far_swarm.agent(s, "joint3")["detail"] == "external" and far_swarm.agent(s, "joint3")["pid"],
            30, "joint3 joined",
        )  # fmt: skip
        joint3 = far_swarm.agent(joined, "joint3")
        assert (joint3["state"], joint3["pid"], joint3["managed"]) == ("running", agent.pid, False)
        status = far_swarm.reach([0.3, 0.4])
        assert abs(status["q"][2]) > 1e-3, "joint3, commanded from outside, never moved"
    finally:
        if agent.poll() is None:
            agent.send_signal(signal.SIGINT)
            try:
                agent.wait(10)
            except subprocess.TimeoutExpired:
                agent.kill()
                agent.wait()
    assert "joint3: stopped" in log.read_text(), log.read_text()


def _forged_tokens_are_not_seen(swarm: AuthSwarm) -> None:
    """A viewer's liveliness subscriber sees an agent-role user's token and none of an operator's."""
    s, root = swarm.name, keys.root(swarm.name)
    with contextlib.ExitStack() as stack:
        op, agent, viewer = (swarm.session(who) for who in (OPERATOR, AGENT, VIEWER))
        for session in (op, agent, viewer):
            stack.callback(session.close)
        seen: queue.SimpleQueue = queue.SimpleQueue()
        viewer.liveliness().declare_subscriber(keys.alive(s), lambda sample: seen.put(str(sample.key_expr)))
        time.sleep(0.3)
        tokens = [op.liveliness().declare_token(k) for k in (keys.alive(s, "joint3"), f"{root}/**", f"{root}/*/joint3")]
        tokens.append(agent.liveliness().declare_token(keys.alive(s, "joint9")))  # no such joint: ignored
        deadline, keys_seen = time.monotonic() + 1.0, set()
        while time.monotonic() < deadline:
            with contextlib.suppress(queue.Empty):
                keys_seen.add(seen.get(timeout=0.05))
        assert keys_seen == {keys.alive(s, "joint9")}
        replies = viewer.liveliness().get(keys.alive(s, "joint3"), timeout=0.5)
        assert not [r for r in replies if r.ok is not None]
        joint3 = swarm.agent(swarm.status(), "joint3")
        assert (joint3["state"], joint3["detail"]) == ("dead", "absent")
        for token in tokens:
            token.undeclare()


def test_credentials_travel_by_environment_and_the_dictionary_is_private(tmp_path):
    swarm = _start(tmp_path)
    try:
        _check_credentials(swarm)
    finally:
        swarm.close()


def _check_credentials(swarm: AuthSwarm) -> None:
    children = [psutil.Process(pid) for pid in swarm.pids()]
    assert len(children) == 6
    users = {p.environ().get("ARPH_USER") for p in children}
    passwords = {p.environ().get("ARPH_PASSWORD") for p in children}
    assert len(users) == 1 and next(iter(users)).startswith("arph-run-")
    (password,) = passwords
    assert password and len(password) >= 24
    for p in children:
        argv = " ".join(p.cmdline())
        assert password not in argv and "--password" not in argv
    (user,) = users
    dictionaries = [f for f in Path(tempfile.gettempdir()).glob("arph-users-*") if f"{user}:" in _read(f)]
    assert len(dictionaries) == 1
    assert dictionaries[0].stat().st_mode & 0o777 == 0o600
    assert {line.split(":")[0] for line in _read(dictionaries[0]).splitlines()} == {"op", "view", "far", user}
    swarm.close()
    assert not dictionaries[0].exists(), "the router's dictionary outlived the swarm"


def _read(path: Path) -> str:
    try:
        return path.read_text()
    except OSError:
        return ""
