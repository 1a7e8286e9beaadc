"""User-facing failures: one line on stderr, a non-zero exit, never a traceback."""

from __future__ import annotations

import typer
from rich.console import Console
from rich.markup import escape

stderr = Console(stderr=True, highlight=False)


def fail(message: str, code: int = 2) -> typer.Exit:
    """Print ``error: message`` and return the Exit to raise.  The message is shown as it is: text in
    square brackets (a TOML table, a list of values) is not taken for rich markup."""
    stderr.print(f"[bold red]error:[/] {escape(message)}", soft_wrap=True)
    return typer.Exit(code)
