"""The keys of ``arph teleop`` as a goal (``arph.cli.drive``), on a fake clock: no terminal, no bus."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from arph.bus.limits import GOAL_BOUND_M
from arph.bus.messages import Goal, State, decode
from arph.cli.drive import DEADMAN_S, EDGE, MIN_DEADMAN_S, RELEASE_GUARD_S, REPEATS, SPEEDS, Drive, Reach, reach_of
from arph.cli.options import SwarmAddress
from arph.cli.teleop import Teleop, View, render
from arph.sim.arm import ArmError
from arph.sim.robots import load_arm, load_mobile

PLANAR = Reach(2, np.zeros(2), 0.98)


def started(reach: Reach = PLANAR, ee=(0.5, 0.3), base=None, mobile: bool = False) -> Drive:
    d = Drive(reach, mobile=mobile)
    d.start(ee, base, now=0.0)
    return d


def test_a_release_stops_the_goal_where_it_is():
    d = started()
    d.press("right", 0.0, ee=(0.5, 0.3))
    d.press("right", 0.03, ee=(0.5, 0.3))
    d.press("~up", 0.05, ee=(0.5, 0.3))  # another key's release: still moving
    assert d.moving(0.06)
    d.press("~right", 0.1, ee=(0.5, 0.3))
    assert not d.moving(0.1) and d.goal == pytest.approx([0.5 + SPEEDS[2] * 0.1, 0.3])
    assert not d.advance(1.0)  # no deadman's coast after a release
    d.press("up", 2.0, ee=(0.5, 0.3))  # the terminal reports releases: a first press moves through the repeat delay
    assert d.deadman == RELEASE_GUARD_S and d.moving(2.0 + RELEASE_GUARD_S - 1e-9)
    assert not d.moving(2.0 + RELEASE_GUARD_S + 1e-9)  # a release that never came


def test_a_held_key_moves_the_goal_at_the_speed_and_stops_after_the_deadman():
    d = started()
    d.press("right", 0.0, ee=(0.5, 0.3))
    assert d.deadman == DEADMAN_S  # a first press: the terminal's repeat rate is not known yet
    for k in range(1, 10):  # repeats every 30 ms for 0.27 s
        d.press("right", k * 0.03, ee=(0.5, 0.3))
    last, stop = 9 * 0.03, REPEATS * 0.03  # a key that repeats stops a few of its intervals after the last repeat
    assert d.deadman == pytest.approx(stop) and stop < DEADMAN_S
    assert d.moving(last + stop - 1e-9) and not d.moving(last + stop + 1e-9)
    assert d.advance(0.3)
    assert d.goal == pytest.approx([0.5 + SPEEDS[2] * 0.3, 0.3])
    assert d.advance(1.0) and d.goal == pytest.approx([0.5 + SPEEDS[2] * (last + stop), 0.3])
    assert not d.advance(2.0)  # still: nothing to send


def test_the_deadman_follows_the_slowest_recent_repeat_within_its_bounds():
    d = started()
    for t in (0.0, 0.01, 0.02, 0.03):  # repeats read in a burst by a busy terminal
        d.press("up", t, ee=(0.5, 0.3))
    assert d.deadman == MIN_DEADMAN_S
    for t in (0.07, 0.10, 0.13, 0.16, 0.19):  # a late repeat counts until four more have come
        d.press("up", t, ee=(0.5, 0.3))
    assert d.deadman == pytest.approx(REPEATS * 0.03)
    d.press("up", 0.33, ee=(0.5, 0.3))  # slower than the deadman allows: not a repeat, a new press
    assert d.deadman == DEADMAN_S
    d.press("left", 0.35, ee=(0.5, 0.3))  # another key: its own repeats, not known yet
    assert d.deadman == DEADMAN_S


def test_a_gap_longer_than_the_deadman_is_not_driven():
    d = started()
    d.press("up", 0.0, ee=(0.5, 0.3))  # the first press, then the terminal's repeat delay
    d.press("up", 0.5, ee=(0.5, 0.3))
    d.advance(0.6)
    assert d.goal == pytest.approx([0.5, 0.3 + SPEEDS[2] * (DEADMAN_S + 0.1)])


def test_speed_steps_space_holds_and_home_returns():
    d = started()
    for _ in range(10):
        d.press("+", 0.0, ee=(0.5, 0.3))
    assert d.speed == SPEEDS[-1]
    for _ in range(10):
        d.press("-", 0.0, ee=(0.5, 0.3))
    assert d.speed == SPEEDS[0]
    d.press("=", 0.0, ee=(0.5, 0.3))
    d.press("left", 0.0, ee=(0.5, 0.3))
    d.advance(0.1)
    assert d.goal == pytest.approx([0.5 - 0.002, 0.3])
    d.press("space", 0.12, ee=(0.499, 0.3))  # hold where the gripper is, not where the goal ran to
    assert d.goal == pytest.approx([0.499, 0.3]) and not d.moving(0.12) and not d.advance(0.2)
    d.press("h", 0.2, ee=(0.499, 0.3))
    assert d.moving(0.3)
    d.advance(1.0)
    assert d.goal == pytest.approx([0.5, 0.3]) and d.note == "home" and not d.moving(1.0)


def test_keys_that_mean_nothing_are_ignored():
    d = started()
    for key in ("x", "?", "r", "f", "pgup", "t", "1", "\t"):  # r/f: a planar arm has no up; t: no platform
        assert not d.press(key, 0.1, ee=(0.5, 0.3))
    assert not d.advance(1.0) and d.goal == pytest.approx([0.5, 0.3]) and d.frame == "world"
    assert d.press("q", 1.0, ee=(0.5, 0.3))


def test_a_goal_beyond_reach_is_held_at_the_edge():
    d = started(ee=(0.97, 0.0))
    d.press("+", 0.0, ee=(0.97, 0.0))
    d.press("right", 0.0, ee=(0.97, 0.0))
    d.advance(DEADMAN_S)  # 10 cm/s for the deadman: 1.5 cm, beyond the edge
    assert math.hypot(*d.goal) == pytest.approx(0.98) and d.note == EDGE
    d.press("left", 0.2, ee=(0.97, 0.0))
    d.advance(0.3)
    assert d.note == "" and math.hypot(*d.goal) < 0.98


def test_the_platform_frame_turns_with_the_base():
    body = load_mobile("mobile-manus")
    d = started(reach_of(body.arm, body), ee=(0.0, 0.5, 0.7), base=(0.0, 0.0, 0.0), mobile=True)
    d.press("t", 0.0, ee=(0.0, 0.5, 0.7), base=(0, 0, 0))
    assert d.frame == "platform"
    d.press("up", 0.0, ee=(0.0, 0.5, 0.7), base=(0, 0, 0))  # forward, the base heading +x
    d.advance(0.1, base=(0.0, 0.0, 0.0))
    assert d.goal == pytest.approx([0.005, 0.5, 0.7])
    d.press("r", 0.1, ee=(0.0, 0.5, 0.7), base=(0, 0, math.pi / 2))
    d.advance(0.2, base=(0.0, 0.0, math.pi / 2))
    assert d.goal == pytest.approx([0.005, 0.5, 0.705])
    for _ in range(5):
        d.press("+", d.t, ee=(0.0, 0.5, 0.7))
    for _ in range(40):  # up and up: held at the height the arm reaches from its deck
        d.press("r", d.t, ee=(0.0, 0.5, 0.7))
        d.advance(d.t + 0.14)
    assert d.goal[2] == pytest.approx(d.reach.high) and d.note == EDGE


def test_a_mobile_home_is_where_the_gripper_was_on_the_platform():
    body = load_mobile("mobile-manus")
    d = started(reach_of(body.arm, body), ee=(1.0, 0.5, 0.7), base=(1.0, 0.0, math.pi / 2), mobile=True)
    d.press("h", 0.0, ee=(1.0, 0.5, 0.7), base=(3.0, 0.0, math.pi / 2))
    d.advance(100.0, base=(3.0, 0.0, math.pi / 2))  # the base drove 2 m along +x
    assert d.goal == pytest.approx([3.0, 0.5, 0.7])


def test_reach_of_a_fixed_arm_is_a_ball_about_its_shoulder():
    manus = reach_of(load_arm("manus"), None)
    assert manus.centre == pytest.approx([0, 0, 0.45]) and 0.8 < manus.radius < 1.0
    planar = reach_of(load_arm("planar5"), None)
    assert planar.radius == pytest.approx(0.98) and planar.dim == 2


def test_render_says_waiting_and_what_is_driven():
    assert "waiting for swarm s1" in _text(render(View(swarm="s1")))
    shown = _text(render(View(swarm="s1", arm="mobile-manus", connected=True, goal=(1, 2, 0.5), ee=(1, 2.003, 0.5),
                              base=(0.5, 1.0, 0.0), speed=0.05, note=EDGE)))  # fmt: skip
    assert "speed 5 cm/s" in shown and "error    3.0 mm" in shown and EDGE in shown and "heading +0.0 deg" in shown


def _text(renderable) -> str:
    from rich.console import Console

    console = Console(width=120, record=True, file=open("/dev/null", "w"))  # noqa: SIM115
    console.print(renderable)
    return console.export_text()


class FakeFeed:
    def __init__(self):
        self.state = None

    def fresh(self, within: float):
        return self.state


class FakePublisher:
    def __init__(self):
        self.goals = []

    def put(self, data: bytes) -> None:
        self.goals.append(decode(Goal, data))


def test_teleop_sends_nothing_while_the_swarm_is_away_and_a_new_episode_when_it_is_back():
    feed, pub = FakeFeed(), FakePublisher()
    loop = Teleop(SwarmAddress(swarm="s1"), started(), feed, pub, "planar5", 100.0)
    assert not loop.tick("\x1b[C", 0.0) and pub.goals == [] and not loop.connected
    feed.state = State(tick=1, t=0.0, q=(0.0,) * 5, ee=(0.5, 0.3))
    loop.tick("", 1.0)
    assert [(g.p, g.follow) for g in pub.goals] == [((0.5, 0.3), False)]  # an episode at the gripper
    loop.tick("\x1b[C", 1.0)
    loop.tick("", 1.1)
    assert pub.goals[-1].follow and pub.goals[-1].p[0] > 0.5
    feed.state, sent = None, len(pub.goals)
    loop.tick("\x1b[C", 1.2)
    loop.tick("", 1.3)
    assert len(pub.goals) == sent and not loop.view().connected
    feed.state = State(tick=9, t=1.0, q=(0.0,) * 5, ee=(0.6, 0.3))
    loop.tick("", 2.0)
    assert (pub.goals[-1].p, pub.goals[-1].follow) == ((0.6, 0.3), False)
    assert loop.tick("q", 2.1)


def test_the_goal_rate_is_the_swarms_within_bounds():
    from arph.cli.teleop import MAX_RATE, driving

    assert driving({"arm": "planar5", "rate": 50})[1] == 50
    assert driving({"arm": "planar5", "rate": 1e9})[1] == MAX_RATE
    for rate in (None, "fast", 0, -1, float("nan"), True):
        assert driving({"arm": "planar5", "rate": rate})[1] == 100.0
    with pytest.raises(ArmError, match="cannot drive"):
        driving({"arm": "nothing"})


@pytest.mark.parametrize(("args", "says"), [
    (["teleop"], "reads keys from a terminal"),
    (["viz", "--host", "0.0.0.0"], "refusing to serve beyond loopback"),
    (["viz", "--port", "70000"], "--port must be in 0..65535"),
])  # fmt: skip
def test_teleop_and_viz_refuse_in_one_line(args, says):
    from typer.testing import CliRunner

    from arph.cli.app import app

    result = CliRunner().invoke(app, args)
    assert result.exit_code == 2 and says in result.output and "Traceback" not in result.output, result.output


TOKENS = st.sampled_from(["up", "down", "left", "right", "w", "a", "s", "d", "r", "f", "pgup", "pgdn", "+", "-",
                          "space", "h", "t", "~up", "~left", "~r", "x", "~", "q"])  # fmt: skip
MOBILE = load_mobile("mobile-manus")
MOBILE_REACH = reach_of(MOBILE.arm, MOBILE)


@pytest.mark.parametrize("mobile", [False, True], ids=["planar", "mobile-manus"])
@given(stream=st.lists(st.tuples(st.one_of(TOKENS, st.text(max_size=8).map(lambda t: t or "x")), st.floats(0, 2),
                                 st.floats(-1e3, 1e3), st.floats(-math.pi, math.pi)), max_size=60))  # fmt: skip
def test_any_key_stream_keeps_the_goal_finite_and_within_reach(mobile, stream):
    """Keys in any order, at any pace, with the platform anywhere: the goal stays a finite point the robot
    can be asked for (a fixed arm's within its ball, a mobile arm's between its heights and the goal bound)."""
    reach = MOBILE_REACH if mobile else PLANAR
    d = started(reach, ee=(0.0, 0.5, 0.7), base=(0.0, 0.0, 0.0), mobile=True) if mobile else started()
    now = 0.0
    for key, gap, x, heading in stream:
        now += gap
        base = (x, -x, heading) if mobile else None
        if d.press(key, now, ee=tuple(d.goal), base=base):
            assert key == "q"
            continue
        d.advance(now + gap / 2, base)
        assert np.all(np.isfinite(d.goal))
        if mobile:
            assert reach.low - 1e-9 <= d.goal[2] <= reach.high + 1e-9
            assert math.hypot(d.goal[0], d.goal[1]) <= GOAL_BOUND_M + 1e-6
        else:
            assert np.linalg.norm(d.goal - reach.centre) <= reach.radius + 1e-9
