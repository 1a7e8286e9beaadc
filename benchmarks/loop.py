"""How fast the real swarm runs: a swarm (``arph up`` as its own process) watched by its own zenoh session,
ticks/s, sense->act latency, period jitter, CPU% and RSS per process; and the same of the raw baseline
(``arph.bus.raw``) in the same run, so that a figure on a shared, noisy machine means something as a ratio.
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
import subprocess
import sys
import time
import uuid
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import msgspec
import numpy as np
import psutil

from arph.bench.compare import ratio_of
from arph.bench.launcher import LocalSwarm, wait_for
from arph.bus import keys, realtime
from arph.bus.messages import Goal, encode
from arph.bus.raw import FASTEST, REPLY, TICK, Shape, raw_config
from arph.bus.session import config, free_port, open_session
from arph.sim.robots import load_robot

DEFAULT_RATES = (500.0, 100.0)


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


class Recorder:
    """Receipt times of every tick and of every answer to it, appended from zenoh callbacks.

    ``list.append`` is atomic under the GIL, so the callbacks take no lock and stay short: the
    observer must disturb the loop it measures as little as it can.
    """

    def __init__(
        self,
        session: Any,
        tick_key: str,
        reply_key: str,
        read_tick: Callable[[bytes], tuple[int, float]],
        read_reply: Callable[[bytes], int],
    ):
        self.ticks: list[tuple[int, float, float]] = []  # (tick, published at, received at), unix s
        self.replies: list[tuple[int, str, float]] = []  # (tick, who, received at)

        def on_tick(sample: Any) -> None:
            now = time.time()
            self.ticks.append((*read_tick(sample.payload.to_bytes()), now))

        def on_reply(sample: Any) -> None:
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
    ``late``: the fraction of ticks not answered by every agent within ``period`` (a deadline miss).
    Jitter: receipt intervals of consecutive ticks minus the nominal ``period``; the simulator's own
    jitter (``sim_jitter_*``): the same of the publish times the ticks carry (consecutive tick numbers only),
    which leaves out the bus and the observer.
    """
    out = {"ticks": len(ticks), "ticks_per_s": 0.0, "complete": 0.0, "latency_median_us": None,
           "latency_p99_us": None, "jitter_median_us": None, "jitter_p99_us": None, "sim_jitter_median_us": None,
           "sim_jitter_p99_us": None, "late": None}  # fmt: skip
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
    if period:  # late: not answered by every agent within the period (deadline misses)
        out["late"] = round(1 - float(np.sum(latency <= period)) / len(published), 4)
        jitter = np.abs(np.diff(received) - period)
        out["jitter_median_us"], out["jitter_p99_us"] = _us(jitter, 50), _us(jitter, 99)
        k_pub, t_pub = np.array(sorted(published.items())).T.reshape(2, -1)
        sim = np.abs(np.diff(t_pub)[np.diff(k_pub) == 1] - period)
        out["sim_jitter_median_us"], out["sim_jitter_p99_us"] = _us(sim, 50), _us(sim, 99)
    return out


def cpu_ns(pid: int) -> int | None:
    """The CPU time of every live thread of ``pid`` in ns, from the scheduler's own account
    (``/proc/PID/task/*/schedstat``): psutil's figure counts clock ticks of 10 ms, coarser than what an
    agent spends in a window of seconds.  None where there is no schedstat."""
    total = 0
    try:
        tasks = os.listdir(f"/proc/{pid}/task")
    except OSError:
        return None
    for task in tasks:
        try:
            with open(f"/proc/{pid}/task/{task}/schedstat") as f:
                total += int(f.read().split()[0])
        except (OSError, ValueError, IndexError):
            continue  # a thread that ended in between
    return total


class Usage:
    """CPU% (over a window) and RSS of a set of processes, by name."""

    def __init__(self, procs: dict[str, psutil.Process]):
        self.procs = procs
        self.since = time.monotonic()
        self.start = {name: cpu_ns(p.pid) for name, p in procs.items()}
        for p in procs.values():
            with contextlib.suppress(psutil.Error):
                p.cpu_percent(None)  # the first call only starts the window

    def read(self) -> dict[str, dict]:
        out, elapsed = {}, time.monotonic() - self.since
        for name, p in self.procs.items():
            try:
                start, now = self.start[name], cpu_ns(p.pid)
                busy = (now - start) / elapsed / 1e7 if start is not None and now is not None else p.cpu_percent(None)
                out[name] = {
                    "cpu_percent": round(busy, 2),
                    "rss_mb": round(p.memory_info().rss / 2**20, 1),
                    "fifo": realtime.is_fifo(p.pid),  # did --rt-priority take?
                }
            except psutil.Error:
                out[name] = {"cpu_percent": None, "rss_mb": None, "fifo": False}
        return out


