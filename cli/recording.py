"""Recordings: ``arph record`` writes a swarm's bus to MCAP, ``arph replay`` puts it back, ``arph plot`` draws it.

MCAP, because Foxglove (and the ``mcap`` tools) open it as is: one channel per key, each sample
decoded from msgpack into its message class and stored as JSON with a JSON schema per class
(Foxglove's ``json``/``jsonschema`` pair). A sample that does not decode is kept too, on
``<key>#raw``, as JSON with the bytes in base64 and the reason: Foxglove reads no msgpack, and a
recording is most useful exactly when something sent garbage. ``log_time`` is when the recorder
received the sample; ``publish_time`` is the sender's ``t`` where the message has one.

Replaying needs no swarm: the replay answers ``control/status`` itself from the recorded status
messages, so ``arph dash`` shows a recording as it showed the live swarm.
"""

from __future__ import annotations

import base64
import contextlib
import json
import math
import queue
import signal
import threading
import time
from collections import Counter
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any

import numpy as np
import typer
import zenoh
from mcap.exceptions import InvalidMagic
from mcap.reader import make_reader
from mcap.writer import Writer
from rich.console import Console
from rich.markup import escape

from arph.bus import access, keys
from arph.bus.messages import (
    BaseCommand,
    BasePose,
    Blackboard,
    Command,
    EePose,
    Fault,
    Goal,
    Message,
    MessageError,
    Reply,
    State,
    Status,
    as_plain,
    decode,
    encode,
    from_plain,
    json_schema,
)
from arph.bus.node import stop_on_signals
from arph.bus.session import DEFAULT_ENDPOINT, config, is_loopback, open_session
from arph.cli import parse
from arph.bus.client import SwarmError, call
from arph.cli.errors import fail, one_line, reason, stderr
from arph.cli.options import Connect, Password, Swarm, TlsCa, User, checked

console = Console(highlight=False, emoji=False)
RAW = "#raw"  # topic suffix of the samples that did not decode
ALIVE = "alive"
FAULT_COLOURS = {"locked": "tab:red", "noisy": "tab:orange", "encoder": "tab:purple"}


class RecordingError(ValueError):
    """A file that is not a readable arph recording; the text says which and why, in one line."""


# --- what a key holds -------------------------------------------------------------------------------------------


def split_key(key: str) -> tuple[str, str] | None:
    """``arph/<swarm>/<rel>`` -> (swarm, rel); None for a key outside arph's space."""
    parts = key.split("/", 2)
    return (parts[1], parts[2]) if len(parts) == 3 and parts[0] == keys.PREFIX and parts[1] and parts[2] else None


def message_class(rel: str) -> type[Message] | None:
    """The message class a key below ``arph/<swarm>/`` carries (the README's key table), or None."""
    if rel in ("pose/ee", "pose/base", "goal", "state"):
        return {"pose/ee": EePose, "pose/base": BasePose, "goal": Goal, "state": State}[rel]
    head, _, name = rel.partition("/")
    if not name or "/" in name:
        return None
    if head == "cmd":
        return BaseCommand if name == keys.BASE else Command
    return {"blackboard": Blackboard, "fault": Fault, "status": Status}.get(head)


RAW_SCHEMA = {
    "title": "arph.Raw",
    "type": "object",
    "properties": {"error": {"type": "string"}, "data": {"type": "string", "contentEncoding": "base64"}},
}
ALIVE_SCHEMA = {"title": "arph.Alive", "type": "object", "properties": {"alive": {"type": "boolean"}}}


# --- writing ----------------------------------------------------------------------------------------------------


