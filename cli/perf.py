"""``arph bench loop`` and ``arph bench compare``: how fast the real swarm runs, and how MSMA compares.

``loop`` starts a real swarm (``arph up`` as its own process) and watches it with its own zenoh
session: ticks/s, sense->act latency, period jitter, CPU% and RSS per process.  This machine is
shared and noisy, so an absolute figure means little; the same run therefore measures a RAW zenoh
baseline (the same number of processes doing a bare lockstep ping-pong, no arph code on the path)
and reports arph/raw.

``compare`` runs every controller (and IKPy when it is installed) on the same random reachable
goals with the same locked joints: fraction reached, time per goal, ticks.

Run as ``python -m arph.cli.perf pingpong-sim|pingpong-agent ...`` this module is one process of
the raw baseline; that half imports nothing of arph's on its message path.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import signal
import struct
import subprocess
import sys
import threading
import time
import uuid
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated

import msgspec
import numpy as np
import psutil
import typer
import zenoh
from rich.console import Console
from rich.markup import escape
from rich.table import Table

from arph.agents.methods import MethodError, controller
from arph.agents.msma import MsmaParams
from arph.bus import keys, realtime
from arph.bus.messages import Goal, encode
from arph.bus.node import stop_on_signals
from arph.bus.session import config, free_port, open_session
from arph.cli import ikpy_peer, parse
from arph.bus.client import SwarmError, call
from arph.cli.errors import fail
from arph.cli.ikpy_peer import TOLERANCE_M, has_ikpy
from arph.cli.options import RtPriority, arm_option, output_option, seed_option, write_output
from arph.sim.arm import Arm, ArmError, load_arm
from arph.bench.harness import DT, run_batch
from arph.sim.mobile import load_robot
from arph.sim.workspace import random_reachable_goals

console = Console(emoji=False)

DEFAULT_RATES = (500.0, 100.0)
DEFAULT_BROKEN = ("joint2=30", "joint4=-40")
GOAL_PERIOD_S = 0.5  # loop: switch between the two goals this often, so the agents always have work
GOALS = ((0.5, 0.3), (-0.3, 0.5))  # planar5: both reachable, far apart (the first two coordinates of spatial arms)
MOBILE_GOALS = ((0.05, 0.0, 0.0), (-0.05, 0.05, 0.0))  # a mobile arm: from its gripper at home, within the arm's reach
WARMUP_S = 0.5
START_TIMEOUT_S = 60.0


@dataclass(frozen=True)
class LoopSubject:
    """What ``bench loop`` runs: the swarm's arm, the agents that answer every tick (a mobile arm's base
    too: the raw baseline gets as many processes), and the two goals it alternates to keep them busy."""

    name: str
    agents: tuple[str, ...]
    goals: tuple[tuple[float, ...], ...]

    @classmethod
    def of(cls, arm: str) -> LoopSubject:
        model, body = load_robot(arm)
        if body is None:
            return cls(model.name, model.joints, tuple((*g, *[0.0] * (model.dim - 2)) for g in GOALS))
        ee = body.fk(*body.home())
        return cls(body.name, (*model.joints, keys.BASE), tuple(tuple((ee + d).tolist()) for d in MOBILE_GOALS))


# --- the raw baseline: bare zenoh ping-pong, self-contained ---------------------------------------------------------

TICK = struct.Struct("<qd")  # tick number, publish time (unix s); tick -1 ends the agents
REPLY = struct.Struct("<qi")  # tick number, agent index


def _zconfig(mode: str, endpoint: str) -> zenoh.Config:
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
    session = zenoh.open(_zconfig("client", endpoint))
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
    session = zenoh.open(_zconfig("client", endpoint))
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
    p = argparse.ArgumentParser(prog="python -m arph.cli.perf", description="a process of the raw zenoh baseline")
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
        realtime.add_flag(q)
    args = p.parse_args(argv)
    rt = realtime.request(args.rt_priority, f"raw {args.role}")  # as arph's processes: before the session opens
    stop = threading.Event()  # SIGTERM/SIGINT: leave the loop and close the session (exiting with it open can hang)
    stop_on_signals(stop)
    if args.role == "pingpong-sim":
        pingpong_sim(args.connect, args.prefix, args.agents, args.seconds, stop, rate=args.rate, rt=rt)
    else:
        pingpong_agent(args.connect, args.prefix, args.index, stop)


# --- watching a loop from outside ------------------------------------------------------------------------------------


class Recorder:
    """Receipt times of every tick and of every answer to it, appended from zenoh callbacks.

    ``list.append`` is atomic under the GIL, so the callbacks take no lock and stay short: the
    observer must disturb the loop it measures as little as it can.
    """

    def __init__(
        self,
        session: zenoh.Session,
        tick_key: str,
        reply_key: str,
        read_tick: Callable[[bytes], tuple[int, float]],
        read_reply: Callable[[bytes], int],
    ):
        self.ticks: list[tuple[int, float, float]] = []  # (tick, published at, received at), unix s
        self.replies: list[tuple[int, str, float]] = []  # (tick, who, received at)

        def on_tick(sample: zenoh.Sample) -> None:
            now = time.time()
            self.ticks.append((*read_tick(sample.payload.to_bytes()), now))

        def on_reply(sample: zenoh.Sample) -> None:
            now = time.time()
            self.replies.append((read_reply(sample.payload.to_bytes()), str(sample.key_expr), now))

        self.subs = [session.declare_subscriber(tick_key, on_tick), session.declare_subscriber(reply_key, on_reply)]

    def clear(self) -> None:
        self.ticks.clear()
        self.replies.clear()

    def snapshot(self) -> tuple[list, list]:
        return list(self.ticks), list(self.replies)

    def close(self) -> None:
        for s in self.subs:
            with contextlib.suppress(Exception):
                s.undeclare()


class _Stamp(msgspec.Struct, gc=False):
    """What the observer reads of a ``state`` or ``cmd`` sample; the other fields are skipped unread, as the raw
    observer reads a 16-byte struct: unpacking every field of every sample was the observer's cost on arph's side."""

    tick: int
    t: float = 0.0


_read_stamp = msgspec.msgpack.Decoder(_Stamp).decode


def _read_arph_tick(data: bytes) -> tuple[int, float]:
    m = _read_stamp(data)
    return m.tick, m.t


def _read_arph_reply(data: bytes) -> int:
    return _read_stamp(data).tick


def _read_raw_tick(data: bytes) -> tuple[int, float]:
    return TICK.unpack(data)


def _read_raw_reply(data: bytes) -> int:
    return REPLY.unpack(data)[0]


def _us(x: np.ndarray, q: float) -> float | None:
    return round(float(np.percentile(x, q)) * 1e6, 1) if len(x) else None


def loop_figures(ticks: list, replies: list, agents: int, period: float | None = None) -> dict:
    """Ticks/s, sense->act latency and period jitter from what a ``Recorder`` saw.

    Latency of tick k: from the tick's publish time to the receipt of the last of the ``agents``
    answers to k (only ticks every agent answered count; ``complete`` says what fraction did).
    Jitter: receipt intervals of consecutive ticks minus the nominal ``period``; the simulator's own
    jitter (``sim_jitter_*``): the same of the publish times the ticks carry (consecutive tick numbers only),
    which leaves out the bus and the observer.
    """
    out = {"ticks": len(ticks), "ticks_per_s": 0.0, "complete": 0.0, "latency_median_us": None,
           "latency_p99_us": None, "jitter_median_us": None, "jitter_p99_us": None, "sim_jitter_median_us": None,
           "sim_jitter_p99_us": None}  # fmt: skip
    if len(ticks) < 2:
        return out
    ticks = sorted(ticks, key=lambda x: x[2])
    k = np.array([x[0] for x in ticks])
    received = np.array([x[2] for x in ticks])
    out["ticks_per_s"] = round(float((k[-1] - k[0]) / (received[-1] - received[0])), 1)
    published = {x[0]: x[1] for x in ticks}
    answers: dict[int, dict[str, float]] = {}
    for tick, who, at in replies:
        answers.setdefault(tick, {}).setdefault(who, at)  # the first answer of each agent counts
    latency = np.array(
        [max(a.values()) - published[t] for t, a in answers.items() if len(a) >= agents and t in published]
    )
    out["complete"] = round(len(latency) / len(published), 4)
    out["latency_median_us"], out["latency_p99_us"] = _us(latency, 50), _us(latency, 99)
    if period:
        jitter = np.abs(np.diff(received) - period)
        out["jitter_median_us"], out["jitter_p99_us"] = _us(jitter, 50), _us(jitter, 99)
        k_pub, t_pub = np.array(sorted(published.items())).T.reshape(2, -1)
        sim = np.abs(np.diff(t_pub)[np.diff(k_pub) == 1] - period)
        out["sim_jitter_median_us"], out["sim_jitter_p99_us"] = _us(sim, 50), _us(sim, 99)
    return out


class Usage:
    """CPU% (over a window) and RSS of a set of processes, by name."""

    def __init__(self, procs: dict[str, psutil.Process]):
        self.procs = procs
        for p in procs.values():
            with contextlib.suppress(psutil.Error):
                p.cpu_percent(None)  # the first call only starts the window

    def read(self) -> dict[str, dict]:
        out = {}
        for name, p in self.procs.items():
            try:
                out[name] = {
                    "cpu_percent": round(p.cpu_percent(None), 1),
                    "rss_mb": round(p.memory_info().rss / 2**20, 1),
                    "fifo": realtime.is_fifo(p.pid),  # did --rt-priority take?
                }
            except psutil.Error:
                out[name] = {"cpu_percent": None, "rss_mb": None, "fifo": False}
        return out


def _swarm_processes(root: psutil.Process) -> dict[str, psutil.Process]:
    """The swarm's processes by role: ``arph up`` (supervisor + router), the simulator, one per agent."""
    out = {"supervisor": root}
    for child in root.children(recursive=True):
        with contextlib.suppress(psutil.Error):
            argv = child.cmdline()
            if "arph.sim.simulator" in argv:
                out["simulator"] = child
            elif "arph.agents.host" in argv:
                out[argv[argv.index("arph.agents.host") + 1]] = child
    return out


