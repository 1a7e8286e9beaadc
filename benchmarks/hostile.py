"""Hostile input against a live swarm: a hypothesis state machine whose rules are what anyone on the bus
may send, and whose invariant is what must survive all of it.

The rules put generated payloads on every key of the swarm (schema-valid with finite extremes, wrong
dimensions, ticks from the future, schema-invalid trees and bytes), flood keys with thousands of samples,
forge heartbeats (with the real pids and session ids, copied off the bus, and poisoned telemetry), come
and go with liveliness tokens, and ask every control verb with any arguments, wildcards included.  None
of it is an operator's legitimate command that changes processes (``down``, ``kill``, ``hang``,
``restart``, ``freeze`` of a real agent are never sent).  After every step: every process has the pid it
had at the start and no restart, ``status`` answers within ``STATUS_S``, no alarm is raised, and, every
joint repaired, a fresh goal near the arm is reached.  Shrinking then turns a failure into the shortest
sequence that reproduces it.

``HostileSwarm.against(target)`` makes the machine class for one running swarm; the test suite runs it
briefly (``tests/integration/test_hostile.py``), ``arph chaos --hostile`` for as long as asked.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

import msgpack
import numpy as np
from hypothesis import strategies as st
from hypothesis.stateful import RuleBasedStateMachine, invariant, rule

from arph.bench.launcher import wait_for
from arph.bus import keys
from arph.bus.client import Client
from arph.bus.messages import FAULT_KINDS, VERSION, Reply, Request, Status, decode
from arph.sim.robots import load_robot

STATUS_S = 2.0  # status must answer within this, whatever came before
GOAL_S = 20.0  # a fresh goal near the arm is reached within this
QUERY_S = 0.5
NEAR_RAD = 0.15  # how far from the arm's posture a fresh goal's configuration lies, per joint (at first)
INTERIOR = 0.85  # a fresh goal lies within this share of the arm's reach from its foot
DANGEROUS = ("down", "kill", "hang", "restart", "freeze")  # an operator's process-changing verbs: never sent
EXTREMES = (1e308, -1e308, 5e-324, -5e-324, 0.0, -0.0, 1e-300, 1e300, 2.0**53, 1e3, -1e3, 1000.0000001, 3.0, -3.0)
BIG_INTS = (0, 1, -1, 2**31, 2**53, 2**62, 2**63 - 1, -(2**63), 2**64 - 1)

finite = st.one_of(st.sampled_from(EXTREMES), st.floats(allow_nan=False, allow_infinity=False))
ints = st.one_of(st.sampled_from(BIG_INTS), st.integers(min_value=-(2**63), max_value=2**64 - 1))
vectors = st.one_of(st.lists(finite, max_size=8), st.lists(finite, min_size=60, max_size=70))
scalars = st.one_of(
    st.none(), st.booleans(), ints, st.floats(), st.text(max_size=40), st.text(min_size=250, max_size=300),
    st.binary(max_size=32),
)  # fmt: skip
junk = st.recursive(
    scalars, lambda inner: st.one_of(st.lists(inner, max_size=5), st.dictionaries(st.text(max_size=8), inner, max_size=5)),
    max_leaves=20,
)  # fmt: skip


def _field(typed: st.SearchStrategy) -> st.SearchStrategy:
    """A field's value: mostly of its type (at its extremes), sometimes anything."""
    return st.one_of(typed, typed, typed, junk)


def _shaped(**fields: st.SearchStrategy) -> st.SearchStrategy[dict]:
    """A map with a version (mostly the right one) and any subset of the message's fields."""
    version = st.one_of(st.just(VERSION), st.just(VERSION), junk)
    return st.fixed_dictionaries({"v": version}, optional={k: _field(v) for k, v in fields.items()})


def _payload(shaped: st.SearchStrategy[dict]) -> st.SearchStrategy[Any]:
    """What goes on a key: a shaped map (packed at send time), any tree, or bytes."""
    return st.one_of(shaped, shaped, junk, st.binary(max_size=256))


@dataclass(frozen=True)
class Live:
    """A value read off the swarm when the payload is sent, not when it is drawn (a tick near the
    simulator's, a process's real pid or session id), so that what hypothesis draws does not depend
    on the swarm's state and a failure replays and shrinks."""

    what: str  # tick | pid | zid
    arg: Any = None  # tick: the offset; pid, zid: the process's name


def _pack(obj: Any, target: Target) -> bytes:
    """``obj`` as it goes on the wire, with its live values filled in."""
    if isinstance(obj, bytes):
        return obj
    try:
        return msgpack.packb(_resolve(obj, target), use_bin_type=True)
    except (OverflowError, TypeError, ValueError):
        return b"\xc1"  # never valid msgpack