class McapLog:
    """An MCAP file of bus samples, one JSON channel per key. Not thread-safe: one thread writes."""

    def __init__(self, path: str | Path):
        self.path = Path(path)
        self._file = open(self.path, "wb")  # noqa: SIM115 - closed by close(), after the writer's finish()
        try:  # the header written through now: a file that takes no bytes (a full disk, /dev/full) fails here
            self._mcap = Writer(self._file)
            self._mcap.start(library="arph")
            self._file.flush()
        except BaseException:
            with contextlib.suppress(OSError):
                self._file.close()
            raise
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self.counts: Counter[str] = Counter()  # messages per topic
        self.raw = 0  # samples that did not decode

    def _write(self, topic: str, schema: dict, obj: dict, log_ns: int, publish_ns: int) -> None:
        channel = self._channels.get(topic)
        if channel is None:
            name = schema["title"]
            if name not in self._schemas:
                self._schemas[name] = self._mcap.register_schema(name, "jsonschema", json.dumps(schema).encode())
            channel = self._channels[topic] = self._mcap.register_channel(topic, "json", self._schemas[name])
        data = json.dumps(obj, separators=(",", ":")).encode()
        self._mcap.add_message(
            channel, log_time=log_ns, data=data, publish_time=publish_ns, sequence=self.counts[topic]
        )
        self.counts[topic] += 1

    def sample(self, key: str, payload: bytes, log_ns: int) -> None:
        """One bus sample: as JSON of its message class, or raw on ``<key>#raw`` if it does not decode."""
        where = split_key(key)
        cls = message_class(where[1]) if where else None
        try:
            if cls is None:
                raise MessageError("no arph message is published on this key")
            msg = decode(cls, payload)
        except MessageError as exc:
            self.raw += 1
            raw = {"error": str(exc), "data": base64.b64encode(payload).decode()}
            self._write(key + RAW, RAW_SCHEMA, raw, log_ns, log_ns)
            return
        t = getattr(msg, "t", None)
        publish_ns = int(t * 1e9) if t is not None and 0 <= t < 2**63 / 1e9 else log_ns
        self._write(key, json_schema(cls), as_plain(msg), log_ns, publish_ns)

    def alive(self, key: str, present: bool, log_ns: int) -> None:
        """A liveliness token appearing (True) or going away (False)."""
        self._write(key, ALIVE_SCHEMA, {"alive": present}, log_ns, log_ns)

    def metadata(self, name: str, data: dict[str, Any]) -> None:
        self._mcap.add_metadata(name, {k: v if isinstance(v, str) else json.dumps(v) for k, v in data.items()})

    def close(self) -> None:
        """Write the summary and index (what makes the file complete), then close it; safe to call twice."""
        if self._file.closed:
            return
        try:
            self._mcap.finish()
        finally:
            self._file.close()


class Recorder:
    """A swarm's bus into a McapLog. Zenoh's callbacks only enqueue: mcap's writer is not thread-safe,
    and compressing a chunk or a slow disk must never hold up zenoh's threads."""

    def __init__(self, log: McapLog, swarm: str):
        self.log, self.swarm = log, keys.check_name(swarm)
        self.queue: queue.SimpleQueue[tuple] = queue.SimpleQueue()
        self._declared: list[Any] = []  # kept referenced: a dropped subscriber may be undeclared

    def attach(self, session: zenoh.Session) -> None:
        put = self.queue.put

        def on_sample(s: zenoh.Sample) -> None:
            put(("sample", str(s.key_expr), s.payload.to_bytes(), time.time_ns()))

        def on_alive(s: zenoh.Sample) -> None:
            put(("alive", str(s.key_expr), s.kind == zenoh.SampleKind.PUT, time.time_ns()))

        self._declared.append(session.declare_subscriber(keys.all_keys(self.swarm), on_sample))
        alive = session.liveliness().declare_subscriber(keys.alive(self.swarm), on_alive, history=True)
        self._declared.append(alive)

    def drain(self, timeout: float, until: float = math.inf) -> None:
        """Write what is queued, waiting up to ``timeout`` for the first item, until the queue is empty or
        ``time.monotonic()`` passes ``until`` (a bus faster than the disk must not hold up the end). An item
        is the name of the McapLog method to call (``sample``, ``alive``, ``metadata``) and its arguments."""
        try:
            item = self.queue.get(timeout=timeout) if timeout > 0 else self.queue.get_nowait()
            while True:
                kind, *args = item
                getattr(self.log, kind)(*args)
                if time.monotonic() >= until:
                    return
                item = self.queue.get_nowait()
        except queue.Empty:
            return

    def run(self, stop: threading.Event, until: float = math.inf) -> None:
        """Write until ``stop`` is set or ``time.monotonic()`` passes ``until``, then what had arrived."""
        while not stop.is_set() and time.monotonic() < until:
            self.drain(min(0.1, max(0.0, until - time.monotonic())), until)
        self.drain(0)