def _window(
    recs: list[Recorder], usage_of: Callable[[], Usage], seconds: float, every: Callable[[], None] | None
) -> tuple:
    """Warm up, then record ``seconds``, calling ``every`` each GOAL_PERIOD_S; what each recorder saw, and the usage."""
    time.sleep(WARMUP_S)
    for rec in recs:
        rec.clear()
    usage = usage_of()
    end = time.monotonic() + seconds
    while (left := end - time.monotonic()) > 0:
        if every is not None:
            every()
        time.sleep(min(GOAL_PERIOD_S, left))
    return [rec.snapshot() for rec in recs], usage.read()


def combined(runs: list[tuple[list, list]], agents: int, period: float | None, usage: dict[str, dict]) -> dict:
    """The loop figures of one or more loops measured at once (on one router): per swarm, their mean, and the
    usage of every process (``i:name``, i counting the loops from 0, when there are several)."""
    each = [loop_figures(ticks, replies, agents, period) for ticks, replies in runs]
    figures = dict(each[0])
    if len(each) > 1:
        for key, value in figures.items():
            values = [f[key] for f in each if f[key] is not None]
            figures[key] = round(float(np.mean(values)), 4) if values and isinstance(value, float) else value
        figures["each"] = each
    figures["processes"] = usage
    figures["cpu_percent_total"] = round(sum(u["cpu_percent"] or 0 for u in usage.values()), 1)
    return figures


def measure_swarm(
    arm: str,
    subject: LoopSubject,
    clock: list[str],
    seconds: float,
    period: float | None,
    rt_priority: int = 0,
    mode: str = "model",
    swarms: int = 1,
) -> dict:
    """``swarms`` swarms of ``arm`` (name or file, ``subject`` loaded) on one router (the first one's) under one
    clock: loop figures, CPU% and RSS (with ``rt_priority``: ``arph up --rt-priority``)."""
    argv = ("--arm", arm, "--mode", mode, *clock, *realtime.argv(rt_priority))
    with contextlib.ExitStack() as stack:
        first = stack.enter_context(LocalSwarm(*argv, timeout=START_TIMEOUT_S))
        endpoint = first.endpoint
        more = [
            LocalSwarm(*argv, "--connect", endpoint, endpoint=endpoint, timeout=START_TIMEOUT_S)
            for _ in range(swarms - 1)
        ]
        for swarm in more:  # started at once, each taken down whatever happens
            stack.callback(swarm.close)
            swarm.launch()
        group = [first, *(swarm.ready() for swarm in more)]
        session = open_session(config("client", connect=[endpoint]))
        stack.callback(session.close)
        # the tick as the agents receive it (``state``), as the raw observer hears the raw agents' tick: watching
        # pose/ee instead would make the simulator build and publish a sample that only the observer wants
        recs = [
            Recorder(session, keys.state(s.name), keys.cmd(s.name), _read_arph_tick, _read_arph_reply) for s in group
        ]
        for rec in recs:
            stack.callback(rec.close)
        goals = [encode(Goal(p=list(g))) for g in subject.goals]
        turn = [0]

        def next_goal() -> None:  # put straight on the goal key, as any client may: no session per goal
            for s in group:
                session.put(keys.goal(s.name), goals[turn[0] % 2])
            turn[0] += 1

        next_goal()
        procs = {
            f"{i}:{who}" if swarms > 1 else who: p for i, s in enumerate(group) for who, p in s.processes().items()
        }
        runs, usage = _window(recs, lambda: Usage(procs), seconds, next_goal)
    return combined(runs, len(subject.agents), period, usage)


