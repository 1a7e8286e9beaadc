"""``arph bench compare`` through CliRunner, and the pure arithmetic behind ``arph bench loop``."""

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from arph.bench import compare
from arph.bench.ikpy_peer import has_ikpy
from arph.bench.loop import LoopSubject, loop_figures
from arph.cli.app import app
from arph.sim.robots import load_arm

runner = CliRunner()
ARM = load_arm("planar5")
METHODS = ["msma-model", "msma-blind", "md", "dls"]


def test_compare_prints_every_method_and_writes_json(tmp_path):
    out = tmp_path / "compare.json"
    result = runner.invoke(app, ["bench", "compare", "--goals", "20", "--max-ticks", "2000", "--json", str(out)])
    assert result.exit_code == 0, result.output
    for name in METHODS:
        assert name in result.output
    data = json.loads(out.read_text())
    assert data["arm"] == "planar5" and data["goals"] == 20 and data["tolerance_m"] == 0.001
    assert data["broken"] == {"joint2": 30.0, "joint4": -40.0}  # the default locked joints
    assert set(data["methods"]) == set(METHODS) | ({"ikpy"} if has_ikpy() else set())
    for name, m in data["methods"].items():
        assert {"reached", "fraction", "per_goal_ms", "batch_s", "median_ticks"} <= set(m), name
        assert 0 <= m["reached"] <= 20 and m["fraction"] == pytest.approx(m["reached"] / 20, abs=1e-4)
        assert m["per_goal_ms"] > 0
    assert data["methods"]["msma-model"]["fraction"] > 0.5
    if has_ikpy():
        assert "ikpy" in result.output and data["ikpy_over_msma_model"] > 0
    else:
        assert "IKPy is not installed" in result.output and data["ikpy_over_msma_model"] is None


def test_compare_without_ikpy_says_so(tmp_path, monkeypatch):
    monkeypatch.setattr(compare, "has_ikpy", lambda: False)
    out = tmp_path / "compare.json"
    result = runner.invoke(app, ["bench", "compare", "--goals", "5", "--max-ticks", "300", "--json", str(out)])
    assert result.exit_code == 0, result.output
    assert "IKPy is not installed" in result.output
    data = json.loads(out.read_text())
    assert set(data["methods"]) == set(METHODS) and data["ikpy_over_msma_model"] is None


def test_compare_runs_only_the_methods_asked_for(tmp_path):
    out = tmp_path / "compare.json"
    args = ["bench", "compare", "--goals", "5", "--max-ticks", "300", "--method", "md", "--method", "dls"]
    result = runner.invoke(app, [*args, "--json", str(out)])
    assert result.exit_code == 0, result.output
    data = json.loads(out.read_text())
    assert set(data["methods"]) == {"md", "dls"} and data["ikpy_over_msma_model"] is None
    assert "IKPy" not in result.output  # not asked for: no note about it either


def test_compare_names_the_valid_methods_for_an_unknown_one():
    result = runner.invoke(app, ["bench", "compare", "--goals", "5", "--method", "msma", "--method", "ikpy"])
    assert result.exit_code != 0
    assert "unknown method msma" in result.output
    for name in [*METHODS, "ikpy"]:
        assert name in result.output


def test_compare_process_times_every_method_and_ikpy_as_its_own_process(tmp_path):
    out = tmp_path / "compare.json"
    args = ["bench", "compare", "--goals", "5", "--max-ticks", "300", "--process", "--json", str(out)]
    result = runner.invoke(app, args)
    assert result.exit_code == 0, result.output
    data = json.loads(out.read_text())
    assert all(data["methods"][name]["process_s"] > 0 for name in METHODS)
    if has_ikpy():
        assert data["methods"]["ikpy"]["process_s"] > 0
        assert data["ikpy_over_msma_model_process"] > 0 and data["ikpy_process_over_msma_model_process"] > 0
        assert "whole process" in result.output
    else:
        assert data["ikpy_over_msma_model_process"] is None


def test_compare_rejects_a_bad_joint():
    result = runner.invoke(app, ["bench", "compare", "--goals", "5", "--broken", "joint9=10"])
    assert result.exit_code == 2
    assert "valid: joint1" in result.output


def test_ikpy_chain_has_our_forward_kinematics():
    pytest.importorskip("ikpy")
    from arph.bench.ikpy_peer import ikpy_chain

    locked = {1: np.radians(30)}
    chain = ikpy_chain(ARM, locked)
    q = np.random.default_rng(3).uniform(ARM.lower, ARM.upper, size=(5, ARM.n))
    for row in q:
        tip = chain.forward_kinematics(np.concatenate([[0.0], row, [0.0]]))[:3, 3]
        np.testing.assert_allclose(tip[:2], ARM.fk(row), atol=1e-9)
        assert tip[2] == pytest.approx(0.0)
    assert list(chain.active_links_mask) == [False, True, False, True, True, True, False]


