"""A room as data: boxes, vertical cylinders and walls on a floor, with the goals to reach and where a base may start.

Pure: no I/O beyond reading the file, no clock.  A scene file is TOML::

    name = "room-table"
    [start]                       # where the platform may start: an area (x, y ranges) and, for a swarm, one pose
    x = [0.6, 2.4]
    y = [0.6, 1.6]
    base = [1.0, 1.0, 90.0]       # x, y (m), heading (deg)
    [[box]]                       # centre, size (m), turn about z (deg)
    name = "table"
    center = [3.0, 3.0, 0.36]
    size = [1.2, 0.8, 0.72]
    yaw_deg = 0
    [[cylinder]]                  # a vertical cylinder standing on z = bottom (default the floor)
    name = "bin"
    center = [1.0, 3.5]
    radius = 0.15
    height = 0.6
    [[wall]]                      # a box from one floor point to another, ``thickness`` wide, ``height`` tall
    name = "north"
    from = [0.0, 5.0]
    to = [5.0, 5.0]
    thickness = 0.1
    height = 2.5
    [[goal]]                      # a point to reach (an object on the table)
    name = "cup"
    p = [3.1, 2.9, 0.80]

Every scene has its floor (z = 0).  ``distance`` is the signed distance of points to the nearest shape or the floor
(negative inside), exact for boxes and cylinders; ``distance_2d`` is the same on the floor's plane for what stands
below ``height`` (what a platform of that height runs into).  ``SceneError`` names the file, the shape and the
problem: a number that is not finite, a size that is not positive, shapes that overlap, a goal inside a shape.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from arph.bus.limits import GOAL_BOUND_M

MIN_SIZE_M = 0.01  # a shape thinner than this is a typo, not furniture
MAX_SHAPES = 256
MAX_SUBSETS = 64  # subsets of its shapes a scene keeps (``Scene.around``)
OVERLAP_M = 1e-3  # shapes may touch (walls meeting at a corner): they may not share more than this
BUILTIN = ("empty", "room-table", "room-doorway")


class SceneError(ValueError):
    """A scene that cannot be used; the text is one line naming the file, the shape and the problem."""


@dataclass(frozen=True)
class Shape:
    """A box (``radius`` 0: ``size`` its extent, turned ``yaw`` about z) or a vertical cylinder (``radius`` > 0,
    ``size`` (0, 0, height)), ``center`` the middle of it."""

    kind: str
    name: str
    center: tuple[float, float, float]
    size: tuple[float, float, float]
    yaw: float = 0.0
    radius: float = 0.0

    @property
    def bottom(self) -> float:
        return self.center[2] - self.size[2] / 2

    @property
    def top(self) -> float:
        return self.center[2] + self.size[2] / 2

    def outline(self, segments: int = 24) -> np.ndarray:
        """(K, 2) the shape seen from above as a closed ring (its first point again last): a box's four corners, a
        cylinder's rim as a polygon of ``segments`` sides."""
        cx, cy, _ = self.center
        if self.kind == "cylinder":
            a = np.linspace(0, 2 * np.pi, segments + 1)
            return np.stack([cx + self.radius * np.cos(a), cy + self.radius * np.sin(a)], axis=-1)
        hx, hy = self.size[0] / 2, self.size[1] / 2
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        return np.array([[hx, hy], [-hx, hy], [-hx, -hy], [hx, -hy], [hx, hy]]) @ np.array([[c, s], [-s, c]]) + (cx, cy)


