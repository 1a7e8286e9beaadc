"""The simulator process: applies the agents' commands each tick and publishes what sensors see.

Per tick k it publishes the whole tick on ``state`` (every encoder reading, the end
effector, the goal in effect: the agents' one sample per tick), then every joint's encoder
reading on ``blackboard/<joint>`` and the end effector on ``pose/ee`` (all stamped with k
and the goal sequence in effect), then gathers the commands ``cmd/<joint>`` that answer
tick k and advances the joints.

Clocks: ``--rate HZ`` (real time: the latest unconsumed command wins, a missing one is
no motion) or ``--lockstep`` (tick k+1 starts once every live agent has answered k, or
after ``--deadline``; an agent that missed a deadline is not waited for again until
it answers, so a dead or frozen agent costs one deadline, not a stall).  In lockstep the thread that
delivers the last awaited answer runs the next tick (``Inbox``); the main thread watches the deadline.  Deadman: a
command is applied once; a joint whose agent went silent does not move.

The simulator owns the goal's timeline: a goal put on ``goal`` by anyone is adopted at
the next tick with a new sequence number, and the ``goal`` queryable answers with the
goal in effect, its sequence number and the tick it started (``Goal.seq``/``since``),
so every agent starts the episode on the same tick.

``--rt-priority N`` runs the process under SCHED_FIFO (``bus/realtime.py``), asked for before the
session opens so that zenoh's threads are real-time too; a tick that did not block (an overrun, or
nobody to wait for) then still sleeps ``MIN_PAUSE_S``.
"""

from __future__ import annotations

import argparse
import json
import sys
import threading
import time

import numpy as np
import zenoh

from arph.bus import access, keys, realtime
from arph.bus.limits import GOAL_BOUND_M, MAX_TICK_SKEW, check_goal
from arph.bus.messages import BaseCommand, BasePose, Blackboard, Command, EePose, Fault, Goal, State, encode
from arph.bus.node import Node
from arph.sim.robots import load_robot
from arph.sim.world import Resume, World

PENDING_GOALS = 64  # goals put within one tick that are kept (the newest); a flood of them costs no memory
STALE_TICKS = 3  # real time: a command answering a tick older than this is ignored (deadman)
LOCKSTEP_WATCH_S = 0.1  # lockstep: how often the main thread looks up from the deadline watch (to stop)


AWAITING, MAIN, BUSY = "awaiting", "main", "busy"  # lockstep: whose turn it is to run the next tick


