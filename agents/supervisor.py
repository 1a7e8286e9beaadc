"""The supervisor: embeds the zenoh router, starts the simulator and one process per agent,
watches them (exit codes, liveliness tokens, heartbeats), restarts them by policy, injects
faults, and serves the control verbs as zenoh queries on ``control/<verb>``.

Freeze = SIGSTOP, thaw = SIGCONT, kill = SIGKILL of the process; what happens next is
the restart policy's business (``agents/lifecycle.py``), never the agents'.  Faults are
published on ``fault/<joint>`` for the simulator; the supervisor keeps the fault table,
the goal and the latest joint values, so a restarted simulator resumes where it was.

It trusts nothing it copies.  A heartbeat counts only from the process it started (its pid and the
zenoh session the process announced on a private pipe) or, for an agent run elsewhere, from the
session that holds that agent's liveliness token; what a heartbeat says is checked before it is
kept (``SimView``), and what a restarted simulator resumes is checked again (``sim.world.Resume``).
A simulator that dies within its start-up with a resumed goal is restarted without it (``safe``),
then with nothing resumed (``bare``), before the crash-loop cap can give up on it.  A verb answers
only a query on its own key (a wildcard selector runs nothing), and every query it takes gets a
reply.  The goal in effect is kept and put again until the simulator's heartbeat shows it.
"""

from __future__ import annotations

import functools
import json
import math
import signal
import subprocess
import sys
import threading
import time
import traceback
from collections.abc import Callable

from arph.agents.children import Child, SimView
from arph.agents.lifecycle import RestartPolicy, State
from arph.agents.verbs import VERBS, alarm
from arph.bus import access, keys, memory
from arph.bus.limits import check_goal, check_orientation
from arph.bus.messages import MAX_STR, Fault, Goal, MessageError, Reply, Request, Status, decode, encode
from arph.bus.node import Node, Withheld
from arph.bus.process import AgentSpec, SimulatorSpec, SwarmSpec
from arph.sim.arm import ArmError
from arph.sim.contact import Room
from arph.sim.placement import check_goal as check_clear
from arph.sim.placement import scene_for, start_pose
from arph.sim.robots import load_robot
from arph.sim.world import Resume, posable

STOP_GRACE_S = 2.0


GOAL_CONFIRM_S = 0.3  # a simulator heartbeat this long after a goal was put must show it, else it is put again


OTHER_SWARM_S = 1.0  # joining a router: how long to listen for another supervisor of the same swarm name


TELEMETRY = ("mode", "dq", "direction", "step", "explored", "v", "w", "rate_hz", "alive", "children", "withheld",
             "collisions", "clearance_m", "base_clearance_m", "min_clearance_m")  # fmt: skip


RESUME_LEVELS = ("full", "safe", "bare")  # what a restarted simulator takes up: all, all but the goal, nothing


class SwarmTaken(RuntimeError):
    """Another supervisor already runs a swarm of this name on the router."""


