"""Recording a swarm's bus into MCAP, which Foxglove (and the ``mcap`` tools) open as is.

One channel per key; each sample decoded into its message class and stored as JSON, with the JSON
schema of that class (Foxglove's ``json``/``jsonschema`` pair).  A sample that does not decode is
kept too, on ``<key>#raw``, as JSON with the bytes in base64 and the reason: Foxglove reads no
msgpack, and a recording is most useful exactly when something sent garbage.  ``log_time`` is when
the recorder received the sample; ``publish_time`` is the sender's ``t`` where the message has one.
Reading a recording back and replaying it is ``bus/replay.py``.
"""

from __future__ import annotations

import base64
import contextlib
import functools
import json
import math
import queue
import sys
import threading
import time
from collections import Counter
from pathlib import Path
from typing import Any

import msgspec
import zenoh
from mcap.writer import Writer

from arph.bus import keys
from arph.bus.client import SwarmError, call
from arph.bus.keys import message_class, split_key
from arph.bus.messages import M, Message, MessageError, State, decode, refusal
from arph.bus.session import config, open_session

RAW = "#raw"  # topic suffix of the samples that did not decode
ALIVE = "alive"

def as_plain(msg: Message) -> dict[str, Any]:
    """A message's fields as plain Python values (a recording's JSON), without the version."""
    obj = msgspec.to_builtins(msg)
    obj.pop("v", None)
    return obj


def from_plain(cls: type[M], obj: Any) -> M:
    """A message from its plain fields (a recording's JSON), checked as a payload off the bus is."""
    if not isinstance(obj, dict):
        raise MessageError(f"{cls.__name__}: not a JSON object")
    try:
        return msgspec.convert(obj, cls)
    except msgspec.ValidationError as exc:
        raise refusal(cls, exc) from None


@functools.cache
def json_schema(cls: type[Message]) -> dict[str, Any]:
    """The JSON schema of a message's plain fields, from its definition (``msgspec.json.schema``)."""
    body = dict(msgspec.json.schema(cls)["$defs"][cls.__name__])
    body["properties"] = {k: v for k, v in body["properties"].items() if k != "v"}
    body["required"] = [k for k in body.get("required", []) if k != "v"]
    return body | {"title": f"arph.{cls.__name__}"}


RAW_SCHEMA = {
    "title": "arph.Raw",
    "type": "object",
    "properties": {"error": {"type": "string"}, "data": {"type": "string", "contentEncoding": "base64"}},
}
ALIVE_SCHEMA = {"title": "arph.Alive", "type": "object", "properties": {"alive": {"type": "boolean"}}}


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
        self.view: Any = None  # draws each tick on channels of its own: describe(swarm info), state(log, State, ns)

    def _write(self, topic: str, schema: dict, obj: dict, log_ns: int, publish_ns: int) -> None:
        data = json.dumps(obj, separators=(",", ":")).encode()
        self.encoded(topic, (schema["title"], "jsonschema", json.dumps(schema).encode()), "json", data, log_ns,
                     publish_ns)  # fmt: skip

    def encoded(self, topic: str, schema: tuple[str, str, bytes], encoding: str, data: bytes, log_ns: int,
                publish_ns: int | None = None) -> None:  # fmt: skip
        """A message already encoded, on ``topic`` with ``schema`` (name, schema encoding, schema data)."""
        channel = self._channels.get(topic)
        if channel is None:
            name = schema[0]
            if name not in self._schemas:
                self._schemas[name] = self._mcap.register_schema(name, schema[1], schema[2])
            channel = self._channels[topic] = self._mcap.register_channel(topic, encoding, self._schemas[name])
        publish = log_ns if publish_ns is None else publish_ns
        self._mcap.add_message(channel, log_time=log_ns, data=data, publish_time=publish, sequence=self.counts[topic])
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
        if self.view is not None and isinstance(msg, State):
            self.view.state(self, msg, log_ns)

    def alive(self, key: str, present: bool, log_ns: int) -> None:
        """A liveliness token appearing (True) or going away (False)."""
        self._write(key, ALIVE_SCHEMA, {"alive": present}, log_ns, log_ns)

    def metadata(self, name: str, data: dict[str, Any]) -> None:
        if self.view is not None and name == "arph.swarm":
            self.view.describe(data)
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
        """Write until ``stop`` is set or ``time.monotonic()`` passes ``until``, then what had arrived: the bus is
        left first, or a writer slower than the bus (a loaded machine) would go on writing what came after."""
        while not stop.is_set() and time.monotonic() < until:
            self.drain(min(0.1, max(0.0, until - time.monotonic())), until)
        self.detach()
        self.drain(0)

    def detach(self) -> None:
        """Take nothing more from the bus."""
        for declared in self._declared:
            with contextlib.suppress(Exception):  # the session already closing
                declared.undeclare()
        self._declared.clear()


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
        info = {k: data.get(k) for k in ("swarm", "arm", "mode", "clock", "joints", "rate_hz", "scene")}
        recorder.queue.put(("metadata", "arph.swarm", info))
        return


def record_swarm(session: zenoh.Session, endpoint: str, swarm: str, log: McapLog, stop: threading.Event,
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
    endpoint: str, swarm: str, path: str | Path, stop: threading.Event, security: dict | None = None, view: Any = None
) -> threading.Thread:
    """Record ``swarm`` into ``path`` on a thread until ``stop`` is set (for ``arph up --record``).

    The file is created now (an OSError says why it cannot be); the session is opened on the thread,
    retried until the router answers, since ``up`` starts its router after this. The thread is not a
    daemon so the interpreter waits for the file's summary; join it after setting ``stop``.
    """
    log = McapLog(path)
    log.view = view

    def run() -> None:
        try:
            while not stop.is_set():
                try:
                    session = open_session(config("client", connect=[endpoint], **(security or {})))
                except Exception:
                    stop.wait(0.2)
                    continue
                try:
                    record_swarm(session, endpoint, swarm, log, stop, security=security)
                finally:
                    session.close()
            log.close()
        except OSError as exc:  # the disk filled up: the swarm runs on, unrecorded
            print(f"warning: recording to {path} stopped: {exc.strerror or exc}", file=sys.stderr, flush=True)
        finally:
            with contextlib.suppress(OSError):
                log.close()

    thread = threading.Thread(target=run, name="arph-record")
    thread.start()
    return thread
