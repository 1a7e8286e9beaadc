"""``arph bench coverage`` through typer's CliRunner: results, JSON contract, and bad input."""

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from arph.cli.app import app
from arph.sim.robots import load_arm

runner = CliRunner()
ARM = load_arm("planar5")


def test_coverage_json_contract(tmp_path):
    out = tmp_path / "cov.json"
    args = ["bench", "coverage", "--mode", "blind", "--broken", "joint2=30", "--broken", "joint4=-40"]
    result = runner.invoke(app, [*args, "--random", "40", "--json", str(out)])
    assert result.exit_code == 0, result.output
    data = json.loads(out.read_text())
    assert data["arm"] == "planar5" and data["mode"] == "blind" and data["method"] == "msma"
    assert data["broken"] == {"joint2": 30.0, "joint4": -40.0}
    assert data["tolerance_m"] == 0.001
    q = np.array(data["final_q"])
    goals = np.array(data["goals"])
    assert q.shape == (40, 5) and goals.shape == (40, 2)
    np.testing.assert_allclose(q[:, 1], np.radians(30))
    np.testing.assert_allclose(q[:, 3], np.radians(-40))
    assert np.all(q >= ARM.lower) and np.all(q <= ARM.upper)
    reached = np.linalg.norm(ARM.fk(q) - goals, axis=1) < 0.001
    assert data["reached"] == reached.tolist()
    s = data["summary"]
    assert set(s) == {"n", "reached", "fraction", "median_ticks", "p99_ticks", "max_ticks", "seconds"}
    assert s["n"] == 40 and s["reached"] == int(reached.sum()) and s["fraction"] == pytest.approx(reached.mean())
    assert len(data["ticks"]) == 40
    assert s["max_ticks"] == max(t for t, r in zip(data["ticks"], data["reached"], strict=True) if r)
    assert s["median_ticks"] <= s["p99_ticks"] <= s["max_ticks"]


def test_coverage_grid_says_how_many_points(tmp_path):
    result = runner.invoke(app, ["bench", "coverage", "--grid-points", "60", "--method", "dls", "--max-ticks", "800"])
    assert result.exit_code == 0, result.output
    assert "systematic grid of" in result.output and "reachable points" in result.output


def test_coverage_prints_the_maximum_and_plots_a_tick_histogram(tmp_path):
    out = tmp_path / "figs" / "new"  # made if need be
    args = ["bench", "coverage", "--random", "12", "--json", str(tmp_path / "c.json"), "--plot", str(out)]
    result = runner.invoke(app, args)
    assert result.exit_code == 0, result.output
    assert "max" in result.output  # the table's column (its header wraps at 80 characters)
    s = json.loads((tmp_path / "c.json").read_text())["summary"]
    row = next(line for line in result.output.splitlines() if "│" in line and "msma" in line)
    assert f"{s['max_ticks']}" in row.split()
    png = out / "ticks.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and "ticks.png" in result.output


def test_coverage_plot_needs_matplotlib(monkeypatch, tmp_path):
    import importlib.util

    find_spec = importlib.util.find_spec
    monkeypatch.setattr(
        importlib.util, "find_spec", lambda name, *a: None if name == "matplotlib" else find_spec(name, *a)
    )
    result = runner.invoke(app, ["bench", "coverage", "--random", "3", "--plot", str(tmp_path)])
    assert result.exit_code == 1 and "pip install 'arph[plots]'" in result.output and "Traceback" not in result.output


def test_coverage_plot_into_a_file_is_refused(tmp_path):
    f = tmp_path / "file"
    f.write_text("")
    result = runner.invoke(app, ["bench", "coverage", "--random", "3", "--plot", str(f / "sub")])
    assert result.exit_code == 2 and "is not a directory" in result.output and "Traceback" not in result.output


def test_coverage_goals_file(tmp_path):
    f = tmp_path / "goals.csv"
    f.write_text("x,y\n0.5,0.2\n-0.3,0.4\n")
    result = runner.invoke(app, ["bench", "coverage", "--goals", str(f), "--json", str(tmp_path / "o.json")])
    assert result.exit_code == 0, result.output
    assert json.loads((tmp_path / "o.json").read_text())["summary"]["reached"] == 2


@pytest.mark.parametrize(
    "args, message",
    [
        (["--arm", "planar9"], "valid: manus, mobile-manus, planar5"),
        (["--arm", "mobile-manus"], "mobile-manus is a mobile manipulator (manus on a base)"),
        (["--mode", "blond"], "valid: model, blind"),
        (["--method", "ikfast"], "valid: msma, md, dls"),
        (["--broken", "joint7=10"], "valid: joint1, joint2"),
        (["--broken", "joint2"], "NAME=DEG"),
        (["--broken", "joint2=abc"], "not a number"),
        (["--broken", "joint2=nan"], "finite"),
        (["--broken", "joint2=200"], "outside its limits"),
        (["--tolerance", "0.01"], "tolerance"),
        (["--method", "md", "--mode", "blind"], "needs the model"),
    ],
)
def test_bad_input_one_line_nonzero_no_traceback(args, message):
    result = runner.invoke(app, ["bench", "coverage", *args])
    assert result.exit_code != 0
    assert message in result.output
    assert "Traceback" not in result.output


def test_error_text_in_brackets_is_shown_as_it_is(tmp_path):
    """Error messages are not rich markup: a TOML table's name in brackets reaches the user."""
    f = tmp_path / "empty.toml"
    f.write_text('name = "empty"\n')
    result = runner.invoke(app, ["bench", "coverage", "--arm", str(f)])
    assert result.exit_code == 2
    assert "no [[joint]] entries" in result.output


@pytest.mark.parametrize(
    "content, message",
    [
        ("a,b\n1,2\n", "header x,y"),
        ("x,y\n1,2,3\n", "line 2: expected 2 values"),
        ("x,y\n0.1,zz\n", "line 2: not a number"),
        ("x,y\nnan,0.1\n", "NaN"),
        ("x,y\n3,0\n", "beyond the reach"),
        ("x,y\n", "no goals"),
    ],
)
def test_malformed_goals_file(tmp_path, content, message):
    f = tmp_path / "g.csv"
    f.write_text(content)
    result = runner.invoke(app, ["bench", "coverage", "--goals", str(f)])
    assert result.exit_code != 0 and message in result.output and "Traceback" not in result.output


def test_missing_goals_file(tmp_path):
    result = runner.invoke(app, ["bench", "coverage", "--goals", str(tmp_path / "none.csv")])
    assert result.exit_code != 0 and "cannot read goals file" in result.output
