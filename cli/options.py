"""The options every client command shares, as typer ``Annotated`` aliases (one definition), and the
option factories whose values are checked as they are parsed: a bad one is one ``error:`` line and
exit 2 before the command starts (before a swarm is asked, a batch is run, a file is written)."""

from __future__ import annotations

import functools
import inspect
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any

import typer

from arph.bus import access, keys, limits, realtime
from arph.bus.client import Client, SwarmError, call
from arph.bus.session import DEFAULT_ENDPOINT
from arph.cli import parse
from arph.cli.errors import fail

NUMBERS = {"ignore_unknown_options": True}  # a command's settings so that `arph goal -0.4 0.2` reads -0.4 as a number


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


def _link(link: str, option: str) -> str:
    if not link or len(link) > 256:
        raise ValueError(f"{option}: a link name of 1 to 256 characters, not {len(link)}")
    return link


Base = Annotated[
    str | None,
    typer.Option("--base", help="URDF arms: the chain's first link [default: the root link].", callback=checked(_link)),
]
Tip = Annotated[
    str | None,
    typer.Option(
        "--tip", help="URDF arms: the chain's last link [default: the end of the longest chain].", callback=checked(_link)
    ),
]


def scene_name(name: str, option: str) -> str:
    """A scene that loads (``sim.scene.load_scene``): a built-in's name, or a scene file as an absolute path (the
    swarm's processes may run elsewhere); a bad one is its one ``SceneError`` line."""
    from arph.sim.scene import BUILTIN, load_scene

    load_scene(name)
    return name if name in BUILTIN else str(Path(name).resolve())


Scene = Annotated[
    str | None,
    typer.Option(
        "--scene",
        help="The room (mobile arms): empty | room-table | room-doorway, or a scene file (.toml) [default: empty].",
        callback=checked(scene_name),
    ),
]


def seed_option(help: str) -> Any:
    """A ``--seed`` option: an int64 (``limits.check_seed``), as the bus carries it."""
    return typer.Option(help=help, callback=checked(lambda value, _: limits.check_seed(value)))


def output_option(*decls: str, help: str) -> Any:
    """An option naming a file written when the work is done: refused before it starts if it cannot be."""
    return typer.Option(*decls, help=help, callback=checked(parse.output_file))


def output_dir_option(*decls: str, help: str) -> Any:
    """An option naming a folder files are written into when the work is done: refused before it starts if it cannot be."""
    return typer.Option(*decls, help=help, callback=checked(parse.output_dir))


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


@dataclass(frozen=True)
class SwarmAddress:
    """Where a swarm is and who asks it: what every client command takes (``client_options``)."""

    connect: str = DEFAULT_ENDPOINT
    swarm: str = "default"
    user: str | None = None
    password: str | None = None
    tls_ca: str | None = None

    def security(self) -> dict[str, Any]:
        """The session's credentials and TLS, as ``session.config``, ``call``, ``Client`` and the dashboard's
        store take them; a user without a password (or the reverse) is a ``ValueError``."""
        return access.credentials(self.user, self.password) | ({"tls_ca": self.tls_ca} if self.tls_ca else {})

    def call(self, verb: str, args: dict | None = None) -> dict:
        """One verb in its own session; a swarm that does not answer or refuses is one error line (exit 1)."""
        try:
            return call(verb, args or {}, self.connect, self.swarm, user=self.user, password=self.password,
                        tls_ca=self.tls_ca)  # fmt: skip
        except (SwarmError, ValueError) as exc:
            raise fail(str(exc), code=1) from None

    def client(self) -> Client:
        """One session for many verbs (a monitor, a soak)."""
        return Client(self.connect, self.swarm, user=self.user, password=self.password, tls_ca=self.tls_ca)


_CLIENT_OPTIONS = (
    ("connect", Connect, DEFAULT_ENDPOINT), ("swarm", Swarm, "default"), ("user", User, None),
    ("password", Password, None), ("tls_ca", TlsCa, None),
)  # fmt: skip


def client_options(command: Callable[..., Any]) -> Callable[..., Any]:
    """``command(..., at: SwarmAddress)`` as a typer command taking ``--connect``, ``--swarm``, ``--user``,
    ``--password`` and ``--tls-ca``: declared once, here, for every command that asks a swarm."""
    sig = inspect.signature(command, eval_str=True)
    own = [p for p in sig.parameters.values() if p.name != "at"]
    shared = [inspect.Parameter(name, inspect.Parameter.KEYWORD_ONLY, annotation=kind, default=default)
              for name, kind, default in _CLIENT_OPTIONS]  # fmt: skip

    @functools.wraps(command)
    def with_address(*args: Any, connect: str, swarm: str, user: str | None, password: str | None,
                     tls_ca: str | None, **kwargs: Any) -> Any:  # fmt: skip
        return command(*args, at=SwarmAddress(connect, swarm, user, password, tls_ca), **kwargs)

    with_address.__signature__ = sig.replace(parameters=[*own, *shared])  # what typer reads
    with_address.__annotations__ = {p.name: p.annotation for p in (*own, *shared)}
    del with_address.__wrapped__  # typer and inspect read the signature above, not the command's own
    return with_address
