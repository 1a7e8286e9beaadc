"""The room as the swarm's processes, the CLI and the views take it: a scene checked for the robot before anything
starts (one line naming the shape and the problem, exit 2), carried by the process specs, drawn by the dashboard and
the Foxglove view; no garbled scene file does more than a ``SceneError``."""

from __future__ import annotations

import io
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from rich.console import Console
from typer.testing import CliRunner

from arph.bench.room import START_CLEAR_M, start_poses
from arph.bench.room_swarm import summary
from arph.bus.process import AgentSpec, SimulatorSpec
from arph.cli.app import full
from arph.cli.dashboard.render import natural_height, render
from arph.cli.dashboard.store import Snapshot, outlines
from arph.cli.dashboard.topview import TopView, clip
from arph.sim.contact import Room
from arph.sim.placement import check_goal, scene_for, start_pose
from arph.sim.robots import load_robot
from arph.sim.scene import SceneError, load_scene, scene_from_toml
from arph.sim.world import World

ARM, BODY = load_robot("mobile-manus")
PLANAR = load_robot("planar5")
runner = CliRunner()

BAD = {
    "overlap.toml": ('[[box]]\nname = "a"\ncenter = [2, 2, 0.5]\nsize = [1, 1, 1]\n'
                     '[[box]]\nname = "b"\ncenter = [2.4, 2, 0.5]\nsize = [1, 1, 1]\n', "box 'a' and box 'b' overlap"),
    "nan.toml": ('[[cylinder]]\nname = "post"\ncenter = [2, nan]\nradius = 0.1\nheight = 1\n', "cylinder 'post'"),
    "negative.toml": ('[[box]]\nname = "crate"\ncenter = [2, 2, 0.5]\nsize = [1, -1, 1]\n', "box 'crate': sizes"),
    "malformed.toml": ('[[wall]]\nname = "w"\nfrom = [0, 0]\n', "wall 'w': missing to"),
    "start.toml": ('[start]\nbase = [2, 2, 0]\n[[box]]\nname = "crate"\ncenter = [2, 2, 0.3]\nsize = [0.5, 0.5, 0.6]\n',
                   "puts the platform in contact with box 'crate'"),
    "goal.toml": ('[[box]]\nname = "table"\ncenter = [3, 3, 0.36]\nsize = [1, 1, 0.72]\n'
                  '[[goal]]\nname = "cup"\np = [3, 3, 0.5]\n', "goal 'cup'"),
    "graze.toml": ('[[box]]\nname = "table"\ncenter = [3, 3, 0.36]\nsize = [1, 1, 0.72]\n'
                   '[[goal]]\nname = "cup"\np = [3, 3, 0.74]\n', "goal 'cup' [3.0, 3.0, 0.74] is 0.020 m from box 'table'"),
    "walled.toml": ('[start]\nbase = [1.5, 1.5, 0]\n' + "".join(
        f'[[wall]]\nname = "{n}"\nfrom = {a}\nto = {b}\n' for n, a, b in (
            ("south", [-0.05, 0], [3.05, 0]), ("north", [-0.05, 3], [3.05, 3]), ("west", [0, 0.05], [0, 2.95]),
            ("east", [3, 0.05], [3, 2.95]))) + '[[goal]]\nname = "cup"\np = [6, 1.5, 0.8]\n',
        "goal 'cup' [6.0, 1.5, 0.8] is walled off"),
    "toml.toml": ("[[box]\n", "not valid TOML"),
}  # fmt: skip


@pytest.fixture
def bad_scenes(tmp_path):
    out = {}
    for name, (text, message) in BAD.items():
        (tmp_path / name).write_text(text)
        out[str(tmp_path / name)] = message
    return out


