"""The pure parts of ``arph bench scale``: the generated chains are arms, a point's arithmetic."""

import numpy as np

from arph.bench.loop import GOALS
from arph.bench.scale import Point, planar_chain, point_figures
from arph.sim.robots import load_arm


def test_planar_chains_are_arm_data_that_reach_the_loops_goals(tmp_path):
    for n in (5, 40):
        path = tmp_path / f"planar{n}.toml"
        path.write_text(planar_chain(n))
        arm = load_arm(str(path))
        assert arm.n == n and arm.joints[-1] == f"joint{n}"
        stretched = arm.fk(np.zeros((1, n)))[0]
        assert np.isclose(np.linalg.norm(stretched), 1.0) and all(np.hypot(*g) < 1.0 for g in GOALS)


def test_a_point_counts_cpu_per_agent_tick_over_every_swarm():
    usage = {f"{i}:{who}": {"cpu_percent": 10.0, "rss_mb": 40.0} for i in range(2)
             for who in ("supervisor", "simulator", *(f"joint{j}" for j in range(1, 6)))}  # fmt: skip
    arph = {"ticks_per_s": 100.0, "complete": 0.99, "late": 0.01, "cpu_percent_total": 140.0, "processes": usage,
            "latency_median_us": 900.0}  # fmt: skip
    bare = {"ticks_per_s": 100.0, "complete": 1.0, "late": 0.0, "cpu_percent_total": 70.0}
    p = point_figures(Point("swarms", 2, "model"), arph, bare)
    assert (p["sweep"], p["n"], p["clock"], p["joints"], p["swarms"]) == ("swarms", 2, "100Hz", 5, 2)
    assert p["cpu_us_per_agent_tick"] == 1400.0  # 1.4 cores over 2 x 5 agents x 100 ticks/s
    assert p["agent_cpu_us_per_tick"] == 1000.0 and p["bare_cpu_us_per_agent_tick"] == 700.0
    assert p["rss_mb_per_agent"] == 40.0 and p["ratio"] == 1.0
