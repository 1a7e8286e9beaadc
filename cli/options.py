"""The options every client command shares, as typer ``Annotated`` aliases (one definition), and the
option factories whose values are checked as they are parsed: a bad one is one ``error:`` line and
exit 2 before the command starts (before a swarm is asked, a batch is run, a file is written)."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Annotated, Any

import typer

from arph.bus import access, keys, limits, realtime
from arph.cli import parse
from arph.cli.errors import fail


def checked(check: Callable[[Any, str], Any]) -> Callable[[typer.CallbackParam, Any], Any]:
    """A typer callback: ``check(value, option)`` on a value given (None passes), its ValueError as ``fail``."""

    def callback(param: typer.CallbackParam, value: Any) -> Any:
        if value is None:
            return None
        try:
            return check(value, param.opts[0] if param.opts else str(param.name))
        except ValueError as exc:
            raise fail(str(exc)) from None

    return callback


def pem_file(path: str | None, option: str) -> str | None:
    """A PEM file (``parse.whole_file``), as an absolute path (the swarm's processes may run elsewhere)."""
    return None if path is None else str(parse.whole_file(Path(path), option).resolve())


def arm_option(help: str) -> Any:
    """An ``--arm`` option: a built-in name or a model file (``parse.model``: a file of model size)."""
    return typer.Option(help=help, callback=checked(parse.model))


def seed_option(help: str) -> Any:
    """A ``--seed`` option: an int64 (``limits.check_seed``), as the bus carries it."""
    return typer.Option(help=help, callback=checked(lambda value, _: limits.check_seed(value)))


def output_option(*decls: str, help: str) -> Any:
    """An option naming a file written when the work is done: refused before it starts if it cannot be."""
    return typer.Option(*decls, help=help, callback=checked(parse.output_file))


def write_output(path: Path, text: str) -> None:
    """Write a result to the file an ``output_option`` named: a failure now (a full disk, ``/dev/full``)
    is one error line and exit 1."""
    try:
        path.write_text(text)
    except OSError as exc:
        raise fail(f"cannot write {path}: {exc.strerror or exc}", code=1) from None


def pem_option(help: str) -> Any:
    """An option naming a certificate or key file (PEM): ``pem_file``."""
    return typer.Option(help=help, callback=checked(pem_file))


Connect = Annotated[str, typer.Option(help="Router endpoint of the swarm.")]
Swarm = Annotated[str, typer.Option(help="Swarm name.", callback=checked(lambda name, _: keys.check_name(name)))]
User = Annotated[str | None, typer.Option(envvar=access.USER_ENV, help="Bus user of a swarm run with --auth.")]
Password = Annotated[
    str | None,
    typer.Option(envvar=access.PASSWORD_ENV, show_default=False, help="Its password (prefer the env: ps shows flags)."),
]
TlsCa = Annotated[str | None, pem_option("CA certificate of a tls/ router (PEM).")]
RtPriority = Annotated[
    int,
    typer.Option(
        help=f"Run the loop processes under SCHED_FIFO at this priority ({realtime.LOWEST}..{realtime.HIGHEST}; "
        "0: normal scheduling). Refused (no privilege): a line on stderr, normal scheduling."
    ),
]