def _describe(recorder: Recorder, endpoint: str, security: dict, stop: threading.Event) -> None:
    """Ask the supervisor what the swarm is (arm, mode, clock, joints) and keep it as file metadata:
    the replay tells the dashboard, which needs the arm's name for its picture. Best effort, retried
    for a while (``up --record`` starts recording before the supervisor answers)."""
    for _ in range(10):
        try:
            data = call("status", {}, endpoint, recorder.swarm, **security)
        except (SwarmError, ValueError):
            if stop.wait(0.5):
                return
            continue
        info = {k: data.get(k) for k in ("swarm", "arm", "mode", "clock", "joints", "rate_hz")}
        recorder.queue.put(("metadata", "arph.swarm", info))
        return


def _record(session: zenoh.Session, endpoint: str, swarm: str, log: McapLog, stop: threading.Event,
            until: float = math.inf, security: dict | None = None) -> None:  # fmt: skip
    recorder = Recorder(log, swarm)
    log.metadata("arph.recording", {"swarm": swarm, "endpoint": endpoint, "started": time.time()})
    recorder.attach(session)
    # Not a daemon: one still inside a status call when the interpreter finalizes dies in zenoh's Rust
    # frames, which aborts the process. It ends at most one call after the recording does.
    done = threading.Event()
    threading.Thread(target=_describe, args=(recorder, endpoint, security or {}, done), name="describe").start()
    try:
        recorder.run(stop, until)
    finally:
        done.set()


def start_recording(
    endpoint: str, swarm: str, path: str | Path, stop: threading.Event, security: dict | None = None
) -> threading.Thread:
    """Record ``swarm`` into ``path`` on a thread until ``stop`` is set (for ``arph up --record``).

    The file is created now (an OSError says why it cannot be); the session is opened on the thread,
    retried until the router answers, since ``up`` starts its router after this. The thread is not a
    daemon so the interpreter waits for the file's summary; join it after setting ``stop``.
    """
    log = McapLog(path)

    def run() -> None:
        try:
            while not stop.is_set():
                try:
                    session = open_session(config("client", connect=[endpoint], **(security or {})))
                except Exception:
                    stop.wait(0.2)
                    continue
                try:
                    _record(session, endpoint, swarm, log, stop, security=security)
                finally:
                    session.close()
            log.close()
        except OSError as exc:  # the disk filled up: the swarm runs on, unrecorded
            stderr.print(
                one_line(f"warning: recording to {path} stopped: {exc.strerror or exc}"), markup=False, soft_wrap=True
            )
        finally:
            with contextlib.suppress(OSError):
                log.close()

    thread = threading.Thread(target=run, name="arph-record")
    thread.start()
    return thread


# --- reading ----------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Entry:
    log_ns: int
    rel: str  # the key below arph/<swarm>/
    msg: Message | None  # None: a liveliness change


@dataclass(frozen=True)
class Recording:
    path: Path
    swarm: str
    entries: tuple[Entry, ...]  # in log-time order; raw samples are counted, not kept
    raw: int
    metadata: dict[str, dict[str, str]]

    def series(self, cls: type[Message]) -> list[tuple[float, str, Any]]:
        """(seconds since the recording's start, rel, message) of one message class."""
        t0 = self.entries[0].log_ns
        return [((e.log_ns - t0) / 1e9, e.rel, e.msg) for e in self.entries if type(e.msg) is cls]

    def swarm_info(self) -> dict[str, Any]:
        info = {}
        for k, v in self.metadata.get("arph.swarm", {}).items():
            try:
                info[k] = json.loads(v)
            except ValueError:
                info[k] = v  # metadata keeps strings as they are, anything else as JSON
        return info