def _resolve(obj: Any, target: Target) -> Any:
    if isinstance(obj, Live):
        if obj.what == "tick":
            return target.tick + obj.arg
        return (target.pids if obj.what == "pid" else target.zids).get(obj.arg, 1 if obj.what == "pid" else "")
    if isinstance(obj, dict):
        return {k: _resolve(v, target) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_resolve(v, target) for v in obj]
    return obj


class Target:
    """The swarm under attack, seen through one client session: its processes, and the session ids
    their heartbeats carry (copied off the bus, as an attacker would)."""

    def __init__(self, client: Client):
        self.client = client
        self.endpoint, self.swarm = client.connect, client.swarm
        swarm = self.swarm
        self.session = self.client.session
        status = self.status()
        self.arm, self.body = load_robot(status["arm"])
        self.names = [a["name"] for a in status["agents"]]
        self.pids: dict[str, int] = {}
        self.zids: dict[str, str] = {}
        self.tick = int(status["tick"])
        self._listen = self.session.declare_subscriber(keys.status(swarm), self._heard)
        self.baseline = identity(status)
        self.rng = np.random.default_rng(0)

    def _heard(self, sample: Any) -> None:
        try:
            st_ = decode(Status, sample.payload.to_bytes())
        except ValueError:
            return
        if st_.zid and st_.name in self.names:
            self.pids[st_.name], self.zids[st_.name] = st_.pid, st_.zid
            if st_.name == "simulator":
                self.tick = st_.tick

    def call(self, verb: str, timeout: float = STATUS_S, **args: Any) -> dict:
        return self.client.call(verb, args, timeout=timeout)

    def status(self) -> dict:
        return self.call("status")

    def key(self, rest: str) -> str:
        return f"{keys.root(self.swarm)}/{rest}"

    def close(self) -> None:
        self._listen.undeclare()
        self.client.close()

    def fresh_goal(self, status: dict) -> list[float]:
        """A goal the arm reaches without its base, inside its workspace (within INTERIOR of the reach: the
        edge is where MSMA is slow, issue 18's matter, not this machine's): the end effector of a posture near
        the present one (a fixed arm), or near its home posture where the platform stands (a mobile arm,
        whose present posture would drift round by round to the awkward reaches of a tall arm)."""
        arm = self.arm
        base = None if self.body is None else np.array(status["base"], dtype=float)
        q = np.array(status["q"], dtype=float) if base is None else self.body.home()[0]
        foot = np.zeros(arm.dim) if base is None else self.body.points(q, base)[0]
        spread = NEAR_RAD
        while True:
            near = arm.clip(q + self.rng.uniform(-spread, spread, arm.n) * _moving(arm))
            goal = arm.fk(near) if base is None else self.body.fk(near, base)
            if np.linalg.norm(goal - foot) <= INTERIOR * arm.reach():
                return [float(v) for v in goal]
            spread = min(math.pi, spread * 1.5)


def identity(status: dict) -> dict[str, tuple]:
    """Who runs the swarm: every managed process's pid and restart count, and the supervisor's pid."""
    procs = {a["name"]: (a["pid"], a["restarts"]) for a in status["agents"] if a.get("managed", True)}
    return procs | {"supervisor": (status["supervisor"]["pid"], 0)}


def _moving(arm) -> np.ndarray:
    """1 for the joints that place the end effector, 0 for those that hold (a wrist)."""
    out = np.zeros(arm.n)
    out[list(arm.positions())] = 1.0
    return out


