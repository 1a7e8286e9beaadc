"""Clearance in the joint agents' rule: a trial that brings the arm within the margin of anything is worse than any
trial that does not, and among those within it the clearer is the better.

A joint agent still judges its trials by one number, so the rule it decides by is unchanged: where the arm stays
``margin`` clear of the scene, the floor, the platform and itself (``sim/contact.py``), the number is the distance
to the goal; where it does not, it is more than any distance to a goal and grows with how far within the margin
the arm is.  An arm that finds itself within the margin therefore takes whatever step climbs out fastest, and the
agents' steps, which shrink as the goal nears, keep the motion out of contact.

The margin gives way only where the goal asks it to: a gripper on a goal a centimetre above a table is within a
two-centimetre margin of it.  The margin a trial keeps is no more than its distance to the goal (the closer to the
goal, the closer to things the arm may come), and never less than the goal's ``reserve``: half the clearance the
gripper has on the goal, which a model agent works out from the scene it is told (a blind one has none to tell).

Outside the margin a band as wide (as narrow as the distance to the goal, near it) rises from nothing to the band's
width at the margin, twice as steep there as any distance falls: a trial that takes the gripper nearer the goal
along a table or round a carton gains more than the band costs it, so the agents, each turning its own joint
alone, slide along what is in the way rather than stall against a wall no single joint's trial may cross.  Pushed
straight into something, the arm rests halfway into the band, its margin untouched.
"""

from __future__ import annotations

import numpy as np

from arph.bus.limits import GOAL_BOUND_M

# What a trial within the margin is judged at, plus its shortfall: more than any distance to a goal (goals and the
# robot both lie within ``GOAL_BOUND_M`` of the world's origin).
WITHIN_M = 4 * GOAL_BOUND_M


def judged(d: np.ndarray, clearance: np.ndarray, margin: float, reserve: np.ndarray | float = 0.0) -> np.ndarray:
    """The number a trial at distance ``d`` from the goal with the arm ``clearance`` clear is judged by (the module's
    docstring): ``WITHIN_M`` plus how far within the margin it is, else ``d`` plus the band's rise."""
    keep = np.minimum(margin, np.maximum(d, reserve))
    short = keep - clearance
    band = np.minimum(margin, d)
    rise = np.maximum(short + band, 0.0) ** 2 / np.where(band > 0, band, np.inf)
    return np.where(short > 0, WITHIN_M + short, d + rise)


def within(score: np.ndarray) -> np.ndarray:
    """True where a judged number is a trial within the margin."""
    return score >= WITHIN_M


class KeepClear:
    """A model agent's view of the room it is told: its trials' clearances, stacked into one measure a tick, and none
    at all while the arm is too far from everything for any trial to come within the margin and its band."""

    def __init__(self, room, margin: float):
        self.room, self.margin = room, margin
        pts = room.body.arm.points(room.body.arm.zero())
        self.length = float(np.linalg.norm(np.diff(pts, axis=0), axis=-1).sum())  # no sample is farther from a joint
        self.radius = float(np.linalg.norm(room.body.mount)) + self.length  # ... or from the platform's origin

    def reserve(self, goal: np.ndarray) -> np.ndarray:
        """Half the clearance a gripper has on ``goal`` (..., 3): what the margin gives way to there."""
        return 0.5 * np.maximum(self.room.scene.distance(goal[..., :3]) - self.room.body.footprint.link_radius, 0.0)

    def judge(self, obs, configs: np.ndarray, base: np.ndarray, d: list[np.ndarray]) -> list[np.ndarray]:
        """``d`` (one (B,) distance a configuration of ``configs`` (V, B, n)) as each is judged, the platform at
        ``base`` (B, 3): one clearance measure over all of them, skipped where the clearance seen (``obs``) less
        how far any trial moves any point of the arm leaves more than the margin and its band everywhere."""
        if obs.clearance is not None and obs.base is not None:
            turned = np.abs(configs - obs.q).sum(axis=-1).max(axis=0)
            carried = np.linalg.norm(base[:, :2] - obs.base[:, :2], axis=-1) + self.radius * np.abs(
                base[:, 2] - obs.base[:, 2]
            )
            if np.all(obs.clearance - self.length * turned - carried > 2 * self.margin):
                return d
        clear = self.room.arm_clearance(configs, base)
        reserve = self.reserve(obs.goal)
        return [judged(x, c, self.margin, reserve) for x, c in zip(d, clear, strict=True)]
