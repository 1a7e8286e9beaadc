"""The simulator process: applies the agents' commands each tick and publishes what sensors see.

Per tick k it publishes the whole tick on ``state`` (every encoder reading, the end
effector, the goal in effect: the agents' one sample per tick), then every joint's encoder
reading on ``blackboard/<joint>`` and the end effector on ``pose/ee`` (all stamped with k
and the goal sequence in effect), for a mobile arm the base's pose on ``pose/base`` and the ultrasonic
belt's ranges on ``sense/belt``, then gathers the commands ``cmd/<joint>`` that answer
tick k and advances the joints.

The clock (``sim/clocks.py``) decides when the next tick starts: real time at ``--rate HZ``, or
``--lockstep`` (once every live agent answered, or after ``--deadline``).  Deadman: a command is
applied once; a joint whose agent went silent does not move.  A command for a tick never published
(or far in the past) is dropped and counted.

The simulator owns the goal's timeline: a goal put on ``goal`` by anyone is adopted at the next
tick with a new sequence number, and the ``goal`` queryable answers with the goal in effect, its
sequence number and the tick it started (``Goal.seq``/``since``), so every agent starts the episode
on the same tick.  A goal put with ``since`` later than the next tick is held until that tick: a
trajectory put in advance takes effect tick by tick however late its sender runs, until a goal due
at once overrides it.

A mobile arm lives in ``--scene`` (default the empty room: its floor), starting at ``--start`` or the scene's
start pose; the world stops what would run into something and counts it (``State.collisions``), and a goal the
gripper cannot be at clear of the scene is dropped and counted.

``--rt-priority N`` runs the process under SCHED_FIFO (``bus/realtime.py``), asked for before the
session opens so that zenoh's threads are real-time too.
"""

from __future__ import annotations

import json
import math
import sys
import threading
import time

import numpy as np

from arph.bus import keys, realtime
from arph.bus.limits import MAX_TICK_SKEW, check_goal, check_orientation
from arph.bus.messages import BaseCommand, BasePose, Belt, Blackboard, Command, EePose, Fault, Goal, State, encode
from arph.bus.node import Node
from arph.bus.process import SimulatorSpec
from arph.sim.clocks import Lockstep, RealTime
from arph.sim.inbox import Inbox
from arph.sim.placement import check_goal as check_clear
from arph.sim.placement import scene_for, start_pose
from arph.sim.robots import load_robot
from arph.sim.scene import SceneError
from arph.sim.world import Resume, World

PENDING_GOALS = 1024  # goals put and not yet in effect that are kept (the newest): a flood costs no memory


