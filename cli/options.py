"""The options every client command shares, as typer ``Annotated`` aliases (one definition)."""

from __future__ import annotations

from typing import Annotated

import typer

from arph.bus import access, realtime

Connect = Annotated[str, typer.Option(help="Router endpoint of the swarm.")]
Swarm = Annotated[str, typer.Option(help="Swarm name.")]
User = Annotated[str | None, typer.Option(envvar=access.USER_ENV, help="Bus user of a swarm run with --auth.")]
Password = Annotated[
    str | None,
    typer.Option(envvar=access.PASSWORD_ENV, show_default=False, help="Its password (prefer the env: ps shows flags)."),
]
TlsCa = Annotated[str | None, typer.Option(help="CA certificate of a tls/ router (PEM).")]
RtPriority = Annotated[
    int,
    typer.Option(
        help=f"Run the loop processes under SCHED_FIFO at this priority ({realtime.LOWEST}..{realtime.HIGHEST}; "
        "0: normal scheduling). Refused (no privilege): a line on stderr, normal scheduling."
    ),
]