def load(path: str | Path) -> Recording:
    """Read a recording whole (so a bad file fails before anything is replayed or drawn)."""
    path = Path(path)
    entries: list[Entry] = []
    swarms: Counter[str] = Counter()
    foreign: set[str] = set()
    raw = 0
    try:
        with open(path, "rb") as f:
            if path.stat().st_size == 0:
                raise RecordingError(f"{path}: empty file, not an MCAP recording")
            reader = make_reader(f, validate_crcs=True)
            for _, channel, message in reader.iter_messages():
                where = split_key(channel.topic.removesuffix(RAW))
                if where is None:
                    foreign.add(channel.topic)
                    continue
                swarms[where[0]] += 1
                if channel.topic.endswith(RAW):
                    raw += 1
                    continue
                entry = _entry(where[1], channel.message_encoding, message.data, message.log_time)
                if entry is None:
                    raw += 1
                else:
                    entries.append(entry)
            metadata = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
    except RecordingError:
        raise
    except OSError as exc:
        raise RecordingError(f"{path}: {exc.strerror or exc}") from None
    except InvalidMagic:
        raise RecordingError(f"{path}: not an MCAP file") from None
    except Exception as exc:  # mcap, zstd, lz4 and struct each have their own error for a cut or garbled file
        why = str(exc).splitlines()[0][:120] if str(exc) else type(exc).__name__
        raise RecordingError(f"{path}: truncated or corrupt MCAP file ({why})") from None
    if not any(e.msg is not None for e in entries):
        seen = ", ".join(sorted(foreign)[:5]) or "none"
        raise RecordingError(f"{path}: no arph messages in this MCAP file (its topics: {seen})")
    return Recording(path, swarms.most_common(1)[0][0], tuple(entries), raw, metadata)


def _entry(rel: str, encoding: str, data: bytes, log_ns: int) -> Entry | None:
    """One recorded message, or None if it does not hold what its key should (or its key is not one arph
    could have put: a replay puts it again)."""
    try:
        for chunk in rel.split("/"):
            keys.check_name(chunk)
    except ValueError:
        return None
    try:
        obj = json.loads(data) if encoding == "json" else None
    except ValueError:
        return None
    if rel.startswith(ALIVE + "/"):
        return Entry(log_ns, rel, None) if isinstance(obj, dict) and isinstance(obj.get("alive"), bool) else None
    cls = message_class(rel)
    try:
        return Entry(log_ns, rel, from_plain(cls, obj)) if cls is not None else None
    except MessageError:
        return None


# --- replaying --------------------------------------------------------------------------------------------------