def _one_line_error(result, message: str) -> None:
    assert result.exit_code == 2, result.output
    lines = [line for line in result.output.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: ") and message in lines[0], result.output


NOWHERE = ["--connect", "tcp/127.0.0.1:9"]  # nothing listens: a command that got past its options would say so


@pytest.mark.parametrize("command", [["up", "--arm", "mobile-manus", "--headless"], ["agent", "joint1", *NOWHERE],
                                     ["dash", "--once", *NOWHERE], ["bench", "room", "--episodes", "1"]])  # fmt: skip
def test_a_bad_scene_is_one_line_naming_the_shape_on_every_command(bad_scenes, command):
    for path, message in bad_scenes.items():
        if command[0] != "up" and path.endswith(("start.toml", "graze.toml", "walled.toml")):
            continue  # the robot's checks (its outline, its links' radius): `agent` makes them once the swarm answers
        _one_line_error(runner.invoke(full(), [*command, "--scene", path]), message)


def test_an_unknown_scene_a_fixed_arm_and_a_start_in_a_wall_are_refused():
    app = full()
    _one_line_error(
        runner.invoke(app, ["up", "--arm", "mobile-manus", "--scene", "kitchen"]), "unknown scene 'kitchen'"
    )
    _one_line_error(runner.invoke(app, ["up", "--scene", "room-table"]), "planar5 has a fixed base")
    _one_line_error(runner.invoke(app, ["up", "--arm", "mobile-manus", "--scene", "room-table", "--start", "0.1", "2", "0"]),
                    "contact with wall 'west'")  # fmt: skip
    _one_line_error(runner.invoke(app, ["up", "--start", "1", "1", "0"]), "--start places a mobile platform")
    _one_line_error(runner.invoke(app, ["up", "--arm", "mobile-manus", "--start", "1", "nan", "0"]), "finite")


@settings(max_examples=200, deadline=None, suppress_health_check=list(HealthCheck))
@given(st.text(max_size=400) | st.lists(st.sampled_from([
    "[[box]]\n", "[[cylinder]]\n", "[[wall]]\n", "[[goal]]\n", "[start]\n", 'name = "x"\n', "center = [1, 2, 0.5]\n",
    "center = [1, 2]\n", "size = [0.5, 0.5, 0.5]\n", "size = [0, -1, nan]\n", "radius = 0.2\n", "radius = inf\n",
    "height = 1\n", "height = 1e400\n", "from = [0, 0]\n", "to = [3, 0]\n", "to = [0, 0]\n", "p = [1, 2, 0.5]\n",
    "p = [1, 2, -1]\n", "x = [0, 1]\n", "y = [1, 0]\n", "base = [1, 1, 90]\n", "yaw_deg = 1e308\n", "bottom = -5\n",
    "name = 3\n", "thickness = 0.001\n", "box = 1\n", "= =\n", "[[box]]\nname = 'a'\n",
]), max_size=30).map("".join))  # fmt: skip
def test_a_garbled_scene_file_is_a_scene_error_and_nothing_else(text):
    try:
        scene = scene_from_toml(text, "fuzz")
        scene_for_robot(scene)
    except SceneError as exc:
        assert "\n" not in str(exc)


def scene_for_robot(scene) -> None:
    room = Room(BODY, scene)
    from arph.sim.placement import check_start

    check_start(room, start_pose(scene, BODY))
    for p in scene.goals:
        check_goal(room, p)


def test_built_in_scenes_fit_the_mobile_arm_and_start_where_they_say():
    for name in ("empty", "room-table", "room-doorway"):
        scene = scene_for(name, ARM, BODY)
        assert np.allclose(start_pose(scene, BODY), scene.start if scene.start else BODY.home()[1])
    assert scene_for("empty", *PLANAR).name == "empty"


def test_a_goal_the_gripper_cannot_be_at_clear_is_refused():
    room = Room(BODY, load_scene("room-table"))
    check_goal(room, [4.1, 3.72, 0.8])
    with pytest.raises(SceneError, match="inside box 'table'"):
        check_goal(room, [4.4, 3.9, 0.5])
    with pytest.raises(SceneError, match="from the floor"):
        check_goal(room, [2.0, 2.0, 0.01])
    with pytest.raises(SceneError, match="below the floor"):
        check_goal(room, [2.0, 2.0, -1.0])


def test_a_goal_beyond_the_walls_is_refused_and_one_through_the_door_is_not():
    room, start = Room(BODY, load_scene("room-doorway")), start_pose(load_scene("room-doorway"), BODY)
    check_goal(room, [1.2, 6.6, 0.8], base=start)  # the next room's table, through the 85 cm door
    check_goal(room, [3.6, 7.0, 0.8], base=[3.0, 6.0, 0.0])  # and from there
    with pytest.raises(SceneError, match=r"goal \[2.0, 9.5, 0.8\] is walled off: nowhere the platform can drive from "
                                         r"\(1.50, 1.50\)"):  # fmt: skip
        check_goal(room, [2.0, 9.5, 0.8], base=start)
    check_goal(room, [2.0, 9.5, 0.8])  # without the platform's place, only the gripper's clearance is checked
    check_goal(Room(BODY, load_scene("empty")), [900.0, -900.0, 0.5], base=[0.0, 0.0, 0.0])  # no walls: open floor


def test_a_platform_penned_in_reaches_only_what_is_near_its_pen():
    walls = "".join(f'[[wall]]\nname = "{n}"\nfrom = {a}\nto = {b}\n' for n, a, b in (
        ("south", [-0.05, 0], [1.25, 0]), ("north", [-0.05, 1.6], [1.25, 1.6]), ("west", [0, 0.05], [0, 1.55]),
        ("east", [1.2, 0.05], [1.2, 1.55])))  # fmt: skip
    room = Room(BODY, scene_from_toml(walls, "pen"))
    base = [0.6, 0.8, math.pi / 2]
    check_goal(room, [1.9, 0.8, 0.8], base=base)  # over the east wall, within the arm's reach of the pen
    with pytest.raises(SceneError, match="walled off"):
        check_goal(room, [3.5, 0.8, 0.8], base=base)


def _clear_pose(room: Room, rng: np.random.Generator) -> np.ndarray | None:
    """A platform pose drawn anywhere over the scene's floor where the platform is clear of everything."""
    lo, hi = room.scene.extents()
    base = np.r_[rng.uniform(lo[:, :2].min(axis=0), hi[:, :2].max(axis=0)), rng.uniform(-math.pi, math.pi)]
    return base if float(room.base_clearance(base)) > 0 else None


@settings(max_examples=60, deadline=None)
@given(scene=st.sampled_from(["room-table", "room-doorway"]), seed=st.integers(0, 2**32 - 1))
def test_no_goal_the_platform_can_take_the_gripper_to_is_walled_off(scene, seed):
    """Sound: every point a clear platform pose and a posture of the arm put the gripper at, anywhere the platform
    can stand in the scene (both rooms are one floor), is accepted from where the scene starts the platform."""
    rng = np.random.default_rng(seed)
    room = Room(BODY, load_scene(scene))
    start = start_pose(room.scene, BODY)
    base = None
    while base is None:
        base = _clear_pose(room, rng)
    q = rng.uniform(ARM.lower, ARM.upper)
    p = BODY.fk(q, base)
    try:
        check_goal(room, p, base=start)
    except SceneError as exc:
        assert "walled off" not in str(exc)


def test_the_specs_carry_the_scene_and_the_start():
    sim = SimulatorSpec(arm="mobile-manus", scene="/tmp/room.toml", start=(1.0, -2.5, -1.25))
    assert SimulatorSpec.parse(sim.argv()) == sim
    agent = AgentSpec(arm="mobile-manus", scene="room-table", name="joint2")
    assert AgentSpec.parse(agent.argv()) == agent
    assert "--scene" not in AgentSpec().argv() and "--start" not in SimulatorSpec().argv()


def test_the_world_starts_at_a_given_pose_and_keeps_its_least_clearance():
    scene = load_scene("room-table")
    w = World(ARM, 0.01, body=BODY, scene=scene, base=np.array([3.0, 4.3, math.pi / 2]))
    assert np.allclose(w.base, [3.0, 4.3, math.pi / 2]) and w.least == min(w.clearance(), w.base_clearance())
    for _ in range(300):  # into the north wall: stopped at contact, counted
        w.step(np.zeros(ARM.n), np.array([0.5, 0.0]))
    assert w.collisions >= 1 and w.base_clearance() >= 0 and 0 <= w.least < 0.05
    assert len(w.belt()) == BODY.belt.count and min(w.belt()) <= 0.2


def test_random_starts_are_in_the_start_area_and_clear():
    room = Room(BODY, load_scene("room-table"))
    starts = start_poses(BODY, room, 50, np.random.default_rng(1), BODY.home()[0])
    (x0, x1), (y0, y1) = room.scene.start_area
    assert starts.shape == (50, 3) and np.all((starts[:, 0] >= x0) & (starts[:, 0] <= x1) & (starts[:, 1] >= y0))
    clear = room.clearance(np.broadcast_to(BODY.home()[0], (50, ARM.n)), starts)
    assert np.all(clear.base >= START_CLEAR_M) and np.all(clear.arm > 0)
    rows = [{"reached": True, "collisions": 0, "min_clearance_m": 0.2}, {"reached": False, "collisions": 2,
            "min_clearance_m": None}]  # fmt: skip
    assert summary(rows) == {"episodes": 2, "reached": 1, "collisions": 2, "min_clearance_m": 0.2}


def _room_snapshot(**more) -> Snapshot:
    q, _ = BODY.home()
    fields = dict(arm="mobile-manus", mode="model", clock="lockstep", tick=5, joints=ARM.joints, q=tuple(q),
                  base=(1.5, 1.5, math.pi / 2), goal=(4.1, 3.72, 0.8), ee=(1.5, 1.9, 0.8),
                  room={"collisions": 3, "clearance_m": 0.12, "base_clearance_m": 0.3, "min_clearance_m": -0.004},
                  belt=(3.0, 2.5, 0.4, 3.0, 0.2, 0.05, 1.0, 3.0), obstacles=outlines(load_scene("room-table")))  # fmt: skip
    return Snapshot("tcp/127.0.0.1:7447", "s", **(fields | more))


def _text(snapshot: Snapshot, width: int = 140) -> str:
    console = Console(file=io.StringIO(), width=width, record=True)
    height = natural_height(snapshot) + 4
    console.print(render(snapshot, width, height), height=height)
    return console.export_text()


def test_the_dashboard_shows_collisions_clearances_the_belt_and_the_obstacles():
    text = _text(_room_snapshot())
    assert "collisions 3" in text and "clearance arm 0.120 m" in text and "least -0.004 m" in text
    assert "belt" in text and "0.05" in text and "obstacles" in text
    plain = _text(_room_snapshot(obstacles=()))
    assert "obstacles" not in plain


def test_the_dashboard_draws_any_room_it_is_sent():
    junk = _room_snapshot(room={"collisions": math.nan, "clearance_m": math.inf}, belt=(math.nan, 1e308, -5.0),
                          belt_max=0.0, obstacles=(((math.nan, 1.0), (1e308, -1e308)), ((0.0, 0.0),), "x"))  # fmt: skip
    assert "room" in _text(junk, 100)


def test_an_obstacle_outline_is_clipped_to_the_view():
    assert clip((-10, 5), (30, 5), 20, 10) == (0, 5, 20, 5)
    assert clip((-10, -10), (-5, -1), 20, 10) is None
    rows = TopView([(0.0, 0.0), (0.5, 0.0)], 1.0, obstacles=[[(-100.0, 0.8), (100.0, 0.8)]]).draw(20, 10)
    assert any(line.plain.strip() for line in rows)


def test_the_foxglove_view_draws_the_room_the_belt_and_a_contact():
    foxglove = pytest.importorskip("foxglove")
    from arph.bus.messages import State
    from arph.cli.viz import Viewer, room_of
    from arph.cli.viz_scene import Robot

    class Sink:
        def __init__(self):
            self.messages = []

        def has_sinks(self):
            return True

        def log(self, message, log_time):
            self.messages.append(message)

    sink = Sink()
    viewer = Viewer(foxglove, Robot(ARM, BODY), sink, sink, sink, sink)
    viewer.room = room_of("room-table")
    assert room_of("empty") is None and room_of("nowhere.toml") is None
    q, _ = BODY.home()
    viewer.publish(State(tick=1, t=0.0, q=tuple(q), ee=(1.5, 1.9, 0.8), base=(1.5, 1.5, 1.57), vw=(0.0, 0.0),
                         clearance=-0.01, collisions=2, belt=(3.0,) * 4 + (0.2,) * 4), 0.0)  # fmt: skip
    scene = next(m for m in sink.messages if type(m).__name__ == "SceneUpdate").encode()
    assert b"room" in scene and b"collisions 2" in scene
    tick = next(m for m in sink.messages if isinstance(m, dict))
    assert tick["collisions"] == 2 and tick["clearance_m"] == -0.01
