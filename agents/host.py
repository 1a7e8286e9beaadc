"""The agent host: one joint agent as its own OS process on the bus.

It subscribes only to what its sensing mode allows (blind: ``pose/ee``; model: ``state``,
the simulator's whole tick in one sample: every joint as the blackboard reads it and the
goal in effect), runs the pure policy with a batch of one, and answers each tick on
``cmd/<joint>``.  A blind agent asks the simulator's ``goal`` queryable for the goal when a
tick says the goal changed.  The model agent's policy is the scalar twin of the batch rule
(``agents/scalar.py``, bit-identical, ~4x cheaper at one episode); anything else runs the
batch rule itself (``agents/msma.py``).  A model agent of a mobile arm is first shown the commands of
the tick of the agents that answer before it (the base, the joints before it: ``TurnWatch``), then
goes round again (``ROUNDS``), revising its answer shown the other joints' newer steps.

One thread answers: it blocks on the newest tick (only the latest unread one is kept, so an
agent that fell behind answers the present tick, which lockstep needs to take it back),
and answers it at once: one wake-up per tick, as in the raw baseline of ``arph bench loop``.
The main thread keeps the heartbeat while no tick comes and falls silent while an answer is
stuck, so a hang (process alive, no answers) shows as a silent heartbeat.  It declares its
liveliness token; SIGTERM/SIGINT, or the death of its parent, end it cleanly.
"""

from __future__ import annotations

import math
import signal
import threading
import time
from collections.abc import Sequence

import msgspec
import numpy as np

from arph.agents.base import BaseAgent
from arph.agents.msma import ModelJointAgent, MsmaParams
from arph.agents.policy import Observation
from arph.agents.scalar import ScalarModelAgent
from arph.agents.team import AGENTS, ROUNDS, agent_for
from arph.agents.watches import LinkWatch, TurnWatch
from arph.bus import keys, realtime
from arph.bus.limits import check_orientation
from arph.bus.messages import BaseCommand, Command, EePose, Goal, State, decode_or_drop
from arph.bus.node import Node
from arph.bus.process import AgentSpec
from arph.sim import pose
from arph.sim.arm import Arm, ArmError
from arph.sim.contact import Room
from arph.sim.mobile import MobileArm
from arph.sim.placement import scene_for
from arph.sim.robots import load_robot
from arph.sim.scene import SceneError
from arph.sim.world import posable

GOAL_QUERY_S = 0.5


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
        out = (self.agent.again if again else self.agent.act)(obs)[0]
        return float(out) if np.ndim(out) == 0 else tuple(float(x) for x in out)

    def telemetry(self) -> dict:
        a = self.agent
        if isinstance(a, BaseAgent):
            return {"v": float(a.v[0]), "w": float(a.w[0])} if len(a.v) else {}
        if not len(a.step):  # no state before the first goal
            return {}
        return {"step": float(a.step[0]), "explored": int(a.explored[0])}


class Scalar(ScalarModelAgent):
    """The scalar model agent behind the same face as ``BatchOfOne``."""

    def act(self, goal: Sequence[float], episode: int, tick: int, q=None, ee=None, base=None, shown=None, again=False,
            **room):  # fmt: skip
        return super().act(goal, episode, tick, q)

    def telemetry(self) -> dict:
        return {"step": self.step, "explored": self.explored}


class PositionOrPose:
    """The scalar twin for position goals, the batch rule for pose goals (the twin has none): each episode is
    one or the other, and a new goal resets both."""

    def __init__(self, scalar: Scalar, batch: BatchOfOne):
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
    if not ScalarModelAgent.covers(agent):
        return BatchOfOne(agent)
    if arm.dim == 3:
        return PositionOrPose(Scalar(agent), BatchOfOne(agent_for(arm, arm.index(name), mode, dt, params, body, room)))
    return Scalar(agent)


