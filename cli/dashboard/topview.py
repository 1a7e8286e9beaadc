"""A top view of the arm in braille: each terminal cell holds 2x4 dots, so a small panel is a fine plot.

Dots are about square on a terminal (a cell is twice as tall as wide, and holds twice as many dots
down as across), so world metres map to dots with one scale on both axes and circles stay round.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from rich.console import Console, ConsoleOptions, RenderResult
from rich.text import Text

# Bit of each dot of a braille cell, indexed [y][x] within the 2-wide, 4-tall cell (Unicode U+2800 block).
_BITS = ((0x01, 0x08), (0x02, 0x10), (0x04, 0x20), (0x40, 0x80))
BLANK = " "  # an empty cell; U+2800 looks blank too but some fonts draw it as an empty frame


def _on_canvas(v: float, size: int) -> float:
    """A coordinate kept within one canvas size of its edges: a point a kilometre away is drawn off the rim
    of what is shown, not as a line of a billion dots or an overflow (NaN: the centre)."""
    return size / 2 if math.isnan(v) else min(max(v, -size), 2.0 * size)

class BrailleCanvas:
    """A width x height grid of terminal cells, drawn on in dot coordinates (x right, y down)."""

    def __init__(self, width: int, height: int):
        self.width, self.height = max(0, width), max(0, height)
        self.cells = [[0] * self.width for _ in range(self.height)]

    @property
    def dots(self) -> tuple[int, int]:
        """Size in dots: (2 * width, 4 * height)."""
        return 2 * self.width, 4 * self.height

    def set(self, x: int, y: int) -> None:
        """Light one dot; dots outside the canvas are ignored (clipping for free)."""
        col, row = x >> 1, y >> 2
        if 0 <= col < self.width and 0 <= row < self.height and x >= 0 and y >= 0:
            self.cells[row][col] |= _BITS[y & 3][x & 1]

    def line(self, x0: int, y0: int, x1: int, y1: int) -> None:
        """Bresenham's line, both ends included."""
        dx, dy = abs(x1 - x0), -abs(y1 - y0)
        sx, sy = (1 if x0 < x1 else -1), (1 if y0 < y1 else -1)
        err = dx + dy
        while True:
            self.set(x0, y0)
            if x0 == x1 and y0 == y1:
                return
            e2 = 2 * err
            if e2 >= dy:
                err += dy
                x0 += sx
            if e2 <= dx:
                err += dx
                y0 += sy

    def rows(self) -> list[str]:
        return ["".join(chr(0x2800 + m) if m else BLANK for m in row) for row in self.cells]


def compose(layers: Sequence[tuple[BrailleCanvas, str]]) -> list[Text]:
    """Overlay same-sized canvases: a cell shows every layer's dots, in the style of the last layer with any."""
    if not layers:
        return []
    base = layers[0][0]
    out = []
    for r in range(base.height):
        line = Text(no_wrap=True, overflow="crop")
        for c in range(base.width):
            mask, style = 0, ""
            for canvas, layer_style in layers:
                if canvas.cells[r][c]:
                    mask |= canvas.cells[r][c]
                    style = layer_style
            line.append(chr(0x2800 + mask) if mask else BLANK, style)
        out.append(line)
    return out


def _drawable(p: Sequence[float]) -> bool:
    """A point with finite x and y (what is not cannot be placed on the canvas)."""
    return len(p) >= 2 and math.isfinite(p[0]) and math.isfinite(p[1])


