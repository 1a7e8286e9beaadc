"""The ``arph`` command: one typer app, one module per command group."""

from __future__ import annotations

import typer

from arph.cli import agent, bench, chaos, dashboard, lag, paper, recording, router, swarm, track, trajectory

app = typer.Typer(
    help="arph: a fault-tolerant MSMA controller for a mobile manipulator, a swarm of agent processes over zenoh.",
    no_args_is_help=True,
    pretty_exceptions_enable=False,
)
bench.app.command("track")(track.track)
bench.app.command("paper")(paper.paper)
bench.app.command("lag")(lag.lag)
app.add_typer(bench.app, name="bench")
app.add_typer(trajectory.app, name="track")
swarm.register(app)
dashboard.register(app)
recording.register(app)
app.command()(chaos.chaos)
app.command()(agent.agent)
app.command()(router.router)


@app.callback()
def _root() -> None:
    """arph: every arm joint an independent reactive agent; break joints and watch the arm still reach."""


def main() -> None:
    app()


if __name__ == "__main__":
    main()
