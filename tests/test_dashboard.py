"""The dashboard without a bus: the pure render of hand-built snapshots, the braille canvas, and the store's
bookkeeping fed by fake samples and a fake status reply."""

from __future__ import annotations

import io
import math
from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st
from rich.console import Console

from arph.bus.messages import Blackboard, EePose, Fault, Goal, Status, encode
from arph.cli.dashboard import store as dashboard
from arph.cli.dashboard.render import SPARKS, joint_bar, render, sparkline
from arph.cli.dashboard.store import AgentRow, DashStore, Snapshot, family
from arph.cli.dashboard.topview import BrailleCanvas, TopView
from arph.sim.robots import load_arm

EP, SWARM = "tcp/127.0.0.1:7447", "default"
ARM = load_arm("planar5")


def text_of(renderable, width: int = 120, height: int = 40) -> str:
    console = Console(record=True, width=width, height=height, file=io.StringIO())
    console.print(renderable)
    return console.export_text()


def braille(text: str) -> list[str]:
    return [c for c in text if 0x2801 <= ord(c) <= 0x28FF]


def planar5_snapshot(**overrides) -> Snapshot:
    q = (0.3, math.radians(60), -0.5, 0.4, 0.2)
    goal = (-0.4, 0.3)
    ee = tuple(ARM.fk(np.array(q)))
    agents = tuple(
        AgentRow(f"joint{i}", "agent", 1000 + i, "frozen" if i == 4 else "running", 0, 1 if i % 2 else -1, 0.01, 0.05)
        for i in range(1, 6)
    )
    fields = dict(
        endpoint=EP, swarm=SWARM, arm="planar5", mode="model", clock="100 Hz", tick=4321, rate_hz=99.7,
        goal=goal, ee=ee, distance=0.01234, history=tuple(0.5 * 0.95**i for i in range(120)),
        joints=ARM.joints, q=q, faults={"joint2": ("locked", math.radians(60))}, agents=agents,
        rates={"blackboard": 500.0, "pose/ee": 100.0, "status": 60.0}, dropped={"joint3": 2, "dash": 1},
        status_age=0.2,
    )  # fmt: skip
    return Snapshot(**(fields | overrides))


def test_render_shows_a_pose_goals_orientation_error_and_nothing_for_a_position_goal():
    assert "orientation 0.42°" in text_of(render(planar5_snapshot(angle_deg=0.4213), 120, 40))
    assert "orientation" not in text_of(render(planar5_snapshot(), 120, 40))


def test_render_shows_agents_faults_distance_sparkline_and_top_view():
    text = text_of(render(planar5_snapshot(), 120, 40))
    for name in ARM.joints:
        assert name in text
    assert "frozen" in text and "running" in text
    assert "locked @ 60.0°" in text
    assert "12.34 mm" in text
    assert "█" in text and "▁" in text  # the sparkline spans its range
    assert len(braille(text)) > 20  # the arm, the workspace rim, goal and end effector
    assert "4321" in text and "99.7 Hz" in text
    assert "blackboard 500" in text
    assert "3 in the swarm" not in text and "2 in the swarm, 1 here" in text


def test_waiting_panel_when_no_swarm_answers():
    text = text_of(render(Snapshot(EP, "lab", error="no swarm 'lab' answering"), 100, 10), 100, 10)
    assert f"waiting for swarm at {EP} (swarm lab)" in text
    assert "no swarm 'lab' answering" in text


@pytest.mark.parametrize("size", [(120, 40), (80, 24), (40, 10), (10, 5), (1, 1)])
@pytest.mark.parametrize(
    "snap",
    [
        Snapshot(EP, SWARM),
        Snapshot(EP, SWARM, arm="planar5"),
        Snapshot(EP, SWARM, arm="planar5", joints=ARM.joints, q=(None,) * 5),
        Snapshot(EP, SWARM, arm="no-such-arm", joints=("a",), q=(0.1,), agents=(AgentRow("a"),)),
        Snapshot(EP, SWARM, arm="planar5", joints=ARM.joints, q=(0.0,) * 5, base=(1.0, 2.0, 0.5), history=(0.1,)),
        planar5_snapshot(),
        Snapshot(
            EP,
            SWARM,
            arm="manus",
            joints=tuple(f"joint{i}" for i in range(1, 7)),
            q=(0.1,) * 6,
            goal=(0.3, 0.2, 0.4),
            ee=(0.2, 0.1, 0.5),
        ),  # a spatial arm: its top view is x, y
        Snapshot(
            EP,
            SWARM,
            arm="mobile-manus",
            joints=tuple(f"joint{i}" for i in range(1, 7)),
            q=(0.0,) * 6,
            base=(0.5, -0.2, 1.0),
            goal=(1.0, 1.0, 0.5),
        ),
    ],  # fmt: skip
)
def test_render_never_raises(snap, size):
    width, height = size
    text_of(render(snap, width, height), width, height)


