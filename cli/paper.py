"""``arph bench paper``: the paper's results (its sections 3.2 and 4.2) regenerated as
PNG figures and a markdown report that puts our numbers next to the paper's.

Everything runs on the pure core, in this process: the controllers of
``agents/methods.py`` stepped tick by tick (figures 4 and 5), the batch harness over
the systematic reachable grid (figure 6) and the mobile manipulator's straight-line
task (figures 8 and 9).  No swarm, no bus: anyone with the package can regenerate a
figure, and gets the same one, because every random choice is counter-based.

The notes in the report are computed from the numbers, not written by hand, so when a
change to a controller makes us miss (or meet) one of the paper's figures, the next
report says so.
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import numpy as np
import typer
from rich.console import Console
from rich.markup import escape
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

from arph.agents.methods import controller
from arph.agents.policy import Observation
from arph.bench.harness import DT, run_batch
from arph.bench.track import STEPS, TrackResult, run_track
from arph.cli import parse
from arph.cli.errors import fail
from arph.cli.options import checked
from arph.sim.arm import Arm
from arph.sim.joints import advance
from arph.sim.mobile import MobileArm
from arph.sim.robots import load_arm, load_mobile
from arph.sim.workspace import PAPER_GRID_POINTS, reachable_grid

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

console = Console(emoji=False)

# The paper's own figures, quoted where the report compares with them.
PAPER_ERROR_MM = 3.0  # 4.2.2: "less than 3mm of difference between the real path and the desired one"
PAPER_J23_DEG = 70.0  # 4.2.2: "Angle between joint 2 and joint 3 stabilizes to a 70 degrees value"

TOLERANCE_M = 1e-3  # reached: within 1 mm, as in the batch harness
ARM_MAX_TICKS = 5000  # figures 4 and 5 give up after 50 s
MOVING_RAD = 1e-4  # a joint moves in a tick if it turns by more than this (0.006 deg)
ALIGNED_DEG = 10.0  # the platform is aligned with the arm if |joint1| is below this
COLOURS = {"msma": "tab:blue", "md": "tab:orange", "mim": "tab:red"}


@dataclass(frozen=True)
class Sizes:
    """How big the experiments are; ``--quick`` shrinks the expensive ones (a test, not the paper)."""

    grid_points: int  # about this many goals in figure 6's systematic grid
    batch_max_ticks: int  # figure 6 gives up on a goal after this many ticks of 10 ms
    track_steps: int  # figures 8 and 9: steps of 60 ms


FULL = Sizes(PAPER_GRID_POINTS, 60_000, STEPS)
QUICK = Sizes(150, 3_000, 100)


@dataclass(frozen=True)
class Row:
    """One line of the report's table: a quantity, ours next to the paper's, and what to make of it."""

    figure: str
    quantity: str
    ours: str
    paper: str
    note: str


@dataclass
class Section:
    """One of the paper's figures as we regenerate it: the setup we chose, our PNGs, our rows."""

    figure: str  # "Fig 6": the first column of its rows
    key: str  # its key in results.json
    title: str
    setup: str
    pngs: list[str] = field(default_factory=list)
    rows: list[Row] = field(default_factory=list)
    numbers: dict = field(default_factory=dict)

    def add(self, quantity: str, ours: str, paper: str, note: str = "") -> None:
        self.rows.append(Row(self.figure, quantity, ours, paper, note))


def verdict(ok: bool, miss: str) -> str:
    """The note of a row that compares with the paper: 'matches', or 'misses: ' and by how much."""
    return "matches" if ok else f"misses: {miss}"


class Jobs:
    """One rich progress bar over every job of the run; its description says what runs now."""

    def __init__(self, progress: Progress, total: int):
        self.progress = progress
        self.task = progress.add_task("starting", total=total)

    def doing(self, what: str) -> None:
        self.progress.update(self.task, description=what)

    def done(self) -> None:
        self.progress.advance(self.task)


# ---------------------------------------------------------------- drawing helpers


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


def mm(x_m: float) -> str:
    return f"{x_m * 1000:.1f} mm"


# ---------------------------------------------------------------- figures 4 and 5: MSMA vs MD


@dataclass(frozen=True)
class ArmTask:
    """Figure 4 or 5: one start pose, one goal, MSMA and MD side by side."""

    figure: str
    name: str
    start_deg: tuple[float, ...]
    goal: tuple[float, float]