def _stop(proc: subprocess.Popen, descendants: list[psutil.Process]) -> None:
    """SIGINT, wait, then kill; then kill whatever it started and left behind (only those)."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    for p in descendants:
        with contextlib.suppress(psutil.Error):
            p.kill()  # psutil checks it is still the same process, not a reused pid


@contextlib.contextmanager
def _swarm(arm: str, clock: list[str]) -> Iterator[tuple[str, str, subprocess.Popen]]:
    """``arph up`` on a free loopback port under a unique swarm name, until every agent runs; always stopped."""
    endpoint, name = f"tcp/127.0.0.1:{free_port()}", f"perf{uuid.uuid4().hex[:8]}"
    argv = [sys.executable, "-m", "arph.cli.app", "up", "--headless", "--listen", endpoint, "--swarm", name,
            "--arm", arm, "--mode", "model", *clock]  # fmt: skip
    proc = subprocess.Popen(argv, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    descendants: list[psutil.Process] = []
    try:
        deadline = time.monotonic() + START_TIMEOUT_S
        while True:
            if proc.poll() is not None:
                raise RuntimeError(f"arph up exited with code {proc.returncode} before the swarm ran")
            if time.monotonic() > deadline:
                raise RuntimeError(f"the swarm did not run within {START_TIMEOUT_S:g} s")
            with contextlib.suppress(SwarmError):
                status = call("status", {}, endpoint, name)
                if status["agents"] and all(a["state"] == "running" for a in status["agents"]):
                    break
            time.sleep(0.05)
        descendants = _children(proc)
        yield endpoint, name, proc
    finally:  # those seen at start (in case it died and they were orphaned) and those now (restarted agents)
        _stop(proc, list({p.pid: p for p in [*descendants, *_children(proc)]}.values()))


def _children(proc: subprocess.Popen) -> list[psutil.Process]:
    try:
        return psutil.Process(proc.pid).children(recursive=True)
    except psutil.Error:
        return []


def _window(rec: Recorder, usage_of: Callable[[], Usage], seconds: float, every: Callable[[], None] | None) -> tuple:
    """Warm up, then record ``seconds``, calling ``every`` each GOAL_PERIOD_S; what was seen and the usage."""
    time.sleep(WARMUP_S)
    rec.clear()
    usage = usage_of()
    end = time.monotonic() + seconds
    while (left := end - time.monotonic()) > 0:
        if every is not None:
            every()
        time.sleep(min(GOAL_PERIOD_S, left))
    ticks, replies = rec.snapshot()
    return ticks, replies, usage.read()


def measure_swarm(
    arm: str, subject: LoopSubject, clock: list[str], seconds: float, period: float | None, rt_priority: int = 0
) -> dict:
    """One swarm of ``arm`` (name or file, ``subject`` loaded) under one clock: loop figures, CPU% and RSS
    (with ``rt_priority``: ``arph up --rt-priority``)."""
    with _swarm(arm, [*clock, *realtime.argv(rt_priority)]) as (endpoint, name, proc):
        session = open_session(config("client", connect=[endpoint]))
        # the tick as the agents receive it (``state``), as the raw observer hears the raw agents' tick: watching
        # pose/ee instead would make the simulator build and publish a sample that only the observer wants
        rec = Recorder(session, keys.state(name), keys.cmd(name), _read_arph_tick, _read_arph_reply)
        goals = [Goal(p=list(g)) for g in subject.goals]
        turn = [0]

        def next_goal() -> None:  # put straight on the goal key, as any client may: no session per goal
            session.put(keys.goal(name), encode(goals[turn[0] % 2]))
            turn[0] += 1

        try:
            next_goal()
            procs = _swarm_processes(psutil.Process(proc.pid))
            ticks, replies, usage = _window(rec, lambda: Usage(procs), seconds, next_goal)
        finally:
            rec.close()
            session.close()
    figures = loop_figures(ticks, replies, len(subject.agents), period)
    figures["processes"] = usage
    figures["cpu_percent_total"] = round(sum(u["cpu_percent"] or 0 for u in usage.values()), 1)
    return figures


def measure_raw(names: tuple[str, ...], seconds: float, rate: float | None = None, rt_priority: int = 0) -> dict:
    """1 "simulator" + one process per name in lockstep ping-pong through a router in this process
    (with ``rate``: ticks at that fixed rate, every agent answering each, for the jitter floor; with
    ``rt_priority``: every one of them under SCHED_FIFO, as ``arph up --rt-priority`` runs its own)."""
    endpoint, prefix = f"tcp/127.0.0.1:{free_port()}", f"raw/{uuid.uuid4().hex[:8]}"
    router = zenoh.open(_zconfig("router", endpoint))
    observer = zenoh.open(_zconfig("client", endpoint))  # watches through the router, as it watches arph
    rec = Recorder(observer, f"{prefix}/tick", f"{prefix}/reply/*", _read_raw_tick, _read_raw_reply)
    base = [sys.executable, "-m", "arph.cli.perf"]
    where = ["--connect", endpoint, "--prefix", prefix, *realtime.argv(rt_priority)]
    argvs = {"simulator": [*base, "pingpong-sim", *where, "--agents", str(len(names)), "--seconds", str(seconds + 5),
                           *(["--rate", str(rate)] if rate else [])]}  # fmt: skip
    argvs |= {name: [*base, "pingpong-agent", *where, "--index", str(i)] for i, name in enumerate(names)}
    procs: dict[str, subprocess.Popen] = {}
    try:
        for who, argv in argvs.items():
            procs[who] = subprocess.Popen(
                argv, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
            )
        deadline = time.monotonic() + START_TIMEOUT_S
        while not any(k > 0 for k, _, _ in rec.ticks):  # tick 1 means every agent answered tick 0
            if time.monotonic() > deadline or procs["simulator"].poll() is not None:
                raise RuntimeError("the raw ping-pong did not start")
            time.sleep(0.02)
        pids = {who: psutil.Process(p.pid) for who, p in procs.items()}
        ticks, replies, usage = _window(rec, lambda: Usage(pids), seconds, None)
    finally:
        rec.close()
        for p in procs.values():
            if p.poll() is None:
                p.terminate()
        for p in procs.values():
            try:
                p.wait(5)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
        observer.close()
        router.close()
    figures = loop_figures(ticks, replies, len(names), 1.0 / rate if rate else None)
    figures["processes"] = usage
    figures["cpu_percent_total"] = round(sum(u["cpu_percent"] or 0 for u in usage.values()), 1)
    return figures


def realtime_bus_threads(priority: int) -> None:
    """Start this process's zenoh runtime threads under SCHED_FIFO: they are shared by all its sessions and
    started at the first open, so a throwaway session is opened and closed with this thread real-time for the
    moment.  Then the raw baseline's router (in this process) is real-time as arph's is under ``arph up
    --rt-priority`` (``Node(runtime_priority=...)``), and both observers' zenoh threads are.  Their Python
    callback threads are not: under SCHED_FIFO two of them contending for the GIL on a busy machine starve
    one another (the reply thread fell 0.04-0.4 s behind in lockstep, the latency with it)."""
    with realtime.during(priority, "bench"):
        open_session(config("peer")).close()


def _ratio(a: float | None, b: float | None) -> float | None:
    return round(a / b, 3) if a and b else None


def loop(
    arm: Annotated[str, arm_option("Built-in arm name or model file.")] = "planar5",
    seconds: Annotated[float, typer.Option(help="Seconds each clock is measured.")] = 5.0,
    rate: Annotated[
        list[float] | None, typer.Option(help="Fixed rates (Hz) to measure after lockstep; repeatable [500, 100].")
    ] = None,
    json_out: Annotated[Path | None, output_option("--json", help="Write every figure as JSON here.")] = None,
    rt_priority: RtPriority = 0,
) -> None:
    """Measure a real swarm's loop (ticks/s, sense->act latency, jitter, CPU, RSS) against bare zenoh."""
    rates = list(rate) if rate else list(DEFAULT_RATES)
    try:
        subject = LoopSubject.of(arm)
        parse.between(seconds, "--seconds", 0.5, 600)
        for r in rates:
            parse.between(r, "--rate", 1, 5000, " Hz")
        realtime.check_priority(rt_priority)
    except (ArmError, ValueError) as exc:
        raise fail(str(exc)) from None

    clocks: dict[str, dict] = {}
    if rt_priority:
        console.print(f"SCHED_FIFO priority {rt_priority} for both: simulator, agents, router threads (rt marks)")
        realtime_bus_threads(rt_priority)
    try:
        console.print(
            escape(f"lockstep swarm of {subject.name} ({len(subject.agents)} agents, model mode): {seconds:g} s ...")
        )
        clocks["lockstep"] = measure_swarm(arm, subject, ["--lockstep"], seconds, None, rt_priority)
        console.print(f"raw zenoh ping-pong (1 + {len(subject.agents)} processes): {seconds:g} s ...")
        raw = measure_raw(
            subject.agents, seconds, None, rt_priority
        )  # right after lockstep: the ratio's two sides see the same load
        raw_rates: dict[str, dict] = {}
        for r in rates:
            console.print(f"{r:g} Hz swarm: {seconds:g} s ...")
            clocks[f"rate_{r:g}"] = measure_swarm(arm, subject, ["--rate", str(r)], seconds, 1.0 / r, rt_priority)
            console.print(f"raw zenoh at {r:g} Hz (1 + {len(subject.agents)} processes): {seconds:g} s ...")
            raw_rates[f"rate_{r:g}"] = measure_raw(
                subject.agents, seconds, r, rt_priority
            )  # the jitter this machine allows
    except RuntimeError as exc:
        raise fail(str(exc), code=1) from None
    lock = clocks["lockstep"]
    ratio = {
        "ticks_per_s": _ratio(lock["ticks_per_s"], raw["ticks_per_s"]),
        "latency_median": _ratio(lock["latency_median_us"], raw["latency_median_us"]),
        "latency_p99": _ratio(lock["latency_p99_us"], raw["latency_p99_us"]),
    }
    for name, f in raw_rates.items():
        ratio[f"jitter_p99_{name}"] = _ratio(clocks[name]["jitter_p99_us"], f["jitter_p99_us"])
        ratio[f"sim_jitter_p99_{name}"] = _ratio(clocks[name]["sim_jitter_p99_us"], f["sim_jitter_p99_us"])
    console.print(_loop_table(clocks, raw, ratio, raw_rates))
    console.print(_process_table(clocks, raw))
    if json_out is not None:
        result = {"arm": subject.name, "agents": len(subject.agents), "seconds": seconds, "rt_priority": rt_priority,
                  "clocks": clocks, "raw": raw,
                  "raw_rates": raw_rates, "ratio_arph_over_raw": ratio}  # fmt: skip
        write_output(json_out, json.dumps(result, indent=1))
        console.print(f"wrote {escape(str(json_out))}")


