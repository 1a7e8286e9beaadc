"""``arph bench ...``: experiments that print their figures (and JSON for machines)."""

from __future__ import annotations

import contextlib
import json
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Annotated

import numpy as np
import typer
from rich.console import Console
from rich.markup import escape
from rich.table import Table

from arph.agents.methods import METHODS, MethodError, controller
from arph.agents.msma import MsmaParams
from arph.agents.policy import MODES
from arph.bench.coverage_swarm import RATE_HZ, run_coverage_swarm
from arph.bench.coverage_swarm import sample as sample_goals
from arph.bench.coverage_swarm import summary as swarm_summary
from arph.bench.harness import DT, BatchResult, run_batch
from arph.cli import parse
from arph.cli.errors import fail, needs_matplotlib
from arph.cli.goals import goals_file
from arph.cli.options import Base, Tip, arm_option, output_dir_option, output_option, seed_option, write_output
from arph.sim import pose
from arph.sim.arm import ArmError
from arph.sim.robots import load_arm
from arph.sim.workspace import PAPER_GRID_POINTS, random_reachable_goals, reachable_grid

HELP = "Benchmarks and experiments; each prints its figures."  # ``arph bench``'s (``cli/app.py`` gathers the group)
console = Console(emoji=False)
MAX_SAMPLE = 10_000  # goals of --swarm: each is seconds of real time
DEFAULT_POSES = 1000  # --pose without --random or --goals: this many random reachable poses


