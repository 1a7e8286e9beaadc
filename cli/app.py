"""The ``arph`` command: one typer app, one module per command group.

The app is built on first use, and ``arph bench coverage`` alone builds just that command: the
batch's start-up is part of what it costs (``arph bench compare --process`` times it as a process),
and the swarm's modules (zenoh, the dashboard, ...) would take longer to import than the batch runs.
"""

from __future__ import annotations

import functools
import os
import sys

import typer

LEAN = ("bench", "coverage")  # the command line prefix that needs only its own module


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


def lean() -> typer.Typer:
    """Just ``arph bench coverage``."""
    from arph.cli import bench

    app, group = _typer(), typer.Typer(help=bench.app.info.help, no_args_is_help=True)
    group.command("coverage")(bench.coverage)
    app.add_typer(group, name="bench")
    return app


@functools.cache
def full() -> typer.Typer:
    """Every command."""
    from arph.cli import (
        agent,
        bench,
        chaos,
        lag,
        paper,
        perf,
        recording,
        room,
        router,
        swarm,
        teleop,
        track,
        trajectory,
        viz,
    )
    from arph.cli.dashboard import live

    app = _typer()
    bench.app.command("loop")(perf.loop)
    bench.app.command("compare")(perf.compare)
    bench.app.command("track")(track.track)
    bench.app.command("mobile")(track.mobile)
    bench.app.command("paper")(paper.paper)
    bench.app.command("lag")(lag.lag)
    bench.app.command("room")(room.room)
    app.add_typer(bench.app, name="bench")
    app.add_typer(trajectory.app, name="track")
    swarm.register(app)
    live.register(app)
    teleop.register(app)
    viz.register(app)
    recording.register(app)
    app.command()(chaos.chaos)
    app.command()(agent.agent)
    app.command()(router.router)
    return app


def __getattr__(name: str):
    if name == "app":  # ``from arph.cli.app import app``: the full app, built on first use
        return full()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def main() -> None:
    if tuple(sys.argv[1:3]) == LEAN:
        # The batch is elementwise numpy on one thread: OpenBLAS's thread pool would only cost its
        # start-up (more on a busy 2-core machine, where its threads spin beside ours).
        os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # before numpy is first imported (bench)
        lean()()
    else:
        full()()


if __name__ == "__main__":
    main()
