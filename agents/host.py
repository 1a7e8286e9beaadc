"""The agent host: one joint agent as its own OS process on the bus.

It subscribes only to what its sensing mode allows (blind: ``pose/ee``; model: the
``blackboard``), asks the simulator's ``goal`` queryable for the goal in effect when a
tick says the goal changed, runs the pure policy (``agents/msma.py``) with a batch of
one, and answers each tick on ``cmd/<joint>``.  It declares its liveliness token and
publishes its status from the loop, so a hang (loop stuck, process alive) shows as a
silent heartbeat.  SIGTERM/SIGINT, or the death of its parent, end it cleanly.
"""

from __future__ import annotations

import argparse
import functools
import queue
import signal
import threading
import time

import numpy as np

from arph.agents.msma import AGENTS, MsmaParams, agent_for
from arph.agents.policy import Observation
from arph.bus import access, keys
from arph.bus.messages import Blackboard, Command, EePose, Goal, decode_or_drop
from arph.bus.node import Node
from arph.sim.arm import load_arm

GOAL_QUERY_S = 0.5
LOST_S = 1.0  # no tick for this long: the agent says it lost the simulator (the link, or the swarm, is down)


class Tick:
    """One tick's observation as the agent's mode sees it."""

    def __init__(self, tick: int, g: int, ee: np.ndarray | None = None, q: np.ndarray | None = None):
        self.tick, self.g, self.ee, self.q = tick, g, ee, q


class BlackboardTicks:
    """Gathers the per-joint blackboard messages into whole ticks (model mode)."""

    def __init__(self, joints: tuple[str, ...]):
        self.joints = joints
        self.pending: dict[int, dict[int, float]] = {}
        self.g: dict[int, int] = {}

    def add(self, joint: str, msg: Blackboard) -> Tick | None:
        if joint not in self.joints:
            return None
        values = self.pending.setdefault(msg.tick, {})
        values[self.joints.index(joint)] = msg.q
        self.g[msg.tick] = msg.g
        if len(values) < len(self.joints):
            return None
        for old in [t for t in self.pending if t <= msg.tick]:
            self.pending.pop(old)
            g = self.g.pop(old)
        return Tick(msg.tick, g, q=np.array([values[j] for j in range(len(self.joints))]))


def run(args: argparse.Namespace) -> None:
    arm = load_arm(args.arm)
    j = arm.index(args.joint)
    dt = 0.01 if args.lockstep else 1.0 / args.rate
    agent = agent_for(arm, j, args.mode, dt, MsmaParams(seed=args.seed))
    ticks: queue.SimpleQueue[Tick] = queue.SimpleQueue()
    s = args.swarm

    security = access.bus_security(args)
    with Node(
        args.joint, "agent", s, connect=args.connect, security=security, watch_parent=not args.standalone
    ) as node:
        if args.mode == "blind":
            node.subscribe(keys.ee(s), EePose, lambda m, _k: ticks.put(Tick(m.tick, m.g, ee=np.array(m.p))))
        else:
            board = BlackboardTicks(arm.joints)

            def on_board(m: Blackboard, key: str) -> None:
                whole = board.add(keys.last(key), m)
                if whole is not None:
                    ticks.put(whole)

            node.subscribe(keys.blackboard(s), Blackboard, on_board)
        send = node.publisher(keys.cmd(s, args.joint))

        # Fault injection (`arph hang`): SIGUSR1 makes this loop stop working while the process
        # and its liveliness token live on, as a deadlocked controller would.
        hung = threading.Event()
        signal.signal(signal.SIGUSR1, lambda *_: hung.set())
        goal: Goal | None = None
        last_tick = -1
        link = LinkWatch(args.joint)
        while node.running():
            if hung.is_set():
                node.stop.wait(0.1)
                continue
            try:
                t = ticks.get(timeout=0.1)
            except queue.Empty:
                link.quiet()
                node.heartbeat(last_tick, "waiting", {"mode": args.mode})
                continue
            link.tick()
            while not ticks.empty():  # fell behind: answer only the newest tick
                t = ticks.get_nowait()
            if t.g and (goal is None or goal.seq != t.g):
                goal = fetch_goal(node, t.g) or goal
                if goal is not None and goal.seq == t.g:
                    agent.reset(1)
            dq = 0.0
            if goal is not None and goal.seq == t.g and len(goal.p) == arm.dim:
                obs = Observation(
                    goal=np.array([goal.p]),
                    episode=np.array([goal.seq]),
                    tick=np.array([t.tick - goal.since]),
                    ee=None if t.ee is None else t.ee[None],
                    q=None if t.q is None else t.q[None],
                )
                dq = float(agent.act(obs)[0])
            send(Command(dq=dq, tick=t.tick))
            last_tick = t.tick
            node.heartbeat(t.tick, "running", functools.partial(telemetry, agent, args.mode, dq))
        node.heartbeat(last_tick, "stopped", {"mode": args.mode}, force=True)


class LinkWatch:
    """Says (on stdout) when ticks stop coming and when they come back: on another host than
    the simulator, that is how the operator side reports a lost link."""

    def __init__(self, name: str):
        self.name, self.last, self.lost = name, time.monotonic(), False

    def tick(self) -> None:
        now = time.monotonic()
        if self.lost:
            print(f"{self.name}: ticks back after {now - self.last:.1f} s", flush=True)
        self.last, self.lost = now, False

    def quiet(self) -> None:
        if not self.lost and time.monotonic() - self.last > LOST_S:
            self.lost = True
            print(f"{self.name}: no tick for {LOST_S:g} s: lost the simulator (its deadman holds my joint)", flush=True)


def fetch_goal(node: Node, seq: int) -> Goal | None:
    """The goal in effect, from the simulator's queryable (None if it does not answer)."""
    for reply in node.session.get(keys.goal(node.swarm), timeout=GOAL_QUERY_S):
        if reply.ok is not None:
            goal = decode_or_drop(Goal, reply.ok.payload.to_bytes(), node.drops, "goal query")
            if goal is not None and goal.seq == seq:
                return goal
    return None


def telemetry(agent, mode: str, dq: float) -> dict:
    """What the dashboard shows of an agent: its last step, direction, step size, explorations."""
    info = {"mode": mode, "dq": dq, "direction": int(np.sign(dq))}
    if len(agent.step):  # no state before the first goal
        info |= {"step": float(agent.step[0]), "explored": int(agent.explored[0])}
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
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--standalone", action="store_true", help="started by hand (arph agent): outlive the parent")
    access.add_bus_flags(p)
    run(p.parse_args(argv))


if __name__ == "__main__":
    main()