def coverage(
    arm: Annotated[str, arm_option("Built-in arm name or model file.")] = "planar5",
    base: Base = None,
    tip: Tip = None,
    mode: Annotated[str, typer.Option(help="Sensing mode: " + " | ".join(MODES))] = "model",
    method: Annotated[str, typer.Option(help="Controller: " + " | ".join(METHODS))] = "msma",
    broken: Annotated[
        list[str] | None, typer.Option(help="Lock NAME at DEG degrees, e.g. joint2=30 (repeatable).")
    ] = None,
    goals: Annotated[Path | None, typer.Option(help="CSV of goals with header x,y (or x,y,z).")] = None,
    random: Annotated[int, typer.Option(help="Use N random reachable goals instead of the grid.")] = 0,
    grid_points: Annotated[
        int, typer.Option(help="About how many points the systematic grid holds.")
    ] = PAPER_GRID_POINTS,
    json_out: Annotated[Path | None, output_option("--json", help="Write the full result as JSON here.")] = None,
    tolerance: Annotated[float, typer.Option(help="Reached means within this many metres.")] = 0.001,
    poses: Annotated[
        bool, typer.Option("--pose", help="Full-pose goals (position and orientation; spatial arms, msma).")
    ] = False,
    angle_tolerance: Annotated[
        float, typer.Option(help="Pose goals: reached means also within this many degrees.")
    ] = 1.0,
    max_ticks: Annotated[int, typer.Option(help="Give up on a goal after this many ticks.")] = 60000,
    seed: Annotated[int, seed_option("Seed for the agents' random choices and random goals.")] = 0,
    plot: Annotated[
        Path | None, output_dir_option(help="Write a histogram of the ticks to reach (ticks.png) into this directory.")
    ] = None,
    swarm: Annotated[
        bool,
        typer.Option(
            help=f"Then set --sample of the goals in turn in a real {RATE_HZ:g} Hz swarm: seconds to reach each."
        ),
    ] = False,
    sample: Annotated[int, typer.Option(help="How many goals --swarm sets.")] = 50,
    swarm_timeout: Annotated[float, typer.Option(help="Seconds a goal of --swarm is waited for.")] = 60.0,
) -> None:
    """Run a controller over thousands of goals from the start pose and report how many it reaches."""
    if plot is not None:
        needs_matplotlib("arph bench coverage --plot")
    try:
        arm = parse.arm_spec(arm, base, tip)
        model = load_arm(arm)
        locked = model.locks(broken or [])
        ctl = controller(method, model, mode, DT, MsmaParams(seed=seed))
        if not 0 < tolerance <= 0.001:
            raise ValueError(f"--tolerance must be in (0, 0.001] m, not {tolerance}")
        parse.between(angle_tolerance, "--angle-tolerance", 1e-6, 1, " deg")
        if poses and (model.dim != 3 or method != "msma"):
            raise ValueError("--pose: full poses are for spatial arms and --method msma")
        parse.count(max_ticks, "--max-ticks", 1, parse.MAX_TICKS)
        parse.count(random, "--random", 0, parse.MAX_GOALS)
        parse.count(grid_points, "--grid-points", 1, parse.MAX_GOALS)
        parse.count(sample, "--sample", 1, MAX_SAMPLE)
        parse.between(swarm_timeout, "--swarm-timeout", 1, 3600, " s")
        if swarm and method != "msma":
            raise ValueError(f"--swarm runs the swarm's own agents (msma), not {method}")
        if goals is not None:
            targets, source = goals_file(model, goals), f"{goals}"
            if poses != pose.is_pose(targets):
                raise ValueError(
                    f"{goals}: {'no' if poses else 'an'} orientation in its header, {'with' if poses else 'without'} --pose"
                )
        elif random or poses:
            count = random or DEFAULT_POSES
            targets = random_reachable_goals(model, locked, count, seed, poses=poses)
            source = f"{count} random reachable {'poses' if poses else 'goals'}"
        else:
            grid = reachable_grid(model, locked, target=grid_points, seed=seed)
            targets = grid.goals
            source = f"systematic grid of {len(targets)} reachable points, {grid.spacing * 100:.2f} cm apart"
    except (ArmError, MethodError, ValueError) as exc:
        raise fail(str(exc)) from None

    names = {model.joints[j]: round(float(np.degrees(a)), 6) for j, a in locked.items()}
    what = f"{model.name}, mode {mode}, broken {names or 'none'}: {source}"
    console.print(f"[bold]{method}[/] on {escape(what)}")
    with _progress(len(targets)) as on_tick:
        result = run_batch(model, ctl, targets, sensing=mode, locked=locked, tolerance=tolerance, max_ticks=max_ticks,
                           angle_tolerance=np.radians(angle_tolerance), on_tick=on_tick)  # fmt: skip
    summary = result.summary()
    console.print(_table(summary, mode, method))
    data = _json(model.name, mode, method, tolerance, names, result)
    if result.angle is not None:
        data["angle_tolerance_deg"] = angle_tolerance
        data["angle_deg"] = np.degrees(result.angle).tolist()
    if plot is not None:
        _plot(plot, what, result)
    if swarm:
        picked = sample_goals(targets, sample, seed)
        console.print(f"{len(picked)} of the goals in turn in a fresh {RATE_HZ:g} Hz swarm ({mode}, the same locks)")
        try:
            seconds = run_coverage_swarm(arm, mode, model.joints, locked, targets[picked], seed, tolerance, swarm_timeout,
                                         on_goal=lambda k, s: console.print(f"  goal {k}: " + ("not reached" if s is None else f"{s:.2f} s")),
                                         angle_tolerance_deg=angle_tolerance)  # fmt: skip
        except (RuntimeError, TimeoutError) as exc:  # the swarm would not start, or died
            raise fail(str(exc), code=1) from None
        figures = swarm_summary(seconds)
        console.print(_swarm_table(figures, swarm_timeout))
        data["swarm"] = {"rate_hz": RATE_HZ, "timeout_s": swarm_timeout, "index": picked.tolist(),
                         "swarm_seconds": seconds, "summary": figures}  # fmt: skip
    if json_out is not None:
        write_output(json_out, json.dumps(data))
        console.print(f"wrote {escape(str(json_out))}")


def _plot(out: Path, what: str, result: BatchResult) -> None:
    from arph.bench.drawing import tick_histogram  # matplotlib: only when a figure is drawn

    try:
        path = tick_histogram(result.ticks, result.reached, out / "ticks.png", what)
    except OSError as exc:
        raise fail(f"cannot write into {out}: {exc.strerror or exc}", code=1) from None
    console.print(f"wrote {escape(str(path))}")


@contextlib.contextmanager
def _progress(total: int) -> Iterator[Callable[[int, int], None] | None]:
    """A transient progress bar on a terminal; elsewhere (a pipe, a file) it would print nothing,
    so neither rich.progress is imported nor the harness called back every tick (the batch's
    start-up is part of what it costs, ``arph bench compare --process``)."""
    if not console.is_terminal:
        yield None
        return
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    columns = (TextColumn("goals reached"), BarColumn(), MofNCompleteColumn(), TextColumn("tick {task.fields[tick]}"))
    with Progress(*columns, TimeElapsedColumn(), console=console, transient=True) as progress:
        task = progress.add_task("run", total=total, tick=0)

        def on_tick(tick: int, active: int) -> None:
            if tick % 20 == 0:
                progress.update(task, completed=total - active, tick=tick)

        yield on_tick


