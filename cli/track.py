"""``arph bench track``: the paper's straight-line task for the mobile MANUS (its section 4.2)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import numpy as np
import typer
from rich.console import Console
from rich.markup import escape
from rich.table import Table

from arph.bench.mobile_goals import run_goals
from arph.bench.mobile_goals import summary as mobile_summary
from arph.bench.track import SCENARIOS, SHIFT, STEPS, run_track, start
from arph.bench.track_swarm import run_track_swarm
from arph.bus import limits
from arph.cli import parse
from arph.cli.errors import fail
from arph.cli.options import output_option, seed_option, write_output
from arph.sim.arm import ArmError
from arph.sim.mobile import MobileArm
from arph.sim.robots import load_mobile

console = Console(emoji=False)
MAX_RUNS = 100  # fresh swarms of `bench mobile`: each is a minute or more
METHODS = ("msma", "mim")

# The paper's figures for the same task (section 4.2), for the side-by-side table.
PAPER = {
    "max_error_m": "< 3 mm",
    "base_backward_m": "MSMA 0; MIM ends moving backwards",
    "final_alignment_deg": "MSMA aligns (not with joint1 broken)",
    "j23_deg_final": "~70",
}


def track(
    scenario: Annotated[str, typer.Option(help="Task: " + " | ".join(SCENARIOS))] = "paper",
    method: Annotated[str, typer.Option(help="Controller: " + " | ".join(METHODS))] = "msma",
    broken: Annotated[
        list[str] | None, typer.Option(help="Lock NAME at DEG from t = 0, e.g. joint1=-60 (repeatable).")
    ] = None,
    json_out: Annotated[Path | None, output_option("--json", help="Write every sample and the summary here.")] = None,
    swarm: Annotated[bool, typer.Option(help="Run as real processes (arph up, 60 ms ticks, real time).")] = False,
    lockstep: Annotated[
        bool, typer.Option(help="--swarm: each 60 ms tick waits for every agent's answer instead of the clock.")
    ] = False,
    seed: Annotated[int, seed_option("Seed of the agents' random choices.")] = 0,
    shift: Annotated[
        str | None, typer.Option(help="Another line: the target's move per step, 'DX,DY,DZ' in cm (our frame, z up).")
    ] = None,
) -> None:
    """Follow a straight line with the gripper for 400 steps of 60 ms, the platform free to move."""
    try:
        if scenario not in SCENARIOS:
            raise ValueError(f"unknown scenario {scenario!r}; valid: {', '.join(SCENARIOS)}")
        if method not in METHODS:
            raise ValueError(f"unknown method {method!r}; valid: {', '.join(METHODS)}")
        if lockstep and not swarm:
            raise ValueError("--lockstep is a clock of the swarm: give --swarm too")
        if swarm and method != "msma":
            raise ValueError("--swarm runs the MSMA agents; MIM is a central controller (batch only)")
        body = load_mobile("mobile-manus")
        locked = body.arm.locks(broken or [])
        step = SHIFT if shift is None else _shift(body, locked, shift)
    except (ArmError, ValueError) as exc:
        raise fail(str(exc)) from None
    if swarm:
        try:
            result = run_track_swarm(body, locked, step, seed=seed, lockstep=lockstep)
        except (RuntimeError, TimeoutError) as exc:  # the swarm would not start, or died
            raise fail(str(exc), code=1) from None
    else:
        result = run_track(body, method, locked, seed=seed, shift=step)
    summary = result.summary()
    names = {body.joints[j]: round(float(np.degrees(a)), 3) for j, a in locked.items()}
    where = ("processes, lockstep" if lockstep else "processes") if swarm else "batch"
    table = Table(title=f"track {scenario}: {method} ({where}), broken {names or 'none'}, {STEPS} steps of 60 ms")
    for col in ("figure", "ours", "paper"):
        table.add_column(col)
    for key, value in summary.items():
        shown = f"{value * 1000:.2f} mm" if key.endswith("_m") and "base" not in key else f"{value:.3f}"
        table.add_row(key, shown, PAPER.get(key, ""))
    console.print(table)
    if json_out is not None:
        write_output(json_out, json.dumps({"scenario": scenario, "method": method, "broken": names,
                                           "samples": result.samples(), "summary": summary}))  # fmt: skip
        console.print(f"wrote {escape(str(json_out))}")


def _shift(body: MobileArm, locked: dict[int, float], text: str) -> np.ndarray:
    """``DX,DY,DZ`` cm -> m per step; the line's last target within the goal bound, as every goal is."""
    try:
        step = np.array([float(x) for x in text.split(",")]) / 100
    except ValueError:
        step = np.array([])
    if step.shape != (3,) or not np.all(np.isfinite(step)):
        raise ValueError(f"--shift wants three numbers DX,DY,DZ in cm, got {text!r:.80}")
    try:
        limits.check_goal(body.fk(*start(body, locked)) + STEPS * step, 3)
    except ValueError as exc:
        raise ValueError(f"--shift {text}: the line's last target is too far: {exc}") from None
    return step


def mobile(
    runs: Annotated[int, typer.Option(help="Fresh swarms, each setting one goal per direction in turn.")] = 1,
    seed: Annotated[int, seed_option("Seed of the goals and of the agents' random choices.")] = 0,
    rate: Annotated[float, typer.Option(help="The swarm's real-time tick rate, Hz.")] = 100.0,
    json_out: Annotated[Path | None, output_option("--json", help="Write every goal's figures here.")] = None,
) -> None:
    """Far goals (1-3 m) ahead, beside and behind mobile-manus in a real-time swarm: seconds to reach each."""
    try:
        parse.count(runs, "--runs", 1, MAX_RUNS)
        parse.between(rate, "--rate", 1, 5000, " Hz")
    except ValueError as exc:
        raise fail(str(exc)) from None
    try:
        goals = run_goals(runs, seed=seed, args=("--rate", f"{rate:g}"), log=lambda s: console.print(escape(s)))
    except (RuntimeError, TimeoutError) as exc:  # a swarm would not start, or died
        raise fail(str(exc), code=1) from None
    result = mobile_summary(goals)
    table = Table(title=f"mobile-manus, {rate:g} Hz, {runs} fresh run(s)")
    for col in ("direction", "reached", "within budget", "median s", "max s", "circling", "backwards", "explored"):
        table.add_column(col)
    for name, row in result["per_direction"].items():
        table.add_row(name, f"{row['reached']}/{row['goals']}", f"{row['ok']}/{row['goals']}",
                      "-" if row["median_s"] is None else f"{row['median_s']:.2f}",
                      "-" if row["max_s"] is None else f"{row['max_s']:.2f}",
                      str(row["circling"]), str(row["backwards"]), str(row["explored"]))  # fmt: skip
    console.print(table)
    if json_out is not None:
        write_output(json_out, json.dumps(result, indent=1))