class Simulator:
    """The world on the bus: it takes the agents' commands, faults and goals from callbacks, and publishes
    each tick when its clock says."""

    def __init__(self, node: Node, spec: SimulatorSpec, world: World):
        self.node, self.spec, self.world = node, spec, world
        self.stop = node.stop
        arm, body = world.arm, world.body
        self.dim = arm.dim if body is None else body.dim
        self.answering = arm.joints + ((keys.BASE,) if body is not None else ())  # who commands: the inbox's slots
        self.inbox = Inbox(arm.n, base=body is not None)
        self.alive: set[int] = set()
        self.pending_goals: list[tuple[int, np.ndarray, bool, tuple]] = []  # (due tick, p, follow, quat), as put
        self.lock = threading.Lock()  # the world, between the bus's callbacks and the tick
        self.rate = RateMeter()
        self.clock: Lockstep | RealTime | None = None
        s = spec.swarm
        self.slot = {keys.cmd(s, name): i for i, name in enumerate(self.answering)}  # a command's key -> its slot
        # One subscription for every commander (a joint's Command, the base's BaseCommand): one callback
        # thread, which takes the answers in turn, instead of one per commander contending for the GIL.
        commands = dict.fromkeys(arm.joints, Command) | ({keys.BASE: BaseCommand} if body is not None else {})
        node.subscribe(keys.cmd(s), commands, self.on_cmd)
        node.subscribe(keys.fault(s), Fault, self.on_fault)
        node.subscribe(keys.goal(s), Goal, self.on_goal)
        node.on_liveliness(keys.alive(s), self.on_alive, history=True)
        node.serve(keys.goal(s), self.on_goal_query)
        self.state = node.publisher(keys.state(s))
        self.board = [node.publisher(keys.blackboard(s, j)) for j in arm.joints]
        self.pose = node.publisher(keys.ee(s))
        self.base_pose = node.publisher(keys.base_pose(s)) if body is not None else None
        self.belt = node.publisher(keys.belt(s)) if body is not None else None

    @property
    def tick(self) -> int:
        return self.world.tick

    # --- what comes in (bus callbacks) ---------------------------------------------------------------------------

    def on_cmd(self, cmd: Command | BaseCommand, key: str) -> None:
        now = self.world.tick  # an int read under the GIL: the tick published last
        if not now - MAX_TICK_SKEW <= cmd.tick <= now:  # an answer to a tick never published, or long gone
            self.node.drops.count(key, f"{key}: answers tick {cmd.tick}, the simulator is at {now}")
            return
        if self.inbox.put(self.slot[key], cmd) and isinstance(self.clock, Lockstep):
            self.clock.answered()

    def on_fault(self, f: Fault, key: str) -> None:
        name = keys.last(key)
        if name in self.world.arm.joints:
            with self.lock:
                self.world.set_fault(self.world.arm.joints.index(name), f.kind, f.q, f.amp)

    def on_goal(self, g: Goal, key: str) -> None:
        try:
            p = check_goal(g.p, self.dim, self.spec.goal_bound)
            quat = check_orientation(g.quat, self.world.posable)
            if self.world.room is not None:
                check_clear(self.world.room, p, base=self.world.base)
        except ValueError as exc:
            self.node.drops.count(key, str(exc))
            return
        with self.lock:
            due = self.world.tick + 1  # the next tick published
            if g.since <= due:  # due at once: it overrides a trajectory put ahead
                self.pending_goals = [held for held in self.pending_goals if held[0] <= due]
            del self.pending_goals[: -PENDING_GOALS]  # a flood keeps the newest
            self.pending_goals.append((g.since, np.array(p), g.follow, quat))

    def on_alive(self, name: str, alive: bool) -> None:
        if name in self.answering:
            (self.alive.add if alive else self.alive.discard)(self.answering.index(name))

    def on_goal_query(self, selector: str, payload: bytes | None) -> bytes | None:
        with self.lock:
            w = self.world
            if w.goal is None:
                return None
            return encode(Goal(p=w.goal.tolist(), seq=w.goal_seq, since=w.goal_since, quat=w.goal_orientation()))

    # --- what a clock drives -------------------------------------------------------------------------------------

    def live(self, tick: int) -> set[int]:
        """Who answers ``tick``: a liveliness token, or an answer to the tick before (so an agent whose token
        event was missed is still waited for)."""
        answered = self.inbox.answered_at
        return self.alive.copy() | {j for j in range(len(self.answering)) if answered[j] >= tick - 1}

    def recovered(self, tick: int) -> set[int]:
        """The live agents that answered the tick before ``tick``: back on time."""
        return {j for j in self.alive.copy() if self.inbox.answered_at[j] >= tick - 1}

    def step(self, tick: int, oldest: int) -> None:
        """Advance the world by the commands answering ticks in [oldest, tick]."""
        dq, vw = self.inbox.take(tick, oldest)
        with self.lock:
            self.world.step(dq, vw)

    def _adopt_goals(self, tick: int) -> None:
        """Put the goals due at ``tick`` in effect, earliest due first (as put among equals); keep the rest."""
        due = sorted((g for g in self.pending_goals if g[0] <= tick), key=lambda g: g[0])
        for _, p, follow, quat in due:
            self.world.set_goal(p, follow, quat)
        self.pending_goals = [g for g in self.pending_goals if g[0] > tick]

    def publish(self) -> int:
        """Publish the tick the world is at; its number."""
        w = self.world
        with self.lock:
            if self.pending_goals:
                self._adopt_goals(w.tick)
            k, g = w.tick, w.goal_seq
            enc, ee, quat = w.reading()
            goal_quat = w.goal_orientation()
            goal = () if w.goal is None else tuple(w.goal.tolist())
            since = w.goal_since
            base = () if w.base is None else tuple(w.base.tolist())
            vw = () if w.base is None else tuple(w.vw.tolist())
            belt, clearance, collisions = w.belt(), w.clearance(), w.collisions
        now = time.time()
        # The agents' feed first; then the contract keys, each built only if someone listens.
        if self.state.listened:
            self.state.put(State, tick=k, t=now, q=enc, ee=ee, seq=g, goal=goal, since=since, base=base, vw=vw,
                           quat=quat, goal_quat=goal_quat, clearance=clearance, collisions=collisions,
                           belt=belt)  # fmt: skip
        if self.pose.listened:
            self.pose(EePose(p=ee, tick=k, t=now, seq=g, goal=goal, quat=quat, goal_quat=goal_quat, clearance=clearance))
        if self.base_pose is not None and self.base_pose.listened:
            self.base_pose(BasePose(p=base, tick=k, t=now))
        if self.belt is not None and self.belt.listened:
            self.belt(Belt(ranges=belt, tick=k, t=now, max_m=w.body.belt.max_m))
        for j, board in enumerate(self.board):
            if board.listened:
                board(Blackboard(q=enc[j], tick=k, t=now, seq=g))
        # The heartbeat while the agents think, not between the clock's wake-up and the next publish.
        self.rate.tick()
        self.node.heartbeat(k, "running", lambda: status_info(self.world, self.rate, self.alive))
        return k


