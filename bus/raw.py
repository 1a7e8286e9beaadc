"""The raw baseline of every bus benchmark: a bare zenoh ping-pong of the swarm's shape (one "simulator"
publishing a tick, one process per agent answering it), owing nothing to arph's codec or node: the
fastest honest implementation of the loop, which ``arph bench loop`` and ``arph bench scale`` judge the
swarm against.

A ``Shape`` says how one bare implementation is built (where the router runs, which thread of the
simulator publishes the next tick, how an agent reads the tick, express or batched puts, one reply
subscriber or one per agent): ``python -m arph.bench.bare`` measures every shape in one run, and
``FASTEST`` is the one that won there, the default of every baseline.

Run as ``python -m arph.bus.raw pingpong-sim|pingpong-agent|router ...``: one process of the baseline.
"""

from __future__ import annotations

import argparse
import json
import struct
import threading
import time
from dataclasses import asdict, dataclass

import zenoh

from arph.bus import realtime
from arph.bus.node import stop_on_signals

TICK = struct.Struct("<qd")  # tick number, publish time (unix s); tick -1 ends the agents


REPLY = struct.Struct("<qi")  # tick number, agent index


ROUTERS = ("observer", "sim", "own")  # the router: in the observer's process, in the simulator's, in its own


SIM_WAKES = ("callback", "main", "ring")  # who publishes tick k+1: the last reply's callback, the main thread
# woken by a condition, or the main thread reading the replies from a zenoh ring channel


AGENT_READS = ("callback", "ring")  # an agent answers from its zenoh callback, or from a thread reading a ring


@dataclass(frozen=True)
class Shape:
    """How one bare implementation of the loop is built."""

    router: str = "sim"
    sim_wake: str = "callback"
    agent_read: str = "callback"
    express: bool = False
    reply_subs: str = "one"  # "one" (reply/*) or "each" (one subscriber per agent)

    def argv(self) -> list[str]:
        return ["--shape", json.dumps(asdict(self))]

    @classmethod
    def parse(cls, text: str) -> Shape:
        shape = cls(**json.loads(text))
        if shape.router not in ROUTERS or shape.sim_wake not in SIM_WAKES or shape.agent_read not in AGENT_READS:
            raise ValueError(f"not a shape: {text}")
        return shape

    @property
    def label(self) -> str:
        return (f"router {self.router}, next tick from {self.sim_wake}, agents {self.agent_read}, "
                f"{'express' if self.express else 'batched'}, {self.reply_subs} reply sub")  # fmt: skip


FASTEST = Shape()


def raw_config(mode: str, endpoint: str) -> zenoh.Config:
    """A plain zenoh config (loopback, no scouting), written out here so the baseline owes nothing to arph."""
    conf = zenoh.Config()
    conf.insert_json5("mode", json.dumps(mode))
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("listen/endpoints" if mode == "router" else "connect/endpoints", json.dumps([endpoint]))
    if mode == "client":
        conf.insert_json5("scouting/gossip/enabled", "false")
    return conf


def _publisher(session: zenoh.Session, key: str, express: bool) -> zenoh.Publisher:
    # arph's QoS (drop under congestion), so the ratio measures arph and not a setting
    return session.declare_publisher(key, congestion_control=zenoh.CongestionControl.DROP, express=express)


class _Ticker:
    """The simulator's lockstep: publish tick k, and k+1 once every agent answered k, from whichever thread
    ``replied`` completes the tick on; ``pace`` instead publishes at a fixed rate whoever answered."""

    def __init__(self, pub: zenoh.Publisher, agents: int, seconds: float):
        self.pub, self.seconds = pub, seconds
        self.answered = [-1] * agents
        self.lock = threading.Condition()
        self.k, self.first, self.started, self.done = 0, 0, None, False
        self.paced = False  # at a fixed rate: the answers are counted, the clock alone moves the tick

    def put(self, k: int) -> None:
        self.pub.put(TICK.pack(k, time.time()))

    def replied(self, k: int, i: int, publish: bool) -> bool:
        """Agent ``i`` answered ``k``; True when that completed the tick in progress (published next if ``publish``)."""
        with self.lock:
            if k <= self.answered[i]:
                return False
            self.answered[i] = k
            if self.paced or k != self.k or min(self.answered) < k or self.done:
                return False
            now = time.perf_counter()
            if self.started is None:
                self.started, self.first = now, k
            elif now - self.started >= self.seconds:
                self.done = True
                self.lock.notify_all()
                return False
            self.k = k + 1
            if publish:
                self.put(self.k)
            else:
                self.lock.notify_all()
            return True


