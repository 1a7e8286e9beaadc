"""The ``arph`` app built by parts (``cli/app.py``): each command line gets the part that holds its command, the
same command as in the whole app, and the swarm's client commands start without the modules they do not use."""

import subprocess
import sys

import pytest
import typer.main

from arph.cli import app as cli_app


def commands(app) -> dict:
    return typer.main.get_command(app).commands


def test_each_part_holds_exactly_the_commands_it_names_and_the_whole_app_is_their_union():
    every = []
    for part, (add, names) in cli_app.PARTS.items():
        app = cli_app._typer()
        add(app)
        assert list(commands(app)) == list(names), part
        every += names
    assert sorted(commands(cli_app.full())) == sorted(every) and len(set(every)) == len(every)


@pytest.mark.parametrize("name", [n for _, names in cli_app.PARTS.values() for n in names])
def test_a_command_line_gets_the_same_command_as_the_whole_app(name):
    lean, whole = commands(cli_app.lean([name, "--help"]))[name], commands(cli_app.full())[name]
    assert lean.help == whole.help
    assert [(p.name, p.opts, p.default, p.required) for p in lean.params] == [
        (p.name, p.opts, p.default, p.required) for p in whole.params
    ]


@pytest.mark.parametrize("argv", [[], ["--help"], ["no-such-command"], ["--swarm", "x", "goal"]])
def test_a_command_line_no_part_holds_gets_the_whole_app(argv):
    assert cli_app.lean(argv) is cli_app.full()


def test_bench_coverage_alone_builds_just_that_benchmark():
    assert list(commands(cli_app.lean(["bench", "coverage"]))["bench"].commands) == ["coverage"]
    assert "loop" in commands(cli_app.lean(["bench", "loop"]))["bench"].commands


LOADED = """
import sys
from arph.cli.app import lean
lean(sys.argv[1:])
print(" ".join(sorted(m for m in sys.modules if m == "numpy" or m.startswith(("arph.agents", "arph.sim", "mcap")))))
"""


@pytest.mark.parametrize("verb", ["goal", "break", "kill", "status", "down"])
def test_the_swarm_client_commands_import_no_arm_agent_or_numpy(verb):
    out = subprocess.run([sys.executable, "-c", LOADED, verb], capture_output=True, text=True, timeout=60, check=True)
    assert out.stdout.split() == []


def test_the_startup_benchmark_times_each_way_in_fresh_processes():
    from arph.bench.startup import measure

    figures = measure(["goal"], runs=1)
    assert list(figures) == ["interpreter", "goal: its part", "goal: whole app"]
    assert all(0 < f["min_s"] <= f["median_s"] < 60 for f in figures.values())