def measure_raw(
    names: tuple[str, ...],
    seconds: float,
    rate: float | None = None,
    rt_priority: int = 0,
    shape: Shape = FASTEST,
    swarms: int = 1,
) -> dict:
    """``swarms`` times 1 "simulator" + one process per name in ping-pong on one router, built as ``shape``
    says (the router in this process, in the first simulator's or in its own), watched through that router
    (with ``rate``: ticks at that fixed rate, every agent answering each, for the jitter floor; with
    ``rt_priority``: every one of them under SCHED_FIFO, as ``arph up --rt-priority`` runs its own)."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    prefixes = [f"raw/{uuid.uuid4().hex[:8]}" for _ in range(swarms)]
    base = [sys.executable, "-m", "arph.bus.raw"]
    argvs = {"router": [*base, "router", "--connect", endpoint]} if shape.router == "own" else {}
    for i, prefix in enumerate(prefixes):
        # the first simulator hosts the router (shape "sim"); the others are its clients, as the agents are
        mine = shape if i == 0 or shape.router != "sim" else dataclasses.replace(shape, router="own")
        where = ["--connect", endpoint, "--prefix", prefix, *realtime.argv(rt_priority), *mine.argv()]
        at = f"{i}:" if swarms > 1 else ""
        argvs[f"{at}simulator"] = [*base, "pingpong-sim", *where, "--agents", str(len(names)), "--seconds",
                                   str(seconds + 5), *(["--rate", str(rate)] if rate else [])]  # fmt: skip
        argvs |= {f"{at}{name}": [*base, "pingpong-agent", *where, "--index", str(j)] for j, name in enumerate(names)}
    router = open_session(raw_config("router", endpoint)) if shape.router == "observer" else None
    procs: dict[str, subprocess.Popen] = {}
    observer, recs = None, []
    host = {"own": "router", "sim": "0:simulator" if swarms > 1 else "simulator"}.get(shape.router)
    try:
        for who in sorted(argvs, key=lambda who: who != host):  # the router's process first
            procs[who] = subprocess.Popen(
                argvs[who], stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
            )
            if who == host:  # the rest connect once its router listens
                observer = wait_for(lambda: _open_or_none(endpoint), START_TIMEOUT_S, f"the raw {host}'s router")
        if observer is None:
            observer = open_session(raw_config("client", endpoint))  # watches through the router, as it watches arph
        for prefix in prefixes:
            recs.append(Recorder(observer, f"{prefix}/tick", f"{prefix}/reply/*", _read_raw_tick, _read_raw_reply))
        sims = [p for who, p in procs.items() if who.endswith("simulator")]
        wait_for(lambda: all(any(k > 0 for k, _, _ in rec.ticks) for rec in recs), START_TIMEOUT_S,  # every agent answered tick 0
                 "the raw ping-pong's first tick", alive=lambda: any(p.poll() is not None for p in sims) and "a simulator exited")  # fmt: skip
        pids = {who: psutil.Process(p.pid) for who, p in procs.items()}
        runs, usage = _window(recs, lambda: Usage(pids), seconds, None)
    finally:
        for rec in recs:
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
        if observer is not None:
            observer.close()
        if router is not None:
            router.close()
    figures = combined(runs, len(names), 1.0 / rate if rate else None, usage)
    figures["shape"] = shape.label
    return figures


def _open_or_none(endpoint: str) -> Any:
    """A client session to ``endpoint`` once something listens there (None before)."""
    try:
        return open_session(raw_config("client", endpoint))
    except Exception:
        return None


def realtime_bus_threads(priority: int) -> None:
    """Start this process's zenoh runtime threads under SCHED_FIFO: they are shared by all its sessions and
    started at the first open, so a throwaway session is opened and closed with this thread real-time for the
    moment.  Then the raw baseline's router (in this process) is real-time as arph's is under ``arph up
    --rt-priority`` (``Node(runtime_priority=...)``), and both observers' zenoh threads are.  Their Python
    callback threads are not: under SCHED_FIFO two of them contending for the GIL on a busy machine starve
    one another (the reply thread fell 0.04-0.4 s behind in lockstep, the latency with it)."""
    with realtime.during(priority, "bench"):
        open_session(config("peer")).close()


def measure_loop(
    arm: str,
    subject: LoopSubject,
    seconds: float,
    rates: list[float],
    rt_priority: int = 0,
    say: Callable[[str], None] = print,
) -> dict:
    """The swarm in lockstep and at each fixed rate, each right next to the raw baseline of the same shape
    (so the ratio's two sides see the same load): every figure, and arph/raw."""
    if rt_priority:
        realtime_bus_threads(rt_priority)
    n = len(subject.agents)
    say(f"lockstep swarm of {subject.name} ({n} agents, model mode): {seconds:g} s ...")
    clocks = {"lockstep": measure_swarm(arm, subject, ["--lockstep"], seconds, None, rt_priority)}
    say(f"raw zenoh ping-pong (1 + {n} processes): {seconds:g} s ...")
    raw = measure_raw(subject.agents, seconds, None, rt_priority)
    raw_rates: dict[str, dict] = {}
    for r in rates:
        say(f"{r:g} Hz swarm: {seconds:g} s ...")
        clocks[f"rate_{r:g}"] = measure_swarm(arm, subject, ["--rate", str(r)], seconds, 1.0 / r, rt_priority)
        say(f"raw zenoh at {r:g} Hz (1 + {n} processes): {seconds:g} s ...")
        raw_rates[f"rate_{r:g}"] = measure_raw(
            subject.agents, seconds, r, rt_priority
        )  # the jitter this machine allows
    lock = clocks["lockstep"]
    ratio = {
        "ticks_per_s": ratio_of(lock["ticks_per_s"], raw["ticks_per_s"]),
        "latency_median": ratio_of(lock["latency_median_us"], raw["latency_median_us"]),
        "latency_p99": ratio_of(lock["latency_p99_us"], raw["latency_p99_us"]),
    }
    for name, f in raw_rates.items():
        ratio[f"jitter_p99_{name}"] = ratio_of(clocks[name]["jitter_p99_us"], f["jitter_p99_us"])
        ratio[f"sim_jitter_p99_{name}"] = ratio_of(clocks[name]["sim_jitter_p99_us"], f["sim_jitter_p99_us"])
    return {"arm": subject.name, "agents": n, "seconds": seconds, "rt_priority": rt_priority, "clocks": clocks,
            "raw": raw, "raw_rates": raw_rates, "ratio_arph_over_raw": ratio}  # fmt: skip