def _table(summary: dict, mode: str, method: str) -> Table:
    table = Table(title="coverage")
    for col in ("method", "mode", "goals", "reached", "fraction", "median ticks", "p99 ticks", "max ticks", "seconds"):
        table.add_column(col, justify="right")
    table.add_row(
        method,
        mode,
        str(summary["n"]),
        str(summary["reached"]),
        f"{summary['fraction']:.2%}",
        _num(summary["median_ticks"]),
        _num(summary["p99_ticks"]),
        _num(summary["max_ticks"]),
        f"{summary['seconds']:.2f}",
    )
    return table


def _swarm_table(figures: dict, timeout: float) -> Table:
    table = Table(title=f"in the swarm ({RATE_HZ:g} Hz)")
    for col in ("goals", f"reached in {timeout:g} s", "median s", "p99 s", "max s"):
        table.add_column(col, justify="right")
    seconds = [("-" if figures[k] is None else f"{figures[k]:.2f}") for k in ("median_s", "p99_s", "max_s")]
    table.add_row(str(figures["n"]), str(figures["reached"]), *seconds)
    return table


def _num(x: float | None) -> str:
    return "-" if x is None else f"{x:.0f}"


def _json(arm: str, mode: str, method: str, tolerance: float, broken: dict, result: BatchResult) -> dict:
    return {
        "arm": arm,
        "mode": mode,
        "method": method,
        "tolerance_m": tolerance,
        "broken": broken,
        "goals": result.goals.tolist(),
        "final_q": result.final_q.tolist(),
        "reached": result.reached.tolist(),
        "ticks": result.ticks.tolist(),
        "summary": result.summary(),
    }


def scale(
    quick: Annotated[bool, typer.Option(help="A few small points with short windows (a test run).")] = False,
    json_out: Annotated[Path | None, output_option("--json", help="Write every point as JSON here.")] = None,
    out: Annotated[Path | None, output_dir_option(help="Write the figure (scale.png) into this directory.")] = None,
) -> None:
    """How cost grows: ticks/s, answered ticks and CPU per agent-tick against joints, swarms and mode, each
    point beside bare zenoh of the same shape."""
    from arph.bench.scale import FULL, QUICK, QUICK_SECONDS, SECONDS, run_scale  # zenoh: only for this command

    if out is not None:
        needs_matplotlib("arph bench scale --out")
    points = []
    try:
        for p in run_scale(QUICK if quick else FULL, QUICK_SECONDS if quick else SECONDS, console.print):
            points.append(p)
    except (RuntimeError, TimeoutError) as exc:  # a swarm would not start, or died
        raise fail(str(exc), code=1) from None
    console.print(_scale_table(points))
    if json_out is not None:
        write_output(json_out, json.dumps({"points": points}, indent=1))
        console.print(f"wrote {escape(str(json_out))}")
    if out is not None:
        from arph.bench.drawing import scale_plot

        try:
            console.print(f"wrote {escape(str(scale_plot(points, out / 'scale.png')))}")
        except OSError as exc:
            raise fail(f"cannot write into {out}: {exc.strerror or exc}", code=1) from None


def _scale_table(points: list[dict]) -> Table:
    table = Table(title="scale (joints: lockstep; swarms on one router: 100 Hz): ratio = arph/bare ticks/s, "
                  "bare zenoh of the same shape measured right after; µs/at = CPU µs per agent-tick, every process")  # fmt: skip
    for col in ("point", "ticks/s", "bare", "ratio", "answ%", "late%", "µs/at", "bare", "RSS MB"):
        table.add_column(col, justify="right", no_wrap=col == "point")
    for p in points:
        table.add_row(
            f"{p['n']} {p['sweep']} {p['mode']}", f"{p['ticks_per_s']:.0f}", f"{p['bare_ticks_per_s']:.0f}",
            _fmt(p["ratio"], "{:.2f}"), f"{100 * p['answered']:.1f}", _fmt(p["late"] and 100 * p["late"], "{:.1f}"),
            _fmt(p["cpu_us_per_agent_tick"]), _fmt(p["bare_cpu_us_per_agent_tick"]), _fmt(p["rss_mb_per_agent"], "{:.1f}"),
        )  # fmt: skip
    return table


def _fmt(x: float | None, fmt: str = "{:.0f}") -> str:
    return "-" if x is None else fmt.format(x)
