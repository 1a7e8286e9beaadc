"""The top view of ``arph bench room``: the scene's shapes, the platform's paths, where each started and its goal.

Drawn on a matplotlib ``Figure`` (the Agg canvas, no pyplot); matplotlib is the ``plots`` extra.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from arph.bench.room import Episodes
from arph.sim.mobile import MobileArm, to_world
from arph.sim.scene import Scene


def top_view(path: Path, scene: Scene, result: Episodes, body: MobileArm) -> Path:
    from matplotlib.figure import Figure
    from matplotlib.patches import Circle, Polygon

    fig = Figure(figsize=(7, 7))
    ax = fig.add_subplot()
    for s in scene.shapes:
        if s.kind == "cylinder":
            ax.add_patch(Circle(s.center[:2], s.radius, color="0.55"))
            continue
        ax.add_patch(Polygon(s.outline()[:-1], color="0.3" if s.kind == "wall" else "0.6"))
    fp = body.footprint
    outline = np.array([[fp.rear, -fp.half_width, 0], [fp.front, -fp.half_width, 0], [fp.front, fp.half_width, 0],
                        [fp.rear, fp.half_width, 0], [fp.rear, -fp.half_width, 0]])  # fmt: skip
    for i in range(len(result.reached)):
        trail = result.trail[i][~np.isnan(result.trail[i, :, 0])]
        colour = "tab:green" if result.reached[i] and not result.collisions[i] else "tab:red"
        ax.plot(trail[:, 0], trail[:, 1], lw=0.6, color=colour, alpha=0.6)
        start = to_world(outline, result.start[i])
        ax.plot(start[:, 0], start[:, 1], lw=0.4, color="tab:blue", alpha=0.5)
    goals = np.array(scene.goals)
    ax.plot(goals[:, 0], goals[:, 1], "k*", ms=9, label="goals")
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    s = result.summary()
    ax.set_title(f"{scene.name}: {s['reached']}/{s['episodes']} reached, {s['collisions']} collisions "
                 f"(green: reached without one)", fontsize=9)  # fmt: skip
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    return path
