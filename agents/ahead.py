"""What a model-mode joint agent expects of the others next tick, read from the blackboard's history alone.

A joint agent judges its own step against where the rest of the robot will be when its step is carried out,
not against a robot that stands still: the base where its command (or its last motion) takes it, the other
joints where their commands shown to me, or their last motion, take them (``agents/msma.py``)."""

from __future__ import annotations

import numpy as np

from arph.agents.policy import Observation
from arph.sim.arm import clip
from arph.sim.mobile import bearing


class Foresight:
    """The model agent's expectations of the others (a mixin of ``ModelJointAgent``: its ``base_prev``,
    ``q_prev`` and ``follows`` state, its ``body``, ``dt`` and ``params``)."""

    def _base_ahead(self, obs: Observation) -> np.ndarray | None:
        """Where the base will be next tick (mobile arms only): the agent judges its own step against
        that, not against a base that stands still.  Exact when the base's command for this tick is
        known (``Observation.base_cmd``); else the base is expected to keep its last motion."""
        if obs.base is None:
            return None
        ahead = obs.base if self.base_prev.shape != obs.base.shape else 2 * obs.base - self.base_prev
        self.base_prev = obs.base.copy()
        if obs.base_cmd is not None:
            ahead = self.body.drive(obs.base, obs.base_cmd[:, 0], obs.base_cmd[:, 1], self.dt)
        return ahead

    def _others_ahead(self, obs: Observation, moved: np.ndarray, tracking: bool | None = None) -> np.ndarray:
        """The blackboard next tick if every joint keeps its last motion, while the goal moves:
        the others are tracking too, and my step is judged against where they are going
        (against where they stand, I would also take on the part of the goal's motion they
        carry).  Read from the blackboard's history only; a joint that does not move (held,
        or broken) is simply expected to stay.  Where a joint's command for this tick is shown to
        me (``Observation.dq_cmd``, the joints that decide before me), it is expected to make that
        step, scaled by how far it has been seen to carry out its commands (``_follows``)."""
        q = obs.q
        prev = q if self.q_prev.shape != q.shape else self.q_prev
        self.q_prev = q.copy()
        if tracking is None:  # ``moved.any()``, when the caller has not worked it out already
            tracking = bool(moved.any())
        ahead = np.where(moved[:, None], 2 * q - prev, q) if tracking else q
        if obs.dq_cmd is None:
            return ahead
        follows = self._follows(obs.dq_last, q - prev)
        return np.where(np.isfinite(obs.dq_cmd), q + follows * np.nan_to_num(obs.dq_cmd), ahead)

    def _follows(self, last: np.ndarray | None, moved: np.ndarray) -> np.ndarray:
        """(B, n) the share of its command each joint is expected to carry out: what it did (``moved`` on
        the blackboard) of the step it commanded last tick (``Observation.dq_last``), smoothed; 1 until
        seen.  A broken joint, or one at its limit, comes to 0, and its command is then no sign of where it
        goes (nobody is told of faults: this is what the blackboard shows)."""
        if self.follows.shape != moved.shape:
            self.follows = np.ones(moved.shape)
        if last is None:
            return self.follows
        shown = np.isfinite(last) & (last != 0)
        done = clip(moved / np.where(shown, last, 1.0), 0.0, 1.0)
        a = self.params.follow
        self.follows = np.where(shown, (1 - a) * self.follows + a * done, self.follows)
        return self.follows

    def _turning_to_far_goal(self, obs: Observation, still: np.ndarray) -> np.ndarray:
        """(B,) the base turns (its command this tick, else its motion) in place, or toward a goal more than
        ``abeam_deg`` off its heading, with a ``still`` goal farther than ``wait_m`` from the arm's foot: the platform
        is bringing a goal from abeam or behind round to its front.  A joint that chased it now would swing the arm
        round (or over the shoulder) after a goal the turn brings back, and end pinned at a limit on its far side;
        waiting, it reaches once the platform drives toward it (``agents/msma.py``).  A moving goal is tracked
        through the turn as ever; and in a room an arm within twice its margin of something (the clearance the
        simulator publishes) does not wait: the turn would sweep it in."""
        drive = obs.base_cmd if obs.base_cmd is not None else obs.vw
        if drive is None or obs.base is None:
            return np.zeros(len(obs.goal), dtype=bool)
        turning = (np.abs(drive[:, 1]) > 1e-3) & still
        if obs.clearance is not None:
            turning &= obs.clearance > 2 * self.params.clear_m
        if not turning.any():  # most ticks: no forward kinematics to look for a goal the turn brings round
            return turning
        abeam = np.abs(bearing(obs.goal, obs.base)) > np.radians(self.params.abeam_deg)
        foot = self.body.points(obs.q, obs.base)[:, 0]
        far = np.linalg.norm(obs.goal[:, :3] - foot, axis=-1) > self.params.wait_m
        return turning & ((np.abs(drive[:, 0]) < 1e-3) | abeam) & far