UNFOLD = ArmTask("Fig 4", "unfolding", (150, -150, 150, -150, 150), (0.3, 0.8))
FOLD = ArmTask("Fig 5", "folding", (0, 0, 0, 0, 0), (0.25, 0.15))
ARM_TASKS = (UNFOLD, FOLD)
ARM_METHODS = ("msma", "md")


def arm_run(arm: Arm, method: str, task: ArmTask) -> np.ndarray:
    """Joint values (T+1, n) of one run, tick by tick as in the batch harness, until the end
    effector is within 1 mm.  MSMA runs in model mode: the information MD has, no more."""
    ctl = controller(method, arm, "model", DT)
    ctl.reset(1)
    goal = np.array([task.goal])
    q = arm.clip(np.radians([task.start_deg]))
    qs = [q[0]]
    for tick in range(ARM_MAX_TICKS):
        if np.linalg.norm(arm.fk(q) - goal) < TOLERANCE_M:
            break
        obs = Observation(goal=goal, episode=np.zeros(1, int), tick=np.array([tick]), q=q)
        q = advance(arm, q, ctl.act(obs), DT)
        qs.append(q[0])
    return np.array(qs)


def link_crossings(arm: Arm, qs: np.ndarray) -> int:
    """Ticks at which two non-adjacent links cross (the paper's 'collision between links')."""
    pts = arm.points(qs)  # (T, n+1, 2)

    def side(o, a, b):  # > 0 if b is left of the line o -> a
        return (a[..., 0] - o[..., 0]) * (b[..., 1] - o[..., 1]) - (a[..., 1] - o[..., 1]) * (b[..., 0] - o[..., 0])

    hit = np.zeros(len(qs), dtype=bool)
    for i in range(arm.n):
        for k in range(i + 2, arm.n):
            a, b, c, d = pts[:, i], pts[:, i + 1], pts[:, k], pts[:, k + 1]
            hit |= (side(c, d, a) * side(c, d, b) < 0) & (side(a, b, c) * side(a, b, d) < 0)
    return int(hit.sum())


def spread(arm: Arm, qs: np.ndarray, goal: tuple[float, float]) -> dict:
    """How one run's motion is shared out over the joints.  The paper's claim (figures 4 and 5):
    MSMA moves every joint at once and spreads the motion; MD moves one joint after another,
    starting from the end effector."""
    dq = np.abs(np.diff(qs, axis=0))
    per_joint = dq.sum(axis=0)
    share = per_joint / max(per_joint.sum(), 1e-12)
    moving = (dq > MOVING_RAD).sum(axis=1)
    done = np.cumsum(dq, axis=0) / np.maximum(per_joint, 1e-12)
    return {
        "ticks": len(dq),
        "reached": bool(np.linalg.norm(arm.fk(qs[-1]) - goal) < TOLERANCE_M),
        "share": share.round(4).tolist(),
        "max_share": float(share.max()),
        "joints_over_10pct": int((share > 0.1).sum()),
        "mean_joints_moving": float(moving.mean()),
        "half_motion_tick": np.argmax(done >= 0.5, axis=0).tolist(),
        "link_crossing_ticks": link_crossings(arm, qs),
        "moving_per_tick": moving.tolist(),
    }


def snapshot_ticks(arm: Arm, qs: np.ndarray, goal: tuple[float, float]) -> np.ndarray:
    """The start, the ticks at which 1/3 and 2/3 of the distance to the goal are covered, and the
    end: the shapes the arm goes through, whatever the speed of the method."""
    dist = np.linalg.norm(arm.fk(qs) - goal, axis=-1)
    inner = [int(np.argmax(dist <= dist[0] * (1 - k / 3))) for k in (1, 2)]
    return np.array([0, *inner, len(qs) - 1])


