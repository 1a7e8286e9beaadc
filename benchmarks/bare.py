"""Which bare zenoh-python implementation of the loop is fastest here: every ``Shape`` of ``arph.bus.raw``
measured in one run, in turns (so each sees the same machine load), lockstep rounds/s and CPU per round.
The winner is ``arph.bus.raw.FASTEST``, the baseline of ``arph bench loop`` and ``arph bench scale``.

``python -m arph.bench.bare [--agents 5] [--seconds 3] [--turns 2]``
"""

from __future__ import annotations

import argparse
import json
from dataclasses import asdict

from arph.bench.loop import measure_raw
from arph.bus.raw import Shape

SHAPES = (
    Shape(),
    Shape(router="observer"),
    Shape(router="own"),
    Shape(sim_wake="main"),
    Shape(sim_wake="ring"),
    Shape(agent_read="ring"),
    Shape(express=True),
    Shape(reply_subs="each"),
    Shape(router="observer", sim_wake="main"),
)


def measure_shapes(agents: int, seconds: float, turns: int, shapes=SHAPES) -> list[dict]:
    """Each shape ``turns`` times, in turns: its best rounds/s, and the CPU per round of all its processes."""
    names = tuple(f"joint{i + 1}" for i in range(agents))
    runs: dict[Shape, list[dict]] = {s: [] for s in shapes}
    for _ in range(turns):
        for s in shapes:
            runs[s].append(measure_raw(names, seconds, shape=s))
    out = []
    for s, figures in runs.items():
        best = max(figures, key=lambda f: f["ticks_per_s"])
        rate = best["ticks_per_s"]
        cpu = best["cpu_percent_total"] / 100 / rate * 1e6 if rate else None
        out.append({"shape": asdict(s), "label": s.label, "ticks_per_s": [f["ticks_per_s"] for f in figures],
                    "best": rate, "cpu_us_per_round": cpu and round(cpu, 1),
                    "latency_median_us": best["latency_median_us"]})  # fmt: skip
    return out


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(prog="python -m arph.bench.bare", description=__doc__.splitlines()[0])
    p.add_argument("--agents", type=int, default=5)
    p.add_argument("--seconds", type=float, default=3.0)
    p.add_argument("--turns", type=int, default=2)
    p.add_argument("--json", default=None)
    args = p.parse_args(argv)
    rows = measure_shapes(args.agents, args.seconds, args.turns)
    for r in sorted(rows, key=lambda r: -r["best"]):
        runs = " ".join(f"{x:.0f}" for x in r["ticks_per_s"])
        print(f"{r['best']:8.1f} rounds/s  ({runs})  {r['cpu_us_per_round']} µs CPU/round  {r['label']}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rows, f, indent=1)


if __name__ == "__main__":
    main()
