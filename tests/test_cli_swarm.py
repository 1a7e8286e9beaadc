"""Swarm commands through CliRunner, without a swarm: argument parsing and clear refusals."""

import pytest
from typer.testing import CliRunner

from arph.cli.app import app

runner = CliRunner()
NOWHERE = ["--connect", "tcp/127.0.0.1:1"]


@pytest.mark.parametrize(
    "args",
    [
        ["goal", "-0.4", "0.2"],
        ["goal", "0.1", "-0.2", "-0.3"],
        ["break", "joint4", "-40"],
        ["break", "joint1", "--fault", "noisy"],
        ["repair", "joint1"],
        ["freeze", "joint2"],
        ["thaw", "joint2"],
        ["kill", "joint2"],
        ["status", "--json"],
        ["down"],
        ["agent", "joint5"],
    ],
)
def test_client_commands_parse_and_say_no_swarm(args):
    result = runner.invoke(app, [*args, *NOWHERE])
    assert result.exit_code == 1, result.output
    assert "no swarm answering at tcp/127.0.0.1:1" in result.output
    assert "No such option" not in result.output


@pytest.mark.parametrize(
    "args, message",
    [
        (["up", "--arm", "planar9"], "valid: manus, mobile-manus, planar5"),
        (["up", "--mode", "psychic"], "valid: blind, model"),
        (["up", "--rate", "0"], "--rate"),
        (["up", "--listen", "tcp/192.0.2.1:7447"], "beyond loopback"),
        (["up", "--lockstep", "--deadline", "-1"], "--deadline"),
        (["goal", "nan", "0", *NOWHERE], "finite"),
        (["break", "joint1", "inf", *NOWHERE], "finite"),
        (["status", "--swarm", "a/b", *NOWHERE], "invalid name"),
        (["up", "--except", "joint9"], "not an agent of planar5; valid: joint1, joint2, joint3, joint4, joint5"),
        (["router", "--listen", "tcp/192.0.2.1:7447"], "beyond loopback without --insecure"),
        (["router", "--config", "/nonexistent.json5"], "no such file"),
        (["bench", "lag", "--seconds", "-1", *NOWHERE], "--seconds"),
        (["bench", "lag", *NOWHERE], "no swarm answering"),
        (["up", "--rt-priority", "100"], "--rt-priority must be 0 (off) or a SCHED_FIFO priority 1..99"),
        (["up", "--rt-priority", "-3"], "--rt-priority must be 0 (off)"),
        (["agent", "joint1", "--rt-priority", "100", *NOWHERE], "--rt-priority must be 0 (off)"),
        (["bench", "loop", "--rt-priority", "100"], "--rt-priority must be 0 (off)"),
    ],
)
def test_bad_arguments_are_refused_clearly(args, message):
    result = runner.invoke(app, args)
    assert result.exit_code != 0
    assert message in result.output
    assert "Traceback" not in result.output


def test_status_table_marks_agents_run_elsewhere():
    from rich.console import Console

    from arph.cli.control import render_status

    agent = {"pid": 7, "state": "running", "restarts": 0, "heartbeat_age_s": 0.05, "info": {"dq": 0.001}}
    data = {
        "swarm": "s", "arm": "planar5", "mode": "model", "clock": "100 Hz", "tick": 5, "goal": None, "ee": None,
        "distance": None, "faults": {},
        "agents": [agent | {"name": "joint1", "detail": "running", "managed": True},
                   agent | {"name": "joint5", "detail": "external", "managed": False}],
    }  # fmt: skip
    console = Console(record=True, width=100)
    console.print(render_status(data))
    text = console.export_text()
    assert "external *" in text and "runs elsewhere" in text
    assert "running *" not in text
