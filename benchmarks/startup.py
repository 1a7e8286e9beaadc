"""What a command costs before it does anything: ``arph NAME`` as a fresh process, built by its part of the app
(``cli/app.py``), against the same process building the whole app and against the bare interpreter, in turns in
one run.  ``python -m arph.bench.startup [--runs N] [NAME ...]``.
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import time

BUILD = """
import sys
from arph.cli import app
(app.full() if sys.argv[1] == "whole" else app.lean(sys.argv[2:]))
"""


def wall_s(argv: list[str]) -> float:
    began = time.perf_counter()
    subprocess.run(argv, check=True, capture_output=True, timeout=60)
    return time.perf_counter() - began


def measure(names: list[str], runs: int) -> dict[str, dict[str, float]]:
    """Median seconds per process: the bare interpreter, then per command its part and the whole app."""
    py = sys.executable
    ways = {"interpreter": [py, "-c", "pass"]}
    for name in names:
        ways[f"{name}: its part"] = [py, "-c", BUILD, "part", name]
        ways[f"{name}: whole app"] = [py, "-c", BUILD, "whole", name]
    times: dict[str, list[float]] = {way: [] for way in ways}
    for _ in range(runs):  # in turns: a machine that slows down slows every way alike
        for way, argv in ways.items():
            times[way].append(wall_s(argv))
    return {way: {"median_s": statistics.median(t), "min_s": min(t)} for way, t in times.items()}


def _runs(text: str) -> int:
    if not text.isdigit() or not 1 <= int(text) <= 1000:
        raise argparse.ArgumentTypeError(f"runs from 1 to 1000, not {text!r:.40}")
    return int(text)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=_runs, default=7)
    parser.add_argument("names", nargs="*", default=["goal", "break", "status", "up", "bench"])
    args = parser.parse_args(argv)
    figures = measure(args.names, args.runs)
    for way, f in figures.items():
        print(f"{way:24} {f['median_s'] * 1e3:7.0f} ms median, {f['min_s'] * 1e3:5.0f} ms best")
    for name in args.names:
        part, whole = figures[f"{name}: its part"]["median_s"], figures[f"{name}: whole app"]["median_s"]
        print(f"{name:24} its part / whole app {part / whole:.2f}")


if __name__ == "__main__":
    main()