class ReplayStatus:
    """The ``control/status`` reply of a replayed swarm, kept from the messages replayed so far
    (the fields ``arph dash`` reads, as the supervisor would give them)."""

    def __init__(self, rec: Recording, swarm: str, speed: float):
        info = rec.swarm_info()
        self.swarm, self.speed, self.info = swarm, speed, info
        self._lock = threading.Lock()
        self._status: dict[str, tuple[Status, float]] = {}
        self._q: dict[str, float] = {}
        self._faults: dict[str, dict] = {}
        self._goal: tuple[float, ...] | None = None
        self._ee: EePose | None = None
        joints = info.get("joints")
        self.joints = [str(j) for j in joints] if isinstance(joints, list) else sorted(
            {e.rel.split("/")[1] for e in rec.entries if isinstance(e.msg, Blackboard)}, key=lambda n: (len(n), n)
        )  # fmt: skip

    def update(self, rel: str, msg: Message) -> None:
        with self._lock:
            name = keys.last(rel)
            if isinstance(msg, Status):
                self._status[msg.name] = (msg, time.monotonic())
                goal = msg.info.get("goal") if msg.role == "simulator" else None
                if isinstance(goal, tuple) and self._goal is None:
                    self._goal = goal  # recorded after the goal was put: the simulator says which
            elif isinstance(msg, Blackboard):
                self._q[name] = msg.q
            elif isinstance(msg, EePose):
                self._ee = msg
            elif isinstance(msg, Goal):
                self._goal = msg.p
            elif isinstance(msg, Fault):
                if msg.kind == "none":
                    self._faults.pop(name, None)
                else:
                    self._faults[name] = {"kind": msg.kind, "q": msg.q, "amp": msg.amp}

    def reply(self) -> dict:
        with self._lock:
            now = time.monotonic()
            sim = next((s for s, _ in self._status.values() if s.role == "simulator"), None)
            modes = [s.info.get("mode") for s, _ in self._status.values() if isinstance(s.info.get("mode"), str)]
            ee = self._ee.p if self._ee is not None else None
            dist = None if ee is None or self._goal is None or len(ee) != len(self._goal) else _dist(ee, self._goal)
            agents = [
                {"name": s.name, "role": s.role, "pid": s.pid, "state": s.state, "detail": s.state, "restarts": 0,
                 "heartbeat_age_s": round(now - at, 3), "rss": None,
                 "info": {k: v for k, v in s.info.items() if k not in ("q", "ee", "faults")}}
                for s, at in sorted(self._status.values(), key=lambda sa: _agent_order(sa[0]))
            ]  # fmt: skip
            return {
                "swarm": self.swarm, "arm": str(self.info.get("arm") or "?"),
                "mode": str(self.info.get("mode") or (modes[0] if modes else "?")), "clock": f"replay x{self.speed:g}",
                "tick": self._ee.tick if self._ee else (sim.tick if sim else 0),
                "rate_hz": sim.info.get("rate_hz") if sim else None, "goal": self._goal, "ee": ee, "distance": dist,
                "q": [self._q.get(j) for j in self.joints], "joints": self.joints, "agents": agents,
                "faults": dict(self._faults), "dropped": {s.name: s.dropped for s, _ in self._status.values()},
            }  # fmt: skip


def _agent_order(s: Status) -> tuple:
    """As the supervisor lists them: the simulator, the agents by joint number, then the supervisor."""
    return ({"simulator": 0, "agent": 1}.get(s.role, 2), len(s.name), s.name)


def _dist(a: tuple[float, ...], b: tuple[float, ...]) -> float:
    return float(np.linalg.norm(np.subtract(a, b)))


def serve_status(session: zenoh.Session, swarm: str, status: ReplayStatus, path: Path) -> Any:
    """Answer ``control/status`` as the recorded supervisor would, and refuse every other verb."""

    def handle(query: zenoh.Query) -> None:
        verb = keys.last(query.key_expr)
        try:
            if verb != "status":
                raise MessageError(f"swarm {swarm!r} is a replay of {path.name}: it takes no {verb!r}")
            reply = Reply(ok=True, data=status.reply())
        except MessageError as exc:  # a refusal, or a reply the codec would not carry: say so, never go silent
            reply = Reply(ok=False, reason=str(exc)[:250])
        query.reply(query.key_expr, encode(reply))

    return session.declare_queryable(keys.control(swarm), handle)


def replay(rec: Recording, session: zenoh.Session, swarm: str, speed: float, stop: threading.Event,
           loop: bool = False, status: ReplayStatus | None = None) -> int:  # fmt: skip
    """Put the recorded messages onto ``arph/<swarm>/...`` at their recorded pacing over ``speed``;
    returns how many were sent. Liveliness changes are not replayed (no process stands behind them)."""
    root = keys.root(swarm)
    plays = [(e.log_ns, f"{root}/{e.rel}", e.rel, e.msg) for e in rec.entries if e.msg is not None]
    sent = 0
    while True:
        start, t0 = time.monotonic(), plays[0][0]
        for ns, key, rel, msg in plays:
            if stop.wait(max(0.0, start + (ns - t0) / 1e9 / speed - time.monotonic())):
                return sent
            session.put(key, encode(msg))
            if status is not None:
                status.update(rel, msg)
            sent += 1
        if not loop:
            return sent


