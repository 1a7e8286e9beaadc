"""``arph plot``: a recording drawn with matplotlib (an optional dependency: ``arph[plots]``)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from arph.bus import keys
from arph.bus.messages import BasePose, Blackboard, EePose, Fault, Goal, Status
from arph.bus.replay import Recording, RecordingError, distance

FAULT_COLOURS = {"locked": "tab:red", "noisy": "tab:orange", "encoder": "tab:purple"}


def plot(rec: Recording, out: str | Path) -> list[Path]:
    """PNGs of the end effector's path and distance to the goal, the joint angles and the base's path.

    Drawn on matplotlib ``Figure`` objects (the Agg canvas, no pyplot): no display, no global state.
    """
    from matplotlib.figure import Figure

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    ee, boards, bases = rec.series(EePose), rec.series(Blackboard), rec.series(BasePose)
    goals = _goal_timeline(rec)
    end = (rec.entries[-1].log_ns - rec.entries[0].log_ns) / 1e9
    written: list[Path] = []

    def save(fig: Figure, name: str) -> None:
        fig.tight_layout()
        fig.savefig(out / name, dpi=110)
        written.append(out / name)

    if ee:
        p = np.array([m.p[:2] for _, _, m in ee])
        fig = Figure(figsize=(6, 6))
        ax = fig.add_subplot()
        ax.plot(p[:, 0], p[:, 1], lw=1, label="end effector")
        ax.plot(*p[0], "o", color="tab:green", label="start")
        ax.plot(*p[-1], "s", color="tab:blue", label="end")
        for i, g in enumerate(dict.fromkeys(g for _, g in goals)):
            ax.plot(g[0], g[1], "x", color="tab:red", ms=10, mew=2, label="goal" if i == 0 else None)
        ax.set(xlabel="x (m)", ylabel="y (m)", title="end-effector trajectory (x-y)", aspect="equal")
        ax.legend(loc="best")
        save(fig, "ee_trajectory.png")

        t = np.array([t for t, _, _ in ee])
        d = np.array([_distance_at(goals, t_, m.p) for t_, _, m in ee]) * 1000
        fig = Figure(figsize=(8, 4))
        ax = fig.add_subplot()
        ax.plot(t, np.maximum(d, 1e-4), lw=1)
        ax.axhline(1.0, ls="--", color="grey", lw=0.8, label="1 mm")
        for tg, _ in goals:
            ax.axvline(tg, ls=":", color="tab:red", lw=0.8)
        ax.set(xlabel="time (s)", ylabel="distance to goal (mm)", yscale="log", title="distance to the goal")
        ax.legend(loc="best")
        save(fig, "distance.png")

    if boards:
        fig = Figure(figsize=(8, 4.5))
        ax = fig.add_subplot()
        for name in sorted({rel.split("/")[1] for _, rel, _ in boards}, key=lambda n: (len(n), n)):
            pts = [(t, m.q) for t, rel, m in boards if rel.endswith("/" + name)]
            ax.plot([t for t, _ in pts], np.degrees([q for _, q in pts]), lw=1, label=name)
        shown: set[str] = set()
        for joint, kind, t0, t1 in _fault_periods(rec, end):
            ax.axvspan(t0, t1, color=FAULT_COLOURS.get(kind, "grey"), alpha=0.12,
                       label=None if kind in shown else f"{kind} fault")  # fmt: skip
            ax.text(t0, 1.0, f" {joint}", transform=ax.get_xaxis_transform(), va="top", fontsize=7)
            shown.add(kind)
        ax.set(xlabel="time (s)", ylabel="angle (deg)", title="joint angles")
        ax.legend(loc="best", fontsize=8)
        save(fig, "joints.png")

    if bases:
        p = np.array([m.p[:2] for _, _, m in bases])
        fig = Figure(figsize=(6, 6))
        ax = fig.add_subplot()
        ax.plot(p[:, 0], p[:, 1], lw=1, label="base")
        ax.plot(*p[0], "o", color="tab:green", label="start")
        ax.set(xlabel="x (m)", ylabel="y (m)", title="base trajectory", aspect="equal")
        ax.legend(loc="best")
        save(fig, "base_trajectory.png")
    if not written:
        raise RecordingError(f"{rec.path}: nothing to plot (no pose/ee, blackboard or pose/base messages)")
    return written


def _goal_timeline(rec: Recording) -> list[tuple[float, tuple[float, ...]]]:
    """(time, goal) whenever the goal in effect changed: goal puts, and the simulator's status for a goal
    set before the recording started."""
    events = [(t, m.p) for t, _, m in rec.series(Goal)]
    events += [(t, m.info["goal"]) for t, _, m in rec.series(Status) if isinstance(m.info.get("goal"), tuple)]
    timeline: list[tuple[float, tuple[float, ...]]] = []
    for t, g in sorted(events):
        if not timeline or timeline[-1][1] != g:
            timeline.append((t, g))
    return timeline


def _distance_at(goals: list[tuple[float, tuple[float, ...]]], t: float, p: tuple[float, ...]) -> float:
    current = [g for tg, g in goals if tg <= t]
    g = current[-1] if current else (goals[0][1] if goals else None)
    return math.nan if g is None or len(g) != len(p) else distance(p, g)


def _fault_periods(rec: Recording, end: float) -> list[tuple[str, str, float, float]]:
    """(joint, kind, from, to) of every fault, from the fault messages; one still on runs to the end."""
    periods: list[tuple[str, str, float, float]] = []
    open_: dict[str, tuple[str, float]] = {}
    for t, rel, m in rec.series(Fault):
        joint = keys.last(rel)
        if joint in open_:
            kind, since = open_.pop(joint)
            periods.append((joint, kind, since, t))
        if m.kind != "none":
            open_[joint] = (m.kind, t)
    return periods + [(j, kind, since, end) for j, (kind, since) in open_.items()]


# --- the commands -----------------------------------------------------------------------------------------------
