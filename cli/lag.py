"""``arph bench lag``: how old the swarm's data is when it reaches this host.

Every blackboard and end-effector sample carries the simulator's wall-clock stamp; the
age is receipt minus stamp, so it is exact between network namespaces of one machine and
as good as clock sync (PTP, chrony) between hosts. Run it next to the simulator's router
and on a far router: the difference is what each router hop (and its link) adds. With
``--trace`` every sample is written as a JSON line, which is how the multi-host test sees
the deadman stop a joint to the tick.
"""

from __future__ import annotations

import json
import threading
import time
from pathlib import Path
from typing import Annotated

import numpy as np
import typer
from rich.console import Console
from rich.markup import escape

from arph.bus import keys
from arph.bus.client import SwarmError
from arph.bus.messages import Blackboard, DropCounter, EePose, decode_or_drop
from arph.bus.node import stop_on_signals
from arph.cli import parse
from arph.cli.errors import fail
from arph.cli.options import (
    SwarmAddress,
    client_options,
    output_option,
    write_output,
)

console = Console(highlight=False, emoji=False)
FIRST_SAMPLE_S = 2.0  # nothing by then: say there is no swarm data here
MAX_SECONDS = 7 * 24 * 3600.0  # --seconds: a week of listening, longer is Ctrl-C's (0)


def summary(ages_s: list[float], ticks: list[int], received: list[float]) -> dict:
    """Median/p99/max age in ms and the longest silence between samples (pure, for tests)."""
    if not ages_s:
        return {"samples": 0}
    ms = np.asarray(ages_s) * 1e3
    gaps = np.diff(np.asarray(received)) * 1e3 if len(received) > 1 else np.zeros(1)
    return {
        "samples": len(ms), "ticks": len(set(ticks)), "median_ms": float(np.median(ms)),
        "p99_ms": float(np.percentile(ms, 99)), "max_ms": float(ms.max()), "max_gap_ms": float(gaps.max()),
    }  # fmt: skip


@client_options
def lag(
    seconds: Annotated[float, typer.Option(help="How long to listen (0: until Ctrl-C).")] = 3.0,
    trace: Annotated[Path | None, output_option("--trace", help="Write every sample here as a JSON line.")] = None,
    json_out: Annotated[Path | None, output_option("--json", help="Write the figures as JSON here.")] = None,
    *,
    at: SwarmAddress,
) -> None:
    """Age of the swarm's blackboard and pose samples here (same-clock hosts): the cost of each router hop."""
    connect, swarm = at.connect, at.swarm
    try:
        parse.between(seconds, "--seconds", 0, MAX_SECONDS)
    except ValueError as exc:
        raise fail(str(exc)) from None
    try:
        client = at.client()
    except (SwarmError, ValueError) as exc:
        raise fail(str(exc), code=1) from None
    stop, got, lock, drops = threading.Event(), threading.Event(), threading.Lock(), DropCounter()
    ages: list[float] = []
    ticks: list[int] = []
    received: list[float] = []
    try:
        out = None if trace is None else trace.open("w", encoding="utf-8")
    except OSError as exc:
        client.close()
        raise fail(f"cannot write {trace}: {exc.strerror or exc}", code=1) from None
    lost: list[OSError] = []  # the trace's first write that failed (a full disk): it stops there

    def on_sample(cls, name: str):
        def handle(sample) -> None:
            now = time.time()
            msg = decode_or_drop(cls, sample.payload.to_bytes(), drops, str(sample.key_expr))
            if msg is None:
                return
            got.set()
            with lock:
                ages.append(now - msg.t)
                ticks.append(msg.tick)
                received.append(now)
                if out is not None and not lost:
                    value = msg.q if cls is Blackboard else list(msg.p)
                    key = keys.last(sample.key_expr) if cls is Blackboard else name
                    try:
                        out.write(
                            json.dumps({"recv": now, "key": key, "value": value, "tick": msg.tick, "t": msg.t}) + "\n"
                        )
                    except OSError as exc:
                        lost.append(exc)

        return handle

    stop_on_signals(stop)
    with client:
        subs = [
            client.session.declare_subscriber(keys.blackboard(swarm), on_sample(Blackboard, "blackboard")),
            client.session.declare_subscriber(keys.ee(swarm), on_sample(EePose, "ee")),
        ]
        if not got.wait(FIRST_SAMPLE_S):
            raise fail(f"no swarm {swarm!r} data arriving at {connect} in {FIRST_SAMPLE_S:g} s", code=1)
        stop.wait(seconds if seconds > 0 else None)
        for sub in subs:
            sub.undeclare()
    if out is not None:
        try:
            out.close()
        except OSError as exc:
            lost.append(exc)
    if lost:
        raise fail(f"cannot write {trace}: {lost[0].strerror or lost[0]}", code=1)
    with lock:
        figures = summary(ages, ticks, received) | {"connect": connect, "dropped": drops.total}
    console.print(
        f"{figures['samples']} samples ({figures['ticks']} ticks) at {escape(connect)}: age median {figures['median_ms']:.2f} ms,"
        f" p99 {figures['p99_ms']:.2f} ms, max {figures['max_ms']:.2f} ms; longest silence {figures['max_gap_ms']:.1f} ms"
    )
    if json_out is not None:
        write_output(json_out, json.dumps(figures, indent=1))
