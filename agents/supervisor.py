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

import json
import math
import os
import signal
import subprocess
import sys
import threading
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import psutil

from arph.agents.lifecycle import RestartPolicy, State, Watch
from arph.bus import access, keys, memory
from arph.bus.limits import GOAL_BOUND_M, MAX_NOISE_DEG, check_goal
from arph.bus.messages import MAX_STR, Fault, Goal, MessageError, Reply, Request, Status, decode, encode
from arph.bus.node import ANNOUNCE_FD_ENV, Node, Withheld
from arph.bus.process import AgentSpec, Clock, SimulatorSpec
from arph.sim.arm import ArmError
from arph.sim.robots import load_robot
from arph.sim.world import FAULTS, MAX_GOAL_SEQ, Resume

STOP_GRACE_S = 2.0
DEFAULT_NOISE_DEG = 0.5
GOAL_CONFIRM_S = 0.3  # a simulator heartbeat this long after a goal was put must show it, else it is put again
OTHER_SWARM_S = 1.0  # joining a router: how long to listen for another supervisor of the same swarm name
# What a heartbeat's telemetry may bring into a status reply (numbers, short strings): nothing else is copied.
TELEMETRY = ("mode", "dq", "direction", "step", "explored", "v", "w", "rate_hz", "alive", "children", "withheld")
RESUME_LEVELS = ("full", "safe", "bare")  # what a restarted simulator takes up: all, all but the goal, nothing


@dataclass
class SwarmSpec:
    """Everything ``arph up`` was asked for."""

    arm: str = "planar5"
    mode: str = "model"
    rate: float = 100.0
    lockstep: bool = False
    swarm: str = "default"
    listen: list[str] = field(default_factory=lambda: ["tcp/127.0.0.1:7447"])
    connect: list[str] = field(default_factory=list)
    seed: int = 0
    deadline: float = 0.05
    exclude: list[str] = field(default_factory=list)
    users: list[access.User] | None = None  # --auth: the embedded router admits only these (and the run's own user)
    tls_ca: str | None = None  # CA of the router's TLS certificate (the children verify it)
    tls_cert: str | None = None  # embedded router: certificate chain and key of a tls/ endpoint
    tls_key: str | None = None
    rt_priority: int = 0  # SCHED_FIFO priority of the simulator, the agents and the router's threads (0: off)
    goal_bound: float = GOAL_BOUND_M  # goals farther from the origin are refused (m)

    @property
    def clock(self) -> Clock:
        return Clock(rate=self.rate, lockstep=self.lockstep, deadline=self.deadline)


class SwarmTaken(RuntimeError):
    """Another supervisor already runs a swarm of this name on the router."""


@dataclass(frozen=True)
class SimView:
    """What the supervisor keeps of the simulator's heartbeat: checked, so a forged or broken one cannot
    put into a status reply or a restart what the robot cannot be."""

    at: float
    tick: int
    q: tuple[float, ...]
    ee: tuple[float, ...]
    goal: tuple[float, ...] | None
    goal_seq: int
    distance: float | None
    rate_hz: float | None
    base: tuple[float, ...] | None
    beyond_reach_m: float

    @staticmethod
    def checked(sup: Supervisor, st: Status, now: float) -> SimView:
        info, arm, body = st.info, sup.arm, sup.body
        dim = arm.dim if body is None else body.dim

        def vector(name: str, n: int) -> tuple[float, ...]:
            value = info.get(name)
            if not isinstance(value, tuple) or len(value) != n:
                raise ValueError(f"simulator heartbeat: {name} is not {n} numbers")
            return value

        def number(name: str, default: float | None = None) -> float | None:
            value = info.get(name, default)
            if value is not None and (isinstance(value, bool) or not isinstance(value, int | float)):
                raise ValueError(f"simulator heartbeat: {name} is not a number")
            return None if value is None else float(value)

        goal = info.get("goal")
        if goal is not None:
            goal = tuple(check_goal(goal if isinstance(goal, tuple) else (goal,), dim, sup.spec.goal_bound))
        seq = info.get("goal_seq", 0)
        if isinstance(seq, bool) or not isinstance(seq, int) or not 0 <= seq <= MAX_GOAL_SEQ:
            raise ValueError("simulator heartbeat: goal_seq is not a count")
        if not 0 <= st.tick <= MAX_GOAL_SEQ:
            raise ValueError("simulator heartbeat: tick out of range")
        return SimView(
            at=now, tick=st.tick, q=vector("q", arm.n), ee=vector("ee", dim), goal=goal, goal_seq=seq,
            distance=number("distance"), rate_hz=number("rate_hz"),
            base=vector("base", 3) if body is not None else None, beyond_reach_m=number("beyond_reach_m", 0.0),
        )  # fmt: skip