class Episode:
    """The goal in effect and the policy's answer to each tick, for one agent."""

    def __init__(self, arm: Arm, policy, posable: bool = False):
        self.arm, self.policy, self.posable = arm, policy, posable  # posable: pose goals are this arm's too
        self.goal: Goal | None = None

    def adopt(self, goal: Goal | None) -> None:
        """A goal for the episode a tick announced (None: unknown yet); a new one restarts the policy.  An
        orientation is taken as the unit quaternion it stands for; one that is none (not a fixed-base spatial
        arm's, or (near) zero) leaves the episode without a goal: no motion."""
        if goal is not None and (self.goal is None or goal.seq != self.goal.seq):
            quat = self._orientation(goal.quat)
            self.goal = None if quat is None else msgspec.structs.replace(goal, quat=quat)
            self.policy.reset()

    def follow(self, seq: int, p: Sequence[float], quat: Sequence[float] = ()) -> None:
        """The goal moved within its episode (a trajectory): the same policy state, the new point."""
        goal = self.goal
        if goal is not None and goal.seq == seq and p and (tuple(p), tuple(quat)) != (goal.p, goal.quat):
            unit = self._orientation(quat)
            if unit is not None:
                self.goal = msgspec.structs.replace(goal, p=tuple(p), quat=unit)

    def _orientation(self, quat: Sequence[float]) -> tuple[float, ...] | None:
        try:
            return tuple(check_orientation(quat, self.posable))
        except ValueError:
            return None

    def answer(self, tick: int, seq: int, q=None, ee=None, base=None, shown=None, again=False, vw=None, **room):
        """My answer to a tick of goal ``seq`` (a joint's step, the base's (v, w)); None (no motion) without
        a goal of that tick, for a tick before the goal's start, with readings that do not fit my arm, or
        where the rule cannot compute one (absurd values overflow to inf or NaN: no motion rather than a
        command the codec refuses)."""
        goal = self.goal
        if not seq or goal is None or goal.seq != seq or len(goal.p) != self.arm.dim or tick < goal.since:
            return None
        sees = self.arm.dim + len(goal.quat)  # a blind agent of a pose goal sees the end effector's pose
        if (q is not None and len(q) != self.arm.n) or (ee is not None and len(ee) != sees):
            return None
        more = ({} if vw is None else {"vw": vw}) | room  # the base's: the platform's (v, w) now; the room's signals
        with np.errstate(over="ignore", invalid="ignore"):  # absurd readings' overflow is caught below, not news in my log
            out = self.policy.act(goal.p + goal.quat, goal.seq, tick - goal.since, q=q, ee=ee, base=base, shown=shown,
                                  again=again, **more)  # fmt: skip
        finite = all(map(math.isfinite, out)) if isinstance(out, tuple) else math.isfinite(out)  # plain floats: numpy costs more per call
        return out if finite else None


def goal_of(m: State) -> Goal | None:
    """The goal a state sample says is in effect (no query needed)."""
    return Goal(p=m.goal, seq=m.seq, since=m.since, quat=m.goal_quat) if m.seq and m.goal else None


BASE_WAIT = 0.5


BASE_WAIT_LOCKSTEP_S = 0.02


STUCK_S = 0.5  # an answer that has taken this long is stuck: the heartbeat falls silent


