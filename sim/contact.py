"""A mobile manipulator in a scene: how clear of everything it is, and the contact the simulator enforces.

Pure and vectorised over a batch.  The arm's moving links are capsules (``Footprint.link_radius``) about the
segments between its joint origins, sampled along each; they are kept clear of the scene's shapes, the floor,
the platform's deck and the arm's own column (its first link, fixed to the deck; the next two meet it).  The
platform is its outline (``Footprint``) against what stands lower than it (``Scene.distance_2d``), and every
obstacle corner against the outline, so a thin post cannot slip between the outline's samples.

Contact: a tick's motion that would bring the platform or the arm deeper into contact than it was is stopped
where it was (the base's motion first, then the arm's, so a platform against a wall does not freeze the arm),
and counted (``Contact``): the simulator's step is one tick, so the robot stops within one tick's motion of
the contact.  A motion out of contact is never stopped.

Clearances read at most ``HORIZON_M``.  For one robot (the simulator's) ``focus`` keeps only the shapes that can be
within the horizon of it while it stays within ``SLACK_M / 2`` of where the shapes were chosen: the same figures as
the whole scene gives, at the cost of the few shapes near it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from arph.sim.floor import Floor
from arph.sim.mobile import MobileArm, to_world
from arph.sim.scene import Scene

SAMPLE_M = 0.03  # samples along a link at most this far apart (a capsule's surface between them is clear too)
HORIZON_M = 0.5  # clearances are measured up to this: beyond it they read it (nothing near), as a proximity sensor's
PAD_M = 1e-6  # shapes are left out of a measure only beyond its horizon and this, clear of its rounding
SLACK_M = 0.5  # one robot is judged against the shapes within its reach and the horizon of where it stood, and this


@dataclass
class Contact:
    """What the contact rule did this tick, per episode: the base's motion stopped, the arm's motion stopped."""

    base: np.ndarray
    arm: np.ndarray

    @property
    def any(self) -> np.ndarray:
        return self.base | self.arm


class Room:
    """``body`` in ``scene``: clearances and the contact rule (the module's docstring)."""

    def __init__(self, body: MobileArm, scene: Scene):
        self.body, self.scene = body, scene
        self._near, self._near_belt, self._focus = scene, scene, None
        fp = body.footprint
        pts = body.arm.points(body.arm.zero())  # segment lengths are the same in every configuration
        seg = [(k, f) for k in range(1, len(pts) - 1)
               for f in _fractions(np.linalg.norm(pts[k + 1] - pts[k]))]  # fmt: skip
        self._k = np.array([k for k, _ in seg], dtype=int)
        self._f = np.array([f for _, f in seg])[:, None]
        self._near_column = self._k < 3  # the two links after the column meet it (at the shoulder, its side)
        ab = pts[1]  # the column from the arm's foot to its first joint
        self._column = (body.mount, ab, max(float(ab @ ab), 1e-12))
        self._deck = (np.array([(fp.rear + fp.front) / 2, 0.0, fp.deck / 2]),
                      np.array([(fp.front - fp.rear) / 2, fp.half_width, fp.deck / 2]))  # fmt: skip
        self._outline = fp.outline()
        reach = np.linalg.norm(body.mount[:2]) + body.arm.reach() + fp.link_radius  # the farthest a link gets
        self._extent = max(reach, float(np.linalg.norm(self._outline[:, :2], axis=-1).max())) + HORIZON_M + SLACK_M
        self._belt_extent = float(np.linalg.norm(body.belt.origins(), axis=-1).max()) + body.belt.max_m + SLACK_M

    @property
    def floor(self) -> Floor:
        """Where the platform can take its arm in the scene (``sim/floor.py``), worked out when first asked and kept
        with the scene (``placement.scene_for`` asks, checking the scene's goals, before anything starts)."""
        return self.scene.cached(("floor", self.body.name), lambda: Floor(self.body, self.scene))

    def focus(self, base: np.ndarray) -> None:
        """For one robot at ``base``: judge it against the shapes near it alone (the module's docstring)."""
        if self._focus is not None and np.hypot(*(base[:2] - self._focus)) <= SLACK_M / 2:
            return
        self._focus = np.array(base[:2], dtype=float)
        self._near = self.scene.near(self._focus, self._extent)
        self._near_belt = self.scene.near(self._focus, self._belt_extent)

    @property
    def belt_scene(self) -> Scene:
        """What the belt of the focused robot can hear (the whole scene until ``focus``)."""
        return self._near_belt

    def arm_local(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(samples along the moving links (..., K, 3) in the platform frame, their clearance of the platform itself
        (..., K): its deck and the arm's column) for joint values ``q``: what does not change as the base moves."""
        pts = self.body.arm.points(q) + self.body.mount
        a, b = pts[..., self._k, :], pts[..., self._k + 1, :]
        local = a + self._f * (b - a)
        deck = _box(local, *self._deck)
        column = np.where(
            self._near_column, np.inf, _to_segment(local, *self._column) - self.body.footprint.column_radius
        )
        return local, np.minimum(deck, column)

    def arm_clearance(self, q: np.ndarray, base: np.ndarray, local=None) -> np.ndarray:
        """(...,) metres between the arm's links and everything else (negative: in contact); ``local``: ``arm_local(q)``."""
        local, own = self.arm_local(q) if local is None else local
        world = to_world(local, np.asarray(base)[..., None, :])
        r = self.body.footprint.link_radius
        d = np.minimum(self._near.around(world, HORIZON_M + r + PAD_M).distance(world), own).min(axis=-1) - r
        return np.minimum(d, HORIZON_M)

    def base_clearance(self, base: np.ndarray) -> np.ndarray:
        """(...,) metres between the platform's outline and what it can run into (negative: in contact)."""
        base = np.asarray(base, dtype=float)
        fp = self.body.footprint
        outline = to_world(self._outline, base[..., None, :])
        near = self._near.around(outline, HORIZON_M + PAD_M)
        d = np.minimum(near.distance_2d(outline, fp.height).min(axis=-1), HORIZON_M)
        corners = near.corners_2d(fp.height)
        if len(corners):
            d = np.minimum(d, fp.inside(*_to_platform(corners, base)).min(axis=-1))
        return d

    def clearance(self, q: np.ndarray, base: np.ndarray) -> Clearance:
        local = self.arm_local(q)
        return Clearance(self.arm_clearance(q, base, local), self.base_clearance(base), local)

    def step(self, now: Clearance, q0, base0, q1, base1) -> tuple[np.ndarray, np.ndarray, Contact, Clearance]:
        """The tick's motion from (q0, base0), whose clearance is ``now``, to (q1, base1) under the contact rule:
        the joints and the base taken, what was stopped, and the clearance where the robot is then."""
        arm_still = _same(q1, q0)  # the same joints (or pose, below): the same clearances, not computed again
        local = now.local if arm_still else self.arm_local(q1)
        if _same(base1, base0):
            plat, carried, base_hit = now.base, now.arm, np.zeros(np.shape(now.base), dtype=bool)
            arm = now.arm if arm_still else self.arm_clearance(q1, base0, local)
        else:  # the arm as it was and as it goes, both where the base takes it, in one measure
            plat = self.base_clearance(base1)
            both = tuple(np.array((a, b)) for a, b in zip(now.local, local, strict=True))
            carried, arm = self.arm_clearance(None, base1, both)
            base_hit = (plat < np.minimum(now.base, 0.0)) | (carried < np.minimum(now.arm, 0.0))
            if base_hit.any():
                arm = np.where(base_hit, self.arm_clearance(q1, base0, local), arm)
        arm_hit = arm < np.minimum(np.where(base_hit, now.arm, carried), 0.0)
        if not (base_hit.any() or arm_hit.any()):  # no contact (nearly every tick): the motion as it was asked
            return q1, base1, Contact(base_hit, arm_hit), Clearance(arm, plat, local)
        base = np.where(base_hit[..., None], base0, base1)
        plat = np.where(base_hit, now.base, plat)
        q = np.where(arm_hit[..., None], q0, q1)
        kept = Clearance(np.where(arm_hit, np.where(base_hit, now.arm, carried), arm), plat,
                         tuple(np.where(arm_hit[..., None, None] if i == 0 else arm_hit[..., None], a, b)
                               for i, (a, b) in enumerate(zip(now.local, local, strict=True))))  # fmt: skip
        return q, base, Contact(base_hit, arm_hit), kept


@dataclass
class Clearance:
    """How clear a robot is: its arm (m), its platform (m), and its arm's samples as ``Room.arm_local`` gives them."""

    arm: np.ndarray
    base: np.ndarray
    local: tuple[np.ndarray, np.ndarray]


def _same(a: np.ndarray, b: np.ndarray) -> bool:
    return a is b or (np.shape(a) == np.shape(b) and bool((a == b).all()))


def _fractions(length: float) -> np.ndarray:
    """Where along a segment of ``length`` it is sampled (both ends included; none for a zero-length one)."""
    if length < 1e-9:
        return np.zeros(0)
    return np.linspace(0.0, 1.0, int(np.ceil(length / SAMPLE_M)) + 1)


def _box(p: np.ndarray, c: np.ndarray, half: np.ndarray) -> np.ndarray:
    q = np.abs(p - c) - half
    o = np.maximum(q, 0.0)
    return np.sqrt((o * o).sum(axis=-1)) + np.minimum(q.max(axis=-1), 0.0)


def _to_segment(p: np.ndarray, a: np.ndarray, ab: np.ndarray, length2: float) -> np.ndarray:
    """Distance of points (..., 3) to the segment from ``a`` along ``ab`` (whose squared length is ``length2``)."""
    t = np.minimum(np.maximum(((p - a) @ ab) / length2, 0.0), 1.0)
    d = p - (a + t[..., None] * ab)
    return np.sqrt((d * d).sum(axis=-1))


def _to_platform(points: np.ndarray, base: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World points (K, 2) in the platform frames of base poses (..., 3): their x and y, (..., K) each."""
    dx, dy = points[:, 0] - base[..., None, 0], points[:, 1] - base[..., None, 1]
    c, s = np.cos(base[..., 2])[..., None], np.sin(base[..., 2])[..., None]
    return c * dx + s * dy, -s * dx + c * dy
