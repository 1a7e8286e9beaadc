"""The dashboard's picture of a ``Snapshot`` at one terminal size: pure (no I/O, no clock) and total (any
snapshot draws: NaN, inf, huge, empty, points of the wrong size).
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from rich.align import Align
from rich.console import Group, RenderableType
from rich.layout import Layout
from rich.panel import Panel
from rich.table import Table
from rich.text import Text

from arph.cli.dashboard.store import FAMILIES, STATUS_PERIOD_S, Snapshot
from arph.cli.dashboard.topview import TopView
from arph.sim.arm import Arm, ArmError
from arph.sim.robots import load_arm

SPARKS = "▁▂▃▄▅▆▇█"


MIN_LEFT = 64  # columns the agents table needs; the top view gets the rest ...


MIN_TOP_VIEW = 16  # ... if that is at least this many


STATE_STYLE = {"running": "green", "frozen": "cyan", "dead": "red", "restarting": "yellow"}


FAULT_STYLE = {"locked": "bold red", "noisy": "bold yellow", "encoder": "bold magenta"}


@functools.lru_cache(maxsize=8)
def _model(name: str) -> tuple[Arm | None, Any]:
    """(arm, mobile base model or None) for limits and the top view; (None, None) if this machine does not know it."""
    try:
        return load_arm(name), None
    except ArmError:
        pass  # perhaps a mobile manipulator
    except (OSError, KeyError, ValueError):
        return None, None
    try:
        from arph.sim.robots import load_mobile

        mobile = load_mobile(name)
        return mobile.arm, mobile
    except Exception:
        return None, None


def _arm(name: str | None) -> Arm | None:
    return _model(name)[0] if name else None


def _finite(value: Any) -> float | None:
    """A real finite number as a float, else None: what the render can draw."""
    if isinstance(value, bool) or not isinstance(value, int | float | np.number):
        return None
    out = float(value)
    return out if math.isfinite(out) else None


def _point(value: Any, sizes: tuple[int, ...] = (2, 3)) -> tuple[float, ...] | None:
    """A point of finite coordinates of one of ``sizes``, else None."""
    if not isinstance(value, tuple | list) or len(value) not in sizes:
        return None
    out = tuple(_finite(v) for v in value)
    return None if None in out else out


def sane(s: Snapshot) -> Snapshot:
    """``s`` with every value the render cannot draw (NaN, inf, a point of the wrong size) made unknown:
    the render is total, whatever a swarm, a forged message or a bug put in a snapshot."""
    agents = tuple(
        dataclasses.replace(
            a, name=str(a.name), role=str(a.role), state=str(a.state),
            pid=a.pid if isinstance(a.pid, int) and not isinstance(a.pid, bool) else None,
            restarts=a.restarts if isinstance(a.restarts, int) and not isinstance(a.restarts, bool) else 0,
            direction=a.direction if a.direction in (-1, 0, 1) else None,
            step=_finite(a.step), heartbeat_age=_finite(a.heartbeat_age),
        )
        for a in s.agents
    )  # fmt: skip
    faults = {str(j): (str(f[0]), _finite(f[1])) for j, f in s.faults.items() if isinstance(f, tuple) and len(f) == 2}
    return dataclasses.replace(
        s, tick=s.tick if isinstance(s.tick, int) and not isinstance(s.tick, bool) else None,
        rate_hz=_finite(s.rate_hz), goal=_point(s.goal), ee=_point(s.ee), distance=_finite(s.distance),
        angle_deg=_finite(s.angle_deg),
        history=tuple(v for v in map(_finite, s.history) if v is not None), joints=tuple(map(str, s.joints)),
        q=tuple(map(_finite, s.q)), faults=faults, agents=agents,
        rates={str(k): v for k, v in s.rates.items() if _finite(v) is not None},
        dropped={str(k): v for k, v in s.dropped.items() if isinstance(v, int) and not isinstance(v, bool)},
        base=_point(s.base, (3,)), status_age=_finite(s.status_age), alarms=tuple(map(str, s.alarms)),
        room={str(k): v for k, v in s.room.items() if _finite(v) is not None},
        belt=tuple(v if v is not None else math.nan for v in map(_finite, s.belt))[:64],
        belt_max=_finite(s.belt_max) if _finite(s.belt_max) and s.belt_max > 0 else 3.0,
        obstacles=tuple(o for o in (_outline(o) for o in s.obstacles[:256]) if o),
    )  # fmt: skip


def _outline(points: Any) -> tuple[tuple[float, float], ...]:
    """A closed outline of finite (x, y) points, or nothing."""
    if not isinstance(points, tuple | list):
        return ()
    out = tuple(p for p in (_point(p, (2,)) for p in points[:256]) if p is not None)
    return out if len(out) >= 2 else ()


def sparkline(values: Sequence[float], width: int) -> str:
    """The last ``width`` finite values as ▁..█, scaled between their own min and max."""
    values = [v for v in values if math.isfinite(v)][-max(0, width) :] if width > 0 else []
    if not values:
        return ""
    lo, hi = min(values), max(values)
    span = hi - lo
    if not math.isfinite(span) or span <= 0:  # flat, or too wide a range for floats: one level
        return SPARKS[0] * len(values)
    return "".join(SPARKS[min(len(SPARKS) - 1, int((v - lo) / span * len(SPARKS)))] for v in values)


def joint_bar(q: float | None, lower: float, upper: float, width: int, style: str = "cyan") -> Text:
    """A track from the lower to the upper limit, filled from 0 to the angle, a dot at the angle."""
    width = max(3, width)

    def col(a: float) -> int:
        at = (a - lower) / (upper - lower) * (width - 1) if upper > lower else 0.0
        return min(width - 1, max(0, round(at))) if math.isfinite(at) else 0

    cells = ["─"] * width
    styles = ["grey37"] * width
    zero = col(0.0)
    cells[zero] = "┼"
    if q is not None:
        at = col(q)
        for c in range(min(zero, at), max(zero, at) + 1):
            cells[c], styles[c] = "━", style
        cells[at] = "●"
    text = Text(no_wrap=True, overflow="crop")
    for ch, st in zip(cells, styles, strict=True):
        text.append(ch, st)
    return text


def _fmt(p: Sequence[float] | None) -> str:
    return "-" if p is None else "[" + ", ".join(f"{v:+.3f}" if abs(v) < 1e6 else f"{v:+.3g}" for v in p) + "]"


def waiting(snapshot: Snapshot, height: int | None = None) -> Panel:
    text = Text(f"waiting for swarm at {snapshot.endpoint} (swarm {snapshot.swarm})", style="bold", justify="center")
    if snapshot.error:
        text.append(f"\n{snapshot.error}", style="dim")
    return Panel(Align.center(text, vertical="middle"), title="arph dash", height=height)


def _agents_panel(s: Snapshot) -> Panel:
    table = Table(box=None, expand=True, pad_edge=False, collapse_padding=True, header_style="bold")
    for col, justify in (("agent", "left"), ("pid", "right"), ("state", "left"), ("restarts", "right"),
                         ("dir", "center"), ("step", "right"), ("heartbeat", "right")):  # fmt: skip
        table.add_column(col, justify=justify, no_wrap=True)
    for a in s.agents:
        age = "-" if a.heartbeat_age is None else f"{a.heartbeat_age:.2f} s"
        table.add_row(
            a.name, "-" if a.pid is None else str(a.pid), Text(a.state, STATE_STYLE.get(a.state, "")),
            str(a.restarts), {1: "+", -1: "-", 0: "0"}.get(a.direction, ""),
            "" if a.step is None else f"{math.degrees(a.step):.3f}°",
            Text(age, "yellow" if a.heartbeat_age is not None and a.heartbeat_age > 0.5 else ""),
        )  # fmt: skip
    return Panel(table, title="agents", title_align="left")


def _joints_panel(s: Snapshot, width: int) -> Panel:
    arm = _arm(s.arm)
    grid = Table.grid(padding=(0, 1))
    grid.add_column(no_wrap=True)
    grid.add_column(justify="right", no_wrap=True)
    grid.add_column(no_wrap=True)
    grid.add_column(no_wrap=True)
    bar_width = max(8, width - 4 - 7 - 8 - 16 - 3)  # panel frame, name, angle, "locked @ -170.0°", gaps
    for i, name in enumerate(s.joints):
        q = s.q[i] if i < len(s.q) else None
        kind, at = s.faults.get(name, ("none", None))
        style = FAULT_STYLE.get(kind, "")
        fault = "" if kind == "none" else kind + ("" if at is None else f" @ {math.degrees(at):.1f}°")
        value = "-" if q is None else f"{math.degrees(q):+.1f}°"
        if arm is not None and i < arm.n:
            bar = joint_bar(q, float(arm.lower[i]), float(arm.upper[i]), bar_width, "red" if style else "cyan")
        else:
            bar = Text("")
        grid.add_row(Text(name, style or "bold"), value, bar, Text(fault, style))
    return Panel(grid, title="joints", title_align="left")


def _goal_panel(s: Snapshot, width: int) -> Panel:
    d = "-" if s.distance is None else f"{s.distance * 1000:.2f} mm"
    turn = () if s.angle_deg is None else (("   orientation ", "bold"), f"{s.angle_deg:.2f}°")
    line = Text.assemble(("distance ", "bold"), d, *turn, ("   goal ", "bold"), _fmt(s.goal), ("   ee ", "bold"),
                         _fmt(s.ee))  # fmt: skip
    line.no_wrap, line.overflow = True, "ellipsis"
    spark = Text(sparkline(s.history, width - 4), style="green", no_wrap=True, overflow="crop")
    return Panel(Group(line, spark), title="reach", title_align="left")


def _bus_panel(s: Snapshot) -> Panel:
    rate = "-" if s.rate_hz is None else f"{s.rate_hz:.1f} Hz"
    lines = [Text.assemble(("tick ", "bold"), "-" if s.tick is None else str(s.tick), ("   rate ", "bold"), rate)]
    rates = Text("bus/s", style="bold", no_wrap=True, overflow="ellipsis")
    for fam in FAMILIES[:-2]:  # pose/base and sense are shown with the base and the room, when there are
        rates.append(f"  {fam} ").append(f"{s.rates.get(fam, 0.0):.0f}", "cyan")
    lines.append(rates)
    swarm_drops = sum(v for k, v in s.dropped.items() if k != "dash")
    drops = Text.assemble(("dropped ", "bold"), f"{swarm_drops} in the swarm, {s.dropped.get('dash', 0)} here")
    noisy = [f"{k} {v}" for k, v in s.dropped.items() if v and k != "dash"]
    if noisy:
        drops.append("  (" + ", ".join(noisy) + ")", "yellow")
    lines.append(drops)
    if s.base is not None:
        x, y, heading = s.base
        pose = f"x {x:+.3f}  y {y:+.3f}  heading {math.degrees(heading):+.1f}°  "
        lines.append(Text.assemble(("base ", "bold"), pose, (f"{s.rates.get('pose/base', 0.0):.0f}", "cyan"), "/s"))
    return Panel(Group(*lines), title="bus", title_align="left")


def belt_bars(ranges: Sequence[float], most: float) -> Text:
    """The belt's ranges as one bar each, right sensor first: short and red when something is near, a dot where a
    sensor gave nothing to draw."""
    text = Text(no_wrap=True, overflow="crop")
    for r in ranges:
        if not math.isfinite(r):
            text.append("·", "dim")
            continue
        level = min(len(SPARKS) - 1, int(min(max(r / most, 0.0), 1.0) * len(SPARKS)))
        text.append(SPARKS[level], "red" if r < 0.3 else "yellow" if r < 1.0 else "green")
    return text


def _room_panel(s: Snapshot) -> Panel:
    """Collisions, the arm's and the platform's clearance, and the belt (a mobile arm's)."""
    room = s.room

    def metres(key: str) -> str:
        return "-" if key not in room else f"{room[key]:.3f} m"

    hits = int(room.get("collisions", 0))
    line = Text.assemble(("collisions ", "bold"), (str(hits) if "collisions" in room else "-", "bold red" if hits else ""),
                         ("   clearance arm ", "bold"), metres("clearance_m"), ("  platform ", "bold"),
                         metres("base_clearance_m"), ("  least ", "bold"), metres("min_clearance_m"))  # fmt: skip
    line.no_wrap, line.overflow = True, "ellipsis"
    belt = Text.assemble(("belt ", "bold"))
    if s.belt:
        belt.append_text(belt_bars(s.belt, s.belt_max))
        belt.append("  " + " ".join("-" if not math.isfinite(r) else f"{r:.2f}" for r in s.belt), "dim")
    else:
        belt.append("-")
    belt.append(f"  {s.rates.get('sense', 0.0):.0f}", "cyan").append("/s")
    belt.no_wrap, belt.overflow = True, "ellipsis"
    return Panel(Group(line, belt), title="room", title_align="left")


def _top_panel(s: Snapshot) -> Panel:
    arm, mobile = _model(s.arm) if s.arm else (None, None)
    if arm is None or len(s.q) != arm.n:
        why = f"no model of arm {s.arm!r} here" if arm is None else "no joint values yet"
        return Panel(Text(why, style="dim"), title="top view")
    q = arm.clip(np.array([0.0 if v is None else v for v in s.q]))  # the arm cannot be beyond its limits
    if mobile is None:
        points = arm.points(q)
    else:  # world frame, centred on the arm's foot as the base drives
        points = mobile.points(q, np.array(s.base if s.base is not None else (0.0, 0.0, 0.0)))
    view = TopView(points[:, :2], arm.reach(), s.goal, s.ee, obstacles=s.obstacles)
    legend = Text.assemble(("+", "bold green"), " goal  ", ("■", "bold magenta"), " end effector")
    if s.obstacles:
        legend.append_text(Text.assemble("  ", ("□", "yellow"), " obstacles"))
    return Panel(view, title="top view", subtitle=legend)


def _header(s: Snapshot, hint: str) -> Text:
    text = Text.assemble(("arph dash", "bold"), f"  swarm {s.swarm} at {s.endpoint}  ·  {s.arm}  ·  {s.mode}  ·  ")
    text.append(s.clock)
    if s.status_age is not None and s.status_age > 2 * STATUS_PERIOD_S + 0.5:
        text.append(f"  ·  status {s.status_age:.1f} s old", "yellow")
    text.append(f"   {hint}" if hint else "", "dim")
    for alarm in s.alarms:
        text.append(f"\nALARM {alarm}", "bold red")
    return text


def natural_height(snapshot: Snapshot) -> int:
    """Rows the dashboard needs to show every agent and joint (for printing it once)."""
    if snapshot.arm is None:
        return 5
    head = 1 + len(snapshot.alarms)
    mobile = snapshot.base is not None
    return head + (len(snapshot.agents) + 3) + (len(snapshot.joints) + 2) + 4 + (6 if mobile else 5) + 4 * mobile


def render(snapshot: Snapshot, width: int, height: int, hint: str = "q quits") -> RenderableType:
    """The whole dashboard for one snapshot at one terminal size. Pure: no I/O, no clock.

    ``hint`` is the key help in the header (empty for a one-shot print, where no key does anything).
    """
    snapshot = sane(snapshot)
    if snapshot.arm is None:
        return waiting(snapshot, max(3, height))
    left = max(MIN_LEFT, width * 3 // 5)
    layout = Layout()
    layout.split_column(Layout(_header(snapshot, hint), size=1 + len(snapshot.alarms)), body := Layout())
    if width - left >= MIN_TOP_VIEW:
        body.split_row(column := Layout(), Layout(_top_panel(snapshot), size=width - left))
    else:  # too narrow for a picture: the numbers matter more
        column, left = body, width
    column.split_column(
        Layout(_agents_panel(snapshot), size=len(snapshot.agents) + 3),
        Layout(_joints_panel(snapshot, left), size=len(snapshot.joints) + 2),
        Layout(_goal_panel(snapshot, left), size=4),
        Layout(_bus_panel(snapshot), size=6 if snapshot.base is not None else 5),
        *([Layout(_room_panel(snapshot), size=4)] if snapshot.base is not None else []),
        Layout(Text(" ")),  # the rest of a tall terminal: the top view grows, the text does not
    )
    return layout
