"""``arph bench track --swarm --lockstep``: the paper's task through real processes (60 ms ticks, each waiting
for every agent) gives the batch harness's figures: the swarm is the same controller, not an approximation of it.
In lockstep no agent misses a tick and the line is put ahead, so a loaded machine does not change the figures
(only a round's view of the others, waited for at most ``BASE_WAIT_LOCKSTEP_S``); real time is the benchmark's."""

from __future__ import annotations

import json

import pytest
from typer.testing import CliRunner

from arph.bench.track import run_track
from arph.cli.app import app
from arph.sim.robots import load_mobile

pytestmark = [pytest.mark.integration, pytest.mark.slow]
runner = CliRunner()


def test_paper_task_through_processes_matches_the_batch(tmp_path):
    out = tmp_path / "track.json"
    result = runner.invoke(app, ["bench", "track", "--scenario", "paper", "--swarm", "--lockstep", "--json", str(out)])
    assert result.exit_code == 0, result.output
    data = json.loads(out.read_text())
    assert len(data["samples"]) == 400 and set(data["samples"][0]) == {"t", "ee", "target", "base", "q"}
    swarm, batch = data["summary"], run_track(load_mobile("mobile-manus")).summary()
    print(f"\nswarm max/rms {swarm['max_error_m'] * 1e3:.2f}/{swarm['rms_error_m'] * 1e3:.2f} mm, "
          f"batch {batch['max_error_m'] * 1e3:.2f}/{batch['rms_error_m'] * 1e3:.2f} mm")  # fmt: skip
    assert swarm["base_backward_m"] == 0.0
    assert abs(swarm["rms_error_m"] - batch["rms_error_m"]) < 0.5e-3
    assert abs(swarm["base_forward_m"] - batch["base_forward_m"]) < 0.05
