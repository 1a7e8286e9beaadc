"""``arph bench room``: the mobile manipulator in a room, from random start poses to the scene's goals."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import numpy as np
import typer
from rich.console import Console
from rich.markup import escape
from rich.table import Table

from arph.agents.policy import MODES
from arph.bench.room import MAX_SECONDS, run_room
from arph.cli import parse
from arph.cli.errors import fail, needs_matplotlib
from arph.cli.options import output_dir_option, output_option, seed_option, write_output
from arph.sim.arm import ArmError
from arph.sim.placement import scene_for
from arph.sim.robots import load_mobile
from arph.sim.scene import BUILTIN, SceneError

console = Console(emoji=False)
MAX_EPISODES = 10_000


def room(
    scene: Annotated[
        str, typer.Option(help="Scene: " + " | ".join(BUILTIN[1:]) + " or a .toml scene file.")
    ] = "room-table",
    episodes: Annotated[
        int, typer.Option(help="How many episodes (random start poses; the scene's goals in turn).")
    ] = 200,
    broken: Annotated[
        list[str] | None, typer.Option(help="Lock NAME at DEG degrees, e.g. joint2=30 (repeatable).")
    ] = None,
    mode: Annotated[str, typer.Option(help="Sensing mode of the joint agents: " + " | ".join(MODES))] = "model",
    swarm: Annotated[
        bool, typer.Option(help="Run the episodes in a real lockstep swarm, one after the other.")
    ] = False,
    max_seconds: Annotated[
        float, typer.Option(help="An episode not reached after this many seconds is a miss.")
    ] = MAX_SECONDS,
    seed: Annotated[int, seed_option("Seed of the start poses, the belt's noise and the agents' choices.")] = 0,
    json_out: Annotated[Path | None, output_option("--json", help="Write every episode and the summary here.")] = None,
    plot: Annotated[
        Path | None, output_dir_option(help="Write the top view of the paths (room.png) into this directory.")
    ] = None,
) -> None:
    """Drive the mobile manipulator to the objects of a room: reached within 1 mm, collisions, clearance, time."""
    if plot is not None:
        needs_matplotlib("arph bench room --plot")
    try:
        body = load_mobile("mobile-manus")
        place = scene_for(scene, body.arm, body)
        if not place.goals or place.start_area is None:
            raise ValueError(f"scene {place.name} needs goals ([[goal]]) and a start area ([start] x, y) for episodes")
        locked = body.arm.locks(broken or [])
        parse.count(episodes, "--episodes", 1, MAX_EPISODES)
        parse.between(max_seconds, "--max-seconds", 1, 3600, " s")
        if mode not in MODES:
            raise ValueError(f"unknown mode {mode!r}; valid: {', '.join(MODES)}")
    except (ArmError, SceneError, ValueError) as exc:
        raise fail(str(exc)) from None
    names = {body.joints[j]: round(float(np.degrees(a)), 3) for j, a in locked.items()}
    console.print(f"[bold]room[/] {escape(place.name)}: {episodes} episodes, mode {mode}, broken {names or 'none'}"
                  f"{', in a swarm' if swarm else ''}")  # fmt: skip
    if swarm:
        from arph.bench.room_swarm import run_swarm_episodes

        try:
            data = run_swarm_episodes(scene, episodes, names, seed, mode, max_seconds, log=console.print)
        except (RuntimeError, TimeoutError, ValueError) as exc:  # the swarm would not start, or died
            raise fail(str(exc), code=1) from None
    else:
        try:
            result = run_room(body, place, episodes, mode=mode, locked=locked, seed=seed, max_seconds=max_seconds)
        except ValueError as exc:
            raise fail(str(exc)) from None
        data = result.as_json(place.name)
        if plot is not None:
            from arph.bench.room_plot import top_view

            top_view(plot / "room.png", place, result, body)
    data["broken"], data["mode"] = names, mode
    console.print(_table(data["summary"]))
    if json_out is not None:
        write_output(json_out, json.dumps(data))
        console.print(f"wrote {escape(str(json_out))}")


def _table(summary: dict) -> Table:
    table = Table(title="episodes in the room")
    table.add_column("figure")
    table.add_column("value", justify="right")
    for key, value in summary.items():
        table.add_row(key, "-" if value is None else str(value))
    return table
