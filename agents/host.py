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

import argparse
import functools
import math
import signal
import threading
import time
from collections.abc import Sequence
from typing import NamedTuple

import msgspec
import numpy as np

from arph.agents.base import BaseAgent
from arph.agents.msma import AGENTS, ROUNDS, ModelJointAgent, MsmaParams, agent_for
from arph.agents.policy import Observation
from arph.agents.scalar import ScalarModelAgent
from arph.bus import access, keys, realtime
from arph.bus.messages import BaseCommand, Command, EePose, Goal, State, decode_or_drop
from arph.bus.node import Node
from arph.sim.arm import Arm, ArmError
from arph.sim.mobile import MobileArm
from arph.sim.robots import load_robot

GOAL_QUERY_S = 0.5


class BatchOfOne:
    """A batch policy asked about one episode: blind mode, holding joints, mobile arms, the base."""

    def __init__(self, agent):
        self.agent = agent

    def reset(self) -> None:
        self.agent.reset(1)

    def act(self, goal: Sequence[float], episode: int, tick: int, q=None, ee=None, base=None, shown=None, again=False):
        """A joint's step (float), or the base agent's (v, w); ``again``: a revised answer to the same tick."""
        obs = Observation(
            goal=np.array([goal]), episode=np.array([episode]), tick=np.array([tick]),
            ee=None if ee is None else np.array([ee]), q=None if q is None else np.array([q]),
            base=None if not base else np.array([base]),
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

    def act(self, goal: Sequence[float], episode: int, tick: int, q=None, ee=None, base=None, shown=None, again=False):
        return super().act(goal, episode, tick, q)

    def telemetry(self) -> dict:
        return {"step": self.step, "explored": self.explored}


def policy_for(arm: Arm, body: MobileArm | None, name: str, mode: str, dt: float, params: MsmaParams):
    """The policy of agent ``name``: a joint's MSMA agent (its scalar twin where it has one), or the base's."""
    if name == keys.BASE:
        if body is None:
            raise ArmError(f"{arm.name} has no mobile base: no agent {name!r}")
        return BatchOfOne(BaseAgent(body, dt))
    agent = agent_for(arm, arm.index(name), mode, dt, params, body)
    return Scalar(agent) if ScalarModelAgent.covers(agent) else BatchOfOne(agent)


class Episode:
    """The goal in effect and the policy's answer to each tick, for one agent."""

    def __init__(self, arm: Arm, policy):
        self.arm, self.policy = arm, policy
        self.goal: Goal | None = None

    def adopt(self, goal: Goal | None) -> None:
        """A goal for the episode a tick announced (None: unknown yet); a new one restarts the policy."""
        if goal is not None and (self.goal is None or goal.seq != self.goal.seq):
            self.goal = goal
            self.policy.reset()

    def follow(self, seq: int, p: Sequence[float]) -> None:
        """The goal moved within its episode (a trajectory): the same policy state, the new point."""
        if self.goal is not None and self.goal.seq == seq and p and tuple(p) != self.goal.p:
            self.goal = msgspec.structs.replace(self.goal, p=tuple(p))

    def answer(self, tick: int, seq: int, q=None, ee=None, base=None, shown=None, again=False):
        """My answer to a tick of goal ``seq`` (a joint's step, the base's (v, w)); None (no motion) without
        a goal of that tick, for a tick before the goal's start, with readings that do not fit my arm, or
        where the rule cannot compute one (absurd values overflow to inf or NaN: no motion rather than a
        command the codec refuses)."""
        goal = self.goal
        if not seq or goal is None or goal.seq != seq or len(goal.p) != self.arm.dim or tick < goal.since:
            return None
        if (q is not None and len(q) != self.arm.n) or (ee is not None and len(ee) != self.arm.dim):
            return None
        out = self.policy.act(goal.p, goal.seq, tick - goal.since, q=q, ee=ee, base=base, shown=shown, again=again)
        finite = all(map(math.isfinite, out)) if isinstance(out, tuple) else math.isfinite(out)  # np: ~1 µs more
        return out if finite else None


def goal_of(m: State) -> Goal | None:
    """The goal a state sample says is in effect (no query needed)."""
    return Goal(p=m.goal, seq=m.seq, since=m.since) if m.seq and m.goal else None


def _turn(cmd: Command | BaseCommand) -> tuple[int, int]:
    """Where a command stands in the order of answers: its tick, then its round (the base answers once)."""
    return cmd.tick, getattr(cmd, "round", 0)


class CommandWatch:
    """One agent's latest command (``cmd/<name>``), waited for tick by tick (and round by round) by a
    model-mode joint agent of a mobile arm, which judges its step against what the agents that answer
    before it (the base, the joints before it; in a later round, every other joint) command this tick
    instead of guessing their motion (``Team(sequential=True)`` in the batch).  Waited for only while
    that agent keeps up: it answered the tick before, and its last command came before the wait for it
    ended (whether or not that wait was made), so a dead, frozen or slow agent costs one wait, then none
    until it is on time again.  It also keeps the agent's last few final steps (``last``)."""

    KEPT = 3  # final steps kept, one per tick

    def __init__(self, node: Node, name: str, kind: type[Command] | type[BaseCommand], wait_s: float):
        self.wait_s = wait_s
        self.cond = threading.Condition()
        self.cmd: Command | BaseCommand | None = None
        self.finals: dict[int, float] = {}  # tick -> the step of its final answer (joints)
        self.lagging = False  # the last wait timed out, and no command has come in time since
        self.asked = ((-1, 0), 0.0)  # the (tick, round) last asked for, and when its wait ended (monotonic)
        node.subscribe(keys.cmd(node.swarm, name), kind, self._put)

    def _put(self, cmd, key: str) -> None:
        with self.cond:  # the newest arrival (one publisher, in order): ticks go back when the simulator restarts
            self.cmd = cmd
            if getattr(cmd, "final", False):
                self.finals.pop(cmd.tick, None)
                self.finals[cmd.tick] = cmd.dq
                if len(self.finals) > self.KEPT:
                    del self.finals[next(iter(self.finals))]  # the oldest arrival
            want, until = self.asked
            if cmd.tick == want[0] and _turn(cmd) >= want and time.monotonic() <= until:
                self.lagging = False  # it would have been in time
            self.cond.notify_all()

    def get(self, tick: int, until: float | None = None, round: int = 0) -> Command | BaseCommand | None:
        """The newest command for ``tick``, of ``round`` or a later one, waited for until ``until``
        (monotonic; ``wait_s`` from now by default); None when none of the tick comes in time (an
        earlier round of the tick when that is all that came)."""
        until = time.monotonic() + self.wait_s if until is None else until
        want = (tick, round)
        with self.cond:
            self.asked = (want, until)
            if not self.lagging and self.cmd is not None and self.cmd.tick >= tick - 1:
                self.cond.wait_for(lambda: _turn(self.cmd) >= want, max(until - time.monotonic(), 0.0))
            cmd = self.cmd
            self.lagging = cmd is None or _turn(cmd) < want  # waited in vain: not again until it is on time
        return cmd if cmd is not None and cmd.tick == tick else None

    def last(self, tick: int) -> float:
        """The step of the agent's final answer to ``tick`` (nan: none came)."""
        with self.cond:
            return self.finals.get(tick, math.nan)


class BaseWatch(CommandWatch):
    """The base agent's command: the base answers each tick first, and the joint judges its step against
    where that command takes the platform this tick (the two carried the gripper twice when it guessed)."""

    def __init__(self, node: Node, body: MobileArm, dt: float, wait_s: float):
        self.body, self.dt = body, dt
        super().__init__(node, keys.BASE, BaseCommand, wait_s)

    def drive(self, tick: int, vw: Sequence[float], until: float | None = None) -> tuple[float, float] | None:
        """The (v, w) the platform drives during ``tick``: the base's command for it within the platform's
        limits from ``vw`` (the state's); None when it does not come in time."""
        cmd = self.get(tick, until) if len(vw) == 2 else None
        if cmd is None:
            return None
        v, w = self.body.limit(cmd.vw[0], cmd.vw[1], vw[0], vw[1], self.dt)
        return float(v), float(w)


class Shown(NamedTuple):
    """What a mobile arm's model-mode joint agent is shown of the others when it decides (nan: not known):
    the platform's (v, w) this tick, the other joints' steps this tick, and their final steps last tick."""

    base_cmd: tuple[float, float] | None
    dq_cmd: list[float]
    dq_last: list[float]


class TurnWatch:
    """What a mobile arm's model-mode joint agent is shown, within one wait for the whole tick: in the first
    round the base's command and the steps of the position joints before mine; in round r the steps of the
    joints before mine in round r and of those after mine in round r - 1 (what they answered after me)."""

    def __init__(self, node: Node, body: MobileArm, joint: int, dt: float, wait_s: float):
        self.n, self.joint, self.wait_s = body.arm.n, joint, wait_s
        self.base = BaseWatch(node, body, dt, wait_s)
        others = [j for j in body.arm.positions() if j != joint]
        self.joints = {j: CommandWatch(node, body.arm.joints[j], Command, wait_s) for j in others}
        self.until = 0.0  # the end of this tick's wait
        self.seen: Shown | None = None

    def shown(self, tick: int, vw: Sequence[float]) -> Shown:
        """The first round's view of ``tick``; the wait for the whole tick starts now."""
        self.until = time.monotonic() + self.wait_s
        base_cmd = self.base.drive(tick, vw, self.until)
        dq_last = [math.nan] * self.n
        for j, watch in self.joints.items():
            dq_last[j] = watch.last(tick - 1)
        self.seen = Shown(base_cmd, self._steps(tick, 0), dq_last)
        return self.seen

    def again(self, tick: int, round: int) -> Shown:
        """Round ``round``'s view of ``tick`` (after ``shown``), within what is left of the tick's wait."""
        return self.seen._replace(dq_cmd=self._steps(tick, round))

    def _steps(self, tick: int, round: int) -> list[float]:
        dq_cmd = [math.nan] * self.n
        for j, watch in self.joints.items():
            if j > self.joint and round == 0:
                continue  # they answer after me
            cmd = watch.get(tick, self.until, round if j < self.joint else round - 1)
            if cmd is not None:
                dq_cmd[j] = cmd.dq
        return dq_cmd


# How long a mobile arm's joint agent waits for the commands of the tick of the agents that answer before it (the
# base, the joints before it; one wait for all): half a tick in real time;
# in lockstep, where the simulator waits for everyone anyway (``--deadline``, 50 ms by default), long enough for a
# loaded host, and at most half the deadline, so that one late base does not make the joints late too.
BASE_WAIT = 0.5
BASE_WAIT_LOCKSTEP_S = 0.02
STUCK_S = 0.5  # an answer that has taken this long is stuck: the heartbeat falls silent
LOST_S = 1.0  # no tick for this long: the agent says it lost the simulator (the link, or the swarm, is down)


class LinkWatch:
    """Says (on stdout) when ticks stop coming and when they come back: on another host than
    the simulator, that is how the operator side reports a lost link."""

    def __init__(self, name: str):
        self.name, self.silent_from = name, None

    def check(self, now: float, last_tick_at: float) -> None:
        if self.silent_from is None and now - last_tick_at > LOST_S:
            self.silent_from = last_tick_at
            print(f"{self.name}: no tick for {LOST_S:g} s: lost the simulator (its deadman holds my joint)", flush=True)
        elif self.silent_from is not None and last_tick_at > self.silent_from:
            print(f"{self.name}: ticks back after {last_tick_at - self.silent_from:.1f} s", flush=True)
            self.silent_from = None


def run(args: argparse.Namespace) -> None:
    arm, body = load_robot(args.arm)
    dt = 0.01 if args.lockstep else 1.0 / args.rate
    episode = Episode(arm, policy_for(arm, body, args.joint, args.mode, dt, MsmaParams(seed=args.seed)))
    is_base = args.joint == keys.BASE
    s = args.swarm
    # Fault injection (`arph hang`): SIGUSR1 makes the agent stop answering while the process
    # and its liveliness token live on, as a deadlocked controller would.
    hung = threading.Event()
    signal.signal(signal.SIGUSR1, lambda *_: hung.set())
    busy = [0.0]  # monotonic time the answer in progress started, 0 when none
    last = [-1, time.monotonic()]  # the last tick answered, and when

    security = access.bus_security(args)
    link = LinkWatch(args.joint)
    realtime.request(args.rt_priority, args.joint)  # before the session: its threads inherit it; reads block
    with Node(
        args.joint, "agent", s, connect=args.connect, security=security, watch_parent=not args.standalone
    ) as node:
        send = node.publisher(keys.cmd(s, args.joint))
        # blind joints see the end effector only; the base agent (hybrid) reads the whole tick, as model joints do
        blind = args.mode == "blind" and not is_base
        # the fields of each tick, read only (``view``: the codec's struct of them, no message built)
        read = node.newest(keys.ee(s), EePose) if blind else node.newest(keys.state(s), State)
        # a model joint agent of a mobile arm judges its step against the commands of the base and of the joints
        # before it (holding ones need not)
        judges = isinstance(getattr(episode.policy, "agent", None), ModelJointAgent) and body is not None
        wait_s = min(BASE_WAIT_LOCKSTEP_S, BASE_WAIT * args.deadline) if args.lockstep else BASE_WAIT * dt
        watch = TurnWatch(node, body, arm.index(args.joint), dt, wait_s) if judges else None

        def answer_one(m: State | EePose) -> None:
            busy[0] = time.monotonic()
            whole = not blind  # a State's fields (else an EePose's)
            if m.seq and (episode.goal is None or episode.goal.seq != m.seq):
                episode.adopt(goal_of(m) if whole else fetch_goal(node, m.seq))
            episode.follow(m.seq, m.goal)
            if not whole:
                dq = episode.answer(m.tick, m.seq, ee=m.p) or 0.0
                send.put(Command, dq=dq, tick=m.tick)
            elif is_base:
                dq = 0.0  # (v, w), not a joint step: the telemetry shows them
                v, w = episode.answer(m.tick, m.seq, q=m.q, base=m.base) or (0.0, 0.0)
                send.put(BaseCommand, vw=(v, w), tick=m.tick)
            elif watch is None:
                dq = episode.answer(m.tick, m.seq, q=m.q, base=m.base) or 0.0
                send.put(Command, dq=dq, tick=m.tick)
            else:  # in rounds, each revising the last, shown the others' newer steps
                shown = watch.shown(m.tick, m.vw)
                for r in range(ROUNDS):
                    shown = watch.again(m.tick, r) if r else shown
                    dq = episode.answer(m.tick, m.seq, q=m.q, base=m.base, shown=shown, again=r > 0) or 0.0
                    send.put(Command, dq=dq, tick=m.tick, round=r, final=r == ROUNDS - 1)
            last[0], last[1] = m.tick, time.monotonic()
            node.heartbeat(m.tick, "running", functools.partial(telemetry, episode, args.mode, dq))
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
                raise RuntimeError(f"{args.joint}: the answering thread died")
            now = time.monotonic()
            if last[0] >= 0:
                link.check(now, last[1])
            stuck = busy[0] and now - busy[0] > STUCK_S
            if not hung.is_set() and not stuck and now - last[1] >= node.status_period:
                node.heartbeat(last[0], "waiting", {"mode": args.mode})
        node.heartbeat(last[0], "stopped", {"mode": args.mode}, force=True)
    answering.join(1.0)  # the closed session ended its read


def fetch_goal(node: Node, seq: int) -> Goal | None:
    """The goal in effect, from the simulator's queryable (None if it does not answer)."""
    for reply in node.session.get(keys.goal(node.swarm), timeout=GOAL_QUERY_S):
        if reply.ok is not None:
            goal = decode_or_drop(Goal, reply.ok.payload.to_bytes(), node.drops, "goal query")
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
    p = argparse.ArgumentParser(prog="arph-agent", description=__doc__.splitlines()[0])
    p.add_argument("joint")
    p.add_argument("--swarm", default="default")
    p.add_argument("--connect", action="append", default=[])
    p.add_argument("--arm", default="planar5")
    p.add_argument("--mode", choices=sorted(AGENTS), default="model")
    p.add_argument("--rate", type=float, default=100.0)
    p.add_argument("--lockstep", action="store_true")
    p.add_argument("--deadline", type=float, default=0.05, help="lockstep: the simulator's wait for a late agent (s)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--standalone", action="store_true", help="started by hand (arph agent): outlive the parent")
    access.add_bus_flags(p)
    realtime.add_flag(p)
    run(p.parse_args(argv))


if __name__ == "__main__":
    main()
