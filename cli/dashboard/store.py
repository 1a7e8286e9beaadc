"""What a dashboard knows of a swarm: bus samples and ``control/status`` replies, kept under a lock by a
background thread (``DashStore``), and the plain data a render takes (``Snapshot``).  Only the store
touches zenoh or the clock, so the picture is a function of a snapshot and a size, tested without a bus;
a message flood costs a lock and a counter, never a redraw.
"""

from __future__ import annotations

import contextlib
import math
import threading
import time
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from arph.bus import keys
from arph.bus.client import SwarmError, call
from arph.bus.messages import (
    BasePose,
    Belt,
    Blackboard,
    DropCounter,
    EePose,
    Fault,
    Goal,
    Message,
    Status,
    decode_or_drop,
)
from arph.bus.session import config, open_session
from arph.sim import pose
from arph.sim.scene import Scene, SceneError, load_scene

STATUS_PERIOD_S = 0.5  # how often the store asks the supervisor for pids, states, restarts, faults


HISTORY = 120  # distance samples kept for the sparkline ...


HISTORY_PERIOD_S = 0.1  # ... one every 0.1 s: twelve seconds of approach


FRESH_S = 1.0  # the bus is fresher than the status reply, unless it has been silent this long


STALE_S = 3.0  # no status reply for this long: the swarm is gone, show "waiting" again


CLOSE_S = 2.0  # at most this long for the callbacks' threads to end once the session is closed


FAMILIES = ("blackboard", "pose/ee", "status", "goal", "fault", "pose/base", "sense")
ROOM = ("collisions", "clearance_m", "base_clearance_m", "min_clearance_m")  # the simulator's telemetry of the room


@dataclass(frozen=True)
class AgentRow:
    name: str
    role: str = "agent"
    pid: int | None = None
    state: str = "?"
    restarts: int = 0
    direction: int | None = None  # sign of the last step: +1, -1, 0
    step: float | None = None  # rad
    heartbeat_age: float | None = None  # s


@dataclass(frozen=True)
class Snapshot:
    endpoint: str
    swarm: str
    arm: str | None = None  # None: no swarm answering (yet)
    mode: str = ""
    clock: str = ""
    tick: int | None = None
    rate_hz: float | None = None
    goal: tuple[float, ...] | None = None
    ee: tuple[float, ...] | None = None
    distance: float | None = None  # m
    angle_deg: float | None = None  # a pose goal's orientation error
    history: tuple[float, ...] = ()  # m, oldest first
    joints: tuple[str, ...] = ()
    q: tuple[float | None, ...] = ()  # rad, one per joint
    faults: dict[str, tuple[str, float | None]] = field(default_factory=dict)  # joint -> (kind, locked angle)
    agents: tuple[AgentRow, ...] = ()
    rates: dict[str, float] = field(default_factory=dict)  # bus messages per second per key family
    dropped: dict[str, int] = field(default_factory=dict)  # per process, plus "dash" (this dashboard)
    base: tuple[float, ...] | None = None  # x, y, heading of a mobile base
    status_age: float | None = None  # s since the last status reply
    error: str = ""  # why the last status call failed
    alarms: tuple[str, ...] = ()  # what the supervisor cannot mend alone (a process that gave up)
    room: dict[str, float] = field(default_factory=dict)  # ``ROOM`` of the simulator's telemetry, where known
    belt: tuple[float, ...] = ()  # the ultrasonic belt's ranges (m), sensor by sensor from the right ...
    belt_max: float = 3.0  # ... and its range with no echo
    obstacles: tuple[tuple[tuple[float, float], ...], ...] = ()  # the scene's shapes seen from above: closed outlines


def _floats(value: Any) -> tuple[float, ...] | None:
    """A tuple of finite floats, or None for anything else (a reply is data from another process)."""
    if not isinstance(value, list | tuple) or not value:
        return None
    try:
        out = tuple(float(v) for v in value)
    except (TypeError, ValueError):
        return None
    return out if all(math.isfinite(v) for v in out) else None


def _number(value: Any) -> float | None:
    return float(value) if isinstance(value, int | float) and not isinstance(value, bool) else None


def _items(value: Any) -> list:
    """A reply's list, or nothing when it holds something else."""
    return list(value) if isinstance(value, list | tuple) else []


def _map(value: Any) -> dict:
    return value if isinstance(value, dict) else {}


def family(key: str, root: str) -> str:
    """The key family a sample counts under: ``status/joint3`` -> ``status``, ``pose/ee`` stays ``pose/ee``."""
    rel = key[len(root) + 1 :] if key.startswith(root + "/") else key
    head = rel.split("/", 1)[0]
    return rel if head == "pose" else head


