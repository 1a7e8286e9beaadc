"""``arph chaos``: faults and goals (or, ``--hostile``, what any client may send) against a running swarm."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
from rich.table import Table

from arph.bench.chaos import Chaos, parse_duration
from arph.bus.client import SwarmError
from arph.cli import parse
from arph.cli.errors import fail
from arph.cli.options import SwarmAddress, client_options, output_option, seed_option, write_output

console = Console(emoji=False)


MAX_GOAL_TIMEOUT_S = 3600.0  # --goal-timeout: a goal not reached in an hour is missed


@client_options
def chaos(
    duration: Annotated[str, typer.Option(help="How long: 90s, 10m, 1h.")] = "60s",
    seed: Annotated[int, seed_option("Seed of the fault sequence.")] = 0,
    period: Annotated[float, typer.Option(help="Seconds between injections.")] = 1.0,
    goal_timeout: Annotated[float, typer.Option(help="Seconds a reachable goal may take.")] = 20.0,
    json_out: Annotated[Path | None, output_option("--json", help="Write the report here.")] = None,
    hostile: Annotated[
        bool, typer.Option(help="Hostile input instead of faults: any payload on any key, forged heartbeats, floods.")
    ] = False,
    *,
    at: SwarmAddress,
) -> None:
    """Inject random faults and goals into a running swarm (or, --hostile, what any client may send) and report
    what survived."""
    try:
        seconds = parse_duration(duration)
        parse.between(period, "--period", 0.05, 60, " s")
        parse.between(goal_timeout, "--goal-timeout", 0.1, MAX_GOAL_TIMEOUT_S, " s")
    except ValueError as exc:
        raise fail(str(exc)) from None
    if hostile:
        report = _hostile(at, seconds)
    else:
        try:
            run = Chaos(at.client(), seed, goal_timeout)
        except (ValueError, SwarmError) as exc:
            raise fail(str(exc), code=1) from None
        report = run.run(seconds, period).summary()
    table = Table(title=f"chaos{' --hostile' * hostile} on swarm {at.swarm!r}, seed {seed}, {report['seconds']} s")
    table.add_column("figure")
    table.add_column("value")
    for key, value in report.items():
        table.add_row(key, json.dumps(value) if isinstance(value, dict | list) else str(value))
    console.print(table)
    if json_out is not None:
        write_output(json_out, json.dumps(report))
    if hostile and (report["failures"] or not report["same_processes"]):
        raise typer.Exit(1)


def _hostile(at: SwarmAddress, seconds: float) -> dict:
    """The hostile state machine (``arph.bench.hostile``) against a running swarm for ``seconds``."""
    try:
        from arph.bench.hostile import Target, soak
    except ImportError:
        raise fail("--hostile needs hypothesis: pip install 'arph[hostile]'", code=1) from None
    try:
        target = Target(at.client())
    except (ValueError, SwarmError) as exc:
        raise fail(str(exc), code=1) from None
    try:
        return soak(target, seconds)
    finally:
        target.close()