def _n(x: float | None, fmt: str = "{:.0f}") -> str:
    return "-" if x is None else fmt.format(x)


def _loop_table(clocks: dict, raw: dict, ratio: dict, raw_rates: dict | None = None) -> Table:
    table = Table(
        title="loop (µs): latency = publish -> all answers in; jitter = |interval - period| of receipts, "
        "and of the simulator's publish times (sim)"
    )
    for col in ("clock", "ticks/s", "answ.", "lat med", "lat p99", "jit med", "jit p99", "sim p99", "CPU%"):
        table.add_column(col, justify="right", no_wrap=col == "clock")
    rows = [(name.replace("rate_", "") + (" Hz" if name != "lockstep" else ""), f) for name, f in clocks.items()]
    rows += [("raw " + name.replace("rate_", "") + " Hz", f) for name, f in (raw_rates or {}).items()]
    for label, f in [*rows, ("raw", raw)]:
        table.add_row(
            label, _n(f["ticks_per_s"], "{:.1f}"), f"{f['complete']:.1%}", _n(f["latency_median_us"]),
            _n(f["latency_p99_us"]), _n(f["jitter_median_us"]), _n(f["jitter_p99_us"]), _n(f["sim_jitter_p99_us"]),
            _n(f["cpu_percent_total"]),
        )  # fmt: skip
    table.add_row(
        "arph/raw", _n(ratio["ticks_per_s"], "{:.3f}"), "", _n(ratio["latency_median"], "{:.2f}"),
        _n(ratio["latency_p99"], "{:.2f}"), "", "", "", "", style="bold",
    )  # fmt: skip
    for name in raw_rates or {}:
        label = name.replace("rate_", "") + " Hz arph/raw"
        sim = _n(ratio.get(f"sim_jitter_p99_{name}"), "{:.2f}")
        table.add_row(label, "", "", "", "", "", _n(ratio[f"jitter_p99_{name}"], "{:.2f}"), sim, "", style="bold")
    return table


