"""The supervisor: embeds the zenoh router, starts the simulator and one process per agent,
watches them (exit codes, liveliness tokens, heartbeats), restarts them by policy, injects
faults, and serves the control verbs as zenoh queries on ``control/<verb>``.

Freeze = SIGSTOP, thaw = SIGCONT, kill = SIGKILL of the process; what happens next is
the restart policy's business (``agents/lifecycle.py``), never the agents'.  Faults are
published on ``fault/<joint>`` for the simulator; the supervisor keeps the fault table,
the goal and the latest joint values, so a restarted simulator resumes where it was.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import psutil
import zenoh

from arph.agents.lifecycle import RestartPolicy, State, Watch
from arph.bus import access, keys, memory, realtime
from arph.bus.messages import Fault, Goal, Reply, Request, Status, decode, encode
from arph.bus.node import Node
from arph.sim.arm import ArmError
from arph.sim.mobile import load_robot
from arph.sim.world import FAULTS

STOP_GRACE_S = 2.0
DEFAULT_NOISE_DEG = 0.5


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

    def clock_args(self) -> list[str]:
        clock = ["--lockstep", "--deadline", str(self.deadline)] if self.lockstep else ["--rate", str(self.rate)]
        return clock + realtime.argv(self.rt_priority)

    def simulator_args(self) -> list[str]:
        return ["--seed", str(self.seed)]


class Child:
    """One supervised OS process, or (``managed=False``) an agent started elsewhere with
    ``arph agent``: watched through its liveliness token and heartbeat, never signalled."""

    def __init__(self, name: str, role: str, argv: list[str], policy: RestartPolicy, managed: bool = True):
        self.name, self.role, self.argv, self.managed = name, role, argv, managed
        self.watch = Watch(name, policy) if managed else Watch(name, policy, state=State.DEAD)
        self.proc: subprocess.Popen | None = None
        self.external_pid: int | None = None  # what an external agent's heartbeat says (on its own host)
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
        self.proc = subprocess.Popen(
            self.argv + (extra or []), stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, env=self.env
        )
        self.watch.started(now)

    def signal(self, sig: int) -> None:
        if self.proc is not None and self.proc.poll() is None:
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
        self.base: list[float] | None = None if self.body is None else self.body.home()[1].tolist()
        self.log = log
        self.policy = policy or RestartPolicy()
        self.lock = threading.RLock()
        self.faults: dict[str, Fault] = {}
        self.goal: list[float] | None = None
        self.q: list[float] = [0.0] * self.arm.n
        self.tick = 0
        self.ee: list[float] | None = None
        self.sim_info: dict = {}
        self.children: dict[str, Child] = {}
        self.run_user = access.run_user(spec.users, joining=bool(spec.connect))
        self.child_env = access.child_env(self.run_user)
        base = [sys.executable, "-m"]
        common = ["--swarm", spec.swarm, "--arm", spec.arm, *spec.clock_args()]
        if spec.tls_ca:
            common += ["--tls-ca", spec.tls_ca]
        for ep in self._child_connect():
            common += ["--connect", ep]
        self._add(Child("simulator", "simulator", [*base, "arph.sim.simulator", *common, *spec.simulator_args()],
                        self.policy))  # fmt: skip
        agents = self.arm.joints + ((keys.BASE,) if self.body is not None else ())
        unknown = sorted(set(spec.exclude) - set(agents))
        if unknown:
            raise ValueError(f"cannot leave out {', '.join(unknown)}: {self.robot} has {', '.join(agents)}")
        for joint in agents:
            if joint in spec.exclude:  # to be run elsewhere (`arph agent`): watched, not started
                self._add(Child(joint, "agent", [], self.policy, managed=False))
                continue
            argv = [*base, "arph.agents.host", joint, *common, "--mode", spec.mode, "--seed", str(spec.seed)]
            self._add(Child(joint, "agent", argv, self.policy))

    def _add(self, child: Child) -> None:
        child.env = self.child_env
        self.children[child.name] = child

    def _child_connect(self) -> list[str]:
        if self.spec.connect:
            return self.spec.connect
        return [ep.replace("0.0.0.0", "127.0.0.1") for ep in self.spec.listen]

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
            if stop is not None:
                threading.Thread(target=lambda: (stop.wait(), node.stop.set()), daemon=True).start()
            node.subscribe(keys.status(s), Status, self._on_status)
            node.subscribe(keys.goal(s), Goal, self._on_goal)
            node.declare(node.session.liveliness().declare_subscriber(keys.alive(s), self._on_alive))
            for verb in keys.VERBS:
                node.declare(node.session.declare_queryable(keys.control(s, verb), self._handler(verb)))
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

    def _supervise(self, now: float) -> None:
        if self.node.stop.is_set():
            return  # shutting down: an exit now is ours, not a fault to restart
        with self.lock:
            for child in self._managed():
                before = child.watch.state
                code = child.poll()
                if code is not False and child.watch.state not in (State.DEAD, State.RESTARTING, State.GAVE_UP):
                    self.log(f"{child.name} pid {child.pid} exited ({'killed' if code is None else f'code {code}'})")
                    child.watch.exited(now, code)
                action = child.watch.due(now, stopped=child.stopped())
                if action == "kill":
                    self.log(f"{child.name} hung (no heartbeat for {child.watch.policy.hang_restart_s:g} s): killing")
                    child.signal(signal.SIGKILL)
                elif action == "start":
                    child.start(now, self._restore_args() if child.role == "simulator" else None)
                    self.log(f"restarted {child.name} pid {child.pid} (restart {child.watch.restarts})")
                if child.watch.state is not before:
                    self.log(f"{child.name}: {before.value} -> {child.watch.state.value}")

    def _managed(self) -> list[Child]:
        return [c for c in self.children.values() if c.managed]

    def _restore_args(self) -> list[str]:
        state = {
            "q": self.q,
            "tick": self.tick + 1,
            "goal": self.goal,
            "goal_seq": int(self.sim_info.get("goal_seq") or 1),
            "base": self.sim_info.get("base") or self.base,
            "faults": {j: {"kind": f.kind, "q": f.q, "amp": f.amp} for j, f in self.faults.items()},
        }
        return ["--state", json.dumps(state)]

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
        with self.lock:
            child = self.children.get(st.name)
            if child is not None and not child.managed and st.state != "stopped":
                if child.watch.state is not State.EXTERNAL:  # its first heartbeat, or one after its link came back
                    self._joined(child, st.pid)
                child.external_pid = st.pid
            if child is not None and child.pid == st.pid:
                child.watch.heartbeat(time.monotonic())
                child.info = dict(st.info)
                child.info["dropped"] = st.dropped
                if st.role == "simulator":  # its 10 Hz status carries q and ee: no per-tick subscriptions here
                    self.sim_info = dict(st.info)
                    self.tick = st.tick
                    self.q = list(st.info.get("q") or self.q)
                    self.ee = st.info.get("ee") or self.ee

    def _on_goal(self, g: Goal, key: str) -> None:
        self.goal = list(g.p)

    def _on_alive(self, sample: zenoh.Sample) -> None:
        child = self.children.get(keys.last(sample.key_expr))
        if child is None:
            return
        if child.managed:
            if sample.kind == zenoh.SampleKind.DELETE:
                self._supervise(time.monotonic())  # a killed process: notice now, not at the next poll
            return
        with self.lock:
            if sample.kind == zenoh.SampleKind.DELETE and child.watch.state is State.EXTERNAL:
                child.watch.left(time.monotonic())
                self.log(f"{child.name} left (external, pid {child.pid}): its process ended or its link is down")
            elif sample.kind == zenoh.SampleKind.PUT and child.watch.state is not State.EXTERNAL:
                self._joined(child, child.external_pid)

    def _joined(self, child: Child, pid: int | None) -> None:
        child.external_pid = pid or child.external_pid
        child.watch.joined(time.monotonic())
        self.log(f"{child.name} joined (external): watched, not managed by this supervisor")

    # --- control verbs -------------------------------------------------------------------------------------------

    def _handler(self, verb: str) -> Callable[[zenoh.Query], None]:
        def handle(query: zenoh.Query) -> None:
            try:
                args = decode(Request, query.payload.to_bytes()).args if query.payload else {}
                data = getattr(self, f"verb_{verb}")(args) or {}
                reply = Reply(ok=True, data=data)
            except (ValueError, ArmError, KeyError, TypeError) as exc:
                reply = Reply(ok=False, reason=str(exc)[:250])
            query.reply(query.key_expr, encode(reply))

        return handle

    def _agent(self, args: dict, verb: str) -> Child:
        name = str(args.get("agent", ""))
        if name not in self.children:
            raise ValueError(f"unknown agent {name!r}; valid: {', '.join(self.children)}")
        child = self.children[name]
        if not child.managed:
            raise ValueError(f"{name} runs outside this supervisor (`arph agent`, pid {child.pid} on its host): "
                             f"{verb} it where it runs")  # fmt: skip
        return child

    def _joint(self, args: dict) -> str:
        name = str(args.get("joint", ""))
        self.arm.index(name)
        return name

    def verb_break(self, args: dict) -> dict:
        joint, kind = self._joint(args), str(args.get("kind", "locked"))
        if kind not in FAULTS or kind == "none":
            raise ValueError(f"unknown fault {kind!r}; valid: {', '.join(f for f in FAULTS if f != 'none')}")
        j = self.arm.index(joint)
        deg = args.get("deg")
        q = None
        if deg is not None:
            deg = float(deg)
            lo, hi = np.degrees(self.arm.lower[j]), np.degrees(self.arm.upper[j])
            if not np.isfinite(deg) or not lo - 1e-9 <= deg <= hi + 1e-9:
                raise ValueError(f"{joint} at {deg:g} deg is outside its limits [{lo:g}, {hi:g}] deg")
            q = float(np.radians(deg))
        if kind == "locked" and q is None:
            q = self.q[j]  # hold it where it is
        amp = float(np.radians(args.get("amp_deg", DEFAULT_NOISE_DEG))) if kind == "noisy" else 0.0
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
        child = self._agent(args, "freeze")
        with self.lock:
            child.signal(signal.SIGSTOP)
            child.watch.frozen(time.monotonic())
        self.log(f"froze {child.name} (SIGSTOP pid {child.pid})")
        return {"agent": child.name, "pid": child.pid}

    def verb_thaw(self, args: dict) -> dict:
        child = self._agent(args, "thaw")
        with self.lock:
            child.signal(signal.SIGCONT)
            child.watch.thawed(time.monotonic())
        self.log(f"thawed {child.name} (SIGCONT pid {child.pid})")
        return {"agent": child.name, "pid": child.pid}

    def verb_kill(self, args: dict) -> dict:
        child = self._agent(args, "kill")
        pid = child.pid
        child.signal(signal.SIGCONT)
        child.signal(signal.SIGKILL)
        self.log(f"killed {child.name} (SIGKILL pid {pid})")
        return {"agent": child.name, "pid": pid}

    def verb_hang(self, args: dict) -> dict:
        """Fault injection: the agent's loop stops (SIGUSR1) while its process lives on."""
        child = self._agent(args, "hang")
        if child.role != "agent":
            raise ValueError(f"only an agent can be hung, not the {child.role}")
        child.signal(signal.SIGUSR1)
        self.log(f"hung {child.name} (SIGUSR1 pid {child.pid})")
        return {"agent": child.name, "pid": child.pid}

    def verb_goal(self, args: dict) -> dict:
        p = [float(x) for x in args.get("p", [])]
        dim = self.arm.dim if self.body is None else self.body.dim
        if len(p) != dim or not all(np.isfinite(p)):
            raise ValueError(f"a goal for {self.robot} is {dim} finite coordinates, got {p}")
        follow = bool(args.get("follow", False))  # a trajectory's next point: the same episode
        if self.body is None:
            beyond = max(0.0, float(np.linalg.norm(p)) - self.arm.reach())
        else:  # from where the arm's foot is now: the base can close the gap
            beyond = self.body.beyond_reach(np.array(self.q), np.array(self.sim_info.get("base") or self.base), p)
        self.node.put(keys.goal(self.spec.swarm), Goal(p=p, follow=follow))
        self.goal = p
        if not follow:
            where = " (out of the arm's reach: the base drives toward it)" if self.body is not None else " out of reach"
            self.log(f"goal {p}" + (f" ({beyond:.3f} m{where})" if beyond else ""))
        return {"p": p, "beyond_m": beyond, "mobile": self.body is not None}

    def verb_down(self, args: dict) -> dict:
        self.log("down requested")
        threading.Timer(0.05, self.node.stop.set).start()
        return {}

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
                    "info": {k: v for k, v in c.info.items() if k not in ("q", "ee", "faults")},
                })  # fmt: skip
            goal = self.sim_info.get("goal") or self.goal
            ee = self.sim_info.get("ee") or self.ee
            dist = None if goal is None or ee is None else float(np.linalg.norm(np.subtract(ee, goal)))
            return {
                "swarm": self.spec.swarm, "arm": self.robot, "mode": self.spec.mode,
                "clock": "lockstep" if self.spec.lockstep else f"{self.spec.rate:g} Hz",
                "lockstep": self.spec.lockstep, "deadline": self.spec.deadline, "rate": self.spec.rate, "seed": self.spec.seed,
                "tick": self.tick, "rate_hz": self.sim_info.get("rate_hz"), "goal": goal, "ee": ee,
                "distance": dist, "q": self.sim_info.get("q") or self.q, "joints": list(self.arm.joints),
                "agents": agents,
                "supervisor": {"pid": os.getpid(), "rss": psutil.Process().memory_info().rss},
                "faults": {j: {"kind": f.kind, "q": f.q, "amp": f.amp} for j, f in self.faults.items()},
                "dropped": {c.name: c.info.get("dropped", 0) for c in self.children.values()}
                | {"supervisor": self.node.drops.total},
            } | self._base_status()  # fmt: skip

    def _base_status(self) -> dict:
        """A mobile manipulator's base pose, and how far the goal is beyond the arm's reach now."""
        if self.body is None:
            return {}
        beyond = self.sim_info.get("beyond_reach_m", 0.0)
        return {"base": self.sim_info.get("base") or self.base, "beyond_reach_m": beyond, "out_of_reach": beyond > 0}


def _public_state(state: State) -> str:
    """The four states of the status contract: running | frozen | dead | restarting."""
    return {
        State.STARTING: "restarting", State.RUNNING: "running", State.FROZEN: "frozen", State.HUNG: "frozen",
        State.DEAD: "dead", State.RESTARTING: "restarting", State.GAVE_UP: "dead", State.EXTERNAL: "running",
    }[state]  # fmt: skip