class Inbox:
    """The latest command per joint (and, last, of the base), written by zenoh callbacks, taken by the tick loop.

    Lockstep: the callback that delivers the last awaited answer runs the next tick itself (one thread
    hop fewer than waking the main thread, the hop a tick's latency is made of); the main thread only
    claims a tick whose deadline passed, or one with nobody to wait for (``claim``)."""

    def __init__(self, n: int, base: bool = False):
        self.n = n
        self.lock = threading.Condition()
        self.commands: list[Command | BaseCommand | None] = [None] * (n + base)
        self.answered_at = [-1] * (n + base)  # last tick each joint (and the base) answered
        self.driven = [-1] * (n + base)  # the tick of the last command of each that was driven
        self._awaited: set[int] = set()  # expect: the joints that have not answered yet ...
        self._tick = 0  # ... the tick they are to answer ...
        self._deadline = 0.0  # ... until when
        self._turn = BUSY  # AWAITING: the last answer's callback or the deadline runs the next tick
        self._watching = False  # the main thread waits for a busy tick to end

    def put(self, j: int, cmd: Command | BaseCommand) -> bool:
        """Keep ``cmd`` (the newest is driven); True when it was the last awaited answer: the caller now runs
        the next tick.  A joint that answers in rounds has answered with its final one."""
        with self.lock:
            self.commands[j] = cmd
            if j < self.n and not cmd.final:
                return False
            self.answered_at[j] = max(self.answered_at[j], cmd.tick)
            if self._turn is AWAITING and j in self._awaited and cmd.tick >= self._tick:
                self._awaited.discard(j)
                if not self._awaited:
                    self._turn = BUSY
                    return True
            return False

    def take(self, tick: int, oldest: int) -> tuple[np.ndarray, np.ndarray | None]:
        """Joint steps, and the base's (v, w) (None: no fresh one), of the commands answering ticks
        in [oldest, tick]; each is consumed, and each tick's answer is driven once: a later round of a
        tick already driven (it came after the tick ended) is not driven again the tick after."""
        with self.lock:
            dq, vw = np.zeros(self.n), None
            for j, cmd in enumerate(self.commands):
                if cmd is not None and max(oldest, self.driven[j] + 1) <= cmd.tick <= tick:
                    self.driven[j] = cmd.tick
                    if j < self.n:
                        dq[j] = cmd.dq
                    else:
                        vw = np.array(cmd.vw)
                self.commands[j] = None
            return dq, vw

    def expect(self, joints: set[int], tick: int, deadline: float) -> bool:
        """After publishing ``tick``: await the answers of ``joints`` until ``deadline``. True when none is
        missing: the caller runs the next tick itself."""
        with self.lock:
            self._tick, self._deadline = tick, deadline
            self._awaited = {j for j in joints if self.answered_at[j] < tick}
            if self._watching:
                self.lock.notify_all()
            if not self._awaited:
                return True
            self._turn = AWAITING
            return False

    def hand_over(self) -> None:
        """A callback's tick had nobody to wait for: the main thread runs the next one (a callback must not loop)."""
        with self.lock:
            self._turn = MAIN
            self.lock.notify_all()

    def claim(self, limit: float) -> set[int] | None:
        """Main thread: wait at most ``limit`` s for a tick to run, handed over or past its deadline;
        the joints that did not answer it (None: no tick to run yet)."""
        with self.lock:
            end = time.monotonic() + limit
            while True:
                now = time.monotonic()
                if self._turn is MAIN or (self._turn is AWAITING and now >= self._deadline):
                    self._turn = BUSY
                    late, self._awaited = self._awaited, set()
                    return late
                if now >= end:
                    return None
                self._watching = self._turn is BUSY  # expect() wakes us with the tick's deadline
                self.lock.wait((min(end, self._deadline) if self._turn is AWAITING else end) - now)
                self._watching = False


