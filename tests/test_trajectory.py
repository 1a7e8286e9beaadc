"""``arph track line``: its points, and its refusals without a swarm."""

import numpy as np
import pytest
from typer.testing import CliRunner

from arph.cli.app import app
from arph.cli.trajectory import due_ticks, line_points

runner = CliRunner()
NOWHERE = ["--connect", "tcp/127.0.0.1:1"]


def test_line_points_cover_the_line_at_the_speed():
    start, delta = np.array([0.1, 0.2, 0.3]), np.array([0.3, -0.4, 0.0])  # 0.5 m
    p = line_points(start, delta, speed=0.1, rate=20)
    assert len(p) == 100  # 5 s at 20 goals/s
    assert np.allclose(p[-1], start + delta)
    steps = np.linalg.norm(np.diff(np.vstack([start, p]), axis=0), axis=1)
    assert np.allclose(steps, 0.1 / 20)


def test_points_fall_due_on_the_simulators_ticks_at_the_rate():
    assert due_ticks(4, rate=50, tick_rate=100).tolist() == [2, 4, 6, 8]  # a point every other tick
    assert due_ticks(3, rate=100, tick_rate=16.67).tolist() == [1, 1, 1]  # faster than the clock: the latest counts
    assert due_ticks(2, rate=20, tick_rate=100).tolist() == [5, 10]


@pytest.mark.parametrize(
    "args, message",
    [
        (["track", "line", "0", "0"], "non-zero"),
        (["track", "line", "nan", "0.1"], "finite"),
        (["track", "line", "0.1", "0", "--speed", "-1"], "--speed"),
        (["track", "line", "0.1", "0", "--rate", "0"], "--rate"),
        (["track", "line", "-0.1", "0.2", *NOWHERE], "no swarm answering"),
    ],
)
def test_bad_lines_are_refused_clearly(args, message):
    result = runner.invoke(app, args)
    assert result.exit_code != 0 and message in result.output and "Traceback" not in result.output
