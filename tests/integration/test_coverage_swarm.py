"""``arph bench coverage --swarm``: goals of the batch set in turn in a real 100 Hz swarm, each timed."""

from __future__ import annotations

import json

import pytest
from typer.testing import CliRunner

from arph.bench.coverage_swarm import summary
from arph.cli.app import app

runner = CliRunner()


def test_summary_counts_goals_not_reached_and_times_the_others():
    assert summary([2.0, None, 1.0, 4.0]) == {"n": 4, "reached": 3, "median_s": 2.0, "p99_s": 3.96, "max_s": 4.0}
    assert summary([None]) == {"n": 1, "reached": 0, "median_s": None, "p99_s": None, "max_s": None}


@pytest.mark.integration
def test_sampled_goals_through_a_swarm_with_a_locked_joint(tmp_path):
    out = tmp_path / "coverage.json"
    args = ["bench", "coverage", "--grid-points", "100", "--broken", "joint4=-40", "--swarm", "--sample", "3",
            "--json", str(out)]  # fmt: skip
    result = runner.invoke(app, args)
    assert result.exit_code == 0, result.output
    data = json.loads(out.read_text())
    swarm = data["swarm"]
    assert len(swarm["index"]) == len(swarm["swarm_seconds"]) == 3 and swarm["rate_hz"] == 100.0
    assert all(0 <= i < len(data["goals"]) for i in swarm["index"])
    assert swarm["summary"]["reached"] == 3 and all(s > 0 for s in swarm["swarm_seconds"])
    assert "in the swarm" in result.output


def test_swarm_runs_only_msma():
    result = runner.invoke(app, ["bench", "coverage", "--method", "dls", "--swarm", "--grid-points", "10"])
    assert result.exit_code == 2 and "--swarm runs the swarm's own agents (msma), not dls" in result.output
