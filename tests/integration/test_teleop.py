"""``arph teleop`` in a pseudo-terminal, driving a real lockstep swarm: keys in, follow goals out, the gripper
moving the way the keys say, and nothing more sent once the keys stop."""

from __future__ import annotations

import os
import threading
import time

import numpy as np
import pytest

from arph.bench.launcher import wait_for
from arph.bench.terminal import EVENT_TYPES, RIGHT, UP, Terminal
from arph.bus import keys
from arph.bus.messages import Goal, decode
from arph.cli.drive import DEADMAN_S

pytestmark = pytest.mark.integration


READ_S = 0.05  # how much later than this process teleop may read a key, at most


class Goals:
    """Every goal put on the swarm's goal key, with when it arrived here."""

    def __init__(self, swarm):
        self.lock, self.seen = threading.Lock(), []
        self.sub = swarm.client().session.declare_subscriber(keys.goal(swarm.name), self._on)

    def _on(self, sample) -> None:
        goal = decode(Goal, sample.payload.to_bytes())
        with self.lock:
            self.seen.append((time.monotonic(), goal))

    def all(self) -> list[tuple[float, Goal]]:
        with self.lock:
            return list(self.seen)

    def quiet_for(self, seconds: float) -> bool:
        seen = self.all()
        return bool(seen) and time.monotonic() - seen[-1][0] > seconds


@pytest.fixture
def planar(swarm_factory):
    swarm = swarm_factory("--lockstep", "--mode", "model")
    swarm.reach([0.5, 0.3])
    goals = Goals(swarm)
    yield swarm, goals
    goals.sub.undeclare()


def test_keys_move_the_gripper_and_stop_after_the_last(planar):
    swarm, goals = planar
    term = Terminal("teleop", "--connect", swarm.endpoint, "--swarm", swarm.name, "--speed", "10")
    try:
        start = wait_for(lambda: next((g for _, g in goals.all() if not g.follow), None), 30, "teleop's first goal")
        assert np.allclose(start.p, [0.5, 0.3], atol=1.1e-3)  # the episode starts at the gripper
        began = time.monotonic()
        last = term.hold(RIGHT, 0.6)
        wait_for(lambda: goals.quiet_for(0.5), 10, "the goals to stop")
        follow = [(t, g) for t, g in goals.all() if g.follow]
        assert follow, term.text()
        p = np.array([g.p for _, g in follow])
        assert np.all(np.diff(p[:, 0]) > 0) and np.allclose(p[:, 1], start.p[1])  # right is +x, and only that
        moved = p[-1, 0] - start.p[0]
        # 10 cm/s while the key repeats, plus the deadman; teleop reads each key some ms after it is written (the
        # last later than the first on a loaded machine): READ_S of slack on the clock of this process
        assert 0.1 * 0.3 < moved <= 0.1 * (last - began + DEADMAN_S + READ_S)
        assert follow[-1][0] - last < DEADMAN_S + 0.5  # the last goal follows the last key by the deadman
        status = swarm.wait_until(lambda s: s["distance"] < 1e-3, 30, "the gripper at the driven goal")
        assert np.allclose(status["ee"], p[-1], atol=1e-3)
        term.type("x?\x1b[9Z")  # keys that mean nothing: nothing sent
        term.type("w")
        wait_for(lambda: len(goals.all()) > len(follow) + 1 and goals.quiet_for(0.3), 10, "goals of the w key")
        after = np.array([g.p for _, g in goals.all()[len(follow) + 1 :]])
        assert np.all(after[:, 1] > p[-1, 1]) and np.allclose(after[:, 0], p[-1, 0])  # w is +y on the top view
        assert "speed 10 cm/s" in term.text()
    finally:
        code = term.close()
    assert code == 0, term.text()