class HostileSwarm(RuleBasedStateMachine):
    """Rules: hostile actions on ``target``; invariant: the swarm is intact and still works."""

    target: Target
    rounds = 0  # invariant checks passed, over every example run against this target
    failures: list[str]  # what broke, as first seen (a replay on a swarm taken down sees something else)

    @classmethod
    def against(cls, target: Target) -> type[HostileSwarm]:
        return type(cls.__name__, (cls,), {"target": target, "rounds": 0, "failures": []})

    # --- what may be sent ----------------------------------------------------------------------------------------

    def _ticks(self) -> st.SearchStrategy[int]:
        now = self.target.tick
        return st.one_of(
            ints, st.integers(-3, 3).map(lambda d: now + d), st.integers(-5000, 5000).map(lambda d: now + d)
        )

    def _name(self) -> st.SearchStrategy[str]:
        return st.one_of(st.sampled_from(self.target.names), st.sampled_from(["base", "x", "joint0", "joint99"]))

    def _message(self, family: str, name: str) -> st.SearchStrategy[bytes]:
        if family == "status":
            return _payload(self._forged_status(name))
        ticks = self._ticks()
        shapes = {
            "goal": lambda: _shaped(p=vectors, seq=ints, since=ints, follow=st.booleans(), quat=vectors),
            "cmd": lambda: _shaped(dq=finite, tick=ticks, round=ints, final=st.booleans(), vw=vectors),
            "fault": lambda: _shaped(
                kind=st.sampled_from([*FAULT_KINDS, "LOCKED", ""]), q=st.none() | finite, amp=finite
            ),  # fmt: skip
            "state": lambda: _shaped(
                tick=ticks,
                t=finite,
                q=vectors,
                ee=vectors,
                seq=ints,
                goal=vectors,
                since=ints,
                base=vectors,
                vw=vectors,
                quat=vectors,
                goal_quat=vectors,
                clearance=st.none() | finite,
                collisions=ints,
                belt=vectors,
            ),  # fmt: skip
            "pose/ee": lambda: _shaped(p=vectors, tick=ticks, t=finite, seq=ints, goal=vectors, quat=vectors,
                                       goal_quat=vectors, clearance=st.none() | finite),  # fmt: skip
            "pose/base": lambda: _shaped(p=vectors, tick=ticks, t=finite),
            "sense/belt": lambda: _shaped(ranges=vectors, tick=ticks, t=finite, max_m=finite),
            "blackboard": lambda: _shaped(q=finite, tick=ticks, t=finite, seq=ints),
        }
        return _payload(shapes[family]())

    def _forged_status(self, name: str) -> st.SearchStrategy[dict]:
        """A heartbeat in ``name``'s name, often with its real pid and session id."""
        telemetry = st.dictionaries(
            st.sampled_from(["q", "ee", "goal", "goal_seq", "base", "distance", "rate_hz", "beyond_reach_m", "dq",
                             "step", "mode", "faults", "collisions", "clearance_m", "min_clearance_m", "x" * 200]),
            st.one_of(vectors, finite, ints, st.text(max_size=300), st.none(), st.booleans()), max_size=12,
        )  # fmt: skip
        pid = st.one_of(st.just(Live("pid", name)), ints)
        zid = st.one_of(st.just(Live("zid", name)), st.text(max_size=40))
        return st.fixed_dictionaries(
            {"v": st.just(VERSION), "name": st.just(name), "role": st.sampled_from(["agent", "simulator", "supervisor"]),
             "pid": pid, "tick": self._ticks(), "t": finite, "state": st.sampled_from(["running", "stopped", "x"]),
             "info": telemetry, "zid": zid},
            optional={"dropped": ints},
        )  # fmt: skip

    def _key(self, data: st.DataObject) -> tuple[str, str, str]:
        family = data.draw(st.sampled_from(["goal", "cmd", "fault", "state", "pose/ee", "pose/base", "sense/belt",
                                            "blackboard", "status"]), label="family")  # fmt: skip
        name = data.draw(self._name(), label="name")
        single = family in ("goal", "state", "pose/ee", "pose/base", "sense/belt")
        return family, name, self.target.key(family if single else f"{family}/{name}")

    # --- the rules -------------------------------------------------------------------------------------------------

    @rule(data=st.data())
    def put(self, data: st.DataObject) -> None:
        family, name, key = self._key(data)
        self.target.session.put(key, _pack(data.draw(self._message(family, name), label="payload"), self.target))

    @rule(data=st.data(), count=st.integers(200, 3000))
    def flood(self, data: st.DataObject, count: int) -> None:
        family, name, key = self._key(data)
        drawn = data.draw(st.lists(self._message(family, name), min_size=1, max_size=4), label="payloads")
        payloads = [_pack(p, self.target) for p in drawn]
        put = self.target.session.put
        for i in range(count):
            put(key, payloads[i % len(payloads)])

    @rule(data=st.data())
    def forge_heartbeat(self, data: st.DataObject) -> None:
        name = data.draw(st.sampled_from(self.target.names), label="name")
        forged = data.draw(self._forged_status(name), label="status")
        self.target.session.put(self.target.key(f"status/{name}"), _pack(forged, self.target))

    @rule(data=st.data(), hold=st.floats(0.0, 0.3))
    def token(self, data: st.DataObject, hold: float) -> None:
        """A liveliness token in another's name, come and gone."""
        key = self.target.key(f"alive/{data.draw(self._name(), label='name')}")
        token = self.target.session.liveliness().declare_token(key)
        time.sleep(hold)
        token.undeclare()

    @rule(data=st.data())
    def query(self, data: st.DataObject) -> None:
        t = self.target
        verb = data.draw(st.sampled_from(keys.VERBS), label="verb")
        selector = data.draw(st.sampled_from([
            keys.control(t.swarm, verb), "arph/**", f"{keys.root(t.swarm)}/**", f"{keys.root(t.swarm)}/control/*",
            "arph/*/control/*", f"arph/*/control/{verb}", keys.goal(t.swarm),
        ]), label="selector")  # fmt: skip
        args = st.dictionaries(
            st.sampled_from(["p", "joint", "kind", "deg", "amp_deg", "agent", "follow", "x"]),
            st.one_of(vectors, finite, ints, self._name(), st.sampled_from(FAULT_KINDS), junk), max_size=5,
        )  # fmt: skip
        request = st.fixed_dictionaries({"v": st.just(VERSION), "args": args})
        drawn = data.draw(st.one_of(st.none(), _payload(request)), label="payload")
        payload = None if drawn is None else _pack(drawn, t)
        if _legitimate_and_disruptive(verb, selector, payload, t):
            return
        replies = list(t.session.get(selector, payload=payload, timeout=QUERY_S))
        if selector == keys.control(t.swarm, verb):  # its own key: exactly one well-formed reply
            answers = [r.ok for r in replies if r.ok is not None]
            if len(answers) != 1:
                self.failures.append(f"{verb} on its own key: {len(answers)} replies instead of one")
                raise AssertionError(self.failures[-1])
            decode(Reply, answers[0].payload.to_bytes())

    # --- what must hold after every step -----------------------------------------------------------------------

    @invariant()
    def intact_and_working(self) -> None:
        try:
            self._intact_and_working()
        except Exception as exc:
            self.failures.append(f"after {self.rounds} rounds: {type(exc).__name__}: {exc}")
            raise

    def _intact_and_working(self) -> None:
        t = self.target
        started = time.monotonic()
        status = t.status()
        assert time.monotonic() - started < STATUS_S, "status answered too late"
        assert identity(status) == t.baseline, f"a process restarted: {identity(status)} != {t.baseline}"
        assert not status.get("alarms"), status["alarms"]
        for joint in t.arm.joints:
            t.call("repair", joint=joint)
        goal = t.fresh_goal(status)
        t.call("goal", p=goal)
        reach(t, goal)
        type(self).rounds += 1