def test_loop_figures_rate_latency_jitter():
    # ticks every 2 ms, published 100 µs before receipt; 3 agents answer 300..500 µs after the publish
    ticks = [(k, k * 0.002, k * 0.002 + 1e-4) for k in range(100)]
    replies = [(k, f"cmd/j{i}", k * 0.002 + 3e-4 + i * 1e-4) for k in range(100) for i in range(3)]
    replies += [(k, "cmd/j0", k * 0.002 + 0.01) for k in range(10)]  # a late duplicate does not count
    f = loop_figures(ticks, replies, 3, period=0.002)
    assert f["ticks_per_s"] == pytest.approx(500, rel=1e-3)
    assert f["latency_median_us"] == pytest.approx(500, abs=1) and f["latency_p99_us"] == pytest.approx(500, abs=1)
    assert f["jitter_median_us"] == pytest.approx(0, abs=1)
    assert f["complete"] == 1.0


def test_loop_figures_simulator_jitter_from_publish_times():
    """The simulator's own period jitter comes from the times the ticks carry, apart from the bus's delays:
    here the publishes are 300 µs late every tenth tick while receipts arrive on time; a tick the observer
    missed (a gap in the tick numbers) is no interval."""
    ticks = [(k, k * 0.002 + (3e-4 if k % 10 == 5 else 0.0), k * 0.002 + 1e-4) for k in range(200) if k != 77]
    f = loop_figures(ticks, [], 1, period=0.002)
    assert f["jitter_median_us"] == pytest.approx(0, abs=1)  # receipts on time
    assert f["sim_jitter_median_us"] == pytest.approx(0, abs=1)
    assert f["sim_jitter_p99_us"] == pytest.approx(300, abs=1)
    assert loop_figures(ticks, [], 1)["sim_jitter_p99_us"] is None  # lockstep: no period


def test_loop_figures_incomplete_ticks_and_no_period():
    ticks = [(k, float(k), k + 0.5) for k in range(4)]
    replies = [(0, "a", 0.7), (0, "b", 0.9), (1, "a", 1.6)]  # tick 1 lacks b, ticks 2 and 3 lack both
    f = loop_figures(ticks, replies, 2)
    assert f["ticks_per_s"] == pytest.approx(1.0)
    assert f["complete"] == 0.25 and f["latency_median_us"] == pytest.approx(9e5)
    assert f["jitter_median_us"] is None
    assert loop_figures([], [], 2)["ticks_per_s"] == 0.0


def test_loop_subject_counts_every_agent_that_answers_a_tick():
    """The loop of a mobile arm waits for its base agent too, and the raw baseline gets as many processes;
    its goals are points in the world within the arm's reach from home (planar5's stay in its plane)."""
    from arph.sim.robots import load_mobile

    fixed = LoopSubject.of("planar5")
    assert fixed.agents == ARM.joints and all(len(g) == 2 for g in fixed.goals)
    mobile = LoopSubject.of("mobile-manus")
    body = load_mobile("mobile-manus")
    assert mobile.agents == (*body.joints, "base")
    q, base = body.home()
    assert len(set(mobile.goals)) == 2
    for goal in mobile.goals:
        assert len(goal) == 3 and body.beyond_reach(q, base, np.array(goal)) == 0.0


def test_loop_of_an_unknown_arm_lists_the_valid_ones():
    result = runner.invoke(app, ["bench", "loop", "--arm", "planar9", "--seconds", "1"])
    assert result.exit_code == 2 and "valid: manus, mobile-manus, planar5" in result.output


PANDA = str(__import__("pathlib").Path(__file__).parent / "data" / "panda" / "panda.urdf")


def test_compare_pose_sets_msma_against_tracik_on_a_real_arm(tmp_path):
    pytest.importorskip("yourdfpy")
    out = tmp_path / "compare.json"
    args = ["bench", "compare", "--arm", PANDA, "--pose", "--goals", "6", "--max-ticks", "4000", "--seed", "4"]
    result = runner.invoke(app, [*args, "--json", str(out)])
    assert result.exit_code == 0, result.output
    data = json.loads(out.read_text())
    assert data["poses"] and data["broken"] == {}  # planar5's default locks are not the Panda's joints
    assert "within 1 mm and 1 deg" in result.output.replace("\n", " ")
    assert "md: places the gripper only" in result.output and "md" not in data["methods"]
    assert data["methods"]["msma-model"]["reached"] >= 5
    if compare.has_tracik():  # how many it solves within its 5 ms timeout depends on the machine's load, not on arph
        tracik = data["methods"]["tracik"]
        assert 0 <= tracik["reached"] <= 6 and tracik["per_goal_ms"] > 0 and data["tracik_over_msma_model"] > 0
    else:
        assert "TRAC-IK is not installed" in result.output
    if has_ikpy():  # full pose, on the Panda's own chain: IKPy reaches some, judged by our forward kinematics
        assert 0 < data["methods"]["ikpy"]["reached"] <= 6 and data["ikpy_over_msma_model"] > 0


def test_tracik_is_told_a_locked_joint_and_keeps_it():
    pytest.importorskip("pytracik")
    pytest.importorskip("yourdfpy")
    from arph.bench.tracik_peer import solve
    from arph.sim.workspace import random_reachable_goals

    panda = load_arm(PANDA)
    locked = panda.locks(["panda_joint3=20"])
    goals = random_reachable_goals(panda, locked, 5, seed=2, poses=True)
    q, _, _ = solve(PANDA, ("panda_link0", "panda_hand"), panda, locked, goals)
    np.testing.assert_allclose(q[:, 2], np.radians(20), atol=1e-8)
