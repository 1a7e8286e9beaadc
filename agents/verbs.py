"""The control verbs, one function each, as a table (``VERBS``): each takes the supervisor and the query's
arguments and returns the reply's data, or raises ``ValueError`` (``ArmError``, ``KeyError``...) whose text
is the one-line refusal.  A verb that would act on a process in a state it cannot act on refuses rather
than half-acting (freeze of a process that gave up, kill of one that is not running).
"""

from __future__ import annotations

import math
import os
import signal
import threading
import time
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np
import psutil

from arph.agents.children import Child, SimView, _public_state
from arph.agents.lifecycle import State, Watch
from arph.bus import keys
from arph.bus.limits import MAX_NOISE_DEG, check_goal, check_orientation
from arph.bus.messages import Fault, Goal
from arph.sim.world import FAULTS, posable

if TYPE_CHECKING:
    from arph.agents.supervisor import Supervisor

DEFAULT_NOISE_DEG = 0.5


def _number(value: Any, what: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ValueError(f"{what} must be a finite number, not {value!r:.40}")
    return float(value)


def _agent(sup: Supervisor, args: dict, verb: str) -> Child:
    name = str(args.get("agent", ""))
    if name not in sup.children:
        raise ValueError(f"unknown agent {name!r:.80}; valid: {', '.join(sup.children)}")
    child = sup.children[name]
    if not child.managed:
        raise ValueError(f"{name} runs outside this supervisor (`arph agent`, pid {child.pid} on its host): "
                         f"{verb} it where it runs")  # fmt: skip
    return child


def _live(sup: Supervisor, args: dict, verb: str, states: tuple[State, ...]) -> Child:
    """The agent to signal, if its process runs in one of ``states``; else a reason, never a half-done verb."""
    child = _agent(sup, args, verb)
    state = child.watch.state
    if state not in states or not child.running():
        hint = f": `arph restart {child.name}`" if state in (State.GAVE_UP, State.DEAD) else ""
        raise ValueError(f"cannot {verb} {child.name}: it is {state.value}{hint}")
    return child


def _joint(sup: Supervisor, args: dict) -> str:
    name = str(args.get("joint", ""))
    sup.arm.index(name)
    return name


def break_(sup: Supervisor, args: dict) -> dict:
    joint, kind = _joint(sup, args), str(args.get("kind", "locked"))
    if kind not in FAULTS or kind == "none":
        raise ValueError(f"unknown fault {kind!r:.40}; valid: {', '.join(f for f in FAULTS if f != 'none')}")
    j = sup.arm.index(joint)
    deg = args.get("deg")
    q = None
    if deg is not None:
        deg = _number(deg, "deg")
        lo, hi = np.degrees(sup.arm.lower[j]), np.degrees(sup.arm.upper[j])
        if not lo - 1e-9 <= deg <= hi + 1e-9:
            raise ValueError(f"{joint} at {deg:g} deg is outside its limits [{lo:g}, {hi:g}] deg")
        q = float(np.radians(deg))
    if kind == "locked" and q is None:
        q = sup.q[j]  # hold it where it is
    amp = 0.0
    if kind == "noisy":
        amp_deg = _number(args.get("amp_deg", DEFAULT_NOISE_DEG), "amp_deg")
        if not 0 <= amp_deg <= MAX_NOISE_DEG:
            raise ValueError(f"noise amplitude {amp_deg:g} deg is outside [0, {MAX_NOISE_DEG:g}] deg per tick")
        amp = float(np.radians(amp_deg))
    fault = Fault(kind=kind, q=q, amp=amp)
    with sup.lock:
        sup.faults[joint] = fault
    sup.node.put(keys.fault(sup.spec.swarm, joint), fault)
    sup.log(f"fault {joint}: {kind}" + (f" at {np.degrees(q):.1f} deg" if q is not None else ""))
    return {"joint": joint, "kind": kind, "q": q, "amp": amp}


def repair(sup: Supervisor, args: dict) -> dict:
    joint = _joint(sup, args)
    with sup.lock:
        sup.faults.pop(joint, None)
    sup.node.put(keys.fault(sup.spec.swarm, joint), Fault(kind="none"))
    sup.log(f"repaired {joint}")
    return {"joint": joint}


ALIVE = (State.STARTING, State.RUNNING, State.HUNG, State.FROZEN)  # a process a signal can reach


def _signal(sup: Supervisor, args: dict, verb: str, sig: signal.Signals, note: Callable, done: str) -> dict:
    """Send ``sig`` to a live agent's process and ``note`` it in its watch."""
    with sup.lock:
        child = _live(sup, args, verb, ALIVE)
        child.signal(sig)
        note(child.watch, time.monotonic())
    sup.log(f"{done} {child.name} ({sig.name} pid {child.pid})")
    return {"agent": child.name, "pid": child.pid}


def freeze(sup: Supervisor, args: dict) -> dict:
    return _signal(sup, args, "freeze", signal.SIGSTOP, Watch.frozen, "froze")


def thaw(sup: Supervisor, args: dict) -> dict:
    return _signal(sup, args, "thaw", signal.SIGCONT, Watch.thawed, "thawed")


def kill(sup: Supervisor, args: dict) -> dict:
    with sup.lock:
        child = _live(sup, args, "kill", ALIVE)
        pid = child.pid
        child.killed = True
        child.signal(signal.SIGCONT)
        child.signal(signal.SIGKILL)
    sup.log(f"killed {child.name} (SIGKILL pid {pid})")
    return {"agent": child.name, "pid": pid}


def restart(sup: Supervisor, args: dict) -> dict:
    """Start a process afresh: one that gave up (or ended for good) now, a running one by a kill."""
    with sup.lock:
        child = _agent(sup, args, "restart")
        if child.watch.state in (State.GAVE_UP, State.DEAD):
            if child.role == "simulator" and child.watch.state is State.GAVE_UP:
                child.resume = "safe"  # what it resumed may be what it kept dying of
            child.watch.revive(time.monotonic())
            sup.log(f"restart of {child.name} requested: it was {child.detail()}")
            return {"agent": child.name, "pid": None}
        if child.watch.state is State.RESTARTING:
            return {"agent": child.name, "pid": None}
        pid = child.pid
        child.restart_asked = True
        child.signal(signal.SIGCONT)
        child.signal(signal.SIGKILL)
    sup.log(f"restarting {child.name} (SIGKILL pid {pid})")
    return {"agent": child.name, "pid": pid}


def hang(sup: Supervisor, args: dict) -> dict:
    """Fault injection: the agent's loop stops (SIGUSR1) while its process lives on."""
    with sup.lock:
        child = _live(sup, args, "hang", (State.STARTING, State.RUNNING, State.HUNG))
        if child.role != "agent":
            raise ValueError(f"only an agent can be hung, not the {child.role}")
        child.signal(signal.SIGUSR1)
    sup.log(f"hung {child.name} (SIGUSR1 pid {child.pid})")
    return {"agent": child.name, "pid": child.pid}


def goal(sup: Supervisor, args: dict) -> dict:
    p = check_goal(args.get("p", []) if isinstance(args.get("p"), list) else [], sup.dim, sup.spec.goal_bound)
    quat = args.get("quat") or []
    quat = check_orientation(quat if isinstance(quat, list) else [quat], posable(sup.arm, sup.body))
    sup.check_clear(p)
    if sup.simulator.watch.state is State.GAVE_UP:
        raise ValueError(f"the simulator {alarm(sup.simulator)}; the goal was not set")
    follow = bool(args.get("follow", False))  # a trajectory's next point: the same episode
    if sup.body is None:
        beyond = max(0.0, float(np.linalg.norm(p)) - sup.arm.reach())
    else:  # from where the arm's foot is now: the base can close the gap
        beyond = sup.body.beyond_reach(np.array(sup.q), np.array(sup.base_now()), p)
    with sup.lock:
        sup.goal, sup.goal_quat, sup.goal_follow, sup.goal_sent_at = p, quat, follow, time.monotonic()
    sup.node.put(keys.goal(sup.spec.swarm), Goal(p=p, follow=follow, quat=quat))
    if not follow:
        where = " (out of the arm's reach: the base drives toward it)" if sup.body is not None else " out of reach"
        turned = f" oriented {[round(x, 4) for x in quat]}" if quat else ""
        sup.log(f"goal {p}{turned}" + (f" ({beyond:.3f} m{where})" if beyond else ""))
    return {"p": p, "beyond_m": beyond, "mobile": sup.body is not None} | ({"quat": quat} if quat else {})


def down(sup: Supervisor, args: dict) -> dict:
    sup.log("down requested")
    threading.Timer(0.05, sup.node.stop.set).start()
    return {}


def alarm(child: Child) -> str:
    cap = child.watch.policy
    return (f"{child.name} gave up after {cap.max_restarts} restarts within {cap.window_s:g} s: "
            f"`arph restart {child.name}` brings it back")  # fmt: skip


def status(sup: Supervisor, args: dict) -> dict:
    with sup.lock:
        now = time.monotonic()
        agents = []
        for c in sup.children.values():
            hb = c.watch.last_heartbeat
            agents.append({
                "name": c.name, "role": c.role, "pid": c.pid, "state": _public_state(c.watch.state),
                "detail": c.detail(), "managed": c.managed, "restarts": c.watch.restarts,
                "heartbeat_age_s": None if hb is None else round(now - hb, 3), "rss": c.rss(),
                "info": dict(c.info),
            })  # fmt: skip
        live = sup.simulator.watch.state is State.RUNNING and sup.sim is not None
        sim = sup.sim if live else None  # a dead simulator's last end effector is not where the arm is
        put = sup.goal if sim is None or sup.goal_due <= sim.tick else None  # a goal put ahead is not in effect yet
        goal = list(sim.goal) if sim is not None and sim.goal is not None else put
        ee = None if sim is None else list(sim.ee)
        dist = None if goal is None or ee is None else float(np.linalg.norm(np.subtract(ee, goal)))
        alarms = [alarm(c) for c in sup._managed() if c.watch.state is State.GAVE_UP]
        return {
            "swarm": sup.spec.swarm, "arm": sup.robot, "mode": sup.spec.mode, "scene": sup.spec.scene or "empty",
            "clock": "lockstep" if sup.spec.lockstep else f"{sup.spec.rate:g} Hz",
            "lockstep": sup.spec.lockstep, "deadline": sup.spec.deadline, "rate": sup.spec.rate, "seed": sup.spec.seed,
            "tick": sup.tick, "rate_hz": None if sim is None else sim.rate_hz, "goal": goal, "ee": ee,
            "distance": dist, "q": list(sup.q), "joints": list(sup.arm.joints), "agents": agents,
            "supervisor": {"pid": os.getpid(), "rss": psutil.Process().memory_info().rss},
            "faults": {j: {"kind": f.kind, "q": f.q, "amp": f.amp} for j, f in sup.faults.items()},
            "dropped": {c.name: c.info.get("dropped", 0) for c in sup.children.values()}
            | {"supervisor": sup.node.drops.total}, "alarms": alarms,
        } | _base_status(sup, sim) | _pose_status(sup, sim)  # fmt: skip


def _pose_status(sup: Supervisor, sim: SimView | None) -> dict:
    """A pose goal's orientation, and the end effector's error from it (degrees)."""
    quat = list(sim.goal_quat) if sim is not None and sim.goal is not None else sup.goal_quat
    if not quat:
        return {}
    return {"goal_quat": quat, "angle_deg": None if sim is None else sim.angle_deg}


def _base_status(sup: Supervisor, sim: SimView | None) -> dict:
    """A mobile manipulator's base pose, and how far the goal is beyond the arm's reach now."""
    if sup.body is None:
        return {}
    beyond = 0.0 if sim is None else sim.beyond_reach_m
    base = list(sim.base) if sim is not None and sim.base is not None else sup.base
    return {"base": base, "beyond_reach_m": beyond, "out_of_reach": beyond > 0}


VERBS: dict[str, Callable[[Supervisor, dict], dict]] = {
    "break": break_, "repair": repair, "freeze": freeze, "thaw": thaw, "kill": kill, "status": status,
    "goal": goal, "down": down, "hang": hang, "restart": restart,
}  # fmt: skip
