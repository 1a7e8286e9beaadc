"""What every arph process shares: one zenoh session, a liveliness token, a drop counter,
status heartbeats, and a clean end on SIGTERM/SIGINT or when its parent dies.

A process never dies of its own output: a message the codec refuses to send (a value that is not
finite, a payload too large) is withheld, counted in ``withheld`` and logged once per key on stderr,
so the bug is seen while the process keeps its loop.  A process started by the supervisor tells it
its zenoh session id on a private pipe (``ANNOUNCE_FD_ENV``): the supervisor then takes heartbeats
only from the session it started.

A process module (agent host, simulator, supervisor) is then glue that reads in one
screen: ``with Node(...) as node:`` declare, loop ``while node.running()``, done.
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Mapping
from typing import Any, TypeVar

import zenoh

from arph.bus import keys, realtime
from arph.bus.messages import DropCounter, Message, MessageError, Status, decode_or_drop, encode
from arph.bus.session import config, fast_publisher, open_session

M = TypeVar("M", bound=Message)
NEWEST_BACKLOG = 1024  # samples a `newest` reader may fall behind before the oldest go unseen
STOP_SIGNALS = (signal.SIGTERM, signal.SIGINT)
ANNOUNCE_FD_ENV = "ARPH_ANNOUNCE_FD"  # a pipe's write end: this process writes its zenoh session id there


class Withheld(DropCounter):
    """Messages a process did not send because the codec refused them: counted, each key logged once."""

    def refuse(self, key: str, error: Exception) -> None:
        first = key not in self.by_reason()
        self.count(key, str(error))
        if first:
            print(f"withheld a message on {key}: {error}", file=sys.stderr, flush=True)


def stop_on_signals(stop: threading.Event, signals: tuple[int, ...] = STOP_SIGNALS) -> Callable[[], None]:
    """Set ``stop`` on any of ``signals``; returns a function that puts the previous handlers back.

    The handler must not call ``stop.set()`` itself: Python runs it on the main thread between two
    bytecodes, possibly inside that thread's own ``stop.wait()`` while the wait holds the event's
    lock (not reentrant), and ``set()`` then waits for that lock forever: the process hangs on
    SIGTERM (``arph replay --loop``, whose loop waits on ``stop`` between puts, did).  The handler
    only releases a lock, which never blocks; a helper thread waiting on that lock sets ``stop``."""
    wake, signalled = threading.Lock(), [False]
    wake.acquire()

    def relay() -> None:
        wake.acquire()
        if signalled[0]:
            stop.set()

    def handler(*_: object) -> None:
        signalled[0] = True
        with contextlib.suppress(RuntimeError):  # a second signal: already released
            wake.release()

    threading.Thread(target=relay, name="signal-relay", daemon=True).start()
    previous = {sig: signal.signal(sig, handler) for sig in signals}

    def restore() -> None:
        for sig, old in previous.items():
            signal.signal(sig, old)
        with contextlib.suppress(RuntimeError):  # the relay ends (without setting `stop` if no signal came)
            wake.release()

    return restore


class Publication:
    """Puts messages on one key; ``listened`` says whether any subscriber matches it now, so a
    publisher may skip building a message nobody would receive (zenoh would not send it either).
    zenoh tells a matching listener, declared at the first ask, of every change: a tick then reads a
    bool instead of asking zenoh (a simulator asks for six keys a tick)."""

    def __init__(self, pub: zenoh.Publisher, declare: Callable[[Any], Any], withheld: Withheld):
        self._pub = pub
        self._declare = declare
        self._withheld = withheld
        self._key = str(pub.key_expr)
        self._matching: bool | None = None

    def __call__(self, msg: Message) -> None:
        try:
            data = encode(msg)
        except MessageError as exc:
            self._withheld.refuse(self._key, exc)
            return
        self._pub.put(data)

    def put(self, cls: type[Message], **fields: Any) -> None:
        """Publish ``cls(**fields)``; fields the codec refuses are withheld (counted, logged once), never raised."""
        try:
            data = encode(cls(**fields))
        except MessageError as exc:
            self._withheld.refuse(self._key, exc)
            return
        self._pub.put(data)

    @property
    def listened(self) -> bool:
        if self._matching is None:  # the listener first, then the status: no change between the two is lost
            self._declare(self._pub.declare_matching_listener(self._changed))
            self._matching = self._pub.matching_status.matching
        return self._matching

    def _changed(self, status: zenoh.MatchingStatus) -> None:
        self._matching = status.matching


class Node:
    """One process's presence on the bus."""

    def __init__(
        self,
        name: str,
        role: str,
        swarm: str,
        *,
        mode: str = "client",
        connect: list[str] | None = None,
        listen: list[str] | None = None,
        status_period: float = 0.1,
        watch_parent: bool = True,
        security: Mapping[str, Any] | None = None,
        runtime_priority: int = 0,
    ):
        self.name = keys.check_name(name)
        self.runtime_priority = runtime_priority  # SCHED_FIFO for zenoh's threads only (a router's process)
        self.role = role
        self.swarm = keys.check_name(swarm)
        # credentials, TLS files and (router) admitted users and rules: see session.config and bus/access.py
        self.conf = config(mode, listen=listen or [], connect=connect or [], **(security or {}))
        self.stop = threading.Event()
        self.drops = DropCounter()
        self.withheld = Withheld()
        self.zid = ""
        self.status_period = status_period
        self._parent = os.getppid() if watch_parent else None
        self._last_status = 0.0
        self._declared: list[Any] = []
        self.session: zenoh.Session | None = None

    def __enter__(self) -> Node:
        stop_on_signals(self.stop)
        with realtime.during(self.runtime_priority, f"{self.name} bus threads"):
            self.session = open_session(self.conf)
        self.zid = str(self.session.zid())
        _announce(self.zid)
        self._declared.append(self.session.liveliness().declare_token(keys.alive(self.swarm, self.name)))
        self._status = fast_publisher(self.session, keys.status(self.swarm, self.name))
        realtime.freeze_heap()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop.set()
        for item in reversed(self._declared):
            with contextlib.suppress(Exception):  # already gone with a closing session: nothing to release
                item.undeclare()
        if self.session is not None:
            self.session.close()

    def running(self) -> bool:
        """False once asked to stop, or once the parent that started this process is gone."""
        if self._parent is not None and os.getppid() != self._parent:
            self.stop.set()
        return not self.stop.is_set()

    def subscribe(
        self, key: str, cls: type[M] | Mapping[str, type[M]], handler: Callable[[M, str], None]
    ) -> None:
        """Decode every sample on ``key`` as ``cls``; a bad one is dropped and counted, never raised.
        ``cls`` may map a key's last chunk to its class: one subscription (one callback thread) for
        several keys; a sample on a key it does not name is dropped and counted too."""

        def on_sample(sample: zenoh.Sample) -> None:
            where = str(sample.key_expr)
            kind = cls if isinstance(cls, type) else cls.get(keys.last(where))
            if kind is None:
                self.drops.count(where, f"{where}: no such sender")
                return
            msg = decode_or_drop(kind, sample.payload.to_bytes(), self.drops, where)
            if msg is not None:
                handler(msg, where)

        self._declared.append(self.session.declare_subscriber(key, on_sample))

    def newest(self, key: str, cls: type[M]) -> Callable[[], tuple[M, str] | None]:
        """A blocking read of the newest good sample on ``key`` as ``cls``: a reader that fell behind
        skips to the present.  Every sample is decoded (the skipped ones when the reader wakes), so
        each bad one is dropped and counted even when a good one supersedes it.  zenoh queues them
        (a ring of NEWEST_BACKLOG, no Python thread in between: the reader is the one woken, as a
        callback would be); only a reader stuck that many samples behind loses the oldest uncounted.
        The read returns None once the node closes (how a reading thread ends)."""
        sub = self.session.declare_subscriber(key, zenoh.handlers.RingChannel(NEWEST_BACKLOG))
        self._declared.append(sub)
        def read() -> tuple[M, str] | None:
            newest = None
            try:
                while newest is None:
                    sample = sub.recv()
                    while sample is not None:
                        where = str(sample.key_expr)
                        msg = decode_or_drop(cls, sample.payload.to_bytes(), self.drops, where)
                        if msg is not None:
                            newest = msg, where
                        sample = sub.try_recv()
            except zenoh.ZError:  # undeclared: the node closed
                return None
            return newest

        return read

    def publisher(self, key: str) -> Publication:
        """A put function for ``key`` that never blocks the caller (congestion: drop)."""
        pub = fast_publisher(self.session, key)
        self._declared.append(pub)
        return Publication(pub, self.declare, self.withheld)

    def put(self, key: str, msg: Message) -> None:
        try:
            data = encode(msg)
        except MessageError as exc:
            self.withheld.refuse(key, exc)
            return
        self.session.put(key, data)

    def heartbeat(
        self, tick: int, state: str, info: dict | Callable[[], dict] | None = None, force: bool = False
    ) -> None:
        """Publish this process's Status, at most once per ``status_period``; ``info`` may be a
        function, called only when a heartbeat is due (the loop calls this every tick)."""
        now = time.monotonic()
        if not force and now - self._last_status < self.status_period:
            return
        self._last_status = now
        if callable(info):
            info = info()
        if self.withheld.total:  # what it did not send is part of what it reports
            info = dict(info or {}, withheld=self.withheld.total)
        fields = dict(name=self.name, role=self.role, pid=os.getpid(), tick=tick, t=time.time(), state=state,
                      dropped=self.drops.total, zid=self.zid)  # fmt: skip
        try:
            data = encode(Status(**fields, info=info or {}))
        except MessageError as exc:  # telemetry the codec refuses: the heartbeat still goes, without it
            self.withheld.refuse(keys.status(self.swarm, self.name), exc)
            data = encode(Status(**fields, info={"withheld": self.withheld.total}))
        self._status.put(data)

    def on_liveliness(self, key: str, handler: Callable[[str, bool], None], history: bool = False) -> None:
        """``handler(name, alive)`` for every liveliness token under ``key`` that comes (True) or goes (False);
        ``history``: also for those already there."""

        def on_sample(sample: zenoh.Sample) -> None:
            handler(keys.last(sample.key_expr), sample.kind == zenoh.SampleKind.PUT)

        self.declare(self.session.liveliness().declare_subscriber(key, on_sample, history=history))

    def serve(self, key: str, answer: Callable[[str, bytes | None], bytes | None]) -> None:
        """A queryable on ``key``: ``answer(selector, payload)`` is the reply's payload (None: no reply); the
        selector is the query's key expression as asked (a wildcard query matches more than its own key)."""

        def on_query(query: zenoh.Query) -> None:
            data = answer(str(query.key_expr), None if query.payload is None else query.payload.to_bytes())
            if data is not None:
                query.reply(key, data)

        self.declare(self.session.declare_queryable(key, on_query))

    def ask(self, key: str, payload: bytes | None = None, timeout: float = 1.0) -> list[bytes]:
        """The payloads of the good replies to one query on ``key``."""
        replies = self.session.get(key, payload=payload, timeout=timeout)
        return [r.ok.payload.to_bytes() for r in replies if r.ok is not None]

    def alive(self, key: str, timeout: float = 0.2) -> bool:
        """Whether a liveliness token under ``key`` is on the bus now."""
        return any(r.ok is not None for r in self.session.liveliness().get(key, timeout=timeout))

    def declare(self, thing: Any) -> Any:
        """Keep a declaration (queryable, liveliness subscriber...) to undeclare at exit."""
        self._declared.append(thing)
        return thing


def _announce(zid: str) -> None:
    """Tell the supervisor that started this process which session is its own (a no-op otherwise)."""
    fd = os.environ.pop(ANNOUNCE_FD_ENV, "")
    if not fd.isdigit():
        return
    with contextlib.suppress(OSError):
        os.write(int(fd), f"{zid}\n".encode())
        os.close(int(fd))
