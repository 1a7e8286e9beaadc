"""The raw baseline of every bus benchmark: a bare zenoh ping-pong of the swarm's shape (one "simulator"
publishing a tick, one process per agent answering it), owing nothing to arph's codec or node: the
fastest honest implementation of the loop, which ``arph bench loop`` judges the swarm against.

Run as ``python -m arph.bus.raw pingpong-sim|pingpong-agent ...``: one process of the baseline.
"""

from __future__ import annotations

import argparse
import json
import struct
import threading
import time

import zenoh

from arph.bus import realtime
from arph.bus.node import stop_on_signals

TICK = struct.Struct("<qd")  # tick number, publish time (unix s); tick -1 ends the agents


REPLY = struct.Struct("<qi")  # tick number, agent index


def raw_config(mode: str, endpoint: str) -> zenoh.Config:
    """A plain zenoh config (loopback, no scouting), written out here so the baseline owes nothing to arph."""
    conf = zenoh.Config()
    conf.insert_json5("mode", json.dumps(mode))
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("listen/endpoints" if mode == "router" else "connect/endpoints", json.dumps([endpoint]))
    if mode == "client":
        conf.insert_json5("scouting/gossip/enabled", "false")
    return conf


def _publisher(session: zenoh.Session, key: str) -> zenoh.Publisher:
    # the same QoS as arph's publishers, so the ratio measures arph and not a setting
    return session.declare_publisher(key, congestion_control=zenoh.CongestionControl.DROP, express=False)


def pingpong_sim(
    endpoint: str,
    prefix: str,
    agents: int,
    seconds: float,
    stop: threading.Event,
    deadline: float = 0.05,
    rate: float | None = None,
    rt: bool = False,
) -> None:
    """Publish tick k, wait until every agent answered k, publish k+1; resend k after ``deadline`` (start-up).
    With ``rate``: once every agent answered, publish a tick every 1/rate s whoever answered, paced as
    arph's simulator paces its ticks (an absolute schedule, no catching up after an overrun; ``rt``: an
    overrun still sleeps, as there)."""
    session = zenoh.open(raw_config("client", endpoint))
    answered = [-1] * agents
    cond = threading.Condition()

    def on_reply(sample: zenoh.Sample) -> None:
        k, i = REPLY.unpack(sample.payload.to_bytes())
        with cond:
            answered[i] = max(answered[i], k)
            cond.notify()

    sub = session.declare_subscriber(f"{prefix}/reply/*", on_reply)
    pub = _publisher(session, f"{prefix}/tick")
    k, first, started, next_at = 0, 0, None, 0.0
    while not stop.is_set() and (started is None or time.perf_counter() - started < seconds):
        pub.put(TICK.pack(k, time.time()))
        if started is not None and rate:
            k += 1
            next_at += 1.0 / rate
            pause = next_at - time.perf_counter()
            if pause > 0:
                stop.wait(pause)
            else:
                next_at = time.perf_counter()
                if rt:
                    time.sleep(realtime.MIN_PAUSE_S)
            continue
        with cond:
            if not cond.wait_for(lambda k=k: min(answered) >= k, timeout=deadline):
                continue
        if started is None:
            started, first = time.perf_counter(), k
            next_at = started
        k += 1
    pub.put(TICK.pack(-1, time.time()))
    if started is not None:
        print(json.dumps({"rounds": k - first, "seconds": time.perf_counter() - started}), flush=True)
    sub.undeclare()
    session.close()


def pingpong_agent(endpoint: str, prefix: str, index: int, stop: threading.Event, idle_s: float = 10.0) -> None:
    """Answer every tick from the zenoh callback itself: the cheapest reply Python and zenoh allow."""
    session = zenoh.open(raw_config("client", endpoint))
    pub = _publisher(session, f"{prefix}/reply/{index}")
    heard = [time.monotonic()]

    def on_tick(sample: zenoh.Sample) -> None:
        k, _ = TICK.unpack(sample.payload.to_bytes())
        heard[0] = time.monotonic()
        if k < 0:
            stop.set()
        else:
            pub.put(REPLY.pack(k, index))

    sub = session.declare_subscriber(f"{prefix}/tick", on_tick)
    while not stop.wait(0.2) and time.monotonic() - heard[0] < idle_s:  # no tick for idle_s: the run is gone
        pass
    sub.undeclare()
    session.close()


def _main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(prog="python -m arph.bus.raw", description="a process of the raw zenoh baseline")
    sub = p.add_subparsers(dest="role", required=True)
    sim = sub.add_parser("pingpong-sim")
    agent = sub.add_parser("pingpong-agent")
    for q in (sim, agent):
        q.add_argument("--connect", required=True)
        q.add_argument("--prefix", required=True)
    sim.add_argument("--agents", type=int, required=True)
    sim.add_argument("--seconds", type=float, required=True)
    sim.add_argument("--rate", type=float, default=None, help="fixed rate (Hz) instead of lockstep")
    agent.add_argument("--index", type=int, required=True)
    for q in (sim, agent):
        q.add_argument("--rt-priority", type=int, default=0, help="SCHED_FIFO priority (0: normal scheduling)")
    args = p.parse_args(argv)
    realtime.check_priority(args.rt_priority)
    rt = realtime.request(args.rt_priority, f"raw {args.role}")  # as arph's processes: before the session opens
    stop = threading.Event()  # SIGTERM/SIGINT: leave the loop and close the session (exiting with it open can hang)
    stop_on_signals(stop)
    if args.role == "pingpong-sim":
        pingpong_sim(args.connect, args.prefix, args.agents, args.seconds, stop, rate=args.rate, rt=rt)
    else:
        pingpong_agent(args.connect, args.prefix, args.index, stop)


if __name__ == "__main__":
    _main()
