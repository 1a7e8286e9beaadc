"""``arph router``: a zenoh router for one host of a mesh, where no zenohd is installed.

It does zenohd's job with the same JSON5 configuration files (``deploy/zenohd/``), so a
robot can run either: the robot-side router serves the simulator and the supervisor, an
operator-side router connects to it (router-to-router), and agents or CLI commands on
each host use their own host's router. A lost link is retried every second at most.
"""

from __future__ import annotations

import threading
from pathlib import Path
from typing import Annotated

import typer

from arph.bus import memory
from arph.bus.node import stop_on_signals
from arph.bus.session import DEFAULT_ENDPOINT, is_loopback, open_session, reason, router_config
from arph.cli import parse
from arph.cli.errors import fail
from arph.cli.options import checked


def router(
    listen: Annotated[
        list[str] | None, typer.Option(help=f"Endpoint to listen on (repeat) [default: {DEFAULT_ENDPOINT}].")
    ] = None,
    connect: Annotated[list[str] | None, typer.Option(help="Another router to mesh with (repeat).")] = None,
    config: Annotated[
        Path | None,
        typer.Option(
            help="A zenohd JSON5 configuration (auth, TLS...), taken as written.", callback=checked(parse.whole_file)
        ),
    ] = None,
    insecure: Annotated[
        bool, typer.Option(help="Allow listening beyond loopback without a configuration file.")
    ] = False,
) -> None:
    """Run a zenoh router (what zenohd does) until Ctrl-C: one per host of a router mesh."""
    listen, connect = list(listen or []), list(connect or [])
    try:
        if config is None:
            listen = listen or [DEFAULT_ENDPOINT]
            if not insecure and (wide := [ep for ep in listen if not is_loopback(ep, ("tcp", "udp", "tls"))]):
                raise ValueError(
                    f"refusing to listen on {', '.join(wide)} beyond loopback without --insecure "
                    "(or a --config with authentication, see deploy/)"
                )
        conf = router_config(listen, connect, None if config is None else str(config))
    except ValueError as exc:  # a form refused here, or an endpoint zenoh's configuration refuses
        raise fail(str(exc)) from None
    stop = threading.Event()
    stop_on_signals(stop)
    try:
        session = open_session(conf)
    except Exception as exc:  # a port taken, an address not on this host, a bad certificate
        raise fail(f"cannot start the router: {reason(exc)}", code=1) from None
    with session:
        where = ", ".join(listen) if listen else f"the endpoints of {config}"
        typer.echo(f"router {session.zid()} on {where}" + (f", meshed with {', '.join(connect)}" if connect else ""))
        trim = memory.Trimmer()
        while not stop.wait(trim.period):
            trim()
    typer.echo("router down")