@dataclass(frozen=True)
class Scene:
    name: str
    shapes: tuple[Shape, ...] = ()
    goals: tuple[tuple[float, float, float], ...] = ()
    goal_names: tuple[str, ...] = ()
    start_area: tuple[tuple[float, float], tuple[float, float]] | None = None  # (x range, y range)
    start: tuple[float, float, float] | None = None  # a swarm's base pose: x, y, heading (rad)
    _arrays: dict = field(default_factory=dict, compare=False, repr=False)

    def cached(self, key, make):
        """``make()``, worked out once per scene for ``key``: the arrays the queries of a scene share."""
        if key not in self._arrays:
            self._arrays[key] = make()
        return self._arrays[key]

    @property
    def boxes(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(centres (S, 3), half sizes (S, 3), yaw (S,)) of the boxes, cached."""

        def make():
            b = [s for s in self.shapes if s.kind != "cylinder"]
            return (
                np.array([s.center for s in b], dtype=float).reshape(-1, 3),
                np.array([s.size for s in b], dtype=float).reshape(-1, 3) / 2,
                np.array([s.yaw for s in b], dtype=float),
            )

        return self.cached("boxes", make)

    @property
    def cylinders(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(centres (C, 3), radii (C,), half heights (C,)) of the cylinders, cached."""

        def make():
            c = [s for s in self.shapes if s.kind == "cylinder"]
            return (
                np.array([s.center for s in c], dtype=float).reshape(-1, 3),
                np.array([s.radius for s in c], dtype=float),
                np.array([s.size[2] / 2 for s in c], dtype=float),
            )

        return self.cached("cylinders", make)

    def near(self, xy: np.ndarray, radius: float) -> Scene:
        """The shapes that come within ``radius`` of the floor point ``xy`` (their bounding circles do)."""
        centres, bounds = self.cached("bounds", lambda: (
            np.array([s.center[:2] for s in self.shapes], dtype=float).reshape(-1, 2),
            np.array([s.radius or math.hypot(s.size[0], s.size[1]) / 2 for s in self.shapes]),
        ))  # fmt: skip
        close = np.linalg.norm(centres - xy, axis=-1) - bounds <= radius
        return self if close.all() else Scene(self.name, tuple(s for s, c in zip(self.shapes, close, strict=True) if c))

    def extents(self) -> tuple[np.ndarray, np.ndarray]:
        """(S, 3) the lowest and (S, 3) the highest corners of each shape's bounding box, cached."""
        return self.cached("extents", lambda: _extents(self.shapes))

    def around(self, points: np.ndarray, radius: float) -> Scene:
        """The shapes whose bounding boxes come within ``radius`` of the bounding box of ``points`` (..., 3), or
        (..., 2) on the floor: the rest are farther than ``radius`` from every point, so a distance read up to
        ``radius`` is the same without them.  The last ``MAX_SUBSETS`` subsets are kept with the scene."""
        if not self.shapes:
            return self
        p = np.asarray(points, dtype=float)
        p = p.reshape(-1, p.shape[-1])
        k = p.shape[-1]
        lo, hi = self.extents()
        lo, hi = lo[:, :k], hi[:, :k]
        gap = np.maximum(np.maximum(lo - p.max(axis=0), p.min(axis=0) - hi), 0.0)
        close = (gap * gap).sum(axis=-1) < radius * radius
        if close.all():
            return self
        subsets = self.cached("around", dict)
        key = close.tobytes()
        if key not in subsets:
            if len(subsets) >= MAX_SUBSETS:  # a robot roaming a scene of many shapes meets ever new subsets
                subsets.clear()
            subsets[key] = Scene(self.name, tuple(s for s, c in zip(self.shapes, close, strict=True) if c))
        return subsets[key]

    def distance(self, points: np.ndarray, floor: bool = True) -> np.ndarray:
        """Signed distance (m) of ``points`` (..., 3) to the nearest shape (and the floor): (...)."""
        p = np.asarray(points, dtype=float)
        out = p[..., 2].copy() if floor else np.full(p.shape[:-1], np.inf)
        c, half, yaw = self.boxes
        if len(c):
            out = np.minimum(out, _box_distance(p, c, half, yaw).min(axis=-1))
        c, r, hh = self.cylinders
        if len(c):
            out = np.minimum(out, _cylinder_distance(p, c, r, hh).min(axis=-1))
        return out

    def distance_2d(self, points: np.ndarray, height: float) -> np.ndarray:
        """Signed distance (m) on the floor's plane of ``points`` (..., 2) to what stands lower than ``height``."""
        p = np.asarray(points, dtype=float)
        x, y = p[..., None, 0], p[..., None, 1]
        out = np.full(p.shape[:-1], np.inf)
        boxes, (cx, cy, r) = self.cached(("flat", height), lambda: _flat(self, height))
        if boxes is not None:
            bx, by, hx, hy, cos, sin = boxes
            dx, dy = x - bx, y - by
            qx, qy = np.abs(cos * dx + sin * dy) - hx, np.abs(cos * dy - sin * dx) - hy
            ox, oy = np.maximum(qx, 0.0), np.maximum(qy, 0.0)
            out = np.minimum(out, (np.sqrt(ox * ox + oy * oy) + np.minimum(np.maximum(qx, qy), 0.0)).min(axis=-1))
        if len(r):
            dx, dy = x - cx, y - cy
            out = np.minimum(out, (np.sqrt(dx * dx + dy * dy) - r).min(axis=-1))
        return out

    def low_boxes(self, height: float):
        def make():
            c, half, yaw = self.boxes
            low = c[:, 2] - half[:, 2] < height
            return c[low], half[low], yaw[low]

        return self.cached(("low_boxes", height), make)

    def low_cylinders(self, height: float):
        def make():
            c, r, hh = self.cylinders
            low = c[:, 2] - hh < height
            return c[low], r[low], hh[low]

        return self.cached(("low_cylinders", height), make)

    def corners_2d(self, height: float) -> np.ndarray:
        """(K, 2) the corners of the boxes and the centres of the cylinders lower than ``height``: points of
        the obstacles a footprint's outline could pass round without touching them."""
        return self.cached(("corners", height), lambda: self._corners_2d(height))

    def _corners_2d(self, height: float) -> np.ndarray:
        c, half, yaw = self.low_boxes(height)
        signs = np.array([[1, 1], [1, -1], [-1, 1], [-1, -1]], dtype=float)
        local = signs[None] * half[:, None, :2]  # (S, 4, 2)
        cos, sin = np.cos(yaw)[:, None], np.sin(yaw)[:, None]
        x = cos * local[..., 0] - sin * local[..., 1] + c[:, None, 0]
        y = sin * local[..., 0] + cos * local[..., 1] + c[:, None, 1]
        cyl = self.low_cylinders(height)[0][:, :2]
        return np.concatenate([np.stack([x, y], axis=-1).reshape(-1, 2), cyl])


def _extents(shapes: tuple[Shape, ...]) -> tuple[np.ndarray, np.ndarray]:
    """(S, 3) the lowest and (S, 3) the highest corners of each shape's bounding box."""
    lo, hi = [], []
    for s in shapes:
        ring = s.outline()[:-1] if s.kind != "cylinder" else np.array([s.center[:2]]) + [[-s.radius], [s.radius]]
        lo.append([*ring.min(axis=0), s.bottom])
        hi.append([*ring.max(axis=0), s.top])
    return np.array(lo, dtype=float).reshape(-1, 3), np.array(hi, dtype=float).reshape(-1, 3)


def _flat(scene: Scene, height: float):
    """What ``distance_2d`` needs of the shapes lower than ``height``, by coordinate: the boxes' centres, half sizes and
    turns (None without a box), the cylinders' centres and radii."""
    c, half, yaw = scene.low_boxes(height)
    boxes = (c[:, 0], c[:, 1], half[:, 0], half[:, 1], np.cos(yaw), np.sin(yaw)) if len(c) else None
    cyl, r, _ = scene.low_cylinders(height)
    return boxes, (cyl[:, 0], cyl[:, 1], r)


def _box_distance(p: np.ndarray, c: np.ndarray, half: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """(..., S) signed distance of points (..., 3) to boxes."""
    d = p[..., None, :] - c  # (..., S, 3)
    cos, sin = np.cos(yaw), np.sin(yaw)
    dx, dy = d[..., 0], d[..., 1]
    qx, qy, qz = np.abs(cos * dx + sin * dy) - half[:, 0], np.abs(cos * dy - sin * dx) - half[:, 1], np.abs(d[..., 2]) - half[:, 2]
    ox, oy, oz = np.maximum(qx, 0.0), np.maximum(qy, 0.0), np.maximum(qz, 0.0)  # the norm of the outside part, term by term
    return np.sqrt(ox * ox + oy * oy + oz * oz) + np.minimum(np.maximum(np.maximum(qx, qy), qz), 0.0)


def _cylinder_distance(p: np.ndarray, c: np.ndarray, r: np.ndarray, hh: np.ndarray) -> np.ndarray:
    """(..., C) signed distance of points (..., 3) to vertical cylinders."""
    d = p[..., None, :] - c
    qr, qz = np.hypot(d[..., 0], d[..., 1]) - r, np.abs(d[..., 2]) - hh  # each on its own: no stacking
    orr, oz = np.maximum(qr, 0.0), np.maximum(qz, 0.0)
    return np.sqrt(orr * orr + oz * oz) + np.minimum(np.maximum(qr, qz), 0.0)


# --- files ------------------------------------------------------------------------------------------------------------


def load_scene(name: str | None) -> Scene:
    """A built-in scene by name (``BUILTIN``) or a scene file; None: the empty room (its floor only)."""
    if name is None or name == "empty":
        return Scene("empty")
    if name in BUILTIN:
        text = (Path(__file__).with_name("scenes") / f"{name}.toml").read_text()
        return scene_from_toml(text, name)
    path = Path(name)
    if path.suffix != ".toml":
        raise SceneError(f"unknown scene {name!r:.80}; valid: {', '.join(BUILTIN)} or a .toml scene file")
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise SceneError(f"{path}: cannot read it: {' '.join(str(exc).split())[:120]}") from None
    return scene_from_toml(text, path.stem, source=str(path))


def scene_from_toml(text: str, name: str, source: str | None = None) -> Scene:
    """The scene a TOML file describes, checked (the module's docstring); SceneError otherwise."""
    source = source or f"scene {name}"
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise SceneError(f"{source}: not valid TOML: {' '.join(str(exc).split())[:120]}") from None
    known = {"name", "start", "box", "cylinder", "wall", "goal"}
    extra = sorted(set(data) - known)
    if extra:
        raise SceneError(f"{source}: unknown key {extra[0]!r:.40}; a scene has {', '.join(sorted(known))}")
    shapes: list[Shape] = []
    for i, t in enumerate(_tables(data, "box", source)):
        where = _where(source, "box", i, t)
        shapes.append(Shape("box", _name(t, where, i, "box"), _vec(t, "center", 3, where),
                            _sizes(_vec(t, "size", 3, where), where), math.radians(_num(t, "yaw_deg", where, 0.0))))  # fmt: skip
    for i, t in enumerate(_tables(data, "cylinder", source)):
        where = _where(source, "cylinder", i, t)
        x, y = _vec(t, "center", 2, where)
        radius, height = _sizes((_num(t, "radius", where), _num(t, "height", where)), where)
        bottom = _num(t, "bottom", where, 0.0)
        shapes.append(Shape("cylinder", _name(t, where, i, "cylinder"), (x, y, bottom + height / 2), (0.0, 0.0, height),
                            radius=radius))  # fmt: skip
    for i, t in enumerate(_tables(data, "wall", source)):
        where = _where(source, "wall", i, t)
        a, b = np.array(_vec(t, "from", 2, where)), np.array(_vec(t, "to", 2, where))
        thickness, height = _sizes((_num(t, "thickness", where, 0.1), _num(t, "height", where, 2.5)), where)
        length = float(np.linalg.norm(b - a))
        if length < MIN_SIZE_M:
            raise SceneError(f"{where}: from and to are {length:.3g} m apart; a wall is at least {MIN_SIZE_M} m long")
        mid = (a + b) / 2
        yaw = math.atan2(b[1] - a[1], b[0] - a[0])
        shapes.append(Shape("wall", _name(t, where, i, "wall"), (float(mid[0]), float(mid[1]), height / 2),
                            (length, thickness, height), yaw))  # fmt: skip
    if len(shapes) > MAX_SHAPES:
        raise SceneError(f"{source}: {len(shapes)} shapes; a scene has at most {MAX_SHAPES}")
    names = [s.name for s in shapes]
    twice = next((n for n in names if names.count(n) > 1), None)
    if twice is not None:
        raise SceneError(f"{source}: two shapes are named {twice!r}")
    _no_overlap(shapes, source)
    scene = Scene(str(data.get("name", name))[:64], tuple(shapes))
    goals, goal_names = [], []
    for i, t in enumerate(_tables(data, "goal", source)):
        where = _where(source, "goal", i, t)
        p = _vec(t, "p", 3, where)
        inside = scene.distance(np.array(p))
        if inside <= 0:
            what = "below the floor" if p[2] <= 0 else f"inside {_nearest(scene, np.array(p))}"
            raise SceneError(f"{where}: the goal {list(p)} is {what}")
        goals.append(p)
        goal_names.append(_name(t, where, i, "goal"))
    start = data.get("start", {})
    if not isinstance(start, dict):
        raise SceneError(f"{source}: start must be a table")
    area, pose = None, None
    if "x" in start or "y" in start:
        xs, ys = _vec(start, "x", 2, f"{source}: start"), _vec(start, "y", 2, f"{source}: start")
        if not (xs[0] <= xs[1] and ys[0] <= ys[1]):
            raise SceneError(f"{source}: start: x and y are [low, high] ranges")
        area = (xs, ys)
    if "base" in start:
        x, y, heading = _vec(start, "base", 3, f"{source}: start")
        pose = (x, y, math.radians(heading))
    return Scene(scene.name, scene.shapes, tuple(goals), tuple(goal_names), area, pose)


def _tables(data: dict, key: str, source: str) -> list[dict]:
    value = data.get(key, [])
    if not isinstance(value, list) or not all(isinstance(t, dict) for t in value):
        raise SceneError(f"{source}: {key} must be an array of tables ([[{key}]])")
    return value


def _where(source: str, kind: str, i: int, t: dict) -> str:
    name = t.get("name")
    return f"{source}: {kind} {name!r:.60}" if isinstance(name, str) else f"{source}: {kind} #{i + 1}"


def _name(t: dict, where: str, i: int, kind: str) -> str:
    name = t.get("name", f"{kind}{i + 1}")
    if not isinstance(name, str) or not 0 < len(name) <= 64 or not name.isprintable():
        raise SceneError(f"{where}: name must be 1 to 64 printable characters")
    return name


def _num(t: dict, key: str, where: str, default: float | None = None) -> float:
    if key not in t:
        if default is None:
            raise SceneError(f"{where}: missing {key}")
        return default
    x = t[key]
    if isinstance(x, bool) or not isinstance(x, int | float):
        raise SceneError(f"{where}: {key} must be a number, not {type(x).__name__}")
    if not math.isfinite(x) or abs(x) > GOAL_BOUND_M:
        raise SceneError(f"{where}: {key} = {x!r:.40} is not a finite number within {GOAL_BOUND_M:g} m")
    return float(x)


def _vec(t: dict, key: str, n: int, where: str) -> tuple[float, ...]:
    if key not in t:
        raise SceneError(f"{where}: missing {key}")
    x = t[key]
    if not isinstance(x, list) or len(x) != n:
        raise SceneError(f"{where}: {key} must be {n} numbers")
    return tuple(_num({key: v}, key, where) for v in x)


def _sizes(values: tuple[float, ...], where: str) -> tuple[float, ...]:
    if any(v < MIN_SIZE_M for v in values):
        raise SceneError(f"{where}: sizes must be at least {MIN_SIZE_M} m, got {[round(v, 4) for v in values]}")
    return values


def _no_overlap(shapes: list[Shape], source: str) -> None:
    """SceneError naming the first two shapes that share more than ``OVERLAP_M``: each shape's outline sampled
    against the other's exact signed distance (a box's corners and edges, a cylinder's rim), both ways."""
    solo = [Scene("", (s,)) for s in shapes]
    samples = [_outline(s) for s in shapes]
    for i in range(len(shapes)):
        for j in range(i + 1, len(shapes)):
            a, b = shapes[i], shapes[j]
            if a.top <= b.bottom + OVERLAP_M or b.top <= a.bottom + OVERLAP_M:
                continue
            depth = min(
                solo[j].distance(samples[i], floor=False).min(), solo[i].distance(samples[j], floor=False).min()
            )
            if depth < -OVERLAP_M:
                raise SceneError(f"{source}: {a.kind} {a.name!r} and {b.kind} {b.name!r} overlap by {-depth:.3f} m")


def _outline(s: Shape, per_m: int = 50) -> np.ndarray:
    """Points on a shape's surface dense enough (``per_m`` a metre) for the overlap check, and its centre."""
    cx, cy, cz = s.center
    zs = np.linspace(s.bottom, s.top, max(2, int(s.size[2] * per_m / 5) + 2))
    if s.kind == "cylinder":
        a = np.linspace(0, 2 * np.pi, max(16, int(2 * np.pi * s.radius * per_m)), endpoint=False)
        ring = np.stack([cx + s.radius * np.cos(a), cy + s.radius * np.sin(a)], axis=-1)
    else:
        hx, hy = s.size[0] / 2, s.size[1] / 2
        edge = [np.linspace(-1, 1, max(2, int(2 * h * per_m) + 1)) for h in (hx, hy)]
        local = np.concatenate([
            np.stack([edge[0] * hx, np.full_like(edge[0], hy)], -1), np.stack([edge[0] * hx, np.full_like(edge[0], -hy)], -1),
            np.stack([np.full_like(edge[1], hx), edge[1] * hy], -1), np.stack([np.full_like(edge[1], -hx), edge[1] * hy], -1),
        ])  # fmt: skip
        cos, sin = math.cos(s.yaw), math.sin(s.yaw)
        ring = np.stack([cx + cos * local[:, 0] - sin * local[:, 1], cy + sin * local[:, 0] + cos * local[:, 1]], -1)
    pts = np.concatenate(
        [np.repeat(ring[None], len(zs), 0), np.broadcast_to(zs[:, None, None], (len(zs), len(ring), 1))], -1
    )
    return np.concatenate([pts.reshape(-1, 3), [list(s.center)]])


def _nearest(scene: Scene, p: np.ndarray) -> str:
    best = min(scene.shapes, key=lambda s: Scene("", (s,)).distance(p, floor=False))
    return f"{best.kind} {best.name!r}"