def fig_arm_task(out: Path, arm: Arm, task: ArmTask, jobs: Jobs) -> tuple[Section, dict]:
    """Figure 4 or 5: four snapshots of each method's arm side by side; the spread rows."""
    section = Section(
        task.figure,
        task.figure.lower().replace(" ", ""),
        f"{task.figure}: {task.name}, MSMA vs MD",
        f"planar5 (5 links of 0.2 m), start at joints {task.start_deg} deg, goal {task.goal} m, 1 mm tolerance, "
        f"ticks of 10 ms, at most 1.2 deg per joint per tick. MSMA in model mode (blackboard + model): the "
        f"information MD has. Snapshots at the start, at 1/3 and 2/3 of the distance covered, and at the end.",
    )
    runs = {}
    for method in ARM_METHODS:
        jobs.doing(f"{task.figure}: {task.name} with {method.upper()}")
        runs[method] = arm_run(arm, method, task)
        jobs.done()
    fig, axes = new_figure(len(ARM_METHODS))
    every_point = np.concatenate([arm.points(qs).reshape(-1, 2) for qs in runs.values()])
    lo, hi = every_point.min(axis=0) - 0.05, every_point.max(axis=0) + 0.05
    for ax, (method, qs) in zip(axes[0], runs.items(), strict=True):
        ticks = snapshot_ticks(arm, qs, task.goal)
        for k, tick in enumerate(ticks):
            alpha = min(1.0, 0.2 + 0.8 * k / (len(ticks) - 1))
            draw_arm(ax, arm.points(qs[tick]), COLOURS[method], alpha, label=f"t = {tick * DT:.2f} s")
        ax.plot(*task.goal, "*", color="black", ms=14, label="goal")
        ax.set(xlim=(lo[0], hi[0]), ylim=(lo[1], hi[1]))
        finish(ax, f"{method.upper()}: {task.name}, {len(qs) - 1} ticks", "x (m)", "y (m)", "lower right", True)
    save(fig, out, f"{section.key}_{task.name}.png", section)
    jobs.done()

    stats = {method: spread(arm, qs, task.goal) for method, qs in runs.items()}
    section.numbers = {m: {k: v for k, v in s.items() if k != "moving_per_tick"} for m, s in stats.items()}
    spread_rows(section, task, stats["msma"], stats["md"], arm.n)
    return section, stats


def spread_rows(section: Section, task: ArmTask, msma: dict, md: dict, n: int) -> None:
    """The report's rows for one arm task: MSMA and MD on the same quantity, next to the paper's claim."""

    def pair(key: str, fmt: str) -> str:
        return f"MSMA {format(msma[key], fmt)}, MD {format(md[key], fmt)}"

    reached = (
        f"MSMA {'reached' if msma['reached'] else 'NOT reached'}, MD {'reached' if md['reached'] else 'NOT reached'}"
    )
    section.add(f"{task.name}: ticks of 10 ms to within 1 mm", f"{pair('ticks', 'd')} ({reached})", "not given")
    section.add(
        f"{task.name}: largest share of the total joint motion",
        pair("max_share", ".0%"),
        "MSMA: motion more distributed",
        verdict(md["max_share"] - msma["max_share"] >= 0.05, "about even: MD too ends up moving every joint"),
    )
    section.add(
        f"{task.name}: joints with > 10% of the motion (of {n})",
        pair("joints_over_10pct", "d"),
        "MSMA: each joint contributes",
        verdict(msma["joints_over_10pct"] == n, f"{n - msma['joints_over_10pct']} MSMA joint(s) below 10%"),
    )
    section.add(
        f"{task.name}: mean joints moving per tick",
        pair("mean_joints_moving", ".2f"),
        "MSMA: all links at the same time",
        verdict(msma["mean_joints_moving"] >= 0.8 * n and md["mean_joints_moving"] <= 1.5, "not all at once"),
    )
    tip_first = int(np.argmin(md["half_motion_tick"])) == n - 1
    section.add(
        f"{task.name}: tick at which each joint (j1..j{n}) has done half its motion",
        f"MSMA {msma['half_motion_tick']}, MD {md['half_motion_tick']}",
        "MD starts with the end-effector link",
        verdict(tip_first, "MD's first joint to move is not the tip's"),
    )
    section.add(
        f"{task.name}: ticks with two links crossing",
        pair("link_crossing_ticks", "d"),
        "no collision between links (MSMA)",
        verdict(msma["link_crossing_ticks"] == 0, f"MSMA's links cross in {msma['link_crossing_ticks']} ticks"),
    )