class Child:
    """One supervised OS process, or (``managed=False``) an agent started elsewhere with
    ``arph agent``: watched through its liveliness token and heartbeat, never signalled."""

    def __init__(self, name: str, role: str, argv: list[str], policy: RestartPolicy, managed: bool = True):
        self.name, self.role, self.argv, self.managed = name, role, argv, managed
        self.watch = Watch(name, policy) if managed else Watch(name, policy, state=State.DEAD)
        self.proc: subprocess.Popen | None = None
        self.external_pid: int | None = None  # what an external agent's heartbeat says (on its own host)
        self.zid: str | None = None  # the zenoh session whose heartbeats count (announced, or the token holder's)
        self.token = False  # an external agent: its liveliness token is on the bus
        self.resume = "full"  # the simulator: what its next start takes up (RESUME_LEVELS)
        self.restart_asked = False  # ended by `arph restart`: not a failure
        self.killed = False  # ended by a signal of this supervisor (`arph kill`, a hang): not of what it resumed
        self.resumed = False  # started with a saved state
        self.info: dict = {}
        self.env: dict[str, str] | None = None  # the bus credentials travel here, never in argv

    @property
    def pid(self) -> int | None:
        return self.external_pid if not self.managed else None if self.proc is None else self.proc.pid

    def detail(self) -> str:
        if self.managed or self.watch.state is State.EXTERNAL:
            return self.watch.state.value
        return "left" if self.watch.events else "absent"

    def start(self, now: float, extra: list[str] | None = None) -> None:
        """Spawn it with the write end of a pipe on which it announces its zenoh session id."""
        read, write = os.pipe()
        env = dict(self.env if self.env is not None else os.environ) | {ANNOUNCE_FD_ENV: str(write)}
        self.zid, self.restart_asked, self.killed, self.resumed = None, False, False, bool(extra)
        try:
            self.proc = subprocess.Popen(
                self.argv + (extra or []), stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, env=env,
                pass_fds=(write,),
            )  # fmt: skip
        finally:
            os.close(write)
        threading.Thread(target=self._learn_zid, args=(read, self.proc), name=f"zid-{self.name}", daemon=True).start()
        self.watch.started(now)

    def _learn_zid(self, fd: int, proc: subprocess.Popen) -> None:
        with os.fdopen(fd, "rb") as pipe:
            line = pipe.readline(128)  # one line, or EOF when the process ends without announcing
        zid = line.decode("ascii", "replace").strip()
        if zid and self.proc is proc:
            self.zid = zid

    def running(self) -> bool:
        return self.proc is not None and self.proc.poll() is None

    def signal(self, sig: int) -> None:
        if self.running():
            os.kill(self.proc.pid, sig)

    def poll(self) -> int | None | bool:
        """The exit code, None for killed by a signal, False while it runs."""
        if self.proc is None:
            return False
        code = self.proc.poll()
        if code is None:
            return False
        return code if code >= 0 else None

    def stopped(self) -> bool:
        try:
            return self.proc is not None and psutil.Process(self.proc.pid).status() == psutil.STATUS_STOPPED
        except psutil.Error:
            return False

    def rss(self) -> int | None:
        try:
            return psutil.Process(self.proc.pid).memory_info().rss if self.proc else None
        except psutil.Error:
            return None