def reach(t: Target, goal: list[float], timeout: float = GOAL_S, tolerance: float = 1e-3) -> dict:
    """The status once ``goal`` is in effect and reached; a goal not reached in time is a failure of the round."""
    status: dict = {}

    def reached() -> dict | None:
        status.update(t.status())
        d = status.get("distance")
        return status if status.get("goal") is not None and np.allclose(status["goal"], goal) and d is not None and d < tolerance else None  # fmt: skip

    try:
        return wait_for(reached, timeout, f"fresh goal {goal}", period=0.01)
    except TimeoutError:
        raise AssertionError(f"fresh goal {goal} not reached in {timeout:g} s: distance {status.get('distance')}") from None


def _legitimate_and_disruptive(verb: str, selector: str, payload: bytes | None, t: Target) -> bool:
    """A query that would run an operator's process-changing verb for real: not hostile input, not sent."""
    if verb not in DANGEROUS or selector != keys.control(t.swarm, verb) or payload is None:
        return False
    try:
        args = decode(Request, payload).args
    except ValueError:
        return False  # refused by the codec: hostile, send it
    return verb == "down" or str(args.get("agent", "")) in t.names


def soak(target: Target, seconds: float, steps: int = 20, machine: type[HostileSwarm] | None = None) -> dict:
    """Run the machine against ``target`` for ``seconds`` (examples of up to ``steps`` rounds each, fresh
    random ones every time); stop at the first failure, which the report holds as first seen."""
    from hypothesis import HealthCheck, Phase, settings
    from hypothesis.stateful import run_state_machine_as_test

    machine = machine or HostileSwarm.against(target)
    config = settings(max_examples=2, stateful_step_count=steps, deadline=None, database=None,
                      suppress_health_check=list(HealthCheck), phases=(Phase.generate,))  # fmt: skip
    started, batches = time.monotonic(), 0
    while time.monotonic() - started < seconds and not machine.failures:
        batches += 1
        try:
            run_state_machine_as_test(machine, settings=config)
        except Exception as exc:  # the failure, as hypothesis reports it (its replay may differ: see failures)
            if not machine.failures:
                machine.failures.append(f"{type(exc).__name__}: {' '.join(str(exc).split())[:300]}")
    status = target.status()
    return {
        "seconds": round(time.monotonic() - started, 1), "rounds": machine.rounds, "examples": 2 * batches,
        "failures": list(machine.failures), "restarts": {a["name"]: a["restarts"] for a in status["agents"]},
        "same_processes": identity(status) == target.baseline,
    }  # fmt: skip