def _process_table(clocks: dict, raw: dict) -> Table:
    table = Table(title="per process: CPU % over the window / RSS MB (rt: under SCHED_FIFO)")
    table.add_column("process")
    runs = {**clocks, "raw": raw}
    for name in runs:
        table.add_column(name.replace("rate_", "") + (" Hz" if name.startswith("rate_") else ""), justify="right")
    names = list(dict.fromkeys(p for f in runs.values() for p in f["processes"]))
    for p in names:
        cells = []
        for f in runs.values():
            u = f["processes"].get(p)
            rt = " rt" if u and u.get("fifo") else ""
            cells.append("" if u is None else f"{_n(u['cpu_percent'])} / {_n(u['rss_mb'], '{:.1f}')}{rt}")
        table.add_row(p, *cells)
    return table


# --- compare: every controller on the same goals ---------------------------------------------------------------------

BATCH_METHODS = (("msma-model", "msma", "model"), ("msma-blind", "msma", "blind"), ("md", "md", "model"),
                 ("dls", "dls", "model"))  # fmt: skip
COMPARED = (*(name for name, _, _ in BATCH_METHODS), "ikpy")


def run_ikpy(model: Arm, locked: dict[int, float], goals: np.ndarray) -> dict:
    """IKPy from the start pose for every goal; reached is judged by OUR forward kinematics of its answer."""
    q, setup, seconds = ikpy_peer.solve(model, locked, goals)
    return _method_row(ikpy_peer.reached(model, q, goals), None, seconds, len(goals)) | {"setup_s": round(setup, 3)}


