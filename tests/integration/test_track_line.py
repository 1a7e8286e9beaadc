"""``arph track line`` against a real swarm: the goal moves within one episode and the arm follows."""

from __future__ import annotations

import re

import numpy as np
import pytest
from typer.testing import CliRunner

from arph.cli.app import app

pytestmark = pytest.mark.integration
runner = CliRunner()


def test_the_arm_follows_a_line(swarm_factory):
    swarm = swarm_factory("--mode", "model", "--rate", "100")
    # a swarm that never had a goal: the line starts where the arm stands
    start = np.array(swarm.wait_until(lambda s: s["ee"] is not None, 30, "the end effector")["ee"])
    where = ["--connect", swarm.endpoint, "--swarm", swarm.name]
    first = runner.invoke(app, ["track", "line", "-0.05", "0", "--speed", "0.05", *where])
    assert first.exit_code == 0, first.output
    assert np.allclose(swarm.status()["goal"], start + [-0.05, 0.0], atol=1e-9)
    swarm.reach([0.5, 0.3])
    before = swarm.status()["agents"]
    result = runner.invoke(app, ["track", "line", "-0.2", "0.1", "--speed", "0.05", *where])
    assert result.exit_code == 0, result.output
    figures = re.search(r"max ([\d.]+) mm, rms ([\d.]+) mm .*after\s+the\s+end: ([\d.]+) mm", result.output, re.S)
    assert figures, result.output
    max_mm, rms_mm, final_mm = map(float, figures.groups())
    print(f"\ntrack line at 0.05 m/s, 100 Hz: max {max_mm} mm, rms {rms_mm} mm, settled {final_mm} mm")
    # it followed (its largest error, at the line's start, within 1.2 s of the line's travel: late ticks of a loaded
    # machine lengthen that transient), and arrived
    assert final_mm < 1.0 and rms_mm < max_mm < 60
    after = swarm.status()
    assert np.allclose(after["goal"], [0.3, 0.4], atol=2e-3) and after["distance"] < 1e-3
    assert [a["restarts"] for a in after["agents"]] == [a["restarts"] for a in before]