def fig_spread(out: Path, stats: dict[ArmTask, dict], jobs: Jobs) -> Section:
    """How the motion is spread over the joints in figures 4 and 5: per joint its share of the
    run's total |dq| (bars) and, over time, how many joints move in each tick."""
    jobs.doing("Fig 4/5: drawing the motion spread")
    section = Section(
        "Fig 4/5",
        "fig45",
        "Fig 4/5: how the motion is spread over the joints",
        f"The runs of figures 4 and 5. Left: per joint, its share of the run's total |dq|. Right: joints moving "
        f"in each tick (|dq| > {MOVING_RAD:g} rad).",
    )
    fig, axes = new_figure(2, len(stats), width=5.5, height=3.5)
    for (ax_share, ax_time), (task, by_method) in zip(axes, stats.items(), strict=True):
        for k, (method, s) in enumerate(by_method.items()):
            joints = np.arange(1, len(s["share"]) + 1)
            ax_share.bar(joints + (k - 0.5) * 0.4, s["share"], 0.4, color=COLOURS[method], label=method.upper())
            t = np.arange(1, len(s["moving_per_tick"]) + 1) * DT
            ax_time.step(t, s["moving_per_tick"], where="post", color=COLOURS[method], label=method.upper())
        ax_share.axhline(1 / len(joints), color="grey", ls=":", lw=1, label="even share")
        ax_time.set_ylim(0, len(joints) + 0.5)
        finish(
            ax_share, f"{task.figure} {task.name}: share of joint motion", "joint", "share of total |dq|", "upper left"
        )
        finish(ax_time, f"{task.figure} {task.name}: joints moving per tick", "t (s)", "joints", "center right")
    save(fig, out, "fig45_spread.png", section)
    jobs.done()
    return section


# ---------------------------------------------------------------- figure 6: two broken joints

BROKEN_DEG = {"joint2": 30.0, "joint4": -40.0}  # as in the README's coverage example
FIG6_MODES = ("blind", "model")