class Supervisor:
    def __init__(self, spec: SwarmSpec, log: Callable[[str], None] = print, policy: RestartPolicy | None = None):
        self.spec = spec
        self.arm, self.body = load_robot(spec.arm)  # the base, if it is a mobile manipulator
        self.robot = self.body.name if self.body is not None else self.arm.name
        self.dim = self.arm.dim if self.body is None else self.body.dim
        self.scene = scene_for(spec.scene or None, self.arm, self.body, spec.start)  # SceneError: nothing started
        self.room = None if self.body is None else Room(self.body, self.scene)
        self.base: list[float] | None = None if self.body is None else start_pose(self.scene, self.body,
                                                                                   spec.start).tolist()
        self.log = log
        self.policy = policy or RestartPolicy()
        self.lock = threading.RLock()
        self.faults: dict[str, Fault] = {}
        self.goal: list[float] | None = None  # the goal in effect, kept and put again until the simulator shows it
        self.goal_quat: list[float] = []  # ... and its orientation (a pose goal)
        self.goal_follow = False
        self.goal_due = 0  # ... and the tick it was put for (``Goal.since``: a trajectory put ahead)
        self.goal_sent_at = -math.inf
        self.q: list[float] = [0.0] * self.arm.n
        self.tick = 0
        self.sim: SimView | None = None  # the simulator's last checked heartbeat
        self.children: dict[str, Child] = {}
        self.bugs = Withheld()  # errors inside a verb: answered, counted and logged once
        assert set(VERBS) == set(keys.VERBS)
        self.run_user = access.run_user(spec.users, joining=bool(spec.connect))
        self.child_env = access.child_env(self.run_user)
        base = [sys.executable, "-m"]
        common = dict(swarm=spec.swarm, connect=tuple(self._child_connect()), arm=spec.arm, clock=spec.clock,
                      seed=spec.seed, rt_priority=spec.rt_priority, tls_ca=spec.tls_ca, scene=spec.scene)  # fmt: skip
        simulator = SimulatorSpec(**common, goal_bound=spec.goal_bound, start=spec.start)
        self._add(Child("simulator", "simulator", [*base, "arph.sim.simulator", *simulator.argv()], self.policy))
        agents = self.arm.joints + ((keys.BASE,) if self.body is not None else ())
        unknown = sorted(set(spec.exclude) - set(agents))
        if unknown:
            raise ValueError(f"cannot leave out {', '.join(unknown)}: {self.robot} has {', '.join(agents)}")
        for joint in agents:
            if joint in spec.exclude:  # to be run elsewhere (`arph agent`): watched, not started
                self._add(Child(joint, "agent", [], self.policy, managed=False))
                continue
            agent = AgentSpec(**common, name=joint, mode=spec.mode)
            self._add(Child(joint, "agent", [*base, "arph.agents.host", *agent.argv()], self.policy))

    def _add(self, child: Child) -> None:
        child.env = self.child_env
        self.children[child.name] = child

    def _child_connect(self) -> list[str]:
        if self.spec.connect:
            return self.spec.connect
        return [ep.replace("0.0.0.0", "127.0.0.1") for ep in self.spec.listen]

    @property
    def simulator(self) -> Child:
        return self.children["simulator"]

    # --- the loop ------------------------------------------------------------------------------------------------

    def run(self, stop: threading.Event | None = None) -> None:
        s = self.spec.swarm
        mode = "client" if self.spec.connect else "router"
        with (
            access.swarm_security(self.spec, self.run_user) as security,
            Node("supervisor", "supervisor", s, mode=mode, connect=self.spec.connect,
                 listen=[] if self.spec.connect else self.spec.listen, watch_parent=False, security=security,
                 runtime_priority=self.spec.rt_priority) as node,
        ):  # fmt: skip
            self.node = node
            if self.spec.connect:
                self._refuse_a_second_swarm()
            if stop is not None:
                threading.Thread(target=lambda: (stop.wait(), node.stop.set()), daemon=True).start()
            node.subscribe(keys.status(s), Status, self._on_status)
            node.subscribe(keys.goal(s), Goal, self._on_goal)
            node.on_liveliness(keys.alive(s), self._on_alive, history=True)
            for verb in keys.VERBS:
                node.serve(keys.control(s, verb), self._serve(verb))
            now = time.monotonic()
            for child in self._managed():
                child.start(now)
                self.log(f"started {child.name} pid {child.pid}")
            if self.spec.exclude:
                self.log(f"waiting for {', '.join(self.spec.exclude)} to join (`arph agent NAME --connect ...`)")
            clock = "lockstep" if self.spec.lockstep else f"{self.spec.rate:g} Hz"
            where = (
                f"joined {','.join(self.spec.connect)}"
                if self.spec.connect
                else f"router on {','.join(self.spec.listen)}"
            )
            self.log(f"swarm {s!r}: {self.robot}, mode {self.spec.mode}, {clock}, {where}")
            trim = memory.Trimmer()  # it hosts the router: sessions come and go for as long as it runs
            while node.running():
                trim()
                self._supervise(time.monotonic())
                node.heartbeat(self.tick, "running", {"children": len(self.children)})
                node.stop.wait(0.02)
            self._shutdown()

    def _refuse_a_second_swarm(self) -> None:
        """One swarm of a name per router: a second supervisor would fight the first over every key."""
        if self.node.ask(keys.control(self.spec.swarm, "status"), encode(Request(args={})), OTHER_SWARM_S):
            raise SwarmTaken(f"swarm {self.spec.swarm!r} already runs on {','.join(self.spec.connect)} "
                             f"(its supervisor answered): choose another --swarm")  # fmt: skip

    def _supervise(self, now: float) -> None:
        if self.node.stop.is_set():
            return  # shutting down: an exit now is ours, not a fault to restart
        with self.lock:
            for child in self._managed():
                before = child.watch.state
                code = child.poll()
                if code is not False and child.watch.state not in (State.DEAD, State.RESTARTING, State.GAVE_UP):
                    how = "killed" if code is None else f"code {code}"
                    self.log(f"{child.name} pid {child.pid} exited ({how}{', restart asked' * child.restart_asked})")
                    child.watch.exited(now, code, by_operator=child.restart_asked)
                    self._next_resume(child)
                action = child.watch.due(now, stopped=child.watch.silent(now) and child.stopped())
                if action == "kill":
                    self.log(f"{child.name} hung (no heartbeat for {child.watch.policy.hang_restart_s:g} s): killing")
                    child.killed = True
                    child.signal(signal.SIGKILL)
                elif action == "start":
                    child.start(now, self._resume_args(child) if child.role == "simulator" else None)
                    self.log(f"restarted {child.name} pid {child.pid} (restart {child.watch.restarts})")
                if child.watch.state is not before:
                    self.log(f"{child.name}: {before.value} -> {child.watch.state.value}")
                    if child.watch.state is State.GAVE_UP:
                        self.log(f"ALARM {alarm(child)}")
            self._check_externals()
            self._keep_goal(now)

    def _next_resume(self, child: Child) -> None:
        """A simulator that died within its start-up may have died of what it resumed: resume less next time."""
        if child.role != "simulator":
            return
        if child.resumed and child.watch.died_young and not (child.killed or child.restart_asked):
            level = RESUME_LEVELS[min(RESUME_LEVELS.index(child.resume) + 1, len(RESUME_LEVELS) - 1)]
        else:
            level = "full"
        child.resume = level

    def _managed(self) -> list[Child]:
        return [c for c in self.children.values() if c.managed]

    def _resume_args(self, child: Child) -> list[str]:
        """The state a restarted simulator takes up, checked as the simulator will check it."""
        level = child.resume
        faults = {j: (f.kind, f.q, f.amp) for j, f in self.faults.items()} if level != "bare" else {}
        sim = self.sim
        state = Resume(
            q=tuple(self.q) if level != "bare" else None, tick=self.tick + 1 if level != "bare" else 0,
            goal=tuple(self.goal) if level == "full" and self.goal is not None else None,
            goal_quat=tuple(self.goal_quat) if level == "full" and self.goal is not None and self.goal_quat else None,
            goal_seq=max(1, sim.goal_seq if sim else 1), base=None if sim is None or level == "bare" else sim.base,
            faults=faults,
        )  # fmt: skip
        try:
            state = Resume.checked(self.arm, self.body, state.as_json(), self.spec.goal_bound)
        except ValueError as exc:  # the copy is checked where it is made: reaching here is a bug, shown
            self.log(f"simulator: not resuming its saved state ({exc}): it starts afresh")
            return []
        if level == "safe":
            self.log("simulator died within its start-up: restarting it from a safe state (goal cleared, faults kept)")
            self.goal = None
        elif level == "bare":
            self.log(
                "simulator died within its start-up again: restarting it with nothing resumed (no goal, no faults)"
            )
            self.goal, self.faults = None, {}
        return ["--state", json.dumps(state.as_json())]

    def _keep_goal(self, now: float) -> None:
        """Put the goal in effect again while the simulator's heartbeats do not show it (a goal lost while the
        simulator was frozen, restarting or not yet subscribed), so no goal is answered and then dropped."""
        sim, goal = self.sim, self.goal
        if goal is None or sim is None or self.simulator.watch.state is not State.RUNNING or sim.tick < self.goal_due:
            return  # nothing to confirm yet: the simulator holds a goal put ahead until its tick
        if sim.goal is not None and list(sim.goal) == goal and list(sim.goal_quat) == self.goal_quat:
            return
        if sim.at - self.goal_sent_at > GOAL_CONFIRM_S and now - self.goal_sent_at > GOAL_CONFIRM_S:
            self.goal_sent_at = now
            self.node.put(keys.goal(self.spec.swarm),
                          Goal(p=goal, follow=self.goal_follow, quat=self.goal_quat, since=self.goal_due))  # fmt: skip

    def _check_externals(self) -> None:
        """An external agent whose token went away: left, unless another token of its name is still there
        (a second session's token coming and going does not make the first one leave)."""
        for child in self.children.values():
            if child.managed or child.token or child.watch.state is not State.EXTERNAL:
                continue
            key = keys.alive(self.spec.swarm, child.name)
            if self.node.alive(key):
                child.token = True
                continue
            child.zid = None
            child.watch.left(time.monotonic())
            self.log(f"{child.name} left (external, pid {child.pid}): its process ended or its link is down")

    def _shutdown(self) -> None:
        """SIGCONT the frozen (a stopped process cannot act on SIGTERM), SIGTERM all, wait, SIGKILL the rest."""
        for child in self._managed():
            child.signal(signal.SIGCONT)
            child.signal(signal.SIGTERM)
        deadline = time.monotonic() + STOP_GRACE_S
        for child in self.children.values():
            if child.proc is None:
                continue
            try:
                child.proc.wait(max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                child.proc.kill()
                child.proc.wait()
        self.log("swarm down")

    # --- bus callbacks ---------------------------------------------------------------------------------------------

    def _on_status(self, st: Status, key: str) -> None:
        now = time.monotonic()
        with self.lock:
            child = self.children.get(st.name)
            if st.name == "supervisor":
                return  # its own heartbeat (or one claiming to be): nothing to keep
            if child is None or keys.last(key) != st.name:
                self.node.drops.count(key, f"{key}: a heartbeat of no process of this swarm")
                return
            if not (self._external_heartbeat(child, st) if not child.managed else self._own(child, st)):
                self.node.drops.count(key, f"{key}: not from the session of {child.name}")
                return
            child.watch.heartbeat(now)
            child.info = {k: st.info[k] for k in TELEMETRY if isinstance(st.info.get(k), int | float | str)}
            child.info["dropped"] = st.dropped
            if child.role == "simulator":  # its 10 Hz status carries q and ee: no per-tick subscriptions here
                try:
                    self.sim = SimView.checked(st, now, self.arm, self.body, self.spec.goal_bound)
                except ValueError as exc:
                    self.node.drops.count(key, str(exc))
                    return
                self.tick, self.q = self.sim.tick, list(self.sim.q)

    @staticmethod
    def _own(child: Child, st: Status) -> bool:
        """A heartbeat of the very process this supervisor started: its pid, from the session it announced."""
        return child.running() and st.pid == child.proc.pid and child.zid is not None and st.zid == child.zid

    def _external_heartbeat(self, child: Child, st: Status) -> bool:
        """An external agent's heartbeat counts while its liveliness token is on the bus, from the first
        session that spoke for it since then (a heartbeat alone, without a token, takes no slot)."""
        if not child.token or not st.zid:
            return False
        if child.zid is None:
            child.zid = st.zid
        if st.zid != child.zid:
            return False
        if st.state != "stopped":
            if child.watch.state is not State.EXTERNAL:  # its first heartbeat, or one after its link came back
                self._joined(child, st.pid)
            child.external_pid = st.pid
        return True

    def _on_goal(self, g: Goal, key: str) -> None:
        try:
            p = check_goal(g.p, self.dim, self.spec.goal_bound)
            quat = check_orientation(g.quat, posable(self.arm, self.body))
            self.check_clear(p)
        except ValueError as exc:  # the simulator drops it too: not a goal in effect
            self.node.drops.count(key, str(exc))
            return
        with self.lock:
            self.goal, self.goal_quat, self.goal_follow, self.goal_sent_at = p, quat, g.follow, time.monotonic()
            self.goal_due = g.since

    def base_now(self) -> list[float] | None:
        """Where the platform is, as the simulator's last heartbeat shows (before one, where it started)."""
        sim = self.sim
        return list(sim.base) if sim is not None and sim.base is not None else self.base

    def check_clear(self, p: list[float]) -> None:
        """ValueError unless the gripper can be at goal ``p`` clear of the scene, and the platform, from where it
        is, can take it near (mobile arms)."""
        if self.room is not None:
            check_clear(self.room, p, base=self.base_now())

    def _on_alive(self, name: str, alive: bool) -> None:
        child = self.children.get(name)
        if child is None:
            return
        if child.managed:
            if not alive:
                self._supervise(time.monotonic())  # a killed process: notice now, not at the next poll
            return
        with self.lock:
            child.token = alive
            if child.token and child.watch.state is not State.EXTERNAL:
                self._joined(child, child.external_pid)

    def _joined(self, child: Child, pid: int | None) -> None:
        child.external_pid = pid or child.external_pid
        child.watch.joined(time.monotonic())
        self.log(f"{child.name} joined (external): watched, not managed by this supervisor")

    # --- control verbs -------------------------------------------------------------------------------------------

    def _serve(self, verb: str) -> Callable[[str, bytes | None], bytes | None]:
        key = keys.control(self.spec.swarm, verb)
        run = functools.partial(VERBS[verb], self)

        def answer(selector: str, payload: bytes | None) -> bytes | None:
            if selector != key:  # a wildcard selector (arph/**, control/*) runs nothing
                self.node.drops.count(key, f"query on {selector}: a verb answers only its own key")
                return None
            return self._answer(verb, run, payload)

        return answer

    def _answer(self, verb: str, run: Callable[[dict], dict], payload: bytes | None) -> bytes:
        """The encoded reply to one query: always one, an error reply when the verb or its reply fails."""
        try:
            if payload is None:
                raise ValueError(f"{verb}: a query without its request is refused")
            reply = Reply(ok=True, data=run(decode(Request, payload).args) or {})
        except (ValueError, ArmError, KeyError, TypeError) as exc:  # MessageError is a ValueError
            reply = Reply(ok=False, reason=_line(exc))
        except Exception as exc:  # a bug in a verb: seen on stderr and counted, and the query still answered
            if verb not in self.bugs.by_reason():
                traceback.print_exc(file=sys.stderr)
            self.bugs.count(verb, repr(exc))
            reply = Reply(ok=False, reason=f"{verb} failed inside the supervisor ({type(exc).__name__})")
        try:
            return encode(reply)
        except MessageError as exc:
            return encode(Reply(ok=False, reason=_line(f"{verb}: the reply could not be sent ({exc})")))


def _line(exc: object) -> str:
    """An error as one line that fits a reply."""
    return " ".join(str(exc).split())[: MAX_STR - 6]