def _method_row(reached: np.ndarray, ticks: np.ndarray | None, seconds: float, n: int) -> dict:
    done = None if ticks is None or not reached.any() else float(np.median(ticks[reached]))
    return {"reached": int(reached.sum()), "fraction": round(float(reached.mean()), 4),
            "per_goal_ms": round(seconds / n * 1e3, 3), "batch_s": round(seconds, 3), "median_ticks": done}  # fmt: skip


def _process_seconds(arm: str, method: str, mode: str, broken: list[str], n: int, seed: int, max_ticks: int) -> float:
    """Wall time of ``arph bench coverage`` on the same goals as its own process: start-up included."""
    argv = ["-m", "arph.cli.app", "bench", "coverage", "--arm", arm, "--method", method, "--mode", mode,
            "--random", str(n), "--seed", str(seed), "--max-ticks", str(max_ticks)]  # fmt: skip
    return _wall(argv + [a for b in broken for a in ("--broken", b)])


def _ikpy_process_seconds(arm: str, broken: list[str], n: int, seed: int) -> float:
    """Wall time of IKPy on the same goals as its own process (``python -m arph.cli.ikpy_peer``)."""
    argv = ["-m", "arph.cli.ikpy_peer", "--arm", arm, "--goals", str(n), "--seed", str(seed)]
    # one OpenBLAS thread, as ``arph bench coverage`` sets for itself: the same start-up terms
    env = {"OPENBLAS_NUM_THREADS": "1"} | dict(os.environ)
    return _wall(argv + [a for b in broken for a in ("--broken", b)], env)