def fig_broken(out: Path, arm: Arm, sizes: Sizes, jobs: Jobs) -> Section:
    """Figure 6: MSMA with two broken joints over the systematic test of the reachable area,
    blind (the paper's case: the end effector seen from outside, no model, no encoder) and
    with the model and the blackboard."""
    locked = {arm.index(name): np.radians(deg) for name, deg in BROKEN_DEG.items()}
    jobs.doing("Fig 6: systematic grid of reachable goals")
    grid = reachable_grid(arm, locked, target=sizes.grid_points)
    jobs.done()
    n = len(grid.goals)
    broken = ", ".join(f"{name} broken at {deg:g} deg" for name, deg in BROKEN_DEG.items())
    section = Section(
        "Fig 6",
        "fig6",
        "Fig 6: two broken joints, the systematic test",
        f"planar5 with {broken} (motors dead from t = 0, agents not told). Goals: every point of a "
        f"{grid.spacing * 100:.2f} cm lattice that damped least squares certifies reachable with those joints "
        f"locked ({n} points). Every goal starts from all working joints at 0; 1 mm tolerance; at most "
        f"{sizes.batch_max_ticks} ticks of 10 ms. Three sample final poses of each run are drawn (squares: the "
        f"broken joints; dashed: the links they drive).",
    )
    results = {}
    for mode in FIG6_MODES:

        def on_tick(tick: int, active: int, mode: str = mode) -> None:
            if tick % 50 == 0:
                jobs.doing(f"Fig 6: MSMA {mode}, {n - active}/{n} goals reached, tick {tick}")

        ctl = controller("msma", arm, mode, DT)
        results[mode] = run_batch(
            arm,
            ctl,
            grid.goals,
            sensing=mode,
            locked=locked,
            tolerance=TOLERANCE_M,
            max_ticks=sizes.batch_max_ticks,
            on_tick=on_tick,
        )
        jobs.done()

    jobs.doing("Fig 6: drawing")
    fig, axes = new_figure(len(FIG6_MODES), width=6.0, height=5.5)
    by_angle = np.argsort(np.arctan2(grid.goals[:, 1], grid.goals[:, 0]))
    samples = by_angle[[n // 6, n // 2, 5 * n // 6]]
    circle = np.linspace(0, 2 * np.pi, 200)
    for ax, (mode, r) in zip(axes[0], results.items(), strict=True):
        for ok, colour, label in ((True, "tab:green", "reached"), (False, "tab:red", "not reached")):
            pts = r.goals[r.reached == ok]
            ax.scatter(pts[:, 0], pts[:, 1], s=2, color=colour, label=f"{label}: {len(pts)}")
        reach = arm.reach()
        ax.plot(reach * np.cos(circle), reach * np.sin(circle), ":", color="grey", label="the intact arm's reach")
        for i in samples:
            draw_arm(ax, arm.points(r.final_q[i]), "tab:blue", broken=tuple(locked))
            ax.plot(*r.goals[i], "*", color="black", ms=10)
        finish(ax, f"MSMA {mode}: {int(r.reached.sum())} of {n} reached", "x (m)", "y (m)", "lower left", True)
    save(fig, out, "fig6_broken_joints.png", section)
    jobs.done()

    area = n * grid.spacing**2
    section.numbers = {"broken_deg": BROKEN_DEG, "grid_points": n, "grid_spacing_m": grid.spacing, "area_m2": area}
    section.add(
        "systematic grid: points tested",
        f"{n} ({grid.spacing * 100:.2f} cm apart, {area:.2f} m²)",
        f"{PAPER_GRID_POINTS}",
        "about the paper's size (its spacing is not given)" if abs(n - PAPER_GRID_POINTS) < 0.05 * n else "reduced",
    )
    for mode, r in results.items():
        s = section.numbers[mode] = r.summary()
        blind = mode == "blind"
        section.add(
            f"MSMA {mode} ({'no model, no encoders' if blind else 'blackboard + model'}): goals reached",
            f"{s['reached']} of {n} ({s['fraction']:.2%})",
            f"100% of {PAPER_GRID_POINTS}" if blind else "works if the encoders work",
            verdict(s["reached"] == n, f"{n - s['reached']} goals not reached"),
        )
        ticks = f"{s['median_ticks']:.0f} / {s['p99_ticks']:.0f}" if s["reached"] else "-"
        section.add(f"MSMA {mode}: median / 99th percentile ticks to reach", ticks, "not given")
    return section


# ---------------------------------------------------------------- figures 8 and 9: the mobile manipulator


@dataclass(frozen=True)
class TrackRun:
    """One run of the straight-line task; broken joints in degrees, in our conventions."""

    label: str
    method: str
    broken: tuple[tuple[str, float], ...] = ()
    colour: str = "tab:blue"
    style: str = "-"


TRACK_RUNS = (
    TrackRun("MSMA", "msma"),
    TrackRun("MIM", "mim", colour=COLOURS["mim"]),
    TrackRun("MSMA, joint1 broken at -60°", "msma", (("joint1", -60.0),), "tab:green", "--"),
    TrackRun("MSMA, joint1 broken at -30°", "msma", (("joint1", -30.0),), "tab:purple", "-."),
    TrackRun("MSMA, joint2 broken at 120°", "msma", (("joint2", 120.0),), "tab:brown", ":"),
)
TRACK_SETUP = (
    "mobile-manus, the paper's Table 1: {steps} steps of 60 ms, the target moving 4.2 mm right and 1.2 mm up per "
    "step from the gripper's start, perpendicular to the platform's initial heading (+y). MSMA: joint agents in "
    "model mode and the hybrid base agent; MIM: the manipulability-based comparator. A broken joint is at its angle "
    "from t = 0. The paper's shoulder broken at 60 and 30 deg is our joint1 at -60 and -30 deg (the sign of its "
    "figure 9 legend); its joint2 at 120 deg is our joint2 at 120 deg (README, 'The mobile manipulator')."
)


def run_tracks(body: MobileArm, sizes: Sizes, jobs: Jobs) -> dict[TrackRun, TrackResult]:
    """Every run of figures 8 and 9, once: the no-fault MSMA run is in both."""
    results = {}
    for run in TRACK_RUNS:
        jobs.doing(f"Fig 8/9: {run.label}")
        locked = {body.arm.index(name): np.radians(deg) for name, deg in run.broken}
        results[run] = run_track(body, run.method, locked, steps=sizes.track_steps)
        jobs.done()
    return results


def track_numbers(r: TrackResult) -> dict:
    """The run's own summary plus what the paper's claims need: the time spent within 3 mm, the
    largest error on x alone (figure 9), how often the platform reversed, how far it turned,
    and which way it was going at the end."""
    err = np.linalg.norm(r.ee - r.target, axis=1)
    going = r.v[np.abs(r.v) > 1e-4]
    return {
        **r.summary(),
        "within_3mm": float(np.mean(err < PAPER_ERROR_MM / 1000)),
        "max_x_error_m": float(np.abs(r.ee[:, 0] - r.target[:, 0]).max()),
        "speed_reversals": int(np.sum(np.diff(np.sign(going)) != 0)),
        "total_turn_deg": float(np.degrees(np.abs(np.diff(r.base[:, 2])).sum())),
        "final_speed_m_s": float(r.v[-1]),
    }


def track_section(figure: str, key: str, title: str, tracks: dict[TrackRun, TrackResult], first: bool) -> Section:
    """A section over the track runs: the first states the setup, the others point back to it."""
    steps = len(next(iter(tracks.values())).t)
    setup = TRACK_SETUP.format(steps=steps) if first else "The runs of figure 8 (same setup)."
    return Section(figure, key, title, setup)


def fig_platform(out: Path, tracks: dict[TrackRun, TrackResult], jobs: Jobs) -> Section:
    """Figure 8: the platform's path and heading, MSMA vs MIM; the arm's direction relative to
    the platform (joint1) shows the alignment."""
    jobs.doing("Fig 8: drawing")
    section = track_section("Fig 8", "fig8", "Fig 8: platform path and heading, MSMA vs MIM", tracks, first=True)
    compared = [run for run in TRACK_RUNS if not run.broken]
    fig, axes = new_figure(3, width=5.0, height=4.2)
    ax_xy, ax_heading, ax_align = axes[0]
    for run in compared:
        r = tracks[run]
        ax_xy.plot(r.base[:, 0], r.base[:, 1], color=run.colour, label=f"{run.label} platform")
        every = slice(0, None, max(1, len(r.t) // 8))
        x, y, th = r.base[every].T
        ax_xy.quiver(
            x, y, 0.06 * np.cos(th), 0.06 * np.sin(th), color=run.colour, angles="xy", scale_units="xy", scale=1
        )
        ax_heading.plot(r.t, np.degrees(r.base[:, 2]), color=run.colour, label=run.label)
        ax_align.plot(r.t, np.degrees(r.q[:, 0]), color=run.colour, label=run.label)
    target = tracks[compared[0]].target
    ax_xy.plot(target[:, 0], target[:, 1], color="grey", lw=1, label="gripper target")
    finish(ax_xy, "platform path (arrows: heading)", "x (m)", "y (m)", "lower right", True)
    finish(ax_heading, "platform heading", "t (s)", "heading (deg)", "upper right")
    finish(ax_align, "arm vs platform (joint1; 0 = aligned)", "t (s)", "joint1 (deg)", "lower right")
    save(fig, out, "fig8_platform.png", section)
    jobs.done()

    for run in compared:
        s = section.numbers[run.label] = track_numbers(tracks[run])
        backwards = s["base_backward_m"] > 0 or s["final_speed_m_s"] < 0
        motion = (
            f"{s['base_backward_m']:.3f} m back, {s['base_forward_m']:.2f} m forward, "
            f"{s['speed_reversals']} reversals, final speed {s['final_speed_m_s']:+.3f} m/s"
        )
        aligned = s["final_alignment_deg"] < ALIGNED_DEG
        if run.method == "msma":
            section.add(f"{run.label}: platform motion", motion, "always forward", verdict(not backwards, "it backs"))
            paper, note = "aligns with the arm", verdict(aligned, f"{s['final_alignment_deg']:.0f}° off")
        else:
            miss = "our MIM never reverses and ends going forward"
            paper = "a turning point, ends moving backwards"
            section.add(
                f"{run.label}: platform motion", motion, paper, verdict(backwards and s["speed_reversals"] > 0, miss)
            )
            paper, note = "not stated", ""
        section.add(
            f"{run.label}: final alignment, arm vs platform (|joint1|)", f"{s['final_alignment_deg']:.1f}°", paper, note
        )
    return section


def fig_faults(out: Path, tracks: dict[TrackRun, TrackResult], jobs: Jobs) -> Section:
    """Figure 9: the end effector's x(t) against the target with the shoulder or joint 2 broken,
    and the run without fault."""
    jobs.doing("Fig 9: drawing")
    section = track_section("Fig 9", "fig9", "Fig 9: end effector on x with broken joints", tracks, first=False)
    runs = [run for run in TRACK_RUNS if run.method == "msma"]
    fig, axes = new_figure(1, width=8.0, height=4.5)
    ax = axes[0, 0]
    for k, run in enumerate(runs):
        r = tracks[run]  # each run's target starts at its own gripper: a broken joint moves the start
        ax.plot(r.t, r.target[:, 0] * 100, color="black", lw=0.8, label="targets" if k == 0 else None)
        ax.plot(r.t, r.ee[:, 0] * 100, run.style, color=run.colour, label=run.label)
    finish(ax, "end effector x(t), MSMA", "t (s)", "x (cm)", "upper left")
    save(fig, out, "fig9_broken_x.png", section)
    jobs.done()

    for run in runs:
        if not run.broken:
            continue
        s = section.numbers[run.label] = track_numbers(tracks[run])
        shoulder = run.broken[0][0] == "joint1"
        section.add(
            f"{run.label}: largest |x - target x|",
            mm(s["max_x_error_m"]),
            "follows the wanted path",
            verdict(
                s["max_x_error_m"] * 1000 < PAPER_ERROR_MM, f"{mm(s['max_x_error_m'])} > the paper's 3 mm accuracy"
            ),
        )
        forward, aligned = s["base_backward_m"] == 0, s["final_alignment_deg"] < ALIGNED_DEG
        section.add(
            f"{run.label}: platform back, final |joint1|, total turn",
            f"{s['base_backward_m']:.3f} m, {s['final_alignment_deg']:.0f}°, {s['total_turn_deg']:.0f}°",
            "forward, cannot align (shoulder broken)" if shoulder else "forward and aligns",
            verdict(forward and (shoulder or aligned), "backs" if not forward else "does not align")
            + (f"; the platform circles ({s['total_turn_deg'] / 360:.1f} turns)" if s["total_turn_deg"] > 360 else ""),
        )
    return section


def fig_posture(out: Path, tracks: dict[TrackRun, TrackResult], jobs: Jobs) -> Section:
    """The angle between joints 2 and 3 (|joint3|; 0 is the stretched, singular arm) and the
    tracking error over time, for every run of figures 8 and 9."""
    jobs.doing("j2-j3 angle and tracking error: drawing")
    section = track_section("§4.2.2", "posture", "j2-j3 angle and tracking error (section 4.2.2)", tracks, first=False)
    fig, axes = new_figure(2, width=6.0, height=4.5)
    ax_angle, ax_err = axes[0]
    for run, r in tracks.items():
        err_mm = np.maximum(np.linalg.norm(r.ee - r.target, axis=1) * 1000, 1e-3)
        ax_angle.plot(r.t, np.degrees(np.abs(r.q[:, 2])), run.style, color=run.colour, label=run.label)
        ax_err.plot(r.t, err_mm, run.style, color=run.colour, label=run.label, lw=1)
    ax_angle.axhline(PAPER_J23_DEG, color="black", lw=0.8, label=f"paper: ~{PAPER_J23_DEG:g}°")
    ax_err.axhline(PAPER_ERROR_MM, color="black", lw=0.8, label=f"paper: < {PAPER_ERROR_MM:g} mm")
    ax_err.set_yscale("log")
    finish(ax_angle, "angle between joint 2 and joint 3", "t (s)", "|joint3| (deg)", "lower left")
    finish(ax_err, "tracking error", "t (s)", "|gripper - target| (mm)", "lower right")
    save(fig, out, "posture_error.png", section)
    jobs.done()

    for run, r in tracks.items():
        s = section.numbers[run.label] = track_numbers(r)
        miss = f"ours ends at {s['j23_deg_final']:.0f}°, not ~{PAPER_J23_DEG:g}°"
        if s["j23_deg_min"] < 10:
            miss += f"; the arm stretches (min {s['j23_deg_min']:.1f}°)"
        section.add(
            f"{run.label}: j2-j3 angle at the end (min over the run)",
            f"{s['j23_deg_final']:.1f}° ({s['j23_deg_min']:.1f}°)",
            f"~{PAPER_J23_DEG:g}°, far from 0",
            verdict(abs(s["j23_deg_final"] - PAPER_J23_DEG) <= 5 and s["j23_deg_min"] >= 10, miss),
        )
        section.add(
            f"{run.label}: tracking error max / rms (time within 3 mm)",
            f"{mm(s['max_error_m'])} / {mm(s['rms_error_m'])} ({s['within_3mm']:.0%})",
            f"< {PAPER_ERROR_MM:g} mm",
            verdict(s["max_error_m"] * 1000 < PAPER_ERROR_MM, f"max {mm(s['max_error_m'])} > {PAPER_ERROR_MM:g} mm"),
        )
    return section


# ---------------------------------------------------------------- the report


def cell(text: str) -> str:
    """Text safe inside a markdown table cell."""
    return text.replace("|", "\\|")


def write_report(out: Path, sections: list[Section], seconds: float, sizes: Sizes) -> None:
    """report.md: the side-by-side table first, then every figure with the setup we chose.
    results.json: every number."""
    kind = "full sizes" if sizes == FULL else "QUICK (reduced sizes: a test run, not the paper's experiment)"
    rows = [r for s in sections for r in s.rows]
    misses = sum(r.note.startswith("misses") for r in rows)
    lines = [
        "# The MSMA paper, regenerated by arph",
        "",
        f"`arph bench paper`, {kind}, {seconds:.0f} s. The paper: ../shared/paper/msma-paper.txt, sections 3.2 "
        f"and 4.2. The notes are computed from the numbers: 'matches' when ours meets the paper's figure, "
        f"'misses' with by how much when it does not ({misses} of {len(rows)} rows).",
        "",
        "| figure | quantity | ours | paper | note |",
        "| --- | --- | --- | --- | --- |",
    ]
    lines += ["| " + " | ".join(cell(v) for v in asdict(r).values()) + " |" for r in rows]
    for s in sections:
        lines += ["", f"## {s.title}", "", s.setup, ""]
        lines += [f"![{s.title}]({png})" for png in s.pngs]
    (out / "report.md").write_text("\n".join(lines) + "\n")
    results = {
        "sizes": asdict(sizes),
        "quick": sizes != FULL,
        "seconds": round(seconds, 2),
        "paper": {"grid_points": PAPER_GRID_POINTS, "max_error_mm": PAPER_ERROR_MM, "j23_deg": PAPER_J23_DEG},
        "figures": {s.key: s.numbers for s in sections},
        "rows": [asdict(r) for r in rows],
    }
    (out / "results.json").write_text(json.dumps(results, indent=1))


def job_count() -> int:
    """The progress bar's total: the runs and drawings of every figure, in the order they come."""
    arm = len(ARM_TASKS) * (len(ARM_METHODS) + 1) + 1  # runs and a drawing per task, the spread drawing
    broken = 1 + len(FIG6_MODES) + 1  # the grid, a batch per mode, the drawing
    track = len(TRACK_RUNS) + 3  # the runs, figures 8, 9 and the posture figure
    return arm + broken + track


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
    try:
        out.mkdir(parents=True, exist_ok=True)
        _regenerate(out, sizes)
    except OSError as exc:  # checked before the work; what fails while writing (a full disk) is one line too
        raise fail(f"cannot write into {out}: {exc.strerror or exc}", code=1) from None


def _regenerate(out: Path, sizes: Sizes) -> None:
    """Every figure, report.md and results.json into ``out``."""
    arm, body = load_arm("planar5"), load_mobile("mobile-manus")
    started = time.perf_counter()
    columns = (TextColumn("{task.description:<58}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn())
    with Progress(*columns, console=console, transient=True) as progress:
        jobs = Jobs(progress, job_count())
        sections, stats = [], {}
        for task in ARM_TASKS:
            section, stats[task] = fig_arm_task(out, arm, task, jobs)
            sections.append(section)
        sections += [fig_spread(out, stats, jobs), fig_broken(out, arm, sizes, jobs)]
        tracks = run_tracks(body, sizes, jobs)
        sections += [fig(out, tracks, jobs) for fig in (fig_platform, fig_faults, fig_posture)]
    seconds = time.perf_counter() - started
    write_report(out, sections, seconds, sizes)
    pngs = sum(len(s.pngs) for s in sections)
    console.print(escape(f"wrote {pngs} figures, {out / 'report.md'} and {out / 'results.json'} in {seconds:.0f} s"))