# --- plotting ---------------------------------------------------------------------------------------------------


def plot(rec: Recording, out: str | Path) -> list[Path]:
    """PNGs of the end effector's path and distance to the goal, the joint angles and the base's path.

    Drawn on matplotlib ``Figure`` objects (the Agg canvas, no pyplot): no display, no global state.
    """
    from matplotlib.figure import Figure

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    ee, boards, bases = rec.series(EePose), rec.series(Blackboard), rec.series(BasePose)
    goals = _goal_timeline(rec)
    end = (rec.entries[-1].log_ns - rec.entries[0].log_ns) / 1e9
    written: list[Path] = []

    def save(fig: Figure, name: str) -> None:
        fig.tight_layout()
        fig.savefig(out / name, dpi=110)
        written.append(out / name)

    if ee:
        p = np.array([m.p[:2] for _, _, m in ee])
        fig = Figure(figsize=(6, 6))
        ax = fig.add_subplot()
        ax.plot(p[:, 0], p[:, 1], lw=1, label="end effector")
        ax.plot(*p[0], "o", color="tab:green", label="start")
        ax.plot(*p[-1], "s", color="tab:blue", label="end")
        for i, g in enumerate(dict.fromkeys(g for _, g in goals)):
            ax.plot(g[0], g[1], "x", color="tab:red", ms=10, mew=2, label="goal" if i == 0 else None)
        ax.set(xlabel="x (m)", ylabel="y (m)", title="end-effector trajectory (x-y)", aspect="equal")
        ax.legend(loc="best")
        save(fig, "ee_trajectory.png")

        t = np.array([t for t, _, _ in ee])
        d = np.array([_distance_at(goals, t_, m.p) for t_, _, m in ee]) * 1000
        fig = Figure(figsize=(8, 4))
        ax = fig.add_subplot()
        ax.plot(t, np.maximum(d, 1e-4), lw=1)
        ax.axhline(1.0, ls="--", color="grey", lw=0.8, label="1 mm")
        for tg, _ in goals:
            ax.axvline(tg, ls=":", color="tab:red", lw=0.8)
        ax.set(xlabel="time (s)", ylabel="distance to goal (mm)", yscale="log", title="distance to the goal")
        ax.legend(loc="best")
        save(fig, "distance.png")

    if boards:
        fig = Figure(figsize=(8, 4.5))
        ax = fig.add_subplot()
        for name in sorted({rel.split("/")[1] for _, rel, _ in boards}, key=lambda n: (len(n), n)):
            pts = [(t, m.q) for t, rel, m in boards if rel.endswith("/" + name)]
            ax.plot([t for t, _ in pts], np.degrees([q for _, q in pts]), lw=1, label=name)
        shown: set[str] = set()
        for joint, kind, t0, t1 in _fault_periods(rec, end):
            ax.axvspan(t0, t1, color=FAULT_COLOURS.get(kind, "grey"), alpha=0.12,
                       label=None if kind in shown else f"{kind} fault")  # fmt: skip
            ax.text(t0, 1.0, f" {joint}", transform=ax.get_xaxis_transform(), va="top", fontsize=7)
            shown.add(kind)
        ax.set(xlabel="time (s)", ylabel="angle (deg)", title="joint angles")
        ax.legend(loc="best", fontsize=8)
        save(fig, "joints.png")

    if bases:
        p = np.array([m.p[:2] for _, _, m in bases])
        fig = Figure(figsize=(6, 6))
        ax = fig.add_subplot()
        ax.plot(p[:, 0], p[:, 1], lw=1, label="base")
        ax.plot(*p[0], "o", color="tab:green", label="start")
        ax.set(xlabel="x (m)", ylabel="y (m)", title="base trajectory", aspect="equal")
        ax.legend(loc="best")
        save(fig, "base_trajectory.png")
    if not written:
        raise RecordingError(f"{rec.path}: nothing to plot (no pose/ee, blackboard or pose/base messages)")
    return written