def test_braille_canvas_horizontal_line_lights_the_expected_dots():
    canvas = BrailleCanvas(3, 2)
    canvas.line(0, 0, 5, 0)  # top dot row across every cell
    canvas.line(3, 7, 0, 7)  # bottom dot row of the second cell row, cells 0 and 1, drawn right to left
    assert canvas.rows() == ["⠉⠉⠉", "⣀⣀ "]


def test_braille_canvas_diagonal_vertical_and_clipping():
    canvas = BrailleCanvas(2, 1)
    canvas.line(0, 0, 3, 3)
    assert canvas.rows() == ["⠑⢄"]  # dots (0,0) (1,1) | (2,2) (3,3)
    canvas = BrailleCanvas(1, 1)
    canvas.line(1, -5, 1, 10)  # clipped to the cell: the right column
    canvas.set(-1, 0)
    canvas.set(2, 0)
    assert canvas.rows() == ["⢸"]
    assert BrailleCanvas(0, 0).rows() == []


def test_top_view_draws_the_arm_inside_the_region():
    view = TopView(ARM.points(np.zeros(5)), ARM.reach(), goal=(0.0, 0.5), ee=(1.0, 0.0))
    rows = view.draw(30, 15)
    assert len(rows) == 15 and all(r.cell_len == 30 for r in rows)
    middle = rows[7].plain  # the stretched arm runs along +x from the centre
    assert len(braille(middle[15:])) >= 12


def test_sparkline_and_joint_bar():
    assert sparkline([3.0, 2.0, 1.0, 0.0], 4) == "█▆▃▁"
    assert sparkline([1.0] * 5, 3) == "▁▁▁"
    assert sparkline(range(100), 10) == sparkline(range(90, 100), 10)
    assert sparkline([], 10) == "" and sparkline([1.0], 0) == ""
    assert set(sparkline(np.linspace(0, 1, 50), 50)) <= set(SPARKS)
    bar = joint_bar(-math.pi, -math.pi, math.pi, 11).plain
    assert bar[0] == "●" and bar[5] == "━" and bar[6:] == "─" * 5
    assert joint_bar(None, -1.0, 1.0, 11).plain == "─────┼─────"


def test_family_of_keys():
    root = "arph/default"
    assert family(f"{root}/status/joint3", root) == "status"
    assert family(f"{root}/pose/ee", root) == "pose/ee"
    assert family(f"{root}/pose/base", root) == "pose/base"
    assert family(f"{root}/goal", root) == "goal"


# --- the store, without zenoh: a fake session collects the callbacks, a fake status call answers ------------------


class FakeSession:
    def __init__(self):
        self.callbacks: dict[str, object] = {}

    def declare_subscriber(self, key, callback):
        self.callbacks[key] = callback
        return SimpleNamespace(key=key)

    def close(self):
        pass


def sample(key: str, payload: bytes):
    return SimpleNamespace(key_expr=key, payload=SimpleNamespace(to_bytes=lambda: payload))


STATUS_REPLY = {
    "swarm": SWARM, "arm": "planar5", "mode": "model", "clock": "100 Hz", "tick": 10, "rate_hz": 100.0,
    "goal": [0.5, 0.5], "ee": [1.0, 0.0], "distance": 0.7, "q": [0.0] * 5, "joints": list(ARM.joints),
    "agents": [{"name": "simulator", "role": "simulator", "pid": 7, "state": "running", "restarts": 0,
                "heartbeat_age_s": 0.05, "info": {}},
               {"name": "joint1", "role": "agent", "pid": 8, "state": "restarting", "restarts": 2,
                "heartbeat_age_s": None, "info": {"dq": -0.01, "direction": -1}}],
    "faults": {"joint3": {"kind": "noisy", "q": None, "amp": 0.01}}, "dropped": {"simulator": 0, "joint1": 3},
}  # fmt: skip


