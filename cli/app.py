"""The ``arph`` command: one typer app, one module per command group.

Start-up is part of every command's cost: ``arph break joint1 60`` should answer in the time of a request, not
of importing the supervisor, the agents and the dashboard, and ``arph bench compare --process`` times ``arph
bench coverage`` as a whole process.  So ``arph NAME`` builds only the part of the app that holds NAME
(``PARTS``, ``part_of``); with no name, ``--help`` or a name no part holds, the whole app, whose help lists
every command and whose errors suggest the nearest.
"""

from __future__ import annotations

import functools
import importlib
import os
import sys
from collections.abc import Callable

import typer

LEAN = ("bench", "coverage")  # the command line prefix that needs only its own command


def _root() -> None:
    """arph: every arm joint an independent reactive agent; break joints and watch the arm still reach."""


def _typer() -> typer.Typer:
    app = typer.Typer(
        help="arph: a fault-tolerant MSMA controller for a mobile manipulator, a swarm of agent processes over zenoh.",
        no_args_is_help=True,
        pretty_exceptions_enable=False,
    )
    app.callback()(_root)
    return app


def _bench(app: typer.Typer, only: str | None = None) -> None:
    """``arph bench``: every benchmark, or ``only`` one (``coverage``: just that module)."""
    from arph.cli import bench

    group = typer.Typer(help=bench.HELP, no_args_is_help=True)
    group.command("coverage")(bench.coverage)
    if only != "coverage":
        from arph.cli import lag, paper, perf, room, track

        group.command("scale")(bench.scale)
        for name, command in (("loop", perf.loop), ("compare", perf.compare), ("track", track.track),
                              ("mobile", track.mobile), ("paper", paper.paper), ("lag", lag.lag), ("room", room.room)):  # fmt: skip
            group.command(name)(command)
    app.add_typer(group, name="bench")


def _track(app: typer.Typer) -> None:
    from arph.cli import trajectory

    app.add_typer(trajectory.app, name="track")


def _registered(module: str) -> Callable[[typer.Typer], None]:
    """A part whose module registers its commands itself (``register(app)``)."""

    def add(app: typer.Typer) -> None:
        importlib.import_module(f"arph.cli.{module}").register(app)

    return add


def _command(module: str, name: str) -> Callable[[typer.Typer], None]:
    """A part of one command, the function ``name`` of ``module``."""

    def add(app: typer.Typer) -> None:
        app.command()(getattr(importlib.import_module(f"arph.cli.{module}"), name))

    return add


# The parts of the app in the order its help lists them, each with the commands it holds (``tests/test_cli_app.py``
# checks these names against what each part registers).
PARTS: dict[str, tuple[Callable[[typer.Typer], None], tuple[str, ...]]] = {
    "bench": (_bench, ("bench",)),
    "track": (_track, ("track",)),
    "swarm": (_registered("swarm"), ("up",)),
    "control": (_registered("control"),
                ("goal", "break", "repair", "freeze", "thaw", "kill", "hang", "restart", "down", "status")),
    "dash": (_registered("dashboard.live"), ("dash",)),
    "teleop": (_registered("teleop"), ("teleop",)),
    "viz": (_registered("viz"), ("viz",)),
    "recording": (_registered("recording"), ("record", "replay", "plot")),
    "chaos": (_command("chaos", "chaos"), ("chaos",)),
    "agent": (_command("agent", "agent"), ("agent",)),
    "router": (_command("router", "router"), ("router",)),
}  # fmt: skip


def part_of(name: str) -> str | None:
    """The part that holds the command ``name`` (None: no part does)."""
    return next((part for part, (_, names) in PARTS.items() if name in names), None)


def lean(argv: list[str]) -> typer.Typer:
    """The app for the command line ``argv`` (without the program): only the part holding its command, or the
    whole app."""
    part = part_of(argv[0]) if argv and not argv[0].startswith("-") else None
    if part is None:
        return full()
    app = _typer()
    if part == "bench" and tuple(argv[:2]) == LEAN:
        _bench(app, only="coverage")
    else:
        PARTS[part][0](app)
    return app


@functools.cache
def full() -> typer.Typer:
    """Every command."""
    app = _typer()
    for add, _ in PARTS.values():
        add(app)
    return app


def __getattr__(name: str):
    if name == "app":  # ``from arph.cli.app import app``: the full app, built on first use
        return full()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def main() -> None:
    argv = sys.argv[1:]
    if tuple(argv[:2]) == LEAN:
        # The batch is elementwise numpy on one thread: OpenBLAS's thread pool would only cost its
        # start-up (more on a busy 2-core machine, where its threads spin beside ours).
        os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # before numpy is first imported (bench)
    lean(argv)()


if __name__ == "__main__":
    main()