class Supervisor:
    def __init__(self, spec: SwarmSpec, log: Callable[[str], None] = print, policy: RestartPolicy | None = None):
        self.spec = spec
        self.arm, self.body = load_robot(spec.arm)  # the base, if it is a mobile manipulator
        self.robot = self.body.name if self.body is not None else self.arm.name
        self.dim = self.arm.dim if self.body is None else self.body.dim
        self.base: list[float] | None = None if self.body is None else self.body.home()[1].tolist()
        self.log = log
        self.policy = policy or RestartPolicy()
        self.lock = threading.RLock()
        self.faults: dict[str, Fault] = {}
        self.goal: list[float] | None = None  # the goal in effect, kept and put again until the simulator shows it
        self.goal_follow = False
        self.goal_sent_at = -math.inf
        self.q: list[float] = [0.0] * self.arm.n
        self.tick = 0
        self.sim: SimView | None = None  # the simulator's last checked heartbeat
        self.children: dict[str, Child] = {}
        self.bugs = Withheld()  # errors inside a verb: answered, counted and logged once
        self.verbs: dict[str, Callable[[dict], dict]] = {
            "break": self.verb_break, "repair": self.verb_repair, "freeze": self.verb_freeze,
            "thaw": self.verb_thaw, "kill": self.verb_kill, "status": self.verb_status, "goal": self.verb_goal,
            "down": self.verb_down, "hang": self.verb_hang, "restart": self.verb_restart,
        }  # fmt: skip
        assert set(self.verbs) == set(keys.VERBS)
        self.run_user = access.run_user(spec.users, joining=bool(spec.connect))
        self.child_env = access.child_env(self.run_user)
        base = [sys.executable, "-m"]
        common = dict(swarm=spec.swarm, connect=tuple(self._child_connect()), arm=spec.arm, clock=spec.clock,
                      seed=spec.seed, rt_priority=spec.rt_priority, tls_ca=spec.tls_ca)  # fmt: skip
        simulator = SimulatorSpec(**common, goal_bound=spec.goal_bound)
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
                action = child.watch.due(now, stopped=child.stopped())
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
                        self.log(f"ALARM {self._alarm(child)}")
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
        if goal is None or sim is None or self.simulator.watch.state is not State.RUNNING:
            return
        if sim.goal is not None and list(sim.goal) == goal:
            return
        if sim.at - self.goal_sent_at > GOAL_CONFIRM_S and now - self.goal_sent_at > GOAL_CONFIRM_S:
            self.goal_sent_at = now
            self.node.put(keys.goal(self.spec.swarm), Goal(p=goal, follow=self.goal_follow))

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
                    self.sim = SimView.checked(self, st, now)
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
        except ValueError as exc:  # the simulator drops it too: not a goal in effect
            self.node.drops.count(key, str(exc))
            return
        with self.lock:
            self.goal, self.goal_follow, self.goal_sent_at = p, g.follow, time.monotonic()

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
        run = self.verbs[verb]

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

    def _agent(self, args: dict, verb: str) -> Child:
        name = str(args.get("agent", ""))
        if name not in self.children:
            raise ValueError(f"unknown agent {name!r:.80}; valid: {', '.join(self.children)}")
        child = self.children[name]
        if not child.managed:
            raise ValueError(f"{name} runs outside this supervisor (`arph agent`, pid {child.pid} on its host): "
                             f"{verb} it where it runs")  # fmt: skip
        return child

    def _live(self, args: dict, verb: str, states: tuple[State, ...]) -> Child:
        """The agent to signal, if its process runs in one of ``states``; else a reason, never a half-done verb."""
        child = self._agent(args, verb)
        state = child.watch.state
        if state not in states or not child.running():
            hint = f": `arph restart {child.name}`" if state in (State.GAVE_UP, State.DEAD) else ""
            raise ValueError(f"cannot {verb} {child.name}: it is {state.value}{hint}")
        return child

    def _joint(self, args: dict) -> str:
        name = str(args.get("joint", ""))
        self.arm.index(name)
        return name

    def verb_break(self, args: dict) -> dict:
        joint, kind = self._joint(args), str(args.get("kind", "locked"))
        if kind not in FAULTS or kind == "none":
            raise ValueError(f"unknown fault {kind!r:.40}; valid: {', '.join(f for f in FAULTS if f != 'none')}")
        j = self.arm.index(joint)
        deg = args.get("deg")
        q = None
        if deg is not None:
            deg = _number(deg, "deg")
            lo, hi = np.degrees(self.arm.lower[j]), np.degrees(self.arm.upper[j])
            if not lo - 1e-9 <= deg <= hi + 1e-9:
                raise ValueError(f"{joint} at {deg:g} deg is outside its limits [{lo:g}, {hi:g}] deg")
            q = float(np.radians(deg))
        if kind == "locked" and q is None:
            q = self.q[j]  # hold it where it is
        amp = 0.0
        if kind == "noisy":
            amp_deg = _number(args.get("amp_deg", DEFAULT_NOISE_DEG), "amp_deg")
            if not 0 <= amp_deg <= MAX_NOISE_DEG:
                raise ValueError(f"noise amplitude {amp_deg:g} deg is outside [0, {MAX_NOISE_DEG:g}] deg per tick")
            amp = float(np.radians(amp_deg))
        fault = Fault(kind=kind, q=q, amp=amp)
        with self.lock:
            self.faults[joint] = fault
        self.node.put(keys.fault(self.spec.swarm, joint), fault)
        self.log(f"fault {joint}: {kind}" + (f" at {np.degrees(q):.1f} deg" if q is not None else ""))
        return {"joint": joint, "kind": kind, "q": q, "amp": amp}

    def verb_repair(self, args: dict) -> dict:
        joint = self._joint(args)
        with self.lock:
            self.faults.pop(joint, None)
        self.node.put(keys.fault(self.spec.swarm, joint), Fault(kind="none"))
        self.log(f"repaired {joint}")
        return {"joint": joint}

    def verb_freeze(self, args: dict) -> dict:
        with self.lock:
            child = self._live(args, "freeze", (State.STARTING, State.RUNNING, State.HUNG, State.FROZEN))
            child.signal(signal.SIGSTOP)
            child.watch.frozen(time.monotonic())
        self.log(f"froze {child.name} (SIGSTOP pid {child.pid})")
        return {"agent": child.name, "pid": child.pid}

    def verb_thaw(self, args: dict) -> dict:
        with self.lock:
            child = self._live(args, "thaw", (State.STARTING, State.RUNNING, State.HUNG, State.FROZEN))
            child.signal(signal.SIGCONT)
            child.watch.thawed(time.monotonic())
        self.log(f"thawed {child.name} (SIGCONT pid {child.pid})")
        return {"agent": child.name, "pid": child.pid}

    def verb_kill(self, args: dict) -> dict:
        with self.lock:
            child = self._live(args, "kill", (State.STARTING, State.RUNNING, State.HUNG, State.FROZEN))
            pid = child.pid
            child.killed = True
            child.signal(signal.SIGCONT)
            child.signal(signal.SIGKILL)
        self.log(f"killed {child.name} (SIGKILL pid {pid})")
        return {"agent": child.name, "pid": pid}

    def verb_restart(self, args: dict) -> dict:
        """Start a process afresh: one that gave up (or ended for good) now, a running one by a kill."""
        with self.lock:
            child = self._agent(args, "restart")
            if child.watch.state in (State.GAVE_UP, State.DEAD):
                if child.role == "simulator" and child.watch.state is State.GAVE_UP:
                    child.resume = "safe"  # what it resumed may be what it kept dying of
                child.watch.revive(time.monotonic())
                self.log(f"restart of {child.name} requested: it was {child.detail()}")
                return {"agent": child.name, "pid": None}
            if child.watch.state is State.RESTARTING:
                return {"agent": child.name, "pid": None}
            pid = child.pid
            child.restart_asked = True
            child.signal(signal.SIGCONT)
            child.signal(signal.SIGKILL)
        self.log(f"restarting {child.name} (SIGKILL pid {pid})")
        return {"agent": child.name, "pid": pid}

    def verb_hang(self, args: dict) -> dict:
        """Fault injection: the agent's loop stops (SIGUSR1) while its process lives on."""
        with self.lock:
            child = self._live(args, "hang", (State.STARTING, State.RUNNING, State.HUNG))
            if child.role != "agent":
                raise ValueError(f"only an agent can be hung, not the {child.role}")
            child.signal(signal.SIGUSR1)
        self.log(f"hung {child.name} (SIGUSR1 pid {child.pid})")
        return {"agent": child.name, "pid": child.pid}

    def verb_goal(self, args: dict) -> dict:
        p = check_goal(args.get("p", []) if isinstance(args.get("p"), list) else [], self.dim, self.spec.goal_bound)
        if self.simulator.watch.state is State.GAVE_UP:
            raise ValueError(f"the simulator {self._alarm(self.simulator)}; the goal was not set")
        follow = bool(args.get("follow", False))  # a trajectory's next point: the same episode
        sim = self.sim
        if self.body is None:
            beyond = max(0.0, float(np.linalg.norm(p)) - self.arm.reach())
        else:  # from where the arm's foot is now: the base can close the gap
            base = sim.base if sim is not None and sim.base is not None else self.base
            beyond = self.body.beyond_reach(np.array(self.q), np.array(base), p)
        with self.lock:
            self.goal, self.goal_follow, self.goal_sent_at = p, follow, time.monotonic()
        self.node.put(keys.goal(self.spec.swarm), Goal(p=p, follow=follow))
        if not follow:
            where = " (out of the arm's reach: the base drives toward it)" if self.body is not None else " out of reach"
            self.log(f"goal {p}" + (f" ({beyond:.3f} m{where})" if beyond else ""))
        return {"p": p, "beyond_m": beyond, "mobile": self.body is not None}

    def verb_down(self, args: dict) -> dict:
        self.log("down requested")
        threading.Timer(0.05, self.node.stop.set).start()
        return {}

    def _alarm(self, child: Child) -> str:
        cap = child.watch.policy
        return (f"{child.name} gave up after {cap.max_restarts} restarts within {cap.window_s:g} s: "
                f"`arph restart {child.name}` brings it back")  # fmt: skip

    def verb_status(self, args: dict) -> dict:
        with self.lock:
            now = time.monotonic()
            agents = []
            for c in self.children.values():
                hb = c.watch.last_heartbeat
                agents.append({
                    "name": c.name, "role": c.role, "pid": c.pid, "state": _public_state(c.watch.state),
                    "detail": c.detail(), "managed": c.managed, "restarts": c.watch.restarts,
                    "heartbeat_age_s": None if hb is None else round(now - hb, 3), "rss": c.rss(),
                    "info": dict(c.info),
                })  # fmt: skip
            live = self.simulator.watch.state is State.RUNNING and self.sim is not None
            sim = self.sim if live else None  # a dead simulator's last end effector is not where the arm is
            goal = list(sim.goal) if sim is not None and sim.goal is not None else self.goal
            ee = None if sim is None else list(sim.ee)
            dist = None if goal is None or ee is None else float(np.linalg.norm(np.subtract(ee, goal)))
            alarms = [self._alarm(c) for c in self._managed() if c.watch.state is State.GAVE_UP]
            return {
                "swarm": self.spec.swarm, "arm": self.robot, "mode": self.spec.mode,
                "clock": "lockstep" if self.spec.lockstep else f"{self.spec.rate:g} Hz",
                "lockstep": self.spec.lockstep, "deadline": self.spec.deadline, "rate": self.spec.rate, "seed": self.spec.seed,
                "tick": self.tick, "rate_hz": None if sim is None else sim.rate_hz, "goal": goal, "ee": ee,
                "distance": dist, "q": list(self.q), "joints": list(self.arm.joints), "agents": agents,
                "supervisor": {"pid": os.getpid(), "rss": psutil.Process().memory_info().rss},
                "faults": {j: {"kind": f.kind, "q": f.q, "amp": f.amp} for j, f in self.faults.items()},
                "dropped": {c.name: c.info.get("dropped", 0) for c in self.children.values()}
                | {"supervisor": self.node.drops.total}, "alarms": alarms,
            } | self._base_status(sim)  # fmt: skip

    def _base_status(self, sim: SimView | None) -> dict:
        """A mobile manipulator's base pose, and how far the goal is beyond the arm's reach now."""
        if self.body is None:
            return {}
        beyond = 0.0 if sim is None else sim.beyond_reach_m
        base = list(sim.base) if sim is not None and sim.base is not None else self.base
        return {"base": base, "beyond_reach_m": beyond, "out_of_reach": beyond > 0}


def _public_state(state: State) -> str:
    """The four states of the status contract: running | frozen | dead | restarting."""
    return {
        State.STARTING: "restarting", State.RUNNING: "running", State.FROZEN: "frozen", State.HUNG: "frozen",
        State.DEAD: "dead", State.RESTARTING: "restarting", State.GAVE_UP: "dead", State.EXTERNAL: "running",
    }[state]  # fmt: skip


def _number(value: Any, what: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ValueError(f"{what} must be a finite number, not {value!r:.40}")
    return float(value)


def _line(exc: object) -> str:
    """An error as one line that fits a reply."""
    return " ".join(str(exc).split())[: MAX_STR - 6]