def run(spec: AgentSpec) -> None:
    arm, body = load_robot(spec.arm)
    dt = spec.clock.dt
    try:  # the supervisor (or `arph agent`) checked it first: a file gone since is one line, and no agent
        room = None if body is None else Room(body, scene_for(spec.scene or None, arm, body, drivable=False))
    except SceneError as exc:
        raise SystemExit(f"{spec.name}: {exc}") from None
    policy = policy_for(arm, body, spec.name, spec.mode, dt, MsmaParams(seed=spec.seed), room)
    episode = Episode(arm, policy, posable=posable(arm, body))
    is_base = spec.name == keys.BASE
    s = spec.swarm
    # Fault injection (`arph hang`): SIGUSR1 makes the agent stop answering while the process
    # and its liveliness token live on, as a deadlocked controller would.
    hung = threading.Event()
    signal.signal(signal.SIGUSR1, lambda *_: hung.set())
    busy = [0.0]  # monotonic time the answer in progress started, 0 when none
    last = [-1, time.monotonic()]  # the last tick answered, and when

    link = LinkWatch(spec.name)
    realtime.request(spec.rt_priority, spec.name)  # before the session: its threads inherit it; reads block
    with Node(
        spec.name, "agent", s, connect=list(spec.connect), security=spec.security(), watch_parent=not spec.standalone
    ) as node:
        send = node.publisher(keys.cmd(s, spec.name))
        # blind joints see the end effector only; the base agent (hybrid) reads the whole tick, as model joints do
        blind = spec.mode == "blind" and not is_base
        # the fields of each tick, read only (``view``: the codec's struct of them, no message built)
        read = node.newest(keys.ee(s), EePose) if blind else node.newest(keys.state(s), State)
        # a model joint agent of a mobile arm judges its step against the commands of the base and of the joints
        # before it (holding ones need not)
        judges = isinstance(getattr(episode.policy, "agent", None), ModelJointAgent) and body is not None
        wait_s = min(BASE_WAIT_LOCKSTEP_S, BASE_WAIT * spec.clock.deadline) if spec.clock.lockstep else BASE_WAIT * dt
        watch = TurnWatch(node, body, arm.index(spec.name), dt, wait_s) if judges else None

        said = [0.0]  # the step answered last, for the next heartbeat's telemetry

        def report() -> dict:  # made once: a tick builds no closure for a heartbeat that is due ten times a second
            return telemetry(episode, spec.mode, said[0])

        def answer_one(m: State | EePose) -> None:
            busy[0] = time.monotonic()
            whole = not blind  # a State's fields (else an EePose's)
            if m.seq and (episode.goal is None or episode.goal.seq != m.seq):
                episode.adopt(goal_of(m) if whole else fetch_goal(node, m.seq))
            episode.follow(m.seq, m.goal, m.goal_quat)
            room = {} if body is None else sensed(m)
            if not whole:
                dq = episode.answer(m.tick, m.seq, ee=m.p + m.quat if m.goal_quat else m.p, **room) or 0.0
                send.put(Command, dq=dq, tick=m.tick)
            elif is_base:
                dq = 0.0  # (v, w), not a joint step: the telemetry shows them
                v, w = episode.answer(m.tick, m.seq, q=m.q, base=m.base, vw=m.vw, **room) or (0.0, 0.0)
                send.put(BaseCommand, vw=(v, w), tick=m.tick)
            elif watch is None:
                dq = episode.answer(m.tick, m.seq, q=m.q, base=m.base, **room) or 0.0
                send.put(Command, dq=dq, tick=m.tick)
            else:  # in rounds, each revising the last, shown the others' newer steps
                shown = watch.shown(m.tick, m.vw)
                for r in range(ROUNDS):
                    shown = watch.again(m.tick, r) if r else shown
                    dq = episode.answer(m.tick, m.seq, q=m.q, base=m.base, shown=shown, again=r > 0, vw=m.vw,
                                        **room) or 0.0  # fmt: skip
                    send.put(Command, dq=dq, tick=m.tick, round=r, final=r == ROUNDS - 1)
            last[0], last[1] = m.tick, time.monotonic()
            said[0] = dq
            node.heartbeat(m.tick, "running", report)
            busy[0] = 0.0

        def answer() -> None:
            try:
                while (got := read()) is not None:
                    if not hung.is_set() and not node.stop.is_set():  # the loop watches the parent
                        answer_one(got[0])
            except Exception:
                if not node.stop.is_set():  # not the session closing under a last answer: a bug
                    raise

        answering = threading.Thread(target=answer, name="answer", daemon=True)
        answering.start()
        while node.running():
            node.stop.wait(node.status_period)
            if not answering.is_alive():  # it raised (its traceback is on stderr): end, to be restarted
                raise RuntimeError(f"{spec.name}: the answering thread died")
            now = time.monotonic()
            if last[0] >= 0:
                link.check(now, last[1])
            stuck = busy[0] and now - busy[0] > STUCK_S
            if not hung.is_set() and not stuck and now - last[1] >= node.status_period:
                node.heartbeat(last[0], "waiting", {"mode": spec.mode})
        node.heartbeat(last[0], "stopped", {"mode": spec.mode}, force=True)
    answering.join(1.0)  # the closed session ended its read


def sensed(m: State | EePose) -> dict:
    """What a tick says of the room, as a mobile arm's policy takes it: the belt's ranges (a State's) and the arm's
    clearance (a blind agent's ``pose/ee`` carries only that)."""
    return {"belt": getattr(m, "belt", ()), "clearance": m.clearance}


def fetch_goal(node: Node, seq: int) -> Goal | None:
    """The goal in effect, from the simulator's queryable (None if it does not answer)."""
    for data in node.ask(keys.goal(node.swarm), timeout=GOAL_QUERY_S):
        goal = decode_or_drop(Goal, data, node.drops, "goal query")
        if goal is not None and goal.seq == seq:
            return goal
    return None


def telemetry(episode: Episode, mode: str, dq: float) -> dict:
    """What the dashboard shows of an agent: its last step, direction, step size, explorations."""
    info = {"mode": mode, "dq": dq, "direction": int(np.sign(dq))}
    if episode.goal is not None:  # no state before the first goal; a non-finite value would not encode
        info |= {k: v for k, v in episode.policy.telemetry().items() if math.isfinite(v)}
    return info


def main(argv: list[str] | None = None) -> None:
    spec = AgentSpec.parse(argv, __doc__.splitlines()[0])
    if spec.mode not in AGENTS:
        raise SystemExit(f"arph-agent: error: unknown mode {spec.mode!r}; valid: {', '.join(sorted(AGENTS))}")
    run(spec)


if __name__ == "__main__":
    main()
