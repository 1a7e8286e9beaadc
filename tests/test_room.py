"""The room's pure core: the belt reads what stands in its cones, the contact rule stops what would run into
something (and nothing else), the base's keep-clear judges a motion by where the platform can still stop, the
go-round rule starts only when the platform is held back, and ``arph bench room`` keeps its JSON contract."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from arph.agents.base import BaseAgent
from arph.agents.clearway import Clearway
from arph.agents.go_round import GoRound
from arph.agents.msma import MsmaParams
from arph.agents.policy import Observation
from arph.agents.team import msma_team
from arph.bench.room import run_room
from arph.cli.app import full
from arph.sim.belt import BeltGeometry, ranges, true_ranges
from arph.sim.contact import HORIZON_M, Room
from arph.sim.robots import load_robot
from arph.sim.scene import MAX_SHAPES, MAX_SUBSETS, Scene, Shape, load_scene

ARM, BODY = load_robot("mobile-manus")
WALL = Scene("wall", (Shape("wall", "north", (0.0, 2.0, 1.0), (10.0, 0.1, 2.0)),))  # its face at y = 1.95


def test_a_sensor_facing_a_wall_reads_its_distance_and_one_facing_away_nothing():
    belt = BeltGeometry()
    facing = np.array([0.0, 0.0, math.pi / 2])  # heading +y: the middle sensors face the wall
    true = true_ranges(belt, WALL, facing)[0]
    ahead = 1.95 - belt.x  # from the front edge
    middle = np.abs(belt.angles()) < 0.3
    assert np.all(true[middle] >= ahead - 1e-9) and np.all(true[middle] <= ahead / math.cos(math.radians(15)) + 0.3)
    away = true_ranges(belt, WALL, np.array([0.0, 0.0, -math.pi / 2]))[0]
    assert np.all(np.isinf(away))


def test_the_belt_reads_noise_dropouts_and_its_limits_as_a_real_one():
    belt = BeltGeometry()
    rng = np.random.default_rng(5)
    base = np.tile([0.0, 0.0, math.pi / 2], (4000, 1))
    read = ranges(belt, WALL, base, rng)
    true = true_ranges(belt, WALL, base)
    heard = np.isfinite(true)
    assert np.all((read >= belt.min_m) & (read <= belt.max_m))
    assert np.all(read[~heard] == belt.max_m)  # nothing in range: no echo
    dropped = np.mean(read[heard] == belt.max_m)
    assert 0.5 * belt.dropout < dropped < 2 * belt.dropout
    err = (read - true)[heard & (read < belt.max_m)]
    assert abs(err.mean()) < 0.005 and 0.005 < err.std() < 0.05


def test_the_contact_rule_stops_the_platform_at_a_wall_and_lets_it_leave():
    room = Room(BODY, WALL)
    q = BODY.home()[0]
    base = np.array([0.0, 1.2, math.pi / 2])
    now = room.clearance(q, base)
    stopped = 0
    for _ in range(400):  # drive into the wall at 3 mm a tick
        ahead = BODY.drive(base, np.float64(0.3), np.float64(0.0), 0.01)
        q1, base1, contact, now = room.step(now, q, base, q, ahead)
        stopped += bool(contact.base)
        base = base1
        assert now.base >= 0 and now.arm >= 0  # never in contact
    assert stopped > 0 and now.base < 0.005
    back = BODY.drive(base, np.float64(-0.3), np.float64(0.0), 0.01)
    assert not room.step(now, q, base, q, back)[2].base  # out of contact: never stopped


def test_the_arm_is_stopped_at_the_floor_and_clearances_read_at_most_the_horizon():
    room = Room(BODY, Scene("empty"))
    q, base = np.zeros(ARM.n), np.zeros(3)  # the arm stretched forward, level with the shoulder
    now = room.clearance(q, base)
    assert now.base == HORIZON_M and 0 < now.arm <= HORIZON_M
    down = q.copy()
    hits = 0
    for _ in range(400):  # the shoulder lowers the arm, beyond the platform's front, toward the floor
        down[1] -= 0.005
        q1, _, contact, now = room.step(now, q, base, down.copy(), base)
        hits += bool(contact.arm)
        q = q1
        down = q.copy()
    assert hits > 0 and now.arm >= 0


@settings(max_examples=60, deadline=None)
@given(st.sampled_from(["room-table", "room-doorway"]), st.floats(-1, 7), st.floats(-1, 8), st.floats(0, 1.5),
       st.floats(0.01, 1.5), st.floats(0.05, 1.0), st.booleans(), st.integers(0, 2**32 - 1))  # fmt: skip
def test_a_scene_around_points_leaves_out_only_shapes_beyond_the_radius(name, x, y, z, spread, radius, flat, seed):
    """What ``around`` leaves out is farther than the radius from every point (on the floor's plane too), so a
    distance read up to the radius is the same without it."""
    scene = load_scene(name)
    pts = np.array([x, y, z]) + np.random.default_rng(seed).uniform(-spread, spread, (12, 3))
    kept = scene.around(pts[:, :2] if flat else pts, radius).shapes
    for shape in set(scene.shapes) - set(kept):
        alone = Scene("", (shape,))
        far = alone.distance_2d(pts[:, :2], 10.0) if flat else alone.distance(pts, floor=False)
        assert far.min() >= radius - 1e-9, shape.name


def test_a_scene_of_many_shapes_keeps_a_bounded_number_of_subsets():
    """A robot roaming among many shapes meets a new subset near it again and again: the scene keeps only the last few."""
    shapes = tuple(Shape("cylinder", f"post{i}", (0.5 * (i % 16), 0.5 * (i // 16), 0.25), (0.0, 0.0, 0.5), radius=0.05)
                   for i in range(MAX_SHAPES))  # fmt: skip
    scene = Scene("posts", shapes)
    rng = np.random.default_rng(0)
    met = set()
    for _ in range(500):
        near = scene.around(rng.uniform(0, 8, (4, 3)), 0.3)
        assert set(near.shapes) <= set(shapes)
        met.add(near.shapes)
    assert len(met) > 2 * MAX_SUBSETS  # the bound is what keeps the cache small ...
    assert len(scene.cached("around", dict)) <= MAX_SUBSETS and len(scene._arrays) <= 8  # ... all the scene keeps


@settings(max_examples=40, deadline=None)
@given(st.floats(-3, 3), st.floats(-3, 3), st.floats(-math.pi, math.pi), st.integers(0, 2**32 - 1))
def test_a_focused_room_gives_the_whole_scenes_clearances(x, y, heading, seed):
    """One robot judged against the shapes near it alone reads what the whole scene gives."""
    scene = load_scene("room-table")
    base = np.array([x + 3, y + 2.5, heading])
    q = np.random.default_rng(seed).uniform(ARM.lower, ARM.upper)
    whole, focused = Room(BODY, scene), Room(BODY, scene)
    focused.focus(base)
    a, b = whole.clearance(q, base), focused.clearance(q, base)
    assert a.arm == pytest.approx(b.arm, abs=1e-12) and a.base == pytest.approx(b.base, abs=1e-12)


def test_a_motion_toward_an_echo_is_not_clear_and_one_away_is():
    way = Clearway(BODY, 0.01)
    base = np.array([[0.0, 1.2, math.pi / 2]])
    belt = true_ranges(BODY.belt, WALL, base)
    way.see(np.where(np.isfinite(belt), belt, BODY.belt.max_m), base)
    echoes = way.nearest(base)
    v = np.array([[0.3, 0.0]])
    w = np.zeros((1, 2))
    toward, still = way.clearance(base, v, w, echoes)[0]
    assert toward < still  # braking from 0.3 m/s still carries the platform nearer


def _base_alone(scene: Scene, q: np.ndarray, base: np.ndarray, goal: tuple[float, float, float], ticks: int):
    """The base agent driving the platform in ``scene`` toward ``goal`` for ``ticks``, the arm held at ``q``, the
    simulator's clearance of it shown: asserts the contact rule never stopped the platform; its pose and clearance."""
    agent = BaseAgent(BODY, 0.01)
    agent.reset(1)
    room = Room(BODY, scene)
    now = room.clearance(q, base)
    vw = np.zeros(2)
    rng = np.random.default_rng(0)
    for tick in range(ticks):
        belt = ranges(BODY.belt, scene, base, rng)
        obs = Observation(goal=np.array([goal]), episode=np.zeros(1, int), tick=np.array([tick]), q=q[None],
                          ee=BODY.fk(q, base)[None], base=base[None], vw=vw[None], belt=belt,
                          clearance=np.atleast_1d(now.arm))  # fmt: skip
        v, w = BODY.limit(*agent.act(obs)[0], *vw, 0.01)
        q, base1, contact, now = room.step(now, q, base, q, BODY.drive(base, np.float64(v), np.float64(w), 0.01))
        assert not contact.base
        base, vw = base1, np.array([v, w])
    return base, now


def test_the_base_never_drives_into_what_its_belt_hears():
    """A goal beyond a wall: the platform drives toward it and stops clear of the wall, by the belt alone."""
    base, now = _base_alone(WALL, BODY.home()[0], np.array([0.0, 0.0, math.pi / 2]), (0.0, 4.0, 0.8), 1500)
    assert base[1] > 0.5 and now.base > 0  # it went toward the goal, and stopped clear


@pytest.mark.parametrize("posture", ["stretched toward a post", "at home"])
def test_the_base_never_sweeps_its_arm_into_something(posture):
    """The platform turns in place toward a goal behind it, its arm held (as the model agents hold it through such
    a turn): stretched out beside a post the turn would sweep it into, the platform stops short of it by the
    simulator's clearance alone; at home, clear of the post, it turns on as freely as before."""
    post = Scene("post", (Shape("box", "post", (0.8 * math.cos(0.6), 0.8 * math.sin(0.6), 0.6), (0.1, 0.1, 1.2)),))
    q = np.array([-math.pi / 2, 0.3, 0.0, 0.0, 0.0, 0.0]) if posture != "at home" else BODY.home()[0]
    base, now = _base_alone(post, q, np.array([0.0, 0.0, math.pi / 2]), (-3.0, -3.0, 0.8), 300)
    turned = math.degrees(base[2]) - 90
    if posture == "at home":
        assert turned > 60
    else:
        assert 5 < turned < 30 and 0 < now.arm < 0.02  # it turned up to the post, and stopped there


def test_going_round_starts_only_when_held_back_without_progress():
    rule = GoRound(BODY, 0.01)
    belt = np.full((1, BODY.belt.count), 3.0)
    args = dict(bearing=np.zeros(1), dist=np.full(1, 3.0), wanted=np.full(1, 0.3), approach=np.ones(1, bool))
    for _ in range(rule.params.patience + 5):  # driving freely: never
        going, *_ = rule.step(belt, gap=np.full(1, 2.0), admitted=np.full(1, 0.3), **args)
        assert not going.any()
    gap = 2.0
    for _ in range(rule.params.patience - 1):  # held back, but the arm gets nearer: the arm's turn goes on
        gap -= 0.01
        going, *_ = rule.step(belt, gap=np.full(1, gap), admitted=np.zeros(1), **args)
        assert not going.any()
    for _ in range(rule.params.patience + 1):  # held back, no progress: it goes round
        going, *_ = rule.step(belt, gap=np.full(1, gap), admitted=np.zeros(1), **args)
    assert going.all()


@pytest.mark.parametrize("bearing_deg, goes", [(0.0, True), (60.0, True), (120.0, False), (-170.0, False)])
def test_an_echo_close_ahead_is_in_the_way_only_of_a_goal_ahead(bearing_deg, goes):
    """A wall 0.4 m ahead, the goal 3 m off: going round starts at once toward a goal ahead; with the goal behind,
    the wall is not in its way (the approach turns to face the goal; going round it would lead off along the wall)."""
    rule = GoRound(BODY, 0.01)
    belt = np.full((1, BODY.belt.count), 3.0)
    belt[0, np.abs(BODY.belt.angles()) < math.radians(45)] = 0.4
    going, *_ = rule.step(belt, np.full(1, math.radians(bearing_deg)), np.full(1, 3.0), np.full(1, 2.0),
                          np.full(1, 0.3), np.full(1, 0.3), np.ones(1, bool))  # fmt: skip
    assert bool(going[0]) is goes


def test_bench_room_keeps_its_json_contract(tmp_path):
    out = tmp_path / "room.json"
    result = CliRunner().invoke(full(), ["bench", "room", "--scene", "room-table", "--episodes", "2", "--max-seconds", "2",
                                         "--json", str(out)])  # fmt: skip
    assert result.exit_code == 0, result.output
    data = json.loads(out.read_text())
    assert data["scene"] == "room-table" and set(data["summary"]) >= {
        "episodes",
        "reached",
        "collisions",
        "min_clearance_m",
    }
    assert data["summary"]["episodes"] == 2 and len(data["episodes"]) == 2
    for row in data["episodes"]:
        assert set(row) >= {"start", "goal", "reached", "collisions", "min_clearance_m", "seconds"}
        assert len(row["start"]) == 3 and list(row["goal"]) in [list(g) for g in load_scene("room-table").goals]


def test_a_batch_episode_stops_at_contact_and_counts_it():
    """Whatever the agents do, nothing in the batch goes into contact; what the rule stopped is counted."""
    r = run_room(BODY, load_scene("room-doorway"), 3, seed=2, max_seconds=3)
    assert np.all(r.min_clearance_arm >= 0) and np.all(r.min_clearance_base >= 0)
    assert r.collisions.dtype.kind == "i" and np.all(r.collisions >= 0)
    assert np.all(r.path_m >= 0) and r.trail.shape[0] == 3


@pytest.mark.parametrize(("clearance", "waits"), [(0.3, True), (0.01, False)])
def test_an_arm_near_something_does_not_wait_out_a_turn_in_place(clearance, waits):
    """While the platform turns in place toward a far goal the model agents hold their joints (``agents/ahead.py``),
    but not with the arm within twice its margin of something: the turn would sweep the arm into it."""
    arm, body = load_robot("mobile-manus")
    team = msma_team(arm, "model", 0.01, MsmaParams(), body=body, room=Room(body, load_scene("room-table")))
    team.reset(1)
    q, base = body.home()
    goal = np.array([[4.9, 3.78, 0.77]])
    moved = []
    for tick in range(5):
        obs = Observation(goal=goal, episode=np.zeros(1, int), tick=np.array([tick]), ee=body.fk(q, base)[None],
                          q=q[None], base=base[None], vw=np.array([[0.0, 0.4]]), base_cmd=np.array([[0.0, 0.4]]),
                          clearance=np.array([clearance]))  # fmt: skip
        moved.append(np.abs(team.act(obs)[0]).max())
    assert (max(moved) == 0.0) == waits


def test_an_agent_that_spent_its_explorations_in_a_room_goes_on_deciding():
    """A model agent in a room whose exploration budget is spent and whose stuck watch is due goes back toward its
    best value: its masks stay boolean (a Python ``False`` negated is -1, which made them integers, and an agent
    process of a long room episode with a broken joint raised there)."""
    arm, body = load_robot("mobile-manus")
    team = msma_team(arm, "model", 0.01, MsmaParams(), body=body, room=Room(body, load_scene("room-table")))
    team.reset(1)
    q, base = body.home()
    obs = Observation(goal=np.array([[4.9, 3.78, 0.77]]), episode=np.zeros(1, int), tick=np.array([0]),
                      ee=body.fk(q, base)[None], q=q[None], base=base[None], vw=np.zeros((1, 2)),
                      base_cmd=np.zeros((1, 2)), clearance=np.array([0.01]))  # fmt: skip
    team.act(obs)
    for agent in team.agents[:3]:
        agent.explored[:] = MsmaParams().max_explorations
        agent.idle[:] = 10 * MsmaParams().patience
        agent.mark[:] = 0.0
    dq = team.act(obs)
    assert np.all(np.isfinite(dq))
