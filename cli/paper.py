"""``arph bench paper``: the paper's figures 4, 5, 6, 8 and 9 and a report (``arph.bench.report``)."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
from rich.markup import escape
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

from arph.bench.paper import FULL, QUICK, Jobs, Sizes, job_count
from arph.cli import parse
from arph.cli.errors import fail, needs_matplotlib
from arph.cli.options import checked

console = Console(emoji=False)


def paper(
    out: Annotated[
        Path,
        typer.Option(
            "--out", help="Directory for the PNGs, report.md and results.json.", callback=checked(parse.output_dir)
        ),
    ],
    quick: Annotated[
        bool, typer.Option(help="Reduced sizes (a test run in well under 30 s), not the paper's.")
    ] = False,
) -> None:
    """Regenerate the paper's figures 4, 5, 6, 8 and 9 as PNGs and a report with our numbers next to the paper's."""
    sizes = QUICK if quick else FULL
    needs_matplotlib("arph bench paper")
    try:
        out.mkdir(parents=True, exist_ok=True)
        _regenerate(out, sizes)
    except OSError as exc:  # checked before the work; what fails while writing (a full disk) is one line too
        raise fail(f"cannot write into {out}: {exc.strerror or exc}", code=1) from None


class ProgressJobs(Jobs):
    """One rich progress bar over every job of the run; its description says what runs now."""

    def __init__(self, progress: Progress, total: int):
        self.progress = progress
        self.task = progress.add_task("starting", total=total)

    def doing(self, what: str) -> None:
        self.progress.update(self.task, description=what)

    def done(self) -> None:
        self.progress.advance(self.task)


def _regenerate(out: Path, sizes: Sizes) -> None:
    from arph.bench.report import regenerate  # matplotlib: only when figures are drawn

    started = time.perf_counter()
    columns = (TextColumn("{task.description:<58}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn())
    with Progress(*columns, console=console, transient=True) as progress:
        sections = regenerate(out, sizes, ProgressJobs(progress, job_count()))
    seconds = time.perf_counter() - started
    pngs = sum(len(s.pngs) for s in sections)
    console.print(escape(f"wrote {pngs} figures, {out / 'report.md'} and {out / 'results.json'} in {seconds:.0f} s"))
