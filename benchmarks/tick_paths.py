"""Warm micro-benchmark of a lockstep tick's arph-side paths, in one process: µs per call, best of 7.

Run it with each checkout's interpreter in turn (``<main's venv>/bin/python benchmarks/tick_paths.py``,
then a branch's), alternating, to compare the code, not the machine: it imports ``arph`` from the venv that runs it.
A path costs more inside a running swarm (cold caches on two shared cores) than here.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable

from arph.bench import loop
from arph.bus import keys, messages
from arph.bus.messages import Command, DropCounter, State, decode_or_drop, encode
from arph.bus.node import Node
from arph.bus.session import config, free_port, open_session

CALLS = 20000


def best_us(fn: Callable[[], object], calls: int = CALLS) -> float:
    for _ in range(500):
        fn()
    runs = []
    for _ in range(7):
        start = time.perf_counter()
        for _ in range(calls):
            fn()
        runs.append((time.perf_counter() - start) / calls * 1e6)
    return round(min(runs), 2)


def main() -> None:
    q, ee = [0.1, -0.2, 0.3, 0.0, 1.5], [0.5, 0.3]  # a planar5 tick, as World.reading gives it
    seq = {"seq" if hasattr(State, "__struct_fields__") else "g": 3}  # the goal sequence's name in this checkout
    state = encode(State(tick=1234, t=time.time(), q=q, ee=ee, goal=(0.5, 0.3), since=1000, **seq))
    command = encode(Command(dq=0.0123, tick=1234))
    drops = DropCounter()
    out = {
        "agent: decode_or_drop(State)": best_us(lambda: decode_or_drop(State, state, drops, "k")),
        "agent: encode(Command(...))": best_us(lambda: encode(Command(dq=0.0123, tick=1234))),
        "sim: decode_or_drop(Command)": best_us(lambda: decode_or_drop(Command, command, drops, "k")),
        "sim: encode(State(...))": best_us(
            lambda: encode(State(tick=1234, t=1.5, q=q, ee=ee, goal=(0.5, 0.3), since=1000, **seq))
        ),
        "observer: read a state sample": best_us(lambda: loop._read_arph_tick(state)),
        "observer: read a cmd sample": best_us(lambda: loop._read_arph_reply(command)),
    }
    if hasattr(messages, "payload"):  # what this checkout's processes do a tick, where it has them
        out |= {
            "agent: read_or_drop(State)": best_us(lambda: messages.read_or_drop(State, state, drops, "k")),
            "agent: payload(Command, ...)": best_us(lambda: messages.payload(Command, dq=0.0123, tick=1234)),
            "sim: read_or_drop(Command)": best_us(lambda: messages.read_or_drop(Command, command, drops, "k")),
            "sim: payload(State, ...)": best_us(
                lambda: messages.payload(State, tick=1234, t=1.5, q=q, ee=ee, goal=(0.5, 0.3), since=1000, **seq)
            ),
        }
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    router = open_session(config("router", listen=[endpoint]))
    try:
        with Node("bench", "simulator", "tickpaths", connect=[endpoint], watch_parent=False) as node:
            boards = [node.publisher(keys.blackboard("tickpaths", f"joint{i}")) for i in range(6)]
            time.sleep(0.3)
            out["sim: 6 x Publication.listened"] = best_us(lambda: [p.listened for p in boards])
    finally:
        router.close()
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