def test_a_terminal_that_reports_releases_stops_the_goal_at_the_release(planar):
    swarm, goals = planar
    term = Terminal("teleop", "--connect", swarm.endpoint, "--swarm", swarm.name, "--speed", "10", kitty=True)
    try:
        start = wait_for(lambda: next((g for _, g in goals.all() if not g.follow), None), 30, "teleop's first goal")
        wait_for(lambda: term.key_flags & EVENT_TYPES, 10, "key releases asked for")
        began = time.monotonic()
        released = term.hold(RIGHT, 0.6, repeat_s=0.05)  # repeats-only, the deadman would run 150 ms after the last
        wait_for(lambda: goals.quiet_for(0.5), 10, "the goals to stop")
        p = np.array([g.p for _, g in goals.all() if g.follow])
        moved = p[-1, 0] - start.p[0]
        assert 0.1 * 0.3 < moved <= 0.1 * (released - began + READ_S)  # up to the release, no deadman after it
        os.write(term.master, b"\xff\xfe\x1b[99999999999999999999u\x1b[1;;;;\x1b[?11u\x1b]0;x\x07\x1b[57419;1:9u\x1b")
        term.type("+")  # what is not a key is read and dropped, and the next key is read
        wait_for(lambda: "speed 20 cm/s" in term.text(), 10, "the key after the junk")
        term.type("q")
        term.proc.wait(10)
        wait_for(lambda: term.key_flags == 0, 5, "the keyboard given back")
    finally:
        code = term.close()
    assert code == 0, term.text()


def test_a_lost_swarm_is_waited_for(swarm_factory):
    swarm = swarm_factory("--lockstep", "--mode", "model")
    term = Terminal("teleop", "--connect", swarm.endpoint, "--swarm", swarm.name)
    try:
        wait_for(lambda: "goal" in term.text(), 30, "teleop drawn")
        swarm.close()
        wait_for(lambda: "waiting for swarm" in term.text(), 10, "the waiting line")
        assert term.proc.poll() is None
    finally:
        term.close()


@pytest.mark.parametrize("kitty", [False, True], ids=["repeats", "releases"])
def test_g_in_the_dashboard_drives_the_gripper_and_q_comes_back(planar, kitty):
    swarm, goals = planar
    term = Terminal("dash", "--connect", swarm.endpoint, "--swarm", swarm.name, kitty=kitty)
    try:
        wait_for(lambda: "g drives" in term.text(), 30, "the dashboard drawn")
        term.type("g")
        start = wait_for(lambda: next((g for _, g in goals.all() if not g.follow), None), 30, "drive mode's first goal")
        if kitty:
            wait_for(lambda: term.key_flags & EVENT_TYPES, 10, "key releases asked for in drive mode")
        term.hold(UP, 0.4)
        wait_for(lambda: goals.quiet_for(0.3) and any(g.follow for _, g in goals.all()), 10, "the goals to stop")
        p = np.array([g.p for _, g in goals.all() if g.follow])
        assert np.all(np.diff(p[:, 1]) > 0) and np.allclose(p[:, 0], start.p[0])  # up: +y
        drawn = len(term.text())
        term.type("q")  # out of drive mode, the dashboard goes on
        wait_for(lambda: "g drives" in term.text()[drawn:], 10, "the dashboard again")
        wait_for(lambda: term.key_flags == 0, 5, "the keyboard given back with drive mode")
        assert term.proc.poll() is None
    finally:
        code = term.close()
    assert code == 0, term.text()[-2000:]


def test_r_raises_a_spatial_arms_goal_and_the_gripper_follows(swarm_factory):
    swarm = swarm_factory("--arm", "manus", "--lockstep", "--mode", "model")
    goals = Goals(swarm)
    term = Terminal("teleop", "--connect", swarm.endpoint, "--swarm", swarm.name, "--speed", "5")
    try:
        start = wait_for(lambda: next((g for _, g in goals.all() if not g.follow), None), 30, "teleop's first goal")
        term.hold("r", 0.5)  # up: +z, the third key axis a planar arm does not have
        wait_for(lambda: goals.quiet_for(0.5) and any(g.follow for _, g in goals.all()), 10, "the goals to stop")
        p = np.array([g.p for _, g in goals.all() if g.follow])
        assert len(p[0]) == 3 and np.all(np.diff(p[:, 2]) > 0) and np.allclose(p[:, :2], start.p[:2])
        status = swarm.wait_until(lambda s: s["distance"] < 1e-3, 30, "the gripper at the driven goal")
        assert np.allclose(status["ee"], p[-1], atol=1e-3) and p[-1][2] - start.p[2] > 0.05 * 0.25
    finally:
        code = term.close()
        goals.sub.undeclare()
    assert code == 0, term.text()

