"""What every figure of arph is drawn with: matplotlib on the Agg canvas, imported where a figure is made
(an optional dependency, ``arph[plots]``), so that no other command pays for it.
"""

from __future__ import annotations

import textwrap
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from arph.bench.paper import Section

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure


def new_figure(ncols: int, nrows: int = 1, width: float = 5.0, height: float = 4.5) -> tuple[Figure, np.ndarray]:
    """A figure on the Agg canvas and its axes as a 2-D array.  matplotlib is imported here, not
    at module level, so that every other ``arph`` command starts without paying for it."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width * ncols, height * nrows), layout="constrained")
    FigureCanvasAgg(fig)
    return fig, fig.subplots(nrows, ncols, squeeze=False)


def save(fig: Figure, out: Path, name: str, section: Section) -> None:
    fig.savefig(out / name, dpi=110)
    section.pngs.append(name)


def tick_histogram(ticks: np.ndarray, reached: np.ndarray, path: Path, title: str) -> Path:
    """A PNG of how many ticks the reached goals took (log-spaced bins, counts on a log scale, so the
    tail shows), the median, p99 and maximum marked; the title counts the goals not reached."""
    fig, axes = new_figure(1, width=7.0, height=4.0)
    ax, done = axes[0, 0], np.asarray(ticks)[np.asarray(reached)]
    missed = len(reached) - len(done)
    ax.set_title(textwrap.fill(f"{title}: {len(done)} reached, {missed} not", 90), fontsize=9)
    ax.set(xlabel="ticks to reach (10 ms each)", ylabel="goals")
    if len(done):
        top = max(int(done.max()), 1)
        ax.hist(np.maximum(done, 1), bins=np.geomspace(1, top + 1, 50), color="tab:blue")
        for value, name, style in ((np.median(done), "median", "-"), (np.percentile(done, 99), "p99", "--")):
            ax.axvline(value, ls=style, color="black", lw=1, label=f"{name} {value:.0f}")
        ax.axvline(top, ls=":", color="tab:red", lw=1, label=f"max {top}")
        ax.set(xscale="log", yscale="log", ylim=(0.5, None))  # a bar of one goal shows
        ax.legend(loc="upper right", fontsize=8)
    ax.grid(alpha=0.3)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    return path


def draw_arm(
    ax: Axes, points: np.ndarray, colour: str, alpha: float = 1.0, broken: tuple[int, ...] = (), label: str = ""
) -> None:
    """A planar arm as links and joints; a broken joint is a square and the link it drives is
    dashed, as in the paper's figure 6."""
    for j in range(len(points) - 1):
        seg = points[j : j + 2]
        ls = "--" if j in broken else "-"
        ax.plot(seg[:, 0], seg[:, 1], ls, color=colour, alpha=alpha, lw=2, label=label if j == 0 else None)
    ax.plot(points[:-1, 0], points[:-1, 1], "o", color=colour, alpha=alpha, ms=4)
    for j in broken:
        ax.plot(*points[j], "s", color="black", ms=8, mfc="none", mew=1.5)


def finish(ax: Axes, title: str, xlabel: str, ylabel: str, legend: str = "best", equal: bool = False) -> None:
    """Title, labels, grid and a legend at a fixed place (matplotlib's 'best' is slow on long runs)."""
    ax.set(title=title, xlabel=xlabel, ylabel=ylabel)
    if equal:
        ax.set_aspect("equal", adjustable="box")
    ax.grid(alpha=0.3)
    ax.legend(loc=legend, fontsize=8)


def scale_plot(points: list[dict], path: Path) -> Path:
    """``arph bench scale``'s figure: ticks/s and CPU per agent-tick against joints (lockstep), answered ticks
    and CPU per agent-tick against swarms on one router, arph's modes beside the bare baseline."""
    fig, axes = new_figure(2, 2, width=5.5, height=3.8)
    panels = (("joints", "ticks_per_s", "ticks/s (lockstep)", "bare_ticks_per_s"),
              ("joints", "cpu_us_per_agent_tick", "CPU µs per agent-tick", "bare_cpu_us_per_agent_tick"),
              ("swarms", "answered", "ticks every agent answered", "bare_answered"),
              ("swarms", "cpu_us_per_agent_tick", "CPU µs per agent-tick", "bare_cpu_us_per_agent_tick"))  # fmt: skip
    for ax, (sweep, key, label, bare) in zip(axes.flat, panels, strict=True):
        mine = [p for p in points if p["sweep"] == sweep]
        for mode in dict.fromkeys(p["mode"] for p in mine):
            xs = [p for p in mine if p["mode"] == mode]
            ax.plot([p["n"] for p in xs], [p[key] for p in xs], "o-", label=f"arph {mode}")
            ax.plot([p["n"] for p in xs], [p[bare] for p in xs], "x--", color="grey", label=f"bare zenoh ({mode} run)")
        if mine:
            ns = sorted({p["n"] for p in mine})
            ax.set_xscale("log", base=2)
            ax.set_xticks(ns, [str(n) for n in ns])
        what = "joints (planar chain)" if sweep == "joints" else "planar5 swarms on one router, 100 Hz"
        finish(ax, label, what, label, legend="best")
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    return path
