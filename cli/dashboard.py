"""``arph dash``: a live terminal view of any running swarm, attached from outside it.

bus subscriber -> snapshot store -> pure render -> rich Live redrawn at a fixed rate. Only the store
touches zenoh or the clock, so the picture is a function of a ``Snapshot`` and a size and is tested
without a bus; a message flood costs a lock and a counter, never a redraw. Any number of dashboards
can watch one swarm: each is just another zenoh client that subscribes and asks ``control/status``.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import math
import os
import select
import signal
import sys
import threading
import time
from collections import deque
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from typing import Annotated, Any

import numpy as np
import typer
from rich.align import Align
from rich.console import Console, Group, RenderableType
from rich.layout import Layout
from rich.live import Live
from rich.panel import Panel
from rich.table import Table
from rich.text import Text

from arph.bus import keys
from arph.bus.client import SwarmError, call
from arph.bus.messages import BasePose, Blackboard, DropCounter, EePose, Fault, Goal, Message, Status, decode_or_drop
from arph.bus.session import DEFAULT_ENDPOINT, config, open_session
from arph.cli.errors import fail
from arph.cli.topview import TopView
from arph.sim.arm import Arm, ArmError
from arph.sim.robots import load_arm

STATUS_PERIOD_S = 0.5  # how often the store asks the supervisor for pids, states, restarts, faults
HISTORY = 120  # distance samples kept for the sparkline ...
HISTORY_PERIOD_S = 0.1  # ... one every 0.1 s: twelve seconds of approach
FRESH_S = 1.0  # the bus is fresher than the status reply, unless it has been silent this long
STALE_S = 3.0  # no status reply for this long: the swarm is gone, show "waiting" again
ONCE_SETTLE_S = 0.5  # --once: bus traffic to gather after the first reply (rates, joints, heartbeats)
CLOSE_S = 2.0  # at most this long for the callbacks' threads to end once the session is closed
FAMILIES = ("blackboard", "pose/ee", "status", "goal", "fault", "pose/base")
SPARKS = "▁▂▃▄▅▆▇█"
MIN_LEFT = 64  # columns the agents table needs; the top view gets the rest ...
MIN_TOP_VIEW = 16  # ... if that is at least this many
STATE_STYLE = {"running": "green", "frozen": "cyan", "dead": "red", "restarting": "yellow"}
FAULT_STYLE = {"locked": "bold red", "noisy": "bold yellow", "encoder": "bold magenta"}


# --- the snapshot: plain data, everything the render needs -----------------------------------------------------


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


# --- the store: bus subscriber plus status poller --------------------------------------------------------------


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
        self._ticks.append((now, msg.tick))
        while self._ticks[0][0] < now - 1.0:
            self._ticks.popleft()
        self._sample_distance(_distance(self._goal, msg.p), now)

    def _on_goal(self, msg: Goal, key: str, now: float) -> None:
        self._goal, self._goal_at = msg.p, now

    def _on_base(self, msg: BasePose, key: str, now: float) -> None:
        self._base = msg.p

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
            return Snapshot(
                endpoint=self.endpoint, swarm=self.swarm, arm=str(reply.get("arm", "?")),
                mode=str(reply.get("mode", "")), clock=str(reply.get("clock", "")),
                tick=tick if isinstance(tick, int) else None,
                rate_hz=_number(reply.get("rate_hz")) or self._measured_rate(),
                goal=self._goal, ee=ee, distance=_distance(self._goal, ee), history=tuple(self._history),
                joints=joints, q=q, faults=dict(self._faults), agents=self._agents(reply, now), rates=rates,
                dropped=dropped, base=self._base, status_age=now - self._reply_at, error=self._error,
                alarms=tuple(a for a in _items(reply.get("alarms")) if isinstance(a, str)),
            )  # fmt: skip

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


def _distance(goal: Sequence[float] | None, ee: Sequence[float] | None) -> float | None:
    if goal is None or ee is None or len(goal) != len(ee):
        return None
    return float(np.linalg.norm(np.subtract(ee, goal)))


# --- the pure render -----------------------------------------------------------------------------------------


@functools.lru_cache(maxsize=8)
def _model(name: str) -> tuple[Arm | None, Any]:
    """(arm, mobile base model or None) for limits and the top view; (None, None) if this machine does not know it."""
    try:
        return load_arm(name), None
    except ArmError:
        pass  # perhaps a mobile manipulator
    except (OSError, KeyError, ValueError):
        return None, None
    try:
        from arph.sim.robots import load_mobile

        mobile = load_mobile(name)
        return mobile.arm, mobile
    except Exception:
        return None, None


def _arm(name: str | None) -> Arm | None:
    return _model(name)[0] if name else None


def _finite(value: Any) -> float | None:
    """A real finite number as a float, else None: what the render can draw."""
    if isinstance(value, bool) or not isinstance(value, int | float | np.number):
        return None
    out = float(value)
    return out if math.isfinite(out) else None


def _point(value: Any, sizes: tuple[int, ...] = (2, 3)) -> tuple[float, ...] | None:
    """A point of finite coordinates of one of ``sizes``, else None."""
    if not isinstance(value, tuple | list) or len(value) not in sizes:
        return None
    out = tuple(_finite(v) for v in value)
    return None if None in out else out


def sane(s: Snapshot) -> Snapshot:
    """``s`` with every value the render cannot draw (NaN, inf, a point of the wrong size) made unknown:
    the render is total, whatever a swarm, a forged message or a bug put in a snapshot."""
    agents = tuple(
        dataclasses.replace(
            a, name=str(a.name), role=str(a.role), state=str(a.state),
            pid=a.pid if isinstance(a.pid, int) and not isinstance(a.pid, bool) else None,
            restarts=a.restarts if isinstance(a.restarts, int) and not isinstance(a.restarts, bool) else 0,
            direction=a.direction if a.direction in (-1, 0, 1) else None,
            step=_finite(a.step), heartbeat_age=_finite(a.heartbeat_age),
        )
        for a in s.agents
    )  # fmt: skip
    faults = {str(j): (str(f[0]), _finite(f[1])) for j, f in s.faults.items() if isinstance(f, tuple) and len(f) == 2}
    return dataclasses.replace(
        s, tick=s.tick if isinstance(s.tick, int) and not isinstance(s.tick, bool) else None,
        rate_hz=_finite(s.rate_hz), goal=_point(s.goal), ee=_point(s.ee), distance=_finite(s.distance),
        history=tuple(v for v in map(_finite, s.history) if v is not None), joints=tuple(map(str, s.joints)),
        q=tuple(map(_finite, s.q)), faults=faults, agents=agents,
        rates={str(k): v for k, v in s.rates.items() if _finite(v) is not None},
        dropped={str(k): v for k, v in s.dropped.items() if isinstance(v, int) and not isinstance(v, bool)},
        base=_point(s.base, (3,)), status_age=_finite(s.status_age), alarms=tuple(map(str, s.alarms)),
    )  # fmt: skip


def sparkline(values: Sequence[float], width: int) -> str:
    """The last ``width`` finite values as ▁..█, scaled between their own min and max."""
    values = [v for v in values if math.isfinite(v)][-max(0, width) :] if width > 0 else []
    if not values:
        return ""
    lo, hi = min(values), max(values)
    span = hi - lo
    if not math.isfinite(span) or span <= 0:  # flat, or too wide a range for floats: one level
        return SPARKS[0] * len(values)
    return "".join(SPARKS[min(len(SPARKS) - 1, int((v - lo) / span * len(SPARKS)))] for v in values)


def joint_bar(q: float | None, lower: float, upper: float, width: int, style: str = "cyan") -> Text:
    """A track from the lower to the upper limit, filled from 0 to the angle, a dot at the angle."""
    width = max(3, width)

    def col(a: float) -> int:
        at = (a - lower) / (upper - lower) * (width - 1) if upper > lower else 0.0
        return min(width - 1, max(0, round(at))) if math.isfinite(at) else 0

    cells = ["─"] * width
    styles = ["grey37"] * width
    zero = col(0.0)
    cells[zero] = "┼"
    if q is not None:
        at = col(q)
        for c in range(min(zero, at), max(zero, at) + 1):
            cells[c], styles[c] = "━", style
        cells[at] = "●"
    text = Text(no_wrap=True, overflow="crop")
    for ch, st in zip(cells, styles, strict=True):
        text.append(ch, st)
    return text


def _fmt(p: Sequence[float] | None) -> str:
    return "-" if p is None else "[" + ", ".join(f"{v:+.3f}" if abs(v) < 1e6 else f"{v:+.3g}" for v in p) + "]"


def waiting(snapshot: Snapshot, height: int | None = None) -> Panel:
    text = Text(f"waiting for swarm at {snapshot.endpoint} (swarm {snapshot.swarm})", style="bold", justify="center")
    if snapshot.error:
        text.append(f"\n{snapshot.error}", style="dim")
    return Panel(Align.center(text, vertical="middle"), title="arph dash", height=height)


def _agents_panel(s: Snapshot) -> Panel:
    table = Table(box=None, expand=True, pad_edge=False, collapse_padding=True, header_style="bold")
    for col, justify in (("agent", "left"), ("pid", "right"), ("state", "left"), ("restarts", "right"),
                         ("dir", "center"), ("step", "right"), ("heartbeat", "right")):  # fmt: skip
        table.add_column(col, justify=justify, no_wrap=True)
    for a in s.agents:
        age = "-" if a.heartbeat_age is None else f"{a.heartbeat_age:.2f} s"
        table.add_row(
            a.name, "-" if a.pid is None else str(a.pid), Text(a.state, STATE_STYLE.get(a.state, "")),
            str(a.restarts), {1: "+", -1: "-", 0: "0"}.get(a.direction, ""),
            "" if a.step is None else f"{math.degrees(a.step):.3f}°",
            Text(age, "yellow" if a.heartbeat_age is not None and a.heartbeat_age > 0.5 else ""),
        )  # fmt: skip
    return Panel(table, title="agents", title_align="left")


def _joints_panel(s: Snapshot, width: int) -> Panel:
    arm = _arm(s.arm)
    grid = Table.grid(padding=(0, 1))
    grid.add_column(no_wrap=True)
    grid.add_column(justify="right", no_wrap=True)
    grid.add_column(no_wrap=True)
    grid.add_column(no_wrap=True)
    bar_width = max(8, width - 4 - 7 - 8 - 16 - 3)  # panel frame, name, angle, "locked @ -170.0°", gaps
    for i, name in enumerate(s.joints):
        q = s.q[i] if i < len(s.q) else None
        kind, at = s.faults.get(name, ("none", None))
        style = FAULT_STYLE.get(kind, "")
        fault = "" if kind == "none" else kind + ("" if at is None else f" @ {math.degrees(at):.1f}°")
        value = "-" if q is None else f"{math.degrees(q):+.1f}°"
        if arm is not None and i < arm.n:
            bar = joint_bar(q, float(arm.lower[i]), float(arm.upper[i]), bar_width, "red" if style else "cyan")
        else:
            bar = Text("")
        grid.add_row(Text(name, style or "bold"), value, bar, Text(fault, style))
    return Panel(grid, title="joints", title_align="left")


def _goal_panel(s: Snapshot, width: int) -> Panel:
    d = "-" if s.distance is None else f"{s.distance * 1000:.2f} mm"
    line = Text.assemble(("distance ", "bold"), d, ("   goal ", "bold"), _fmt(s.goal), ("   ee ", "bold"), _fmt(s.ee))
    line.no_wrap, line.overflow = True, "ellipsis"
    spark = Text(sparkline(s.history, width - 4), style="green", no_wrap=True, overflow="crop")
    return Panel(Group(line, spark), title="reach", title_align="left")


def _bus_panel(s: Snapshot) -> Panel:
    rate = "-" if s.rate_hz is None else f"{s.rate_hz:.1f} Hz"
    lines = [Text.assemble(("tick ", "bold"), "-" if s.tick is None else str(s.tick), ("   rate ", "bold"), rate)]
    rates = Text("bus/s", style="bold", no_wrap=True, overflow="ellipsis")
    for fam in FAMILIES[:-1]:  # pose/base is shown with the base, when there is one
        rates.append(f"  {fam} ").append(f"{s.rates.get(fam, 0.0):.0f}", "cyan")
    lines.append(rates)
    swarm_drops = sum(v for k, v in s.dropped.items() if k != "dash")
    drops = Text.assemble(("dropped ", "bold"), f"{swarm_drops} in the swarm, {s.dropped.get('dash', 0)} here")
    noisy = [f"{k} {v}" for k, v in s.dropped.items() if v and k != "dash"]
    if noisy:
        drops.append("  (" + ", ".join(noisy) + ")", "yellow")
    lines.append(drops)
    if s.base is not None:
        x, y, heading = s.base
        pose = f"x {x:+.3f}  y {y:+.3f}  heading {math.degrees(heading):+.1f}°  "
        lines.append(Text.assemble(("base ", "bold"), pose, (f"{s.rates.get('pose/base', 0.0):.0f}", "cyan"), "/s"))
    return Panel(Group(*lines), title="bus", title_align="left")


def _top_panel(s: Snapshot) -> Panel:
    arm, mobile = _model(s.arm) if s.arm else (None, None)
    if arm is None or len(s.q) != arm.n:
        why = f"no model of arm {s.arm!r} here" if arm is None else "no joint values yet"
        return Panel(Text(why, style="dim"), title="top view")
    q = arm.clip(np.array([0.0 if v is None else v for v in s.q]))  # the arm cannot be beyond its limits
    if mobile is None:
        points = arm.points(q)
    else:  # world frame, centred on the arm's foot as the base drives
        points = mobile.points(q, np.array(s.base if s.base is not None else (0.0, 0.0, 0.0)))
    view = TopView(points[:, :2], arm.reach(), s.goal, s.ee)
    legend = Text.assemble(("+", "bold green"), " goal  ", ("■", "bold magenta"), " end effector")
    return Panel(view, title="top view", subtitle=legend)


def _header(s: Snapshot, hint: str) -> Text:
    text = Text.assemble(("arph dash", "bold"), f"  swarm {s.swarm} at {s.endpoint}  ·  {s.arm}  ·  {s.mode}  ·  ")
    text.append(s.clock)
    if s.status_age is not None and s.status_age > 2 * STATUS_PERIOD_S + 0.5:
        text.append(f"  ·  status {s.status_age:.1f} s old", "yellow")
    text.append(f"   {hint}" if hint else "", "dim")
    for alarm in s.alarms:
        text.append(f"\nALARM {alarm}", "bold red")
    return text


def natural_height(snapshot: Snapshot) -> int:
    """Rows the dashboard needs to show every agent and joint (for printing it once)."""
    if snapshot.arm is None:
        return 5
    head = 1 + len(snapshot.alarms)
    return head + (len(snapshot.agents) + 3) + (len(snapshot.joints) + 2) + 4 + (6 if snapshot.base is not None else 5)


def render(snapshot: Snapshot, width: int, height: int, hint: str = "q quits") -> RenderableType:
    """The whole dashboard for one snapshot at one terminal size. Pure: no I/O, no clock.

    ``hint`` is the key help in the header (empty for a one-shot print, where no key does anything).
    """
    snapshot = sane(snapshot)
    if snapshot.arm is None:
        return waiting(snapshot, max(3, height))
    left = max(MIN_LEFT, width * 3 // 5)
    layout = Layout()
    layout.split_column(Layout(_header(snapshot, hint), size=1 + len(snapshot.alarms)), body := Layout())
    if width - left >= MIN_TOP_VIEW:
        body.split_row(column := Layout(), Layout(_top_panel(snapshot), size=width - left))
    else:  # too narrow for a picture: the numbers matter more
        column, left = body, width
    column.split_column(
        Layout(_agents_panel(snapshot), size=len(snapshot.agents) + 3),
        Layout(_joints_panel(snapshot, left), size=len(snapshot.joints) + 2),
        Layout(_goal_panel(snapshot, left), size=4),
        Layout(_bus_panel(snapshot), size=6 if snapshot.base is not None else 5),
        Layout(Text(" ")),  # the rest of a tall terminal: the top view grows, the text does not
    )
    return layout


# --- the terminal: Live loop, keys, one-shot print --------------------------------------------------------------


@contextlib.contextmanager
def _quit_key(stop: threading.Event) -> Iterator[None]:
    """Set ``stop`` when q is pressed: stdin in cbreak mode (keys without Enter, no echo), restored on exit."""
    if not sys.stdin.isatty():
        yield
        return
    import termios
    import tty

    fd = sys.stdin.fileno()
    saved = termios.tcgetattr(fd)
    done = threading.Event()

    def read() -> None:
        while not done.is_set() and not stop.is_set():
            if select.select([fd], [], [], 0.1)[0]:
                data = os.read(fd, 64)
                if not data or b"q" in data.lower():
                    stop.set()

    tty.setcbreak(fd)
    reader = threading.Thread(target=read, name="dash-keys", daemon=True)
    reader.start()
    try:
        yield
    finally:
        done.set()
        reader.join(0.5)
        termios.tcsetattr(fd, termios.TCSADRAIN, saved)


def run_dashboard(
    endpoint: str, swarm: str, refresh: float = 5.0, stop: threading.Event | None = None, security: dict | None = None
) -> None:
    """Full-screen live dashboard until q, Ctrl-C or ``stop``; waits (and retries) while no swarm answers.

    ``security`` (user, password, tls_ca) is for a swarm run with access control.
    """
    stop = stop if stop is not None else threading.Event()
    if threading.current_thread() is threading.main_thread():
        # Ctrl-C quits even when started with SIGINT ignored (e.g. from a background job):
        # Python keeps an inherited SIG_IGN, and a dashboard nobody can interrupt is a hang.
        signal.signal(signal.SIGINT, signal.default_int_handler)
    console = Console(highlight=False)
    period = 1.0 / refresh
    with (
        contextlib.suppress(KeyboardInterrupt),
        DashStore(endpoint, swarm, security=security) as store,
        _quit_key(stop),
    ):
        store.start()
        store.answered.wait(0.5)  # a running swarm answers in milliseconds: no flash of "waiting"
        first = render(store.snapshot(), console.width, console.height)
        with Live(first, console=console, screen=True, auto_refresh=False, refresh_per_second=refresh) as live:
            due = time.monotonic()
            while not stop.is_set():
                due = max(due + period, time.monotonic())
                if stop.wait(due - time.monotonic()):
                    break
                live.update(render(store.snapshot(), console.width, console.height), refresh=True)


def print_once(endpoint: str, swarm: str) -> None:
    """One snapshot on stdout; exit 1 if no swarm answers (a status call waits at most ~1.5 s)."""
    with DashStore(endpoint, swarm) as store:
        store.connect()
        if not store.poll():
            raise fail(f"no swarm answering at {endpoint} (swarm {swarm})", code=1)
        time.sleep(ONCE_SETTLE_S)
        store.poll()
        snap = store.snapshot()
    console = Console(highlight=False, width=None if sys.stdout.isatty() else 120)
    height = natural_height(snap)
    console.print(render(snap, console.width, height, hint=""), height=height)


def register(app: typer.Typer) -> None:
    @app.command()
    def dash(
        connect: Annotated[str, typer.Option(help="Router endpoint of the swarm.")] = DEFAULT_ENDPOINT,
        swarm: Annotated[str, typer.Option(help="Swarm name.")] = "default",
        once: Annotated[bool, typer.Option(help="Print one snapshot and exit (as when piped).")] = False,
        refresh: Annotated[float, typer.Option(help="Redraws per second.")] = 5.0,
    ) -> None:
        """Watch a running swarm live: agents, joints, distance, bus rates and a top view of the arm (q quits)."""
        try:
            keys.check_name(swarm)
            if not (math.isfinite(refresh) and 0.5 <= refresh <= 60):
                raise ValueError(f"--refresh must be between 0.5 and 60 Hz, not {refresh}")
        except ValueError as exc:
            raise fail(str(exc)) from None
        if once or not sys.stdout.isatty():
            print_once(connect, swarm)
        else:
            run_dashboard(connect, swarm, refresh)
