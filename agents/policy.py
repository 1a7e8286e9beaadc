"""What every controller sees and returns, whatever its method.

A controller is asked once per tick for the joint steps of a batch of B episodes
(B = 1 inside an agent process, thousands in the batch harness).  It gets an
``Observation`` holding only what its sensing mode allows and returns ``dq`` of
shape (B, n) in radians.  MSMA is a team of independent joint agents, each
deciding one column; the comparators (MD, DLS) are central and decide them all.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Protocol

import numpy as np

MODES = ("model", "blind")


@dataclass
class Observation:
    """One tick's sensing for a batch of episodes.

    ``goal`` (B, d) the goal; ``ee`` (B, d) the measured end-effector position
    (external localisation, blind mode); ``q`` (B, n) the blackboard of joint values
    (model mode); ``episode`` (B,) ids that key each episode's random choices;
    ``tick`` (B,) ticks since each episode's goal was set.
    """

    goal: np.ndarray
    episode: np.ndarray
    tick: np.ndarray
    ee: np.ndarray | None = None
    q: np.ndarray | None = None
    base: np.ndarray | None = None  # (B, 3) base pose x, y, heading (mobile manipulators)
    # (B, 2) the (v, w) the platform drives this tick, as the base agent commanded it and the platform's
    # limits allow: the joint agents of a mobile arm read the base's command off the bus before deciding.
    base_cmd: np.ndarray | None = None
    # (B, 2) the (v, w) that drove the platform to this tick, as the simulator applied it (the base agent's own
    # commands may have been late, or lost).
    vw: np.ndarray | None = None
    # (B, n) the steps the joints that decide before me this tick commanded, nan where not known (in a later
    # round of turns, every other joint's newest).
    dq_cmd: np.ndarray | None = None
    # (B, n) the step each joint commanded last tick, its last round's (what it was driven by), nan where not known.
    dq_last: np.ndarray | None = None
    # (B, S) the ultrasonic belt's ranges (m; the belt's max_m: no echo), mobile arms: all the base sees of a room.
    belt: np.ndarray | None = None
    # (B,) metres between the arm and everything else, as the simulator measures it (negative: contact): all a
    # blind joint agent sees of a room.
    clearance: np.ndarray | None = None


class Controller(Protocol):
    """Joint steps for a batch of episodes; ``keep`` drops finished episodes' state."""

    def reset(self, batch: int) -> None: ...

    def act(self, obs: Observation) -> np.ndarray: ...

    def keep(self, mask: np.ndarray) -> None: ...


class JointAgent(Protocol):
    """One joint's agent: decides its own joint's step, (B,) radians, and nothing else."""

    joint: int

    def reset(self, batch: int) -> None: ...

    def act(self, obs: Observation) -> np.ndarray: ...

    def keep(self, mask: np.ndarray) -> None: ...


class Team:
    """Independent joint agents side by side: the MSMA controller.

    It only stacks their answers; no agent sees another's state.  ``sequential``: the agents decide
    in turn, each shown the steps those before it chose for this tick (``Observation.dq_cmd``), as
    the agents of a mobile arm read each other's commands off the bus; else none sees another's.
    With ``rounds`` > 1 they then go round again: each revises its answer to the same tick
    (``again``), shown every other joint's newest step, so the joints before it no longer decide
    as if the ones after them held (one round of turns is one sweep of coordinate descent; where
    the joints carry the gripper in similar directions it leaves much of a sudden error).  Each
    is also shown the steps the joints took last tick (``Observation.dq_last``).
    """

    def __init__(self, agents: list[JointAgent], sequential: bool = False, rounds: int = 1):
        self.agents = agents
        self.sequential = sequential
        self.rounds = rounds if sequential else 1
        self.last: np.ndarray | None = None  # sequential: last tick's steps

    def reset(self, batch: int) -> None:
        for agent in self.agents:
            agent.reset(batch)
        self.last = None

    def act(self, obs: Observation) -> np.ndarray:
        if not self.sequential:
            return np.stack([agent.act(obs) for agent in self.agents], axis=-1)
        shown = replace(obs, dq_cmd=np.full((len(obs.goal), len(self.agents)), np.nan), dq_last=self.last)
        for again in range(self.rounds):
            for j, agent in enumerate(self.agents):
                shown.dq_cmd[:, j] = agent.again(shown) if again else agent.act(shown)
        self.last = shown.dq_cmd.copy()
        return shown.dq_cmd

    def keep(self, mask: np.ndarray) -> None:
        for agent in self.agents:
            agent.keep(mask)
        if self.last is not None:
            self.last = self.last[mask]


class StateArrays:
    """Per-episode agent state held as named (B,) arrays, so dropping finished
    episodes (``keep``) is one line for every policy."""

    _fields: tuple[str, ...] = ()

    def keep(self, mask: np.ndarray) -> None:
        rows = np.flatnonzero(mask)  # take by index: cheaper than a boolean mask applied to each array
        for name in self._fields:
            setattr(self, name, getattr(self, name).take(rows, axis=0))