def _goal_timeline(rec: Recording) -> list[tuple[float, tuple[float, ...]]]:
    """(time, goal) whenever the goal in effect changed: goal puts, and the simulator's status for a goal
    set before the recording started."""
    events = [(t, m.p) for t, _, m in rec.series(Goal)]
    events += [(t, m.info["goal"]) for t, _, m in rec.series(Status) if isinstance(m.info.get("goal"), tuple)]
    timeline: list[tuple[float, tuple[float, ...]]] = []
    for t, g in sorted(events):
        if not timeline or timeline[-1][1] != g:
            timeline.append((t, g))
    return timeline


def _distance_at(goals: list[tuple[float, tuple[float, ...]]], t: float, p: tuple[float, ...]) -> float:
    current = [g for tg, g in goals if tg <= t]
    g = current[-1] if current else (goals[0][1] if goals else None)
    return math.nan if g is None or len(g) != len(p) else _dist(p, g)


def _fault_periods(rec: Recording, end: float) -> list[tuple[str, str, float, float]]:
    """(joint, kind, from, to) of every fault, from the fault messages; one still on runs to the end."""
    periods: list[tuple[str, str, float, float]] = []
    open_: dict[str, tuple[str, float]] = {}
    for t, rel, m in rec.series(Fault):
        joint = keys.last(rel)
        if joint in open_:
            kind, since = open_.pop(joint)
            periods.append((joint, kind, since, t))
        if m.kind != "none":
            open_[joint] = (m.kind, t)
    return periods + [(j, kind, since, end) for j, (kind, since) in open_.items()]


# --- the commands -----------------------------------------------------------------------------------------------


def _security(user: str | None, password: str | None, tls_ca: str | None) -> dict:
    security = access.credentials(user, password)
    if tls_ca:
        security["tls_ca"] = tls_ca
    return security


def _load(path: Path) -> Recording:
    try:
        return load(path)
    except RecordingError as exc:
        raise fail(str(exc), code=1) from None


@contextlib.contextmanager
def _interruptible() -> Iterator[threading.Event]:
    """A stop event that SIGTERM sets (so `kill` ends a recording cleanly too); Ctrl-C ends the block quietly."""
    stop = threading.Event()
    restore = stop_on_signals(stop, (signal.SIGTERM,))
    try:
        with contextlib.suppress(KeyboardInterrupt):
            yield stop
    finally:
        restore()


File = Annotated[Path, typer.Argument(help="MCAP file.", show_default=False)]
NewFile = Annotated[Path, typer.Argument(help="MCAP file.", show_default=False, callback=checked(parse.output_file))]