def run(args: argparse.Namespace) -> None:
    arm, body = load_robot(args.arm)
    dt = 0.01 if args.lockstep else 1.0 / args.rate
    world = World(arm, dt, seed=args.seed, body=body)
    if args.state:
        try:
            world.resume(Resume.checked(arm, body, json.loads(args.state), args.goal_bound))
        except ValueError as exc:  # the supervisor checks it first: this is the last line of defence
            print(f"simulator: not resuming the saved state ({exc}): starting afresh", file=sys.stderr, flush=True)
    answering = arm.joints + ((keys.BASE,) if body is not None else ())  # who commands: the inbox's slots
    inbox = Inbox(arm.n, base=body is not None)
    alive: set[int] = set()
    pending_goal: list[tuple[np.ndarray, bool]] = []
    lock = threading.Lock()
    failed: list[Exception] = []  # lockstep: an error in a tick a command callback ran
    rt = realtime.request(args.rt_priority, "simulator")

    with Node("simulator", "simulator", args.swarm, connect=args.connect, security=access.bus_security(args)) as node:
        s = args.swarm
        slot = {keys.cmd(s, name): i for i, name in enumerate(answering)}  # a command's key -> its inbox slot

        def on_cmd(cmd: Command | BaseCommand, key: str) -> None:
            now = world.tick  # an int read under the GIL: the tick published last
            if not now - MAX_TICK_SKEW <= cmd.tick <= now:  # an answer to a tick never published, or long gone
                node.drops.count(key, f"{key}: answers tick {cmd.tick}, the simulator is at {now}")
                return
            if inbox.put(slot[key], cmd):
                try:
                    idle = next_tick(set())
                except Exception as e:  # raised in the main thread, as a tick's error was before
                    failed.append(e)
                    idle = True
                if idle:
                    inbox.hand_over()

        def on_fault(f: Fault, key: str) -> None:
            name = keys.last(key)
            if name in arm.joints:
                with lock:
                    world.set_fault(arm.joints.index(name), f.kind, f.q, f.amp)

        def on_goal(g: Goal, key: str) -> None:
            try:
                p = check_goal(g.p, arm.dim if body is None else body.dim, args.goal_bound)
            except ValueError as exc:
                node.drops.count(key, str(exc))
                return
            with lock:
                del pending_goal[:-PENDING_GOALS]  # a flood keeps the newest
                pending_goal.append((np.array(p), g.follow))

        def on_alive(sample: zenoh.Sample) -> None:
            name = keys.last(sample.key_expr)
            if name in answering:
                (alive.add if sample.kind == zenoh.SampleKind.PUT else alive.discard)(answering.index(name))

        def on_goal_query(query: zenoh.Query) -> None:
            with lock:
                if world.goal is not None:
                    goal = Goal(p=world.goal.tolist(), seq=world.goal_seq, since=world.goal_since)
                    query.reply(keys.goal(s), encode(goal))

        # One subscription for every commander (a joint's Command, the base's BaseCommand): one callback
        # thread, which takes the answers in turn, instead of one per commander contending for the GIL.
        commands = dict.fromkeys(arm.joints, Command) | ({keys.BASE: BaseCommand} if body is not None else {})
        node.subscribe(keys.cmd(s), commands, on_cmd)
        node.subscribe(keys.fault(s), Fault, on_fault)
        node.subscribe(keys.goal(s), Goal, on_goal)
        node.declare(node.session.liveliness().declare_subscriber(keys.alive(s), on_alive, history=True))
        node.declare(node.session.declare_queryable(keys.goal(s), on_goal_query))
        state = node.publisher(keys.state(s))
        board = [node.publisher(keys.blackboard(s, j)) for j in arm.joints]
        pose = node.publisher(keys.ee(s))
        base_pose = node.publisher(keys.base_pose(s)) if body is not None else None

        waited: set[int] = set(range(len(answering)))  # lockstep: who we still wait for
        tick_lock = threading.Lock()  # lockstep: one tick at a time, whichever thread runs it
        rate = RateMeter()

        def publish() -> int:
            """Publish the tick the world is at; its number."""
            with lock:
                for p, follow in pending_goal:
                    world.set_goal(p, follow)
                pending_goal.clear()
                k, g = world.tick, world.goal_seq
                enc, ee = world.reading()
                goal = () if world.goal is None else tuple(world.goal.tolist())
                since = world.goal_since
                base = () if world.base is None else tuple(world.base.tolist())
                vw = () if world.base is None else tuple(world.vw.tolist())
            now = time.time()
            # The agents' feed first; then the contract keys, each built only if someone listens.
            if state.listened:
                state.put(State, tick=k, t=now, q=enc, ee=ee, seq=g, goal=goal, since=since, base=base, vw=vw)
            if pose.listened:
                pose(EePose(p=ee, tick=k, t=now, seq=g, goal=goal))
            if base_pose is not None and base_pose.listened:
                base_pose(BasePose(p=base, tick=k, t=now))
            for j in range(arm.n):
                if board[j].listened:
                    board[j](Blackboard(q=enc[j], tick=k, t=now, seq=g))
            # The heartbeat (a status every status_period) while the agents think, not between the clock's
            # wake-up and the next publish: there it delayed one tick in fifty at 500 Hz.
            rate.tick()
            node.heartbeat(k, "running", lambda: status_info(world, rate, alive, arm))
            return k

        def publish_and_expect() -> bool:
            """Lockstep: publish the tick and await its answers; True when there is nobody to wait for."""
            k = publish()
            # Live: a liveliness token, or an answer to the previous tick (so an agent whose
            # token event was missed is still waited for).
            live = alive.copy() | {j for j in range(len(answering)) if inbox.answered_at[j] >= k - 1}
            return inbox.expect(live & waited, k, time.monotonic() + args.deadline)

        def next_tick(late: set[int]) -> bool:
            """Lockstep: apply the answers to the tick (``late``: who missed it), publish the next one and
            await its answers; True when there is nobody to wait for."""
            nonlocal waited
            with tick_lock:
                if node.stop.is_set():  # closing: the publishers may be gone
                    return False
                k = world.tick
                # Wait again for an agent as soon as it answers the tick before: a late agent is
                # always one tick behind when it recovers, and would never catch up otherwise.
                waited = (waited - late) | {j for j in alive.copy() if inbox.answered_at[j] >= k - 1}
                dq, vw = inbox.take(k, k)
                with lock:
                    world.step(dq, vw)
                return publish_and_expect()

        if args.lockstep:
            with tick_lock:
                mine = publish_and_expect()
            while node.running() and not failed:
                if mine:  # nobody to wait for: a real-time loop must still block
                    if rt:
                        time.sleep(realtime.MIN_PAUSE_S)
                    mine = next_tick(set())
                elif (late := inbox.claim(LOCKSTEP_WATCH_S)) is not None and not failed:
                    mine = next_tick(late)
            with tick_lock:  # a callback's tick in progress ends before the session closes
                pass
            if failed:  # no tick after the one that failed
                raise failed[0]
        period_start = time.monotonic()
        while not args.lockstep and node.running():
            k = publish()
            period_start += dt
            pause = period_start - time.monotonic()
            if pause > 0:
                node.stop.wait(pause)
            else:
                period_start = time.monotonic()  # overrun: do not try to catch up
                if rt:
                    time.sleep(realtime.MIN_PAUSE_S)
            dq, vw = inbox.take(k, k - STALE_TICKS)
            with lock:
                world.step(dq, vw)
        node.heartbeat(world.tick, "stopped", status_info(world, rate, alive, arm), force=True)