def run(spec: SimulatorSpec) -> None:
    arm, body = load_robot(spec.arm)
    try:  # the supervisor checked it first: a file gone or changed since is one line, and no simulator
        scene = scene_for(spec.scene or None, arm, body, spec.start)
    except SceneError as exc:
        raise SystemExit(f"simulator: {exc}") from None
    base = None if body is None else start_pose(scene, body, spec.start)
    world = World(arm, spec.clock.dt, seed=spec.seed, body=body, scene=scene, base=base)
    if spec.state:
        try:
            world.resume(Resume.checked(arm, body, json.loads(spec.state), spec.goal_bound))
        except ValueError as exc:  # the supervisor checks it first: this is the last line of defence
            print(f"simulator: not resuming the saved state ({exc}): starting afresh", file=sys.stderr, flush=True)
    rt = realtime.request(spec.rt_priority, "simulator")
    with Node("simulator", "simulator", spec.swarm, connect=list(spec.connect), security=spec.security()) as node:
        sim = Simulator(node, spec, world)
        c = spec.clock
        sim.clock = Lockstep(sim, c.deadline, rt) if c.lockstep else RealTime(sim, c.dt, rt)
        sim.clock.run()
        node.heartbeat(world.tick, "stopped", status_info(world, sim.rate, sim.alive), force=True)


class RateMeter:
    """Ticks per second over the last second or so."""

    def __init__(self) -> None:
        self.count, self.since, self.rate = 0, time.monotonic(), 0.0

    def tick(self) -> None:
        self.count += 1
        now = time.monotonic()
        if now - self.since >= 0.5:
            self.rate, self.count, self.since = self.count / (now - self.since), 0, now


def status_info(world: World, rate: RateMeter, alive: set[int]) -> dict:
    d, angle, goal_quat = world.distance(), world.angle(), world.goal_orientation()
    return {
        "q": [float(x) for x in world.q],
        "ee": [float(x) for x in world.ee()],
        "goal": None if world.goal is None else [float(x) for x in world.goal],
        "goal_seq": world.goal_seq,
        "distance": d,
        **({"goal_quat": goal_quat, "angle_deg": math.degrees(angle)} if goal_quat else {}),
        "rate_hz": round(rate.rate, 1),
        "alive": len(alive),
        "faults": json.dumps(world.fault_table()),
    } | ({} if world.base is None else {"base": [float(x) for x in world.base], "beyond_reach_m": world.beyond_reach()}
         | room_info(world))  # fmt: skip


def room_info(world: World) -> dict:
    """A mobile arm's contacts and clearances (m; the platform's is nil while nothing stands near enough to tell)."""
    base = world.base_clearance()
    return {"collisions": world.collisions, "clearance_m": world.clearance(),
            "base_clearance_m": base if base is not None and math.isfinite(base) else None,
            "min_clearance_m": world.least if math.isfinite(world.least) else None}  # fmt: skip


def main(argv: list[str] | None = None) -> None:
    run(SimulatorSpec.parse(argv, __doc__.splitlines()[0]))


if __name__ == "__main__":
    main()