class TopView:
    """The arm seen from above, sized to whatever region it is given (a Layout region or a panel body).

    ``points`` are the base, joints and end effector (x, y in metres); ``reach`` sets the scale so the
    whole workspace always fits and the picture does not jump as the arm moves.
    """

    def __init__(
        self,
        points: Sequence[Sequence[float]] | None,
        reach: float,
        goal: Sequence[float] | None = None,
        ee: Sequence[float] | None = None,
        obstacles: Sequence[Sequence[Sequence[float]]] = (),
    ):
        self.points = [tuple(p[:2]) for p in points if _drawable(p)] if points is not None else []
        self.reach = reach if math.isfinite(reach) and reach > 0 else 1.0
        self.goal = tuple(goal[:2]) if goal is not None and _drawable(goal) else None
        self.ee = tuple(ee[:2]) if ee is not None and _drawable(ee) else None
        self.obstacles = [[tuple(p[:2]) for p in o if _drawable(p)] for o in obstacles]

    def __rich_console__(self, console: Console, options: ConsoleOptions) -> RenderResult:
        width = max(1, options.max_width)
        height = max(1, options.height or width // 2)
        yield from self.draw(width, height)

    def draw(self, width: int, height: int) -> list[Text]:
        layers = [BrailleCanvas(width, height) for _ in range(5)]
        workspace, room, arm, goal, ee = layers
        w, h = layers[0].dots
        scale = (min(w, h) - 4) / (2.0 * self.reach)
        ox, oy = (float(v) for v in self.points[0][:2]) if self.points else (0.0, 0.0)

        def at(p: Sequence[float]) -> tuple[float, float]:  # Python floats: a far point is inf, not a numpy warning
            return w / 2 + (float(p[0]) - ox) * scale, h / 2 - (float(p[1]) - oy) * scale

        def dot(p: Sequence[float]) -> tuple[int, int]:
            x, y = at(p)
            return round(_on_canvas(x, w)), round(_on_canvas(y, h))

        steps = max(24, int(2 * math.pi * self.reach * scale / 3))  # a dotted circle: every ~3rd dot of the rim
        for i in range(steps):
            a = 2 * math.pi * i / steps
            workspace.set(*dot((ox + self.reach * math.cos(a), oy + self.reach * math.sin(a))))
        for outline in self.obstacles:  # in dots, clipped to the canvas: a wall beyond the view draws nothing
            ends = [at(p) for p in outline]
            for a, b in zip(ends, ends[1:], strict=False):
                if (seg := clip(a, b, w - 1, h - 1)) is not None:
                    room.line(*seg)
        pts = [dot(p) for p in self.points]
        for (x0, y0), (x1, y1) in zip(pts, pts[1:], strict=False):
            arm.line(x0, y0, x1, y1)
        for x, y in pts[:-1]:  # the base and every joint: a small cross on the links
            arm.line(x - 1, y, x + 1, y)
            arm.line(x, y - 1, x, y + 1)
        if self.goal is not None:
            gx, gy = dot(self.goal)
            goal.line(gx - 2, gy, gx + 2, gy)
            goal.line(gx, gy - 2, gx, gy + 2)
        tip = self.ee if self.ee is not None else (self.points[-1] if self.points else None)
        if tip is not None:
            ex, ey = dot(tip)
            for dx in (-1, 0, 1):
                for dy in (-1, 0, 1):
                    ee.set(ex + dx, ey + dy)
        return compose([(workspace, "grey35"), (room, "yellow"), (arm, "bold white"), (goal, "bold green"),
                        (ee, "bold magenta")])  # fmt: skip


def clip(a: Sequence[float], b: Sequence[float], right: float, bottom: float) -> tuple[int, int, int, int] | None:
    """The part of segment ``a``-``b`` within [0, right] x [0, bottom] (Liang-Barsky), in whole dots; None if none."""
    (x0, y0), (x1, y1) = a, b
    dx, dy = x1 - x0, y1 - y0
    lo, hi = 0.0, 1.0
    for p, q in ((-dx, x0), (dx, right - x0), (-dy, y0), (dy, bottom - y0)):
        if p == 0:
            if q < 0:
                return None
            continue
        t = q / p
        if p < 0:
            lo = max(lo, t)
        else:
            hi = min(hi, t)
        if lo > hi:
            return None
    return round(x0 + lo * dx), round(y0 + lo * dy), round(x0 + hi * dx), round(y0 + hi * dy)
