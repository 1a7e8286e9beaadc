"""deploy/ stays true to arph: its zenohd files parse as zenoh 1.10 configurations, and every
arph command line of its systemd units and compose file names a real command and real options."""

from __future__ import annotations

import json
import re
import shlex
from pathlib import Path

import pytest
import typer

from arph.bus.session import router_config
from arph.cli.app import app

DEPLOY = Path(__file__).parents[1] / "deploy"
ZENOHD = sorted((DEPLOY / "zenohd").glob("*.json5"))


def _get(conf, key: str):
    return json.loads(conf.get_json(key))


@pytest.mark.parametrize("path", ZENOHD, ids=lambda p: p.name)
def test_zenohd_files_are_routers_that_scout_nothing(path):
    conf = router_config([], [], str(path))
    assert _get(conf, "mode") == "router"
    assert _get(conf, "scouting/multicast/enabled") is False
    assert _get(conf, "transport/link/tx/lease") == 1000
    if path.name.startswith("operator"):
        assert _get(conf, "connect/endpoints"), "the operator's router meshes with the robot's"
        assert _get(conf, "connect/retry")["period_max_ms"] <= 1000
        assert all(ep.startswith("tcp/127.0.0.1:") for ep in _get(conf, "listen/endpoints"))


def test_zenohd_endpoints_are_replaced_by_flags():
    conf = router_config(["tcp/127.0.0.1:7999"], ["tcp/127.0.0.1:7998"], str(DEPLOY / "zenohd" / "operator.json5"))
    assert _get(conf, "listen/endpoints") == ["tcp/127.0.0.1:7999"]
    assert _get(conf, "connect/endpoints") == ["tcp/127.0.0.1:7998"]


def test_a_broken_zenohd_file_is_named(tmp_path):
    bad = tmp_path / "bad.json5"
    bad.write_text('{ mode: "rooter" }')
    with pytest.raises(ValueError, match="bad.json5: not a zenoh configuration.*rooter"):
        router_config([], [], str(bad))


def _command_lines() -> list[tuple[str, list[str]]]:
    lines = []
    for unit in sorted((DEPLOY / "systemd").glob("*.service")):
        for line in unit.read_text().splitlines():
            if line.startswith("ExecStart=") and "arph " in line:
                argv = shlex.split(line.removeprefix("ExecStart=").replace("%i", "joint5"))
                lines.append((unit.name, argv[argv.index(next(a for a in argv if a.endswith("arph"))) + 1 :]))
    for match in re.finditer(r"command: (\[.*\])", (DEPLOY / "compose.yaml").read_text()):
        argv = json.loads(match.group(1))
        if argv[0] != "-c":  # zenohd's own
            lines.append(("compose.yaml", argv))
    return lines


@pytest.mark.parametrize("where, argv", _command_lines(), ids=lambda v: v if isinstance(v, str) else " ".join(v[:2]))
def test_deploy_command_lines_use_real_options(where, argv):
    commands = typer.main.get_command(app).commands
    assert argv[0] in commands, f"{where}: no command `arph {argv[0]}`"
    known = {opt for p in commands[argv[0]].params for opt in p.opts}
    unknown = [a for a in argv[1:] if a.startswith("--") and a not in known]
    assert not unknown, f"{where}: `arph {argv[0]}` has no option {unknown}"


def test_every_deploy_file_is_checked():
    assert len(ZENOHD) == 4 and len(_command_lines()) == 5
