"""User-facing failures: one line on stderr, a non-zero exit, never a traceback."""

from __future__ import annotations

import importlib.util
import re

import typer
from rich.console import Console
from rich.markup import escape

# emoji=False: user text such as an endpoint's ``:-1:`` must not become an emoji.
stderr = Console(stderr=True, highlight=False, emoji=False)

MAX_MESSAGE = 600  # characters of one error line: a long argument is cut short, not echoed whole
_CONTROL = re.compile(r"[\x00-\x1f\x7f]")


def one_line(text: str, limit: int = MAX_MESSAGE) -> str:
    """``text`` as one printable line of at most ``limit`` characters: control characters (a newline
    in an argument, a terminal escape) are shown escaped, as in a repr."""
    text = _CONTROL.sub(lambda m: repr(m.group())[1:-1], text)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def fail(message: str, code: int = 2) -> typer.Exit:
    """Print ``error: message`` and return the Exit to raise.  The message is shown as it is: text in
    square brackets (a TOML table, a list of values) is not taken for rich markup, ``:name:`` for an emoji."""
    stderr.print(f"[bold red]error:[/] {escape(one_line(message))}", soft_wrap=True)
    return typer.Exit(code)


def needs_matplotlib(command: str) -> None:
    """A command that draws figures: matplotlib is an optional dependency (``arph[plots]``)."""
    if importlib.util.find_spec("matplotlib") is None:
        raise fail(f"{command} draws with matplotlib, which is not installed: pip install 'arph[plots]'", code=1)
