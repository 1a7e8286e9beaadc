"""The agent host: one joint agent as its own OS process on the bus.

It subscribes only to what its sensing mode allows (blind: ``pose/ee``; model: ``state``,
the simulator's whole tick in one sample: every joint as the blackboard reads it and the
goal in effect), runs the pure policy with a batch of one, and answers each tick on
``cmd/<joint>``.  A blind agent asks the simulator's ``goal`` queryable for the goal when a
tick says the goal changed.  The model agent's policy is the scalar twin of the batch rule
(``agents/scalar.py``, bit-identical, ~4x cheaper at one episode); anything else runs the
batch rule itself (``agents/msma.py``, through ``agents/policies.py``).  A planar arm's agent (either mode)
reads its arm as floats (``sim/planar.py``) and runs without numpy: a third less memory, a quicker start.  A model agent of a mobile arm is first shown the commands of
the tick of the agents that answer before it (the base, the joints before it: ``TurnWatch``), then
goes round again (``team.ROUNDS``), revising its answer shown the other joints' newer steps.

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
from typing import Any, NamedTuple

import msgspec

from arph.agents.params import MsmaParams
from arph.agents.scalar import ScalarPolicy
from arph.agents.scalar_blind import ScalarBlindPolicy
from arph.agents.watches import LinkWatch, TurnWatch
from arph.bus import keys, realtime
from arph.bus.limits import check_orientation
from arph.bus.messages import BaseCommand, Command, EePose, Goal, State, decode_or_drop
from arph.bus.node import Node
from arph.bus.process import AgentSpec
from arph.sim.model_text import ArmError
from arph.sim.planar import load_planar

GOAL_QUERY_S = 0.5

TWINS = {"model": ScalarPolicy, "blind": ScalarBlindPolicy}  # each mode's rule for one episode, in floats


class Setup(NamedTuple):
    """What an agent process runs: its arm (an ``Arm``, or a planar arm's ``PlanarModel``), the arm's base (a
    ``MobileArm``, or None), its policy, whether pose goals are the arm's, and the rounds a mobile arm's model-mode
    joint agent answers in, shown the others' commands (0: it answers once, shown nothing)."""

    arm: Any
    body: Any
    policy: Any
    posable: bool
    rounds: int


def setup(spec: AgentSpec) -> Setup:
    """A planar arm's joint agent: the scalar twin of its mode's rule on its arm as floats, no numpy; any other agent:
    the batch rule (``agents/policies.py``, imported only then)."""
    twin = TWINS.get(spec.mode)
    if twin is not None and spec.name != keys.BASE:
        arm = load_planar(spec.arm)
        if arm is not None and arm.index(spec.name) in arm.positions():
            return Setup(arm, None, twin(arm, arm.index(spec.name), spec.clock.dt, MsmaParams(seed=spec.seed)), False, 0)
    from arph.agents import policies

    return Setup(*policies.setup(spec))


class Episode:
    """The goal in effect and the policy's answer to each tick, for one agent."""

    def __init__(self, arm, policy, posable: bool = False):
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
    try:
        arm, body, policy, can_pose, rounds = setup(spec)
    except ArmError as exc:  # a name or file the supervisor (or `arph agent`) would have refused: one line
        raise SystemExit(f"arph-agent: error: {exc}") from None
    dt = spec.clock.dt
    episode = Episode(arm, policy, posable=can_pose)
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
        wait_s = min(BASE_WAIT_LOCKSTEP_S, BASE_WAIT * spec.clock.deadline) if spec.clock.lockstep else BASE_WAIT * dt
        watch = TurnWatch(node, body, arm.index(spec.name), dt, wait_s) if rounds else None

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
                for r in range(rounds):
                    shown = watch.again(m.tick, r) if r else shown
                    dq = episode.answer(m.tick, m.seq, q=m.q, base=m.base, shown=shown, again=r > 0, vw=m.vw,
                                        **room) or 0.0  # fmt: skip
                    send.put(Command, dq=dq, tick=m.tick, round=r, final=r == rounds - 1)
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
    info = {"mode": mode, "dq": dq, "direction": (dq > 0) - (dq < 0)}
    if episode.goal is not None:  # no state before the first goal; a non-finite value would not encode
        info |= {k: v for k, v in episode.policy.telemetry().items() if math.isfinite(v)}
    return info


def main(argv: list[str] | None = None) -> None:
    run(AgentSpec.parse(argv, __doc__.splitlines()[0]))


if __name__ == "__main__":
    main()
