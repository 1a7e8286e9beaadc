"""How arph's cost grows with the work: lockstep ticks/s and CPU per agent-tick against the number of joints
(planar chains written as arm data), and answered ticks against the number of swarms on one router at a fixed
rate, in both sensing modes, each point next to the bare zenoh baseline of the same shape measured right after
it (so the ratio's two sides see the same load on a shared machine).
"""

from __future__ import annotations

import tempfile
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

from arph.bench import loop
from arph.bench.loop import LoopSubject

RATE_HZ = 100.0  # the swarms sweep's clock: the swarm's own default rate
REACH_M = 1.0  # every generated chain is as long as planar5, so the loop's goals are reachable by each


@dataclass(frozen=True)
class Point:
    """One measurement: ``n`` joints in lockstep (sweep "joints"), or ``n`` planar5 swarms at RATE_HZ on one
    router (sweep "swarms")."""

    sweep: str
    n: int
    mode: str

    @property
    def clock(self) -> str:
        return "lockstep" if self.sweep == "joints" else f"{RATE_HZ:g}Hz"

    @property
    def joints(self) -> int:
        return self.n if self.sweep == "joints" else 5

    @property
    def swarms(self) -> int:
        return self.n if self.sweep == "swarms" else 1


FULL = (
    *(Point("joints", n, mode) for mode in ("model", "blind") for n in (5, 10, 20, 40)),
    *(Point("swarms", n, "model") for n in (1, 2, 4, 8)),
    Point("swarms", 8, "blind"),
)
QUICK = (Point("joints", 5, "model"), Point("swarms", 2, "blind"))  # each sweep, each mode
SECONDS, QUICK_SECONDS = 3.0, 1.0


def planar_chain(n: int) -> str:
    """A planar arm of ``n`` joints as arph's TOML arm data: links of REACH_M / n, planar5's limits."""
    link = REACH_M / n
    joints = "".join(
        f'\n[[joint]]\nname = "joint{i + 1}"\nlink = {link!r}\nlower_deg = -170\nupper_deg = 170\nmax_speed_deg_s = 120\n'
        for i in range(n)
    )
    return f'name = "planar{n}"\nkind = "planar"\n{joints}'


def point_figures(p: Point, arph: dict, bare: dict) -> dict:
    """The JSON point: arph's figures per agent-tick (every process of the swarms: supervisor and router,
    simulator, agents), and the bare baseline's beside them."""
    agent_ticks = arph["ticks_per_s"] * p.joints * p.swarms  # per second, over every swarm
    bare_agent_ticks = bare["ticks_per_s"] * p.joints * p.swarms
    agents = {who: u for who, u in arph["processes"].items() if who.rpartition(":")[2].startswith("joint")}
    rss = [u["rss_mb"] for u in agents.values() if u["rss_mb"] is not None]
    agent_cpu = sum(u["cpu_percent"] or 0 for u in agents.values())
    return {
        "sweep": p.sweep, "n": p.n, "mode": p.mode, "clock": p.clock, "joints": p.joints, "swarms": p.swarms,
        "ticks_per_s": arph["ticks_per_s"], "answered": arph["complete"], "late": arph["late"],
        "cpu_us_per_agent_tick": _per(arph["cpu_percent_total"], agent_ticks),
        "agent_cpu_us_per_tick": _per(agent_cpu, agent_ticks),  # an agent process's own
        "rss_mb_per_agent": round(sum(rss) / len(rss), 1) if rss else None,
        "latency_median_us": arph["latency_median_us"],
        "bare_ticks_per_s": bare["ticks_per_s"], "bare_answered": bare["complete"], "bare_late": bare["late"],
        "bare_cpu_us_per_agent_tick": _per(bare["cpu_percent_total"], bare_agent_ticks),
        "ratio": round(arph["ticks_per_s"] / bare["ticks_per_s"], 3) if bare["ticks_per_s"] else None,
        "processes": arph["processes"],
    }  # fmt: skip


def _per(cpu_percent: float, per_s: float) -> float | None:
    return round(cpu_percent / 100 / per_s * 1e6, 1) if per_s else None


def measure_point(p: Point, arm: str, seconds: float) -> dict:
    """``p`` on the arm file ``arm``: the swarm(s), then the bare baseline of the same shape."""
    subject = LoopSubject.of(arm)
    period = None if p.sweep == "joints" else 1.0 / RATE_HZ
    clock = ["--lockstep"] if period is None else ["--rate", str(RATE_HZ)]
    # through the module, so that a test's stand-ins for the loop's measurements stand in here too
    arph = loop.measure_swarm(arm, subject, clock, seconds, period, mode=p.mode, swarms=p.swarms)
    bare = loop.measure_raw(subject.agents, seconds, None if period is None else RATE_HZ, swarms=p.swarms)
    return point_figures(p, arph, bare)


def run_scale(points: tuple[Point, ...], seconds: float, say: Callable[[str], None] = print) -> Iterator[dict]:
    """Every point in turn, its figures as soon as it is measured."""
    with tempfile.TemporaryDirectory(prefix="arph-scale-") as folder:
        for p in points:
            arm = Path(folder) / f"planar{p.joints}.toml"
            if not arm.exists():
                arm.write_text(planar_chain(p.joints))
            what = f"{p.n} joints in lockstep" if p.sweep == "joints" else f"{p.n} planar5 swarms at {p.clock}"
            say(f"{what}, {p.mode} mode, then bare zenoh: {seconds:g} s each ...")
            yield measure_point(p, str(arm), seconds)