def pingpong_sim(
    endpoint: str,
    prefix: str,
    agents: int,
    seconds: float,
    stop: threading.Event,
    shape: Shape = FASTEST,
    deadline: float = 0.05,
    rate: float | None = None,
    rt: bool = False,
) -> None:
    """Lockstep: publish tick k, and k+1 once every agent answered k (tick 0 resent every ``deadline`` until
    all answered it: start-up).  With ``rate``: then a tick every 1/rate s whoever answered, paced as arph's
    simulator paces its ticks (an absolute schedule, no catching up after an overrun; ``rt``: an overrun still
    sleeps)."""
    session = zenoh.open(raw_config("router" if shape.router == "sim" else "client", endpoint))
    ticker = _Ticker(_publisher(session, f"{prefix}/tick", shape.express), agents, seconds)
    publish = shape.sim_wake == "callback" and not rate
    ring = shape.sim_wake == "ring" and not rate
    keys = (
        [f"{prefix}/reply/*"] if shape.reply_subs == "one" or ring else [f"{prefix}/reply/{i}" for i in range(agents)]
    )

    def on_reply(sample: zenoh.Sample) -> None:
        ticker.replied(*REPLY.unpack(sample.payload.to_bytes()), publish)

    handler = zenoh.handlers.RingChannel(4 * agents) if ring else on_reply
    subs = [session.declare_subscriber(key, handler) for key in keys]
    if ring:  # the read blocks in zenoh: undeclaring its subscriber on a stop ends it
        threading.Thread(target=lambda: (stop.wait(), subs[0].undeclare()), daemon=True).start()
    with _closing():
        while not stop.is_set() and min(ticker.answered) < 0:  # start-up: until every agent heard tick 0
            ticker.put(0)
            _drain(ticker, subs[0] if ring else None, deadline)
        if rate:
            _pace(ticker, stop, rate, rt)
        else:
            _lockstep(ticker, stop, deadline, subs[0] if ring else None, publish)
    ticker.put(-1)
    if ticker.started is not None:
        rounds = ticker.k - ticker.first
        print(json.dumps({"rounds": rounds, "seconds": time.perf_counter() - ticker.started}), flush=True)
    for s in subs:
        with _closing():
            s.undeclare()
    session.close()


def _drain(ticker: _Ticker, ring, wait: float) -> None:
    """Take what came in ``wait`` s (a ring read: polled)."""
    end = time.monotonic() + wait
    while time.monotonic() < end:
        if ring is None or (sample := ring.try_recv()) is None:
            time.sleep(0.002)
        elif ticker.replied(*REPLY.unpack(sample.payload.to_bytes()), False):
            ticker.put(ticker.k)


def _lockstep(ticker: _Ticker, stop: threading.Event, deadline: float, ring, published: bool) -> None:
    """After start-up: tick after tick until the time is up; a tick whose answer was lost is resent."""
    if not published:
        ticker.put(ticker.k)
    while not stop.is_set() and not ticker.done:
        if ring is not None:
            sample = ring.recv()
            while sample is not None:
                if ticker.replied(*REPLY.unpack(sample.payload.to_bytes()), False):
                    ticker.put(ticker.k)
                sample = ring.try_recv()
            continue
        k = ticker.k
        with ticker.lock:
            moved = ticker.lock.wait_for(lambda k=k: ticker.k != k or ticker.done, timeout=deadline)
        if not ticker.done and (not moved or not published):  # lost, or the next tick is ours to publish
            ticker.put(ticker.k)