class DashStore:
    """What a dashboard knows of a swarm, kept current from the bus and from ``control/status``.

    Bus samples and status replies only update fields under a lock; ``snapshot()`` derives the rest
    (rates, ages, distance) at one instant, so the render needs no clock.
    """

    def __init__(
        self,
        endpoint: str,
        swarm: str,
        period: float = STATUS_PERIOD_S,
        security: dict | None = None,
        clock: Callable[[], float] = time.monotonic,
        scene: Scene | None = None,
    ):
        self.endpoint, self.swarm, self.period, self.clock = endpoint, keys.check_name(swarm), period, clock
        self.security = dict(security or {})  # user / password / tls_ca, passed to the session and the status call
        self.drops = DropCounter()
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self.answered = threading.Event()  # set at the first status reply
        self._thread: threading.Thread | None = None
        self._session: Any = None
        self._subscribers: list[Any] = []  # kept referenced: a dropped subscriber may be undeclared
        self._callback_threads: list[threading.Thread] = []  # zenoh's, for the subscribers' callbacks: see close
        self._since: float | None = None  # when the subscriptions started (rates over a shorter window until 1 s)
        self._arrivals: dict[str, deque[float]] = {f: deque() for f in FAMILIES}
        self._status: dict[str, tuple[Status, float]] = {}
        self._q: dict[str, tuple[float, float]] = {}  # joint -> (rad, when)
        self._ee: tuple[tuple[float, ...], int, float] | None = None  # (p, tick, when)
        self._angle: tuple[float | None, float] = (None, -math.inf)  # (a pose goal's orientation error, when)
        self._ticks: deque[tuple[float, int]] = deque()
        self._goal: tuple[float, ...] | None = None
        self._goal_at = -math.inf
        self._faults: dict[str, tuple[str, float | None]] = {}
        self._base: tuple[float, ...] | None = None
        self._history: deque[float] = deque(maxlen=HISTORY)
        self._history_at = -math.inf
        self._reply: dict | None = None
        self._reply_at = -math.inf
        self._error = ""
        self._belt: tuple[tuple[float, ...], float, float] | None = None  # (ranges, max_m, when)
        self._scene = scene  # given (``arph dash --scene``), else the swarm's once it says which
        self._scene_asked = scene is not None
        self._obstacles = outlines(scene) if scene is not None else ()

    def __enter__(self) -> DashStore:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # --- lifecycle -----------------------------------------------------------------------------------------------

    def connect(self) -> bool:
        """Open the session and subscribe, once; False (retry later) while no router answers."""
        if self._session is not None:
            return True
        try:
            session = open_session(config("client", connect=[self.endpoint], **self.security))
        except Exception as exc:
            self._error = str(exc).split("!")[0]
            return False
        self._session, self._since = session, self.clock()
        before = set(threading.enumerate())
        s = self.swarm
        self._subscribe(keys.status(s), Status, self._on_status)
        self._subscribe(keys.ee(s), EePose, self._on_ee)
        self._subscribe(keys.blackboard(s), Blackboard, self._on_board)
        self._subscribe(keys.goal(s), Goal, self._on_goal)
        self._subscribe(keys.base_pose(s), BasePose, self._on_base)
        self._subscribe(keys.fault(s), Fault, self._on_fault)
        self._subscribe(keys.belt(s), Belt, self._on_belt)
        self._callback_threads = [t for t in threading.enumerate() if t not in before]
        return True

    def start(self) -> None:
        """Connect and poll ``status`` in a background thread until ``close``."""
        self._thread = threading.Thread(target=self._run, name="dash-store", daemon=True)
        self._thread.start()

    def close(self) -> None:
        """Stop polling, close the session, and wait for the threads of its callbacks to end.

        zenoh runs each subscriber's callback on a Python thread of its own, a daemon when the
        subscribing thread is one (this store's).  Closing the session ends them, but not at once,
        and the interpreter does not wait for daemons: one that wakes while it finalizes dies inside
        zenoh's Rust frames, which aborts the process (SIGABRT, "FATAL: exception not rethrown",
        seen on a dashboard's q / Ctrl-C)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(2 * self.period + 2.0)  # a status call in flight times out in 1.5 s
        if self._session is not None:
            with contextlib.suppress(Exception):
                self._session.close()
            deadline = time.monotonic() + CLOSE_S
            for thread in self._callback_threads:
                thread.join(max(0.0, deadline - time.monotonic()))
            self._session, self._subscribers, self._callback_threads = None, [], []

    def _run(self) -> None:
        due = time.monotonic()
        while not self._stop.is_set():
            self.connect()
            self.poll()
            due = max(due + self.period, time.monotonic())
            self._stop.wait(due - time.monotonic())

    # --- inputs ----------------------------------------------------------------------------------------------------

    def poll(self) -> bool:
        """Ask the supervisor for ``status`` once; True if it answered."""
        try:
            data = call("status", {}, self.endpoint, self.swarm, **self.security)
        except (SwarmError, ValueError) as exc:
            with self._lock:
                self._error = str(exc)
            return False
        now = self.clock()
        with self._lock:
            self._reply, self._reply_at, self._error = data, now, ""
            self.answered.set()
            faults = data.get("faults")
            if isinstance(faults, dict):
                self._faults = {
                    str(j): (str(f.get("kind", "?")), _number(f.get("q")))
                    for j, f in faults.items()
                    if isinstance(f, dict)
                }
            if now - self._goal_at > FRESH_S:  # no goal put seen lately: the simulator's goal is the truth
                self._goal = _floats(data.get("goal"))
            if self._ee is None or now - self._ee[2] > FRESH_S:
                self._sample_distance(_number(data.get("distance")), now)
            scene = data.get("scene")
        if not self._scene_asked and isinstance(scene, str):
            self._scene_asked = True  # once: the swarm's scene does not change while it runs
            with contextlib.suppress(SceneError):
                obstacles = outlines(load_scene(scene))
                with self._lock:
                    self._obstacles = obstacles
        return True

    def _subscribe(self, key: str, cls: type[Message], handler: Callable[[Any, str, float], None]) -> None:
        root = keys.root(self.swarm)

        def on_sample(sample: Any) -> None:
            key = str(sample.key_expr)
            msg = decode_or_drop(cls, sample.payload.to_bytes(), self.drops, key)
            now = self.clock()
            with self._lock:
                arrivals = self._arrivals.setdefault(family(key, root), deque())
                arrivals.append(now)
                while arrivals[0] < now - 1.0:
                    arrivals.popleft()
                if msg is not None:
                    handler(msg, key, now)

        self._subscribers.append(self._session.declare_subscriber(key, on_sample))

    def _on_status(self, msg: Status, key: str, now: float) -> None:
        self._status[msg.name] = (msg, now)

    def _on_board(self, msg: Blackboard, key: str, now: float) -> None:
        self._q[keys.last(key)] = (msg.q, now)

    def _on_ee(self, msg: EePose, key: str, now: float) -> None:
        self._ee = (msg.p, msg.tick, now)
        self._angle = _angle(msg.quat, msg.goal_quat), now
        self._ticks.append((now, msg.tick))
        while self._ticks[0][0] < now - 1.0:
            self._ticks.popleft()
        self._sample_distance(_distance(self._goal, msg.p), now)

    def _on_goal(self, msg: Goal, key: str, now: float) -> None:
        self._goal, self._goal_at = msg.p, now

    def _on_base(self, msg: BasePose, key: str, now: float) -> None:
        self._base = msg.p

    def _on_belt(self, msg: Belt, key: str, now: float) -> None:
        self._belt = (msg.ranges, msg.max_m, now)

    def _on_fault(self, msg: Fault, key: str, now: float) -> None:
        if msg.kind == "none":
            self._faults.pop(keys.last(key), None)
        else:
            self._faults[keys.last(key)] = (msg.kind, msg.q)

    def _sample_distance(self, d: float | None, now: float) -> None:
        if d is not None and now - self._history_at >= HISTORY_PERIOD_S:
            self._history.append(d)
            self._history_at = now

    # --- output ----------------------------------------------------------------------------------------------------

    def snapshot(self) -> Snapshot:
        """Everything known right now, as plain data (ages and rates computed here, at one instant)."""
        now = self.clock()
        with self._lock:
            reply = self._reply if now - self._reply_at < STALE_S else None
            dropped = {"dash": self.drops.total}
            if reply is None:
                return Snapshot(self.endpoint, self.swarm, error=self._error, dropped=dropped)
            joints = tuple(str(j) for j in _items(reply.get("joints")))
            reply_q = _floats(reply.get("q")) or ()
            q = tuple(self._joint(j, reply_q[i] if i < len(reply_q) else None, now) for i, j in enumerate(joints))
            bus_ee = self._ee is not None and now - self._ee[2] < FRESH_S
            ee = self._ee[0] if bus_ee else _floats(reply.get("ee"))
            tick = self._ee[1] if bus_ee else reply.get("tick")
            window = min(1.0, now - (self._since or now)) or 1.0
            rates = {f: sum(1 for t in self._arrivals.get(f, ()) if t >= now - 1.0) / window for f in FAMILIES}
            if isinstance(reply.get("dropped"), dict):
                dropped = {str(k): int(v) for k, v in reply["dropped"].items() if isinstance(v, int)} | dropped
            angle = self._angle[0] if now - self._angle[1] < FRESH_S else _number(reply.get("angle_deg"))
            return Snapshot(
                endpoint=self.endpoint, swarm=self.swarm, arm=str(reply.get("arm", "?")), angle_deg=angle,
                mode=str(reply.get("mode", "")), clock=str(reply.get("clock", "")),
                tick=tick if isinstance(tick, int) else None,
                rate_hz=_number(reply.get("rate_hz")) or self._measured_rate(),
                goal=self._goal, ee=ee, distance=_distance(self._goal, ee), history=tuple(self._history),
                joints=joints, q=q, faults=dict(self._faults), agents=self._agents(reply, now), rates=rates,
                dropped=dropped, base=self._base, status_age=now - self._reply_at, error=self._error,
                alarms=tuple(a for a in _items(reply.get("alarms")) if isinstance(a, str)),
                room=self._room(reply), obstacles=self._obstacles,
                **({} if self._belt is None or now - self._belt[2] > FRESH_S
                   else {"belt": self._belt[0], "belt_max": self._belt[1]}),
            )  # fmt: skip

    def _room(self, reply: dict) -> dict[str, float]:
        """The simulator's telemetry of the room: its heartbeat on the bus, else the status reply's copy."""
        seen = self._status.get("simulator")
        info = seen[0].info if seen is not None else next(
            (_map(a.get("info")) for a in _items(reply.get("agents")) if isinstance(a, dict)
             and a.get("name") == "simulator"), {})  # fmt: skip
        return {k: float(v) for k in ROOM if (v := _number(info.get(k))) is not None}

    def _joint(self, name: str, replied: float | None, now: float) -> float | None:
        """A joint's value: its blackboard if heard within FRESH_S, else what the status reply said."""
        value, at = self._q.get(name, (None, -math.inf))
        return value if now - at < FRESH_S else replied

    def _agents(self, reply: dict, now: float) -> tuple[AgentRow, ...]:
        """The supervisor's view (pid, state, restarts) with the bus's fresher heartbeats and telemetry."""
        rows = []
        for a in _items(reply.get("agents")):
            if not isinstance(a, dict):
                continue
            name, pid = str(a.get("name", "?")), a.get("pid")
            info = dict(_map(a.get("info")))
            age = _number(a.get("heartbeat_age_s"))
            age = None if age is None else age + now - self._reply_at
            seen = self._status.get(name)
            if seen is not None and seen[0].pid == pid:
                info |= seen[0].info
                age = now - seen[1]
            direction = _number(info.get("direction"))
            step = _number(info.get("step"))
            if step is None and _number(info.get("dq")) is not None:
                step = abs(info["dq"])
            rows.append(
                AgentRow(
                    name=name,
                    role=str(a.get("role", "agent")),
                    pid=pid if isinstance(pid, int) else None,
                    state=str(a.get("state", "?")),
                    restarts=int(_number(a.get("restarts")) or 0),
                    direction=None if direction is None else int(np.sign(direction)),
                    step=step,
                    heartbeat_age=age,
                )
            )
        return tuple(rows)

    def _measured_rate(self) -> float | None:
        if len(self._ticks) < 2 or self._ticks[-1][0] - self._ticks[0][0] < 0.2:
            return None
        (t0, k0), (t1, k1) = self._ticks[0], self._ticks[-1]
        return (k1 - k0) / (t1 - t0)


def outlines(scene: Scene, segments: int = 24) -> tuple[tuple[tuple[float, float], ...], ...]:
    """Each shape of ``scene`` seen from above (``Shape.outline``), as plain floats."""
    return tuple(tuple((float(x), float(y)) for x, y in s.outline(segments)) for s in scene.shapes)


def _angle(quat: Sequence[float], goal_quat: Sequence[float]) -> float | None:
    """The orientation error (degrees) of a pose goal, None for a position goal."""
    if len(quat) != 4 or len(goal_quat) != 4:
        return None
    return math.degrees(float(pose.angle_of(np.dot(quat, goal_quat))))


def _distance(goal: Sequence[float] | None, ee: Sequence[float] | None) -> float | None:
    if goal is None or ee is None or len(goal) != len(ee):
        return None
    return math.dist(ee, goal)  # a far point is inf, not a numpy overflow warning on the dashboard's screen