def register(app: typer.Typer) -> None:
    @app.command()
    def record(
        path: NewFile,
        connect: Connect = DEFAULT_ENDPOINT,
        swarm: Swarm = "default",
        duration: Annotated[float | None, typer.Option(help="Seconds to record; default: until Ctrl-C.")] = None,
        user: User = None,
        password: Password = None,
        tls_ca: TlsCa = None,
    ) -> None:
        """Record a swarm's bus into an MCAP file (readable in Foxglove) until Ctrl-C or --duration."""
        try:
            if duration is not None and not (math.isfinite(duration) and duration > 0):
                raise ValueError(f"--duration must be a positive number of seconds, not {duration}")
            security = _security(user, password, tls_ca)
        except ValueError as exc:
            raise fail(str(exc)) from None
        try:
            session = open_session(config("client", connect=[connect], **security))
        except Exception as exc:
            raise fail(f"no router at {connect}: {reason(exc)}", code=1) from None
        started = time.monotonic()
        until = math.inf if duration is None else started + duration
        log = None
        try:
            log = McapLog(path)
            console.print(
                f"recording swarm {swarm!r} at {escape(connect)} into {escape(str(path))}"
                + ("" if duration else " (Ctrl-C stops)")
            )
            with _interruptible() as stop:
                _record(session, connect, swarm, log, stop, until, security)
            log.close()
        except OSError as exc:
            raise fail(f"cannot write {path}: {exc.strerror or exc}", code=1) from None
        finally:
            session.close()
            if log is not None:
                with contextlib.suppress(OSError):
                    log.close()
        total = sum(log.counts.values())
        console.print(f"wrote {total} messages in {time.monotonic() - started:.1f} s to {escape(str(path))}")
        for topic, n in sorted(log.counts.items()):
            console.print(f"  {n:>8}  {escape(topic)}")
        if log.raw:
            console.print(f"[yellow]{log.raw} samples did not decode[/] (kept on their {RAW} topics)")

    @app.command("replay")
    def replay_command(
        path: File,
        connect: Connect = DEFAULT_ENDPOINT,
        swarm: Swarm = "default",
        speed: Annotated[float, typer.Option(help="Playback speed (2 = twice as fast).")] = 1.0,
        loop: Annotated[bool, typer.Option(help="Start again at the end, until Ctrl-C.")] = False,
        user: User = None,
        password: Password = None,
        tls_ca: TlsCa = None,
    ) -> None:
        """Put a recording back onto the bus at its pacing, as swarm --swarm (watch it with `arph dash`)."""
        try:
            parse.between(speed, "--speed", 0.01, 1000)
            security = _security(user, password, tls_ca)
        except ValueError as exc:
            raise fail(str(exc)) from None
        rec = _load(path)
        session = _replay_session(connect, security)
        sent = None
        try:
            if any(r.ok is not None for r in session.liveliness().get(keys.alive(swarm), timeout=0.5)):
                raise fail(f"swarm {swarm!r} is running at {connect}: replay onto another --swarm name", code=1)
            status = ReplayStatus(rec, swarm, speed)
            _queryable = serve_status(session, swarm, status, path)  # noqa: F841 - kept declared while replaying
            console.print(
                escape(
                    f"replaying {path} (swarm {one_line(repr(rec.swarm))}) as swarm {swarm!r} at {connect}, x{speed:g}"
                )
            )
            with _interruptible() as stop:
                sent = replay(rec, session, swarm, speed, stop, loop, status)
        finally:
            session.close()
        console.print("replay stopped" if sent is None else f"replayed {sent} messages onto swarm {swarm!r}")

    @app.command("plot")
    def plot_command(
        path: File,
        out: Annotated[
            Path, typer.Option(help="Directory for the PNG files.", callback=checked(parse.output_dir))
        ] = Path("."),
    ) -> None:
        """Draw a recording: end-effector path with goals, distance to the goal, joint angles (faults shaded)."""
        rec = _load(path)
        try:
            files = plot(rec, out)
        except RecordingError as exc:
            raise fail(str(exc), code=1) from None
        except OSError as exc:
            raise fail(f"cannot write into {out}: {exc.strerror or exc}", code=1) from None
        for f in files:
            console.print(escape(str(f)))


def _replay_session(connect: str, security: dict) -> zenoh.Session:
    """A client of the router at ``connect``; with none there (and on loopback) the replay serves one,
    so ``arph replay FILE`` and ``arph dash`` work with no swarm running."""
    try:
        return open_session(config("client", connect=[connect], **security))
    except Exception as exc:
        if not is_loopback(connect) or security:
            raise fail(f"no router at {connect}: {reason(exc)}", code=1) from None
    try:
        session = open_session(config("router", listen=[connect]))
    except Exception as exc:
        raise fail(f"no router at {connect}, and cannot listen there: {reason(exc)}", code=1) from None
    console.print(f"no router at {escape(connect)}: serving one there for the replay")
    return session