def _pace(ticker: _Ticker, stop: threading.Event, rate: float, rt: bool) -> None:
    """A tick every 1/rate s, whoever answered."""
    with ticker.lock:
        ticker.paced = True
    ticker.started, ticker.first = time.perf_counter(), ticker.k
    next_at = ticker.started
    while not stop.is_set() and time.perf_counter() - ticker.started < ticker.seconds:
        ticker.k += 1
        ticker.put(ticker.k)
        next_at += 1.0 / rate
        pause = next_at - time.perf_counter()
        if pause > 0:  # a short pause is a plain sleep: Event.wait's timed wait costs more CPU
            time.sleep(pause) if pause <= 0.05 else stop.wait(pause)
        else:
            next_at = time.perf_counter()
            if rt:
                time.sleep(realtime.MIN_PAUSE_S)


def pingpong_agent(
    endpoint: str, prefix: str, index: int, stop: threading.Event, shape: Shape = FASTEST, idle_s: float = 10.0
) -> None:
    """Answer every tick at once: from the zenoh callback itself, or from a thread blocked on a ring of one."""
    session = zenoh.open(raw_config("client", endpoint))
    pub = _publisher(session, f"{prefix}/reply/{index}", shape.express)
    heard = [time.monotonic()]

    def on_tick(sample: zenoh.Sample) -> None:
        k, _ = TICK.unpack(sample.payload.to_bytes())
        heard[0] = time.monotonic()
        if k < 0:
            stop.set()
        else:
            pub.put(REPLY.pack(k, index))

    if shape.agent_read == "callback":
        sub = session.declare_subscriber(f"{prefix}/tick", on_tick)
    else:
        sub = session.declare_subscriber(f"{prefix}/tick", zenoh.handlers.RingChannel(1))

        def read() -> None:
            with _closing():
                while (sample := sub.recv()) is not None:
                    on_tick(sample)

        threading.Thread(target=read, daemon=True).start()
    while not stop.wait(0.2) and time.monotonic() - heard[0] < idle_s:  # no tick for idle_s: the run is gone
        pass
    sub.undeclare()
    session.close()


class _closing:
    """A ring read ends with a ZError once its subscriber is undeclared."""

    def __enter__(self) -> None:
        return None

    def __exit__(self, kind, *_: object) -> bool:
        return kind is not None and issubclass(kind, zenoh.ZError)


def router(endpoint: str, stop: threading.Event) -> None:
    """A bare router process, for the shape whose router runs on its own."""
    with zenoh.open(raw_config("router", endpoint)):
        stop.wait()


def _main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(prog="python -m arph.bus.raw", description="a process of the raw zenoh baseline")
    sub = p.add_subparsers(dest="role", required=True)
    sim = sub.add_parser("pingpong-sim")
    agent = sub.add_parser("pingpong-agent")
    own = sub.add_parser("router")
    for q in (sim, agent, own):
        q.add_argument("--connect", required=True, help="the router's endpoint (the sim's or a router's: listen on it)")
    for q in (sim, agent):
        q.add_argument("--prefix", required=True)
        q.add_argument("--shape", type=Shape.parse, default=FASTEST)
        q.add_argument("--rt-priority", type=int, default=0, help="SCHED_FIFO priority (0: normal scheduling)")
    sim.add_argument("--agents", type=int, required=True)
    sim.add_argument("--seconds", type=float, required=True)
    sim.add_argument("--rate", type=float, default=None, help="fixed rate (Hz) instead of lockstep")
    agent.add_argument("--index", type=int, required=True)
    args = p.parse_args(argv)
    stop = threading.Event()  # SIGTERM/SIGINT: leave the loop and close the session (exiting with it open can hang)
    stop_on_signals(stop)
    if args.role == "router":
        router(args.connect, stop)
        return
    realtime.check_priority(args.rt_priority)
    rt = realtime.request(args.rt_priority, f"raw {args.role}")  # as arph's processes: before the session opens
    if args.role == "pingpong-sim":
        pingpong_sim(args.connect, args.prefix, args.agents, args.seconds, stop, args.shape, rate=args.rate, rt=rt)
    else:
        pingpong_agent(args.connect, args.prefix, args.index, stop, args.shape)


if __name__ == "__main__":
    _main()