class FakeClock:
    def __init__(self):
        self.now = 1000.0

    def __call__(self) -> float:
        return self.now


@pytest.fixture
def store(monkeypatch):
    session = FakeSession()
    monkeypatch.setattr(dashboard, "open_session", lambda conf: session)
    monkeypatch.setattr(dashboard, "call", lambda verb, args, ep, swarm, **kw: STATUS_REPLY)
    s = DashStore(EP, SWARM, clock=FakeClock())
    assert s.connect()
    s.session = session
    yield s
    s.close()


def test_store_before_any_reply_is_waiting(store):
    snap = store.snapshot()
    assert snap.arm is None and snap.endpoint == EP and snap.swarm == SWARM


def test_store_merges_status_reply_and_bus(store):
    assert store.poll()
    cb = store.session.callbacks
    root = "arph/default"
    cb[f"{root}/blackboard/*"](sample(f"{root}/blackboard/joint2", encode(Blackboard(q=0.25, tick=11, t=0.0))))
    cb[f"{root}/pose/ee"](sample(f"{root}/pose/ee", encode(EePose(p=[0.9, 0.1], tick=11, t=0.0))))
    cb[f"{root}/goal"](sample(f"{root}/goal", encode(Goal(p=[0.9, 0.2]))))
    cb[f"{root}/fault/*"](sample(f"{root}/fault/joint4", encode(Fault(kind="locked", q=0.5))))
    cb[f"{root}/fault/*"](sample(f"{root}/fault/joint3", encode(Fault(kind="none"))))
    hb = Status(name="joint1", role="agent", pid=8, tick=11, t=0.0, state="running", info={"step": 0.02})
    cb[f"{root}/status/*"](sample(f"{root}/status/joint1", encode(hb)))
    cb[f"{root}/status/*"](sample(f"{root}/status/joint2", b"\xc1garbage"))
    snap = store.snapshot()
    assert snap.arm == "planar5" and snap.tick == 11 and snap.rate_hz == 100.0
    assert snap.q == (0.0, 0.25, 0.0, 0.0, 0.0)  # the blackboard beats the reply for joint2
    assert snap.ee == (0.9, 0.1) and snap.goal == (0.9, 0.2)
    assert snap.distance == pytest.approx(0.1)
    assert snap.faults == {"joint4": ("locked", 0.5)}
    sim, j1 = snap.agents
    assert (j1.state, j1.restarts, j1.direction, j1.step) == ("restarting", 2, -1, 0.02)
    assert j1.heartbeat_age is not None and j1.heartbeat_age < 1.0  # its own heartbeat, just seen
    assert sim.heartbeat_age == pytest.approx(0.05)  # the reply's age, plus the time since the reply
    assert snap.dropped == {"simulator": 0, "joint1": 3, "dash": 1}  # the garbage sample, counted here
    assert snap.rates["status"] > 0 and snap.rates["pose/base"] == 0
    text = text_of(render(snap, 120, 40))
    assert "restarting" in text and "locked @ 28.6°" in text


def test_store_history_rates_and_staleness_follow_the_clock(store):
    store.poll()
    cb = store.session.callbacks["arph/default/pose/ee"]
    for k in range(600):  # 30 s of samples every 0.05 s; one distance kept per 0.1 s
        store.clock.now += 0.05
        cb(sample("arph/default/pose/ee", encode(EePose(p=[0.5, 0.5 + k * 1e-4], tick=k, t=0.0))))
    assert store.snapshot().arm is None  # no status reply for 30 s: the swarm is gone, wait for it again
    store.poll()
    snap = store.snapshot()
    assert len(snap.history) == dashboard.HISTORY
    assert snap.history[-1] == pytest.approx(599e-4) and snap.history[-1] > snap.history[0]
    assert snap.rates["pose/ee"] == pytest.approx(20.0, abs=1.0)  # 20 samples in the last second
    store.clock.now += 0.5
    assert store.snapshot().ee == (0.5, 0.5 + 599e-4)  # the bus is still fresh ...
    store.clock.now += 1.0
    assert store.snapshot().ee == (1.0, 0.0)  # ... until it has been silent a second: then the reply's


