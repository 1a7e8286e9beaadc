"""The base agent's certainty grid and its way round what it holds (``agents/echo_map.py``): a wall the belt reads is
held and the space before it free, a way through a door heads for the door, an empty room leaves the straight way,
and whatever the belt reads the grid stays within its bounds and the way is a finite point or none."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from arph.agents.echo_map import EchoMap, MapParams
from arph.sim.belt import ranges
from arph.sim.robots import load_robot
from arph.sim.scene import Scene, Shape, load_scene

ARM, BODY = load_robot("mobile-manus")
WALL = Scene("wall", (Shape("wall", "north", (0.0, 2.0, 1.0), (10.0, 0.1, 2.0)),))  # its face at y = 1.95


def _look(grid: EchoMap, scene: Scene, poses, goal, seed: int = 0, ticks: int = 30) -> None:
    rng = np.random.default_rng(seed)
    for pose in poses:
        base = np.asarray(pose, dtype=float)[None]
        for _ in range(ticks):
            grid.see(ranges(BODY.belt, scene, base, rng), base, goal)


def _cell(grid: EchoMap, x: float, y: float) -> tuple[int, int]:
    o = grid.origin[0]
    return int((y - o[1]) / grid.params.cell_m), int((x - o[0]) / grid.params.cell_m)


def test_a_wall_the_belt_reads_is_held_and_the_space_before_it_free():
    grid = EchoMap(BODY, 0.01)
    goal = np.array([[0.0, 4.0, 0.8]])
    _look(grid, WALL, [(0.0, 0.8, math.pi / 2), (0.3, 0.9, math.pi / 2 + 0.3), (-0.3, 0.9, math.pi / 2 - 0.3)], goal)
    held = grid.odds[0] > grid.params.held
    for x in (-0.4, -0.2, 0.0, 0.2, 0.4):
        assert held[_cell(grid, x, 1.91)] or held[_cell(grid, x, 1.96)]  # the wall's face, within a cell
        assert grid.odds[0][_cell(grid, x, 1.6)] < 0 and grid.odds[0][_cell(grid, x, 1.4)] < 0
    assert not held[_cell(grid, 0.0, 3.0)]  # beyond the wall nothing was heard: unknown, not held


def test_a_way_through_a_door_heads_for_the_door():
    """In front of the middle wall of ``room-doorway``, the goal beyond it: the way leads toward the 85 cm door."""
    scene = load_scene("room-doorway")
    grid = EchoMap(BODY, 0.01)
    goal = np.array([[1.2, 6.6, 0.8]])
    poses = [(1.5, 3.0, h) for h in np.radians([60, 75, 90, 105, 120, 45, 30, 150, 180, 210])]
    poses += [(2.2, 3.0, math.radians(70)), (1.0, 2.0, math.pi)]  # the west wall seen too: the door is the way
    _look(grid, scene, poses, goal)
    base = np.array([[1.5, 3.0, math.pi / 2]])
    grid.ticks[:] = 1  # a fresh field now
    via = grid.way(base, goal)[0]
    assert np.isfinite(via).all()
    i, j0 = _cell(grid, 2.3, 4.0)
    door = grid.field[0][i, j0 : _cell(grid, 3.15, 4.0)[1]].min()
    assert np.isfinite(door) and door < grid.field[0][_cell(grid, 1.5, 3.0)]  # the way goes through the door
    assert via[0] > 1.9 and via[1] > 3.0  # east, toward the door (2.3-3.15 m), not west round the wall


def test_a_goal_on_a_table_near_its_corner_is_reached_from_a_standpoint_square_to_its_side():
    """The straight way never crosses the table, yet it ends at the table's corner: within the goal's region the way
    leads to a standpoint facing the table's long side, the arm's foot within reach."""
    table = Scene("table", (Shape("box", "table", (0.0, 2.0, 0.36), (1.2, 0.7, 0.72)),))  # its south face at y = 1.65
    grid = EchoMap(BODY, 0.01)
    goal = np.array([[0.35, 1.93, 0.8]])
    path = ((0.0, 0.0), (0.6, 0.2), (1.2, 0.5), (1.6, 1.0))  # coming from the south-east, looking round
    _look(grid, table, [(x, y, h) for x, y in path for h in np.radians([60, 90, 120, 150])], goal)
    base = np.array([[1.1, 1.4, math.radians(150)]])  # beside the table's east end, the goal 0.92 m off
    grid.ticks[:] = 1
    assert np.isfinite(grid.way(base, goal)).all()
    for _ in range(400):  # follow the way a centimetre a tick, facing the goal
        grid.ticks[:] = 1
        via = grid.way(base, goal)[0]
        if np.isnan(via).all():
            break
        base[0, :2] += 0.01 * (via - base[0, :2]) / np.linalg.norm(via - base[0, :2])
        base[0, 2] = math.atan2(goal[0, 1] - base[0, 1], goal[0, 0] - base[0, 0])
    assert grid.at_standpoint(goal)[0]
    assert base[0, 1] + BODY.footprint.front * math.sin(base[0, 2]) < 1.65  # before the long side, not at the corner
    assert abs(base[0, 2] - math.pi / 2) < math.radians(20)
    beyond = np.array([[0.0, 2.6, 0.8]])  # a new goal beyond the table: a way round it at once, not the last one
    grid.ticks[:] = 2  # not a tick of the regular replan
    via = grid.way(base, beyond)[0]
    assert np.isfinite(via).all() and np.hypot(*(via - base[0, :2])) > grid.params.cell_m


def test_an_empty_room_leaves_the_straight_way():
    grid = EchoMap(BODY, 0.01)
    base, goal = np.array([[0.0, 0.0, 0.0]]), np.array([[3.0, 1.0, 0.8]])
    grid.see(np.full((1, BODY.belt.count), BODY.belt.max_m), base, goal)
    assert np.isnan(grid.way(base, goal)).all()


@settings(max_examples=30, deadline=None)
@given(
    readings=st.lists(st.lists(st.floats(0.05, 3.0), min_size=8, max_size=8), min_size=1, max_size=12),
    x=st.floats(-5, 5), y=st.floats(-5, 5), heading=st.floats(-math.pi, math.pi),
    gx=st.floats(-8, 8), gy=st.floats(-8, 8),
)  # fmt: skip
def test_whatever_the_belt_reads_the_grid_is_bounded_and_the_way_finite_or_none(readings, x, y, heading, gx, gy):
    p = MapParams(every=1, replan=1)
    grid = EchoMap(BODY, 0.01, p)
    goal = np.array([[gx, gy, 0.8]])
    for k, belt in enumerate(readings):
        base = np.array([[x + 0.1 * k, y, heading + 0.2 * k]])
        grid.see(np.array([belt]), base, goal)
        via = grid.way(base, goal)
        assert np.isnan(via).all() or np.isfinite(via).all()
    assert (grid.odds >= p.least).all() and (grid.odds <= p.most).all()


def test_a_grid_moved_with_its_platform_keeps_what_it_had_mapped():
    grid = EchoMap(BODY, 0.01)
    goal = np.array([[0.0, 4.0, 0.8]])
    _look(grid, WALL, [(0.0, 0.8, math.pi / 2)], goal)
    before = grid.odds[0][_cell(grid, 0.0, 1.5)], grid.odds[0][_cell(grid, 0.2, 1.96)]
    for x, y in ((6.0, 0.8), (6.0, -4.0), (3.0, 0.8)):  # off the grid's edge: it grows, then moves back
        grid.see(np.full((1, BODY.belt.count), BODY.belt.max_m), np.array([[x, y, 0.0]]), goal)
        assert grid.origin[0, 0] + grid.shape[1] * grid.params.cell_m > x + grid.params.border_m / 2
        assert grid.origin[0, 1] < y - grid.params.border_m / 2
        assert (grid.odds[0][_cell(grid, 0.0, 1.5)], grid.odds[0][_cell(grid, 0.2, 1.96)]) == before


def test_a_goal_far_beyond_the_room_lays_out_a_grid_of_bounded_size():
    """A goal 1 km off (within ``arph goal``'s bound) asked for a grid of 2e8 cells, and the base agent died of it."""
    grid = EchoMap(BODY, 0.01)
    base, goal = np.array([[0.0, 0.0, 0.0]]), np.array([[700.0, 700.0, 0.5]])
    for _ in range(2):
        grid.see(np.full((1, BODY.belt.count), 1.0), base, goal)
        assert np.isnan(grid.way(base, goal)).all() or np.isfinite(grid.way(base, goal)).all()
    side = 2 * (grid.params.span_m + 2 * grid.params.border_m) / grid.params.cell_m
    assert grid.shape[0] <= side and grid.shape[1] <= side
