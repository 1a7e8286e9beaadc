"""``arph bench scale --quick`` end to end: real swarms and bare baselines, the JSON contract, the table, the
figure, and no process left behind."""

import json

import psutil
import pytest
from typer.testing import CliRunner

from arph.cli.app import app

pytestmark = [pytest.mark.integration, pytest.mark.slow]

POINT = {"sweep": str, "n": int, "mode": str, "clock": str, "ticks_per_s": float, "answered": float,
         "cpu_us_per_agent_tick": float, "rss_mb_per_agent": float, "bare_ticks_per_s": float}  # fmt: skip


def test_scale_quick_writes_every_point(tmp_path):
    out = tmp_path / "scale.json"
    before = {p.pid for p in psutil.Process().children(recursive=True)}
    result = CliRunner().invoke(app, ["bench", "scale", "--quick", "--json", str(out), "--out", str(tmp_path / "fig")])
    assert result.exit_code == 0, result.output
    points = json.loads(out.read_text())["points"]
    assert {(p["sweep"], p["mode"]) for p in points} == {("joints", "model"), ("swarms", "blind")}
    for p in points:
        assert all(isinstance(p[k], t) or (t is float and isinstance(p[k], int)) for k, t in POINT.items()), p
        assert p["clock"] == ("lockstep" if p["sweep"] == "joints" else "100Hz")
        assert p["ticks_per_s"] > 0 and p["bare_ticks_per_s"] > 0 and 0 < p["answered"] <= 1
        assert p["cpu_us_per_agent_tick"] > 0 and p["rss_mb_per_agent"] > 0
    assert (tmp_path / "fig" / "scale.png").stat().st_size > 0
    assert "arph/bare" in result.output and "5 joints model" in result.output
    left = {p.pid for p in psutil.Process().children(recursive=True)} - before
    assert not left, f"processes left behind: {left}"
