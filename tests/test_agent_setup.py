"""What an agent process runs, as it starts: a planar arm's agent without numpy, every other agent the batch rule.

Each case in a fresh interpreter (``sys.modules`` is the process's own), as ``python -m arph.agents.host`` starts.
"""

from __future__ import annotations

import subprocess
import sys

import pytest

SETUP = """
import sys
from arph.agents.host import setup
from arph.bus.process import AgentSpec
s = setup(AgentSpec.parse(sys.argv[1:]))
print(type(s.policy).__name__, "numpy" in sys.modules, s.rounds)
"""
HOST = [sys.executable, "-m", "arph.agents.host"]


def started(*argv: str) -> list[str]:
    out = subprocess.run([sys.executable, "-c", SETUP, *argv], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    return out.stdout.split()


@pytest.mark.parametrize(("mode", "twin"), [("model", "ScalarPolicy"), ("blind", "ScalarBlindPolicy")])
@pytest.mark.parametrize("joint", ["joint1", "joint5"])
def test_a_planar_arms_agent_runs_the_scalar_twin_without_numpy(joint, mode, twin):
    assert started(joint, "--arm", "planar5", "--mode", mode) == [twin, "False", "0"]


def test_a_planar_arm_file_too(tmp_path):
    f = tmp_path / "chain.toml"
    f.write_text("".join(f'[[joint]]\nname = "j{i}"\nlink = 0.1\nlower_deg = -90\nupper_deg = 90\n' for i in range(3)))
    assert started("j2", "--arm", str(f)) == ["ScalarPolicy", "False", "0"]


@pytest.mark.parametrize(
    ("argv", "want"),
    [
        (["joint2", "--arm", "manus"], ["PositionOrPose", "True", "0"]),  # a spatial arm: pose goals too
        (["joint2", "--arm", "manus", "--mode", "blind"], ["PositionOrPose", "True", "0"]),
        (["joint2", "--arm", "mobile-manus", "--mode", "blind"], ["BatchOfOne", "True", "0"]),  # in a room: clearance
        (["joint4", "--arm", "manus"], ["BatchOfOne", "True", "0"]),  # manus' wrist: not a position joint
        (["joint2", "--arm", "mobile-manus"], ["BatchOfOne", "True", "2"]),  # on a base: in rounds
        (["base", "--arm", "mobile-manus"], ["BatchOfOne", "True", "0"]),
    ],
)
def test_every_other_agent_runs_the_batch_rule(argv, want):
    assert started(*argv) == want


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["joint9"], "unknown joint 'joint9' for arm planar5"),
        (["joint1", "--mode", "psychic"], "unknown mode 'psychic'"),
        (["base"], "planar5 has no mobile base"),
    ],
)
def test_an_agent_that_cannot_be_is_refused_in_one_line(argv, message):
    out = subprocess.run([*HOST, *argv, "--standalone"], capture_output=True, text=True, timeout=60)
    assert out.returncode != 0 and message in out.stderr and len(out.stderr.strip().splitlines()) == 1, out.stderr
