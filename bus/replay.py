"""Reading a recording back (``load``) and putting it on a bus again (``replay``).

Replaying needs no swarm: the replay answers ``control/status`` itself from the recorded status
messages (``ReplayStatus``), so ``arph dash`` shows a recording as it showed the live swarm.
"""

from __future__ import annotations

import json
import math
import threading
import time
from collections import Counter
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import zenoh
from mcap.exceptions import InvalidMagic
from mcap.reader import make_reader

from arph.bus import keys
from arph.bus.keys import message_class, split_key
from arph.bus.messages import Blackboard, EePose, Fault, Goal, Message, MessageError, Reply, Status, encode
from arph.bus.recording import ALIVE, RAW, from_plain


class RecordingError(ValueError):
    """A file that is not a readable arph recording; the text says which and why, in one line."""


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
            dist = None if ee is None or self._goal is None or len(ee) != len(self._goal) else distance(ee, self._goal)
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


def distance(a: tuple[float, ...], b: tuple[float, ...]) -> float:
    return math.dist(a, b)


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