def _wall(argv: list[str], env: dict[str, str] | None = None) -> float:
    started = time.perf_counter()
    subprocess.run([sys.executable, *argv], stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                   stderr=subprocess.DEVNULL, check=True, env=env)  # fmt: skip
    return round(time.perf_counter() - started, 3)


def compare(
    arm: Annotated[str, arm_option("Built-in arm name or model file.")] = "planar5",
    broken: Annotated[
        list[str] | None, typer.Option(help="Lock NAME at DEG degrees (repeatable) [joint2=30, joint4=-40].")
    ] = None,
    goals: Annotated[int, typer.Option(help="How many random reachable goals.")] = 500,
    seed: Annotated[int, seed_option("Seed of the goals and of the agents' random choices.")] = 0,
    max_ticks: Annotated[int, typer.Option(help="Give up on a goal after this many ticks.")] = 60000,
    process: Annotated[bool, typer.Option(help="Also time each batch method as its own process.")] = False,
    only: Annotated[
        list[str] | None,
        typer.Option("--method", help="Run only this method (repeatable): " + ", ".join(COMPARED) + "."),
    ] = None,
    json_out: Annotated[Path | None, output_option("--json", help="Write every figure as JSON here.")] = None,
) -> None:
    """MSMA (model, blind), MD, DLS and IKPy (if installed) on the same goals with the same locked joints."""
    broken = list(broken) if broken else list(DEFAULT_BROKEN)
    try:
        model = load_arm(arm)
        locked = parse.broken(model, broken)
        parse.count(goals, "--goals", 1, parse.MAX_GOALS)
        parse.count(max_ticks, "--max-ticks", 1, parse.MAX_TICKS)
        unknown = sorted(set(only or ()) - set(COMPARED))
        if unknown:
            raise ValueError(f"unknown method {', '.join(unknown)}; valid: {', '.join(COMPARED)}")
        chosen = [m for m in BATCH_METHODS if not only or m[0] in only]
        targets = random_reachable_goals(model, locked, goals, seed)
        controllers = {name: controller(method, model, mode, DT, MsmaParams(seed=seed))
                       for name, method, mode in chosen}  # fmt: skip
    except (ArmError, MethodError, ValueError) as exc:
        raise fail(str(exc)) from None

    names = {model.joints[j]: round(float(np.degrees(a)), 6) for j, a in locked.items()}
    console.print(escape(f"{goals} random reachable goals on {model.name}, broken {names}, seed {seed}"))
    methods: dict[str, dict] = {}
    for name, method, mode in chosen:
        r = run_batch(model, controllers[name], targets, sensing=mode, locked=locked, tolerance=TOLERANCE_M,
                      max_ticks=max_ticks)  # fmt: skip
        methods[name] = _method_row(r.reached, r.ticks, r.seconds, goals)
        if process:
            methods[name]["process_s"] = _process_seconds(arm, method, mode, broken, goals, seed, max_ticks)
    notes = []
    if only and "ikpy" not in only:
        pass  # not asked for
    elif not has_ikpy():
        notes.append("IKPy is not installed: skipped (pip install ikpy to compare with it)")
    elif model.dim != 2:
        notes.append(f"IKPy: only planar arms are built here, not {model.name}: skipped")
    else:
        methods["ikpy"] = run_ikpy(model, locked, targets)
        if process:
            methods["ikpy"]["process_s"] = _ikpy_process_seconds(arm, broken, goals, seed)
    ikpy, msma = methods.get("ikpy", {}), methods.get("msma-model", {})
    ratio = _ratio(ikpy.get("per_goal_ms"), msma.get("per_goal_ms"))
    # The target's ratio: IKPy's solve alone against msma-model's whole process, start-up included.
    strict = _ratio(ikpy.get("per_goal_ms"), msma.get("process_s", 0) * 1e3 / goals)
    both = _ratio(ikpy.get("process_s"), msma.get("process_s"))  # each as its own process
    console.print(_compare_table(methods, goals, max_ticks))
    if ratio is not None:
        console.print(f"IKPy per-goal time / msma-model per-goal time: [bold]{ratio:.2f}[/]")
    if strict is not None:
        console.print(f"IKPy per-goal time / msma-model's whole process per goal: [bold]{strict:.2f}[/]")
    if both is not None:
        console.print(f"both as their own processes, IKPy / msma-model: [bold]{both:.2f}[/]")
    for note in notes:
        console.print(escape(note))
    if json_out is not None:
        result = {"arm": model.name, "broken": names, "goals": goals, "seed": seed, "tolerance_m": TOLERANCE_M,
                  "max_ticks": max_ticks, "methods": methods, "ikpy_over_msma_model": ratio,
                  "ikpy_over_msma_model_process": strict, "ikpy_process_over_msma_model_process": both,
                  "notes": notes}  # fmt: skip
        write_output(json_out, json.dumps(result, indent=1))
        console.print(f"wrote {escape(str(json_out))}")


def _compare_table(methods: dict, n: int, max_ticks: int) -> Table:
    table = Table(title=f"compare: {n} goals from the start pose, reached = within 1 mm, at most {max_ticks} ticks")
    for col in ("method", "reached", "fraction", "ms / goal", "median ticks", "process s"):
        table.add_column(col, justify="right")
    for name, m in methods.items():
        table.add_row(name, f"{m['reached']}/{n}", f"{m['fraction']:.1%}", f"{m['per_goal_ms']:.2f}",
                      _n(m["median_ticks"]), _n(m.get("process_s"), "{:.2f}"))  # fmt: skip
    return table


if __name__ == "__main__":
    _main()
