"""The MSMA team of an arm: one independent agent per joint, run for a batch of episodes.  A fixed-base
model-mode team runs as one numpy agent over its joints and, for a batch's last few episodes, as scalar
twins of it (``agents/scalar.py``); every other team is a ``Team`` of one agent a joint.

On a mobile base (model mode, 60 ms ticks) the agents decide in turn within the tick, each shown the steps
the joints before it chose (Gauss-Seidel rather than Jacobi): each still decides its own joint alone,
reactively, but against the others' real motion rather than against them holding; then they go round once
more (``ROUNDS``), each revising its step shown the steps of all the others.  A joint that does not place
the end effector holds (``HoldAgent``), or on a fixed-base spatial arm takes part in pose goals
(``WristAgent``)."""

from __future__ import annotations

import numpy as np

from arph.agents.blind import BlindJointAgent
from arph.agents.msma import JointAgent, ModelJointAgent, MsmaParams
from arph.agents.policy import Observation, StateArrays, Team
from arph.agents.scalar import ScalarModelAgent
from arph.sim import pose
from arph.sim.arm import Arm
from arph.sim.world import posable

AGENTS = {"model": ModelJointAgent, "blind": BlindJointAgent}


# A mobile arm's model-mode agents go round this many times a tick, each revising its answer shown the others'
# newer steps (``Team``; the swarm's agents, ``agents/host.py``): a second round halves the first step's error,
# a third changes little (benchmarks/README.md).
ROUNDS = 2


def agent_for(arm: Arm, joint: int, mode: str, dt: float, params: MsmaParams, body=None, room=None):
    """The agent of one joint: MSMA for the joints that place the end effector; for the others (a wrist), on a
    fixed-base spatial arm an MSMA agent of pose goals that holds on position goals, else a hold."""
    if joint in arm.positions():
        return AGENTS[mode](arm, joint, dt, params, body, room)
    if posable(arm, body):
        return WristAgent(AGENTS[mode](arm, joint, dt, params, body))
    return HoldAgent(arm, joint, dt, params, body)


class HoldAgent(StateArrays):
    """A joint that does not take part in placing the end effector (e.g. a wrist): it holds."""

    def __init__(self, arm: Arm, joint: int, dt: float, params: MsmaParams, body=None):
        self.joint = joint
        self.reset(0)

    def reset(self, batch: int) -> None:
        self.step = np.zeros(batch)
        self.explored = np.zeros(batch, dtype=int)

    _fields = ("step", "explored")

    def act(self, obs: Observation) -> np.ndarray:
        return np.zeros(len(obs.goal))

    again = act


class WristAgent:
    """A joint that does not place the end effector (``Arm.position_joints``): it holds while the goal is a
    position and, on a pose goal, is an MSMA agent like the others, the gripper's orientation its concern."""

    def __init__(self, agent: JointAgent):
        self.agent, self.joint = agent, agent.joint

    def reset(self, batch: int) -> None:
        self.agent.reset(batch)

    def keep(self, mask: np.ndarray) -> None:
        self.agent.keep(mask)

    def act(self, obs: Observation) -> np.ndarray:
        return self.agent.act(obs) if pose.is_pose(obs.goal) else np.zeros(len(obs.goal))

    def again(self, obs: Observation) -> np.ndarray:
        return self.agent.again(obs) if pose.is_pose(obs.goal) else np.zeros(len(obs.goal))

    @property
    def step(self) -> np.ndarray:
        return self.agent.step

    @property
    def explored(self) -> np.ndarray:
        return self.agent.explored


SCALAR_BELOW = 3  # episodes: with fewer left, ModelTeam runs its agents as their scalar twins


class ModelTeam(StateArrays):
    """A fixed-base arm's model-mode team for the batch: its MSMA agents as one ``ModelJointAgent``
    over their joints (same decisions as ``Team`` of one agent each, at a fraction of the numpy
    calls), the other joints held.

    Once fewer than ``SCALAR_BELOW`` episodes remain (a batch's last goals, often hundreds of ticks
    of exploring), each episode's agents go on as ``ScalarModelAgent``s taking over their state: the
    same rule bit for bit (``tests/test_scalar_agent.py``), without numpy's cost per call, which is
    then most of a tick (``benchmarks/README.md``)."""

    def __init__(self, arm: Arm, dt: float, params: MsmaParams):
        self.n = arm.n
        placing, whole = arm.positions(), tuple(range(arm.n))
        self.placers = ModelJointAgent(arm, placing, dt, params)
        # pose goals: every joint's agent, the wrist's too (``WristAgent``), in one pass likewise
        every = placing == whole or arm.dim != 3  # the placers are every joint already (or goals are positions)
        self.posers = self.placers if every else ModelJointAgent(arm, whole, dt, params)
        self.agents, self.joints = self.placers, placing
        self.twins: list[list] | None = None  # per episode, per agent: the scalar twins, once taken over

    def reset(self, batch: int) -> None:
        self.agents, self.joints = self.placers, tuple(self.placers.joint.tolist())
        self.agents.reset(batch)
        self.twins = None

    def keep(self, mask: np.ndarray) -> None:
        if self.twins is None:
            self.agents.keep(mask)
        else:
            self.twins = [row for row, kept in zip(self.twins, mask.tolist(), strict=True) if kept]

    def act(self, obs: Observation) -> np.ndarray:
        if pose.is_pose(obs.goal) and self.agents is not self.posers:  # the first tick of a batch of pose goals
            self.agents, self.joints = self.posers, tuple(self.posers.joint.tolist())
            self.agents.reset(len(obs.goal))
        if self.twins is None and len(obs.goal) < SCALAR_BELOW and not pose.is_pose(obs.goal):
            columns = range(len(self.joints))
            self.twins = [
                [ScalarModelAgent.taking_over(self.agents, b, k) for k in columns] for b in range(len(obs.goal))
            ]
        if self.twins is None:
            moves = self.agents.act(obs)
        else:
            seen = zip(
                self.twins, obs.goal.tolist(), obs.episode.tolist(), obs.tick.tolist(), obs.q.tolist(), strict=True
            )
            moves = np.array([[a.act(goal, e, t, q) for a in row] for row, goal, e, t, q in seen])
            moves = moves.reshape(len(obs.goal), len(self.joints))
        if self.joints == tuple(range(self.n)):
            return moves.copy()  # not my velocity itself: the caller may write to it
        out = np.zeros((len(obs.goal), self.n))
        out[:, self.joints] = moves
        return out


def msma_team(arm: Arm, mode: str, dt: float, params: MsmaParams | None = None, body=None, room=None) -> Team | ModelTeam:
    """One independent agent per joint of ``arm`` (a fixed-base model-mode team in one pass).  On a
    mobile base, model mode, the agents decide in turn, each shown the steps of the joints before it,
    then go round again (``ROUNDS``), as the swarm's agents read them off the bus (``agents/host.py``);
    its ticks are long enough."""
    params = params or MsmaParams()
    if mode == "model" and body is None:
        return ModelTeam(arm, dt, params)
    agents = [agent_for(arm, j, mode, dt, params, body, room) for j in range(arm.n)]
    return Team(agents, sequential=mode == "model", rounds=ROUNDS)
