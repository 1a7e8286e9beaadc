"""Whether a robot can be where a scene puts it, checked before anything starts: the platform's start pose and
the arm's home posture clear of everything, and every goal one the gripper can be at clear (no closer to a shape
or the floor than a link's radius).  A scene is a room a mobile platform drives in: a fixed-base arm takes only
the empty one.  Pure; every refusal is one ``SceneError`` line naming the shape and the problem.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from arph.sim.arm import Arm
from arph.sim.contact import Room
from arph.sim.mobile import MobileArm
from arph.sim.scene import Scene, SceneError, load_scene


def scene_for(name: str | None, arm: Arm, body: MobileArm | None, start: Sequence[float] | None = None,
              drivable: bool = True) -> Scene:  # fmt: skip
    """Scene ``name`` (a built-in or a file; None: the empty room) checked for this robot, started at ``start``
    (x, y, heading rad; None: the scene's start pose, else the robot's home).  With ``drivable``, each of its goals
    one the platform can take the gripper near from there (``sim/floor.py``): what takes goals checks that (the
    swarm's launch, supervisor and simulator), an agent, which takes none, need not build the floor."""
    scene = load_scene(name)
    if body is None:
        if name not in (None, "", "empty"):
            raise SceneError(f"scene {scene.name}: a room is where a mobile platform drives; {arm.name} has a fixed "
                             f"base (--arm mobile-manus)")  # fmt: skip
        return scene
    room, base = Room(body, scene), start_pose(scene, body, start)
    check_start(room, base)
    for where, p in zip(scene.goal_names, scene.goals, strict=True):
        check_goal(room, p, f"scene {scene.name}: goal {where!r}", base if drivable else None)
    return scene


def start_pose(scene: Scene, body: MobileArm, start: Sequence[float] | None = None) -> np.ndarray:
    """Where the platform starts: ``start``, else the scene's start pose, else the robot's home."""
    if start is not None:
        return np.array(start, dtype=float)
    return np.array(scene.start, dtype=float) if scene.start is not None else body.home()[1]


def check_start(room: Room, base: np.ndarray) -> None:
    """SceneError unless the platform at ``base``, its arm at home, is clear of everything."""
    q = room.body.home()[0]
    clear = room.clearance(q, base)
    pose = f"[{base[0]:.3f}, {base[1]:.3f}, {math.degrees(base[2]):.1f} deg]"
    if clear.base <= 0:
        what = _nearest(room, lambda r: float(r.base_clearance(base)))
        raise SceneError(f"scene {room.scene.name}: the start pose {pose} puts the platform in {what} "
                         f"({float(clear.base):+.3f} m)")  # fmt: skip
    if clear.arm <= 0:
        what = _nearest(room, lambda r: float(r.arm_clearance(q, base)))
        raise SceneError(f"scene {room.scene.name}: at the start pose {pose} the arm at home is in {what} "
                         f"({float(clear.arm):+.3f} m)")  # fmt: skip


def check_goal(room: Room, p: Sequence[float], where: str = "goal", base: Sequence[float] | None = None) -> None:
    """SceneError (a ValueError) unless the gripper can be at ``p`` clear: farther than a link's radius from every
    shape and from the floor; and, the platform at ``base``, unless it can drive to where the gripper gets near
    ``p`` (``sim/floor.py``: a goal beyond the walls)."""
    point = np.array(p, dtype=float)
    radius = room.body.footprint.link_radius
    d = float(room.scene.distance(point))
    if d > radius:
        if base is not None and not room.floor.within_reach(np.asarray(base, dtype=float), point):
            at = ", ".join(f"{float(v):.2f}" for v in base[:2])
            raise SceneError(f"{where} {_shown(point)} is walled off: nowhere the platform can drive from ({at}) "
                             f"brings the gripper within reach of it")  # fmt: skip
        return
    shown = _shown(point)
    if d <= 0:
        what = "below the floor" if point[2] <= 0 else f"inside {_shape_at(room.scene, point)}"
        raise SceneError(f"{where} {shown} is {what}")
    near = "the floor" if float(point[2]) <= d + 1e-12 else _shape_at(room.scene, point)
    raise SceneError(f"{where} {shown} is {d:.3f} m from {near}: the gripper ({radius:g} m) cannot be there clear")


def _shown(point: np.ndarray) -> list[float]:
    return [round(float(v), 4) for v in point]


def _nearest(room: Room, clearance) -> str:
    """What a robot in contact touches: the shape whose room alone gives the least ``clearance``, else the floor or
    the platform itself (the arm's own)."""
    worst, what = min(clearance(Room(room.body, Scene(""))), 0.0), "contact with the floor or the platform itself"
    for s in room.scene.shapes:
        c = clearance(Room(room.body, Scene("", (s,))))
        if c < worst - 1e-9 or (c <= 0 < worst):
            worst, what = c, f"contact with {s.kind} {s.name!r}"
    return what


def _shape_at(scene: Scene, p: np.ndarray) -> str:
    if not scene.shapes:
        return "the floor"
    best = min(scene.shapes, key=lambda s: float(Scene("", (s,)).distance(p, floor=False)))
    return f"{best.kind} {best.name!r}"