# --- total: any snapshot renders, any reply makes a snapshot -------------------------------------------------------

HOSTILE_NUMBERS = st.one_of(
    st.none(), st.floats(), st.sampled_from([math.nan, math.inf, -math.inf, 1e308, -1e308, 5e-324]), st.integers(),
)  # fmt: skip
ANYTHING = st.recursive(
    st.one_of(HOSTILE_NUMBERS, st.booleans(), st.text(max_size=30)),
    lambda inner: st.one_of(st.lists(inner, max_size=8), st.dictionaries(st.text(max_size=10), inner, max_size=8)),
    max_leaves=30,
)
rows = st.builds(
    AgentRow, name=st.text(max_size=20), role=st.text(max_size=10), pid=st.one_of(st.none(), st.integers()),
    state=st.sampled_from(["running", "frozen", "dead", "restarting", "?"]), restarts=st.integers(),
    direction=st.one_of(st.none(), st.integers(-2, 2)), step=HOSTILE_NUMBERS, heartbeat_age=HOSTILE_NUMBERS,
)  # fmt: skip
points = st.one_of(st.none(), st.lists(HOSTILE_NUMBERS, max_size=5).map(tuple))
snapshots = st.builds(
    Snapshot, endpoint=st.just(EP), swarm=st.just(SWARM),
    arm=st.one_of(st.none(), st.sampled_from(["planar5", "manus", "mobile-manus", "nope", ""])),
    mode=st.text(max_size=10), clock=st.text(max_size=10), tick=st.one_of(st.none(), st.integers()),
    rate_hz=HOSTILE_NUMBERS, goal=points, ee=points, distance=HOSTILE_NUMBERS,
    history=st.lists(st.one_of(st.floats(), st.sampled_from([math.nan, math.inf, 1e308, -1e308])), max_size=150).map(tuple),
    joints=st.lists(st.text(max_size=8), max_size=8).map(tuple), q=st.lists(HOSTILE_NUMBERS, max_size=8).map(tuple),
    faults=st.dictionaries(st.text(max_size=8), st.tuples(st.text(max_size=8), HOSTILE_NUMBERS), max_size=4),
    agents=st.lists(rows, max_size=8).map(tuple),
    rates=st.dictionaries(st.sampled_from(dashboard.FAMILIES), HOSTILE_NUMBERS.filter(lambda v: v is not None)),
    dropped=st.dictionaries(st.text(max_size=8), st.integers()), base=points, status_age=HOSTILE_NUMBERS,
    error=st.text(max_size=40), alarms=st.lists(st.text(max_size=60), max_size=3).map(tuple),
)  # fmt: skip


@pytest.mark.filterwarnings("error::RuntimeWarning")  # a warning printed over the live screen garbles it
@settings(max_examples=150, deadline=None)
@given(snap=snapshots, width=st.integers(1, 160), height=st.integers(1, 50))
def test_any_snapshot_renders(snap, width, height):
    """NaN, inf, huge, empty, points of the wrong size, unknown arms: the render draws, never raises or warns."""
    text_of(render(snap, width, height), width, height)


@pytest.mark.filterwarnings("error::RuntimeWarning")
@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(reply=st.dictionaries(st.sampled_from(list(STATUS_REPLY) + ["alarms", "base", "x"]), ANYTHING))
@example(reply={"goal": [0.0, 4.2802217496721805e306]})  # found by this test: a finite goal off every canvas
def test_any_status_reply_makes_a_snapshot_that_renders(monkeypatch, reply):
    """What a status reply holds is another process's data: whatever it is, the store's snapshot draws."""
    session = FakeSession()  # the same patches for every example: they only differ in the reply
    monkeypatch.setattr(dashboard, "open_session", lambda conf: session)
    monkeypatch.setattr(dashboard, "call", lambda verb, args, ep, swarm, **kw: STATUS_REPLY | reply)
    with DashStore(EP, SWARM, clock=FakeClock()) as s:
        s.connect()
        s.poll()
        text_of(render(s.snapshot(), 120, 40))


def test_an_alarm_is_shown():
    text = text_of(render(planar5_snapshot(alarms=("simulator gave up after 5 restarts",)), 120, 40))
    assert "ALARM simulator gave up after 5 restarts" in text
