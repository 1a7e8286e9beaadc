"""A lockstep mobile-manus swarm in ``room-table``, as real processes: it publishes the belt and the clearances, a goal
inside the table is refused in one line, a platform driven into the north wall (by a careless client on
``cmd/base``, its base agent frozen: the agent itself keeps clear) is stopped at contact and the contact counted, any payload on ``sense/belt`` is dropped and counted, and the dashboard draws the
room."""

from __future__ import annotations

import subprocess
import sys
import threading
import time

import msgpack
import pytest

from arph.bench.hostile import identity
from arph.bus import keys
from arph.bus.client import SwarmError
from arph.bus.feed import StateFeed
from arph.bus.messages import BaseCommand, Belt, Goal, decode, encode
from arph.cli.dashboard.store import DashStore

from .conftest import Swarm

pytestmark = [pytest.mark.integration, pytest.mark.slow]


@pytest.fixture(scope="module")
def room():
    swarm = Swarm("--arm", "mobile-manus", "--lockstep", "--scene", "room-table", "--start", "3.0", "4.25", "90")
    yield swarm
    swarm.close()


def test_the_belt_and_the_clearances_are_published(room):
    session = room.client().session
    sub = session.declare_subscriber(keys.belt(room.name))
    feed = StateFeed(session, room.name)
    try:
        deadline = time.monotonic() + 10
        while (sample := sub.try_recv()) is None and time.monotonic() < deadline:
            time.sleep(0.01)
        belt = decode(Belt, sample.payload.to_bytes())
        assert len(belt.ranges) == 8 and all(0.05 <= r <= belt.max_m for r in belt.ranges)
        assert min(belt.ranges) < 1.0  # the north wall, 0.3 m before the platform's front edge
        feed.wait(0, 5)
        state, _ = feed.latest()
        assert len(state.belt) == 8 and state.clearance is not None and state.collisions == 0
    finally:
        sub.undeclare()
        feed.close()
    status = room.status()
    assert status["scene"] == "room-table" and status["base"][:2] == pytest.approx([3.0, 4.25])
    info = room.agent(status, "simulator")["info"]
    assert info["collisions"] == 0 and info["base_clearance_m"] == pytest.approx(0.25, abs=0.01)


def test_a_goal_inside_the_table_is_refused_in_one_line(room):
    with pytest.raises(SwarmError, match="inside box 'table'"):
        room.call("goal", p=[4.4, 3.9, 0.5])
    out = subprocess.run([sys.executable, "-m", "arph.cli.app", "goal", "4.4", "3.9", "0.5", "--connect", room.endpoint,
                          "--swarm", room.name], capture_output=True, text=True, timeout=30)  # fmt: skip
    assert out.returncode == 1 and out.stderr.count("\n") == 1 and "inside box 'table'" in out.stderr


def test_a_goal_beyond_the_walls_is_refused_in_one_line_and_goes_nowhere(room):
    with pytest.raises(SwarmError, match=r"goal \[9.0, 2.0, 0.5\] is walled off"):
        room.call("goal", p=[9.0, 2.0, 0.5])
    before = room.status()["dropped"]
    room.client().session.put(keys.goal(room.name), encode(Goal(p=(9.0, 2.0, 0.5))))  # on the key: dropped, counted
    room.wait_until(lambda st: st["dropped"]["simulator"] > before["simulator"]
                    and st["dropped"]["supervisor"] > before["supervisor"], 10, "the goal dropped and counted")  # fmt: skip
    assert room.status().get("goal") != [9.0, 2.0, 0.5]


def _drive_at_the_wall(room, stop: threading.Event) -> None:
    """A careless client on ``cmd/base``: forward at 0.3 m/s, answering every tick the simulator publishes (the base
    agent, which keeps clear, is frozen meanwhile)."""
    session = room.client().session
    feed = StateFeed(session, room.name)
    try:
        seen = 0
        while not stop.is_set():
            seen = feed.wait(seen, 0.5)
            state, _ = feed.latest()
            if state is not None:
                session.put(keys.cmd(room.name, keys.BASE), encode(BaseCommand(vw=(0.3, 0.0), tick=state.tick)))
    finally:
        feed.close()


def test_a_platform_driven_into_a_wall_is_stopped_and_counted_and_junk_on_the_belt_is_dropped(room):
    before = identity(room.status())
    with DashStore(room.endpoint, room.name) as store:
        store.start()
        store.answered.wait(5)
        room.call("goal", p=[3.0, 5.6, 0.6])  # beyond the north wall, within the arm's reach of it
        for payload in (b"\xff", msgpack.packb({"v": 2, "ranges": [float("nan")], "tick": 1, "t": 0.0}),
                        msgpack.packb({"v": 2, "ranges": [], "tick": 1, "t": 0.0}), b"x" * 70000):  # fmt: skip
            room.client().session.put(keys.belt(room.name), payload)
        room.call("freeze", agent="base")
        stop = threading.Event()
        driver = threading.Thread(target=_drive_at_the_wall, args=(room, stop), daemon=True)
        driver.start()
        try:
            status = room.wait_until(lambda s: room.agent(s, "simulator")["info"].get("collisions", 0) >= 1, 30,
                                     "a contact with the north wall")  # fmt: skip
        finally:
            stop.set()
            driver.join(5)
            room.call("thaw", agent="base")
        info = room.agent(status, "simulator")["info"]
        assert info["base_clearance_m"] >= -1e-9 and info["min_clearance_m"] >= -1e-9
        assert status["base"][1] < 5.0 - 0.05 - 0.45 + 0.01  # its front edge at the wall's face, not through it
        time.sleep(0.5)
        assert store.drops.total >= 3
        snapshot = store.snapshot()
        assert snapshot.room.get("collisions", 0) >= 1 and len(snapshot.belt) == 8 and snapshot.obstacles
    assert identity(room.status()) == before
    out = subprocess.run([sys.executable, "-m", "arph.cli.app", "dash", "--once", "--connect", room.endpoint,
                          "--swarm", room.name], capture_output=True, text=True, timeout=30)  # fmt: skip
    assert out.returncode == 0 and "room" in out.stdout and "collisions" in out.stdout and "belt" in out.stdout


def test_a_bad_scene_starts_nothing(tmp_path):
    bad = tmp_path / "room.toml"
    bad.write_text('[[box]]\nname = "crate"\ncenter = [0.0, 0.0, 0.3]\nsize = [0.5, 0.5, 0.6]\n')
    out = subprocess.run([sys.executable, "-m", "arph.cli.app", "up", "--headless", "--arm", "mobile-manus", "--scene",
                          str(bad), "--listen", "tcp/127.0.0.1:9"], capture_output=True, text=True, timeout=30)  # fmt: skip
    assert out.returncode == 2 and "box 'crate'" in out.stderr and out.stderr.count("\n") == 1 and not out.stdout
