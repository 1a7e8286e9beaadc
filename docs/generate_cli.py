"""Write docs/cli.md, the reference of every ``arph`` command and option, from the typer app.

    .venv/bin/python docs/generate_cli.py [OUTPUT]      # default: docs/cli.md next to this file

The same as ``typer --app app arph.cli.app utils docs --name arph --output docs/cli.md``, with a first
line saying the file is generated, and by which typer (another version may write other Markdown).  ``--app app`` is needed because ``arph.cli.app`` builds its app on
first use (a module ``__getattr__``), which typer does not find by itself.  ``tests/test_docs.py``
regenerates it and fails when docs/cli.md differs.
"""

from __future__ import annotations

import contextlib
import io
import sys
import tempfile
from importlib import metadata
from pathlib import Path

import typer.cli

CLI_MD = Path(__file__).with_name("cli.md")
HEADER = "<!-- Generated from the typer app by docs/generate_cli.py (typer {version}): do not edit by hand. -->\n\n"


def generate(output: Path) -> None:
    """Write the CLI reference to ``output``."""
    with tempfile.TemporaryDirectory() as tmp:
        raw = Path(tmp) / "cli.md"
        with contextlib.redirect_stdout(io.StringIO()):  # typer says where it saved the file: not there
            typer.cli.app(
                ["--app", "app", "arph.cli.app", "utils", "docs", "--name", "arph", "--output", str(raw)],
                prog_name="typer",
                standalone_mode=False,
            )
        header = HEADER.format(version=metadata.version("typer"))
        output.write_text(header + raw.read_text(encoding="utf-8"), encoding="utf-8")


if __name__ == "__main__":
    out = Path(sys.argv[1]) if len(sys.argv) > 1 else CLI_MD
    generate(out)
    print(f"wrote {out}")