class RateMeter:
    """Ticks per second over the last second or so."""

    def __init__(self) -> None:
        self.count, self.since, self.rate = 0, time.monotonic(), 0.0

    def tick(self) -> None:
        self.count += 1
        now = time.monotonic()
        if now - self.since >= 0.5:
            self.rate, self.count, self.since = self.count / (now - self.since), 0, now


def status_info(world: World, rate: RateMeter, alive: set[int], arm) -> dict:
    d = world.distance()
    return {
        "q": [float(x) for x in world.q],
        "ee": [float(x) for x in world.ee()],
        "goal": None if world.goal is None else [float(x) for x in world.goal],
        "goal_seq": world.goal_seq,
        "distance": d,
        "rate_hz": round(rate.rate, 1),
        "alive": len(alive),
        "faults": json.dumps(world.fault_table()),
    } | ({} if world.base is None else {"base": [float(x) for x in world.base], "beyond_reach_m": world.beyond_reach()})


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(prog="arph-simulator", description=__doc__.splitlines()[0])
    p.add_argument("--swarm", default="default")
    p.add_argument("--connect", action="append", default=[])
    p.add_argument("--arm", default="planar5")
    p.add_argument("--rate", type=float, default=100.0)
    p.add_argument("--lockstep", action="store_true")
    p.add_argument("--deadline", type=float, default=0.05, help="lockstep: seconds to wait for a late agent")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--state", default="", help="JSON state to resume from")
    p.add_argument(
        "--goal-bound", type=float, default=GOAL_BOUND_M, help="goals farther from the origin are dropped (m)"
    )
    realtime.add_flag(p)
    access.add_bus_flags(p)
    run(p.parse_args(argv))


if __name__ == "__main__":
    main()
