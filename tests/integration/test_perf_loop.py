"""``arph bench loop`` end to end: a real swarm, the raw baseline, figures and a ratio, no process left behind."""

import json

import psutil
import pytest
from typer.testing import CliRunner

from arph.cli.app import app

pytestmark = [pytest.mark.integration, pytest.mark.slow]


def test_loop_reports_ticks_and_ratio(tmp_path):
    out = tmp_path / "loop.json"
    before = {p.pid for p in psutil.Process().children(recursive=True)}
    result = CliRunner().invoke(app, ["bench", "loop", "--seconds", "2", "--rate", "500", "--json", str(out)])
    assert result.exit_code == 0, result.output
    data = json.loads(out.read_text())
    assert set(data["clocks"]) == {"lockstep", "rate_500"}
    lock, raw = data["clocks"]["lockstep"], data["raw"]
    assert lock["ticks_per_s"] > 0 and raw["ticks_per_s"] > 0
    assert lock["latency_median_us"] > 0 and lock["latency_p99_us"] >= lock["latency_median_us"]
    assert data["clocks"]["rate_500"]["jitter_median_us"] is not None
    assert data["clocks"]["rate_500"]["sim_jitter_p99_us"] is not None  # the simulator's own, from the ticks' t
    assert data["rt_priority"] == 0 and not any(p["fifo"] for p in lock["processes"].values())
    assert data["ratio_arph_over_raw"]["ticks_per_s"] > 0
    paced = data["raw_rates"]["rate_500"]  # the jitter floor: bare zenoh paced like the simulator
    assert paced["ticks_per_s"] > 0 and paced["jitter_p99_us"] is not None
    assert data["ratio_arph_over_raw"]["jitter_p99_rate_500"] > 0
    assert {"supervisor", "simulator", "joint1", "joint5"} <= set(lock["processes"])
    assert all(p["rss_mb"] > 0 for p in lock["processes"].values())
    assert "arph/raw" in result.output
    left = {p.pid for p in psutil.Process().children(recursive=True)} - before
    assert not left, f"processes left behind: {left}"
