"""The policies of agent processes that run numpy: the batch rule asked about one episode (blind mode, holding
joints, mobile arms, the base), and the scalar twins where they cover an agent of an arm that is not a planar one.

``agents/host.py`` imports this only for such an agent: a planar arm's model-mode joint agent runs the scalar twin
on its arm read as floats (``sim/planar.py``), without numpy.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from arph.agents.base import BaseAgent
from arph.agents.msma import ModelJointAgent, MsmaParams
from arph.agents.policy import Observation
from arph.agents.scalar import ScalarPolicy
from arph.agents.scalar_blind import ScalarBlindPolicy
from arph.agents.team import AGENTS, ROUNDS, agent_for
from arph.bus import keys
from arph.bus.process import AgentSpec
from arph.sim import pose
from arph.sim.arm import Arm, ArmError
from arph.sim.contact import Room
from arph.sim.mobile import MobileArm
from arph.sim.placement import scene_for
from arph.sim.robots import load_robot
from arph.sim.scene import SceneError
from arph.sim.world import posable


class BatchOfOne:
    """A batch policy asked about one episode: blind mode, holding joints, mobile arms, the base."""

    def __init__(self, agent):
        self.agent = agent

    def reset(self) -> None:
        self.agent.reset(1)

    def act(self, goal: Sequence[float], episode: int, tick: int, q=None, ee=None, base=None, shown=None, again=False,
            vw=None, belt=None, clearance=None):  # fmt: skip
        """A joint's step (float), or the base agent's (v, w); ``again``: a revised answer to the same tick;
        ``belt`` and ``clearance`` what the simulator says of the room (mobile arms)."""
        obs = Observation(
            goal=np.array([goal]), episode=np.array([episode]), tick=np.array([tick]),
            ee=None if ee is None else np.array([ee]), q=None if q is None else np.array([q]),
            base=None if not base else np.array([base]), vw=None if not vw else np.array([vw], dtype=float),
            belt=None if not belt else np.array([belt], dtype=float),
            clearance=None if clearance is None else np.array([clearance], dtype=float),
        )  # fmt: skip
        if shown is not None:
            base_cmd, dq_cmd, dq_last = shown
            obs.base_cmd = None if base_cmd is None else np.array([base_cmd])
            obs.dq_cmd, obs.dq_last = np.array([dq_cmd], dtype=float), np.array([dq_last], dtype=float)
        with np.errstate(over="ignore", invalid="ignore"):  # absurd readings' overflow: the host drops a non-finite answer
            out = (self.agent.again if again else self.agent.act)(obs)[0]
        return float(out) if np.ndim(out) == 0 else tuple(float(x) for x in out)

    def telemetry(self) -> dict:
        a = self.agent
        if isinstance(a, BaseAgent):
            return {"v": float(a.v[0]), "w": float(a.w[0])} if len(a.v) else {}
        if not len(a.step):  # no state before the first goal
            return {}
        return {"step": float(a.step[0]), "explored": int(a.explored[0])}


class PositionOrPose:
    """The scalar twin for position goals, the batch rule for pose goals (the twin has none): each episode is
    one or the other, and a new goal resets both."""

    def __init__(self, scalar: ScalarPolicy | ScalarBlindPolicy, batch: BatchOfOne):
        self.scalar, self.batch, self.last = scalar, batch, scalar

    def reset(self) -> None:
        self.scalar.reset()
        self.batch.reset()

    def act(self, goal: Sequence[float], episode: int, tick: int, q=None, **more):
        self.last = self.batch if len(goal) == pose.POSE else self.scalar
        return self.last.act(goal, episode, tick, q=q, **more)

    def telemetry(self) -> dict:
        return self.last.telemetry()


def policy_for(arm: Arm, body: MobileArm | None, name: str, mode: str, dt: float, params: MsmaParams,
               room: Room | None = None):  # fmt: skip
    """The policy of agent ``name``: a joint's MSMA agent (its scalar twin where it has one), or the base's; a
    joint agent is told ``room`` (the scene it keeps the arm clear of)."""
    if name == keys.BASE:
        if body is None:
            raise ArmError(f"{arm.name} has no mobile base: no agent {name!r}")
        return BatchOfOne(BaseAgent(body, dt))
    agent = agent_for(arm, arm.index(name), mode, dt, params, body, room)
    twin = next((t for t in (ScalarPolicy, ScalarBlindPolicy) if t.covers(agent)), None)
    if twin is None:
        return BatchOfOne(agent)
    if arm.dim == 3:  # the twins take position goals: a pose goal is the batch rule's
        return PositionOrPose(twin.of(agent), BatchOfOne(agent_for(arm, arm.index(name), mode, dt, params, body, room)))
    return twin.of(agent)



def setup(spec: AgentSpec) -> tuple[Arm, MobileArm | None, object, bool, int]:
    """What ``agents/host.py`` runs for ``spec`` (its ``Setup``): the arm, its base, the policy, whether pose goals
    are the arm's, and the rounds a mobile arm's model-mode joint agent answers in, shown the others' commands
    (0: it answers once, shown nothing)."""
    if spec.mode not in AGENTS:
        raise SystemExit(f"arph-agent: error: unknown mode {spec.mode!r}; valid: {', '.join(sorted(AGENTS))}")
    arm, body = load_robot(spec.arm)
    try:  # the supervisor (or `arph agent`) checked it first: a file gone since is one line, and no agent
        room = None if body is None else Room(body, scene_for(spec.scene or None, arm, body, drivable=False))
    except SceneError as exc:
        raise SystemExit(f"{spec.name}: {exc}") from None
    policy = policy_for(arm, body, spec.name, spec.mode, spec.clock.dt, MsmaParams(seed=spec.seed), room)
    # a model joint agent of a mobile arm judges its step against the commands of the base and of the joints before
    # it (holding ones need not)
    judges = isinstance(getattr(policy, "agent", None), ModelJointAgent) and body is not None
    return arm, body, policy, posable(arm, body), ROUNDS if judges else 0
