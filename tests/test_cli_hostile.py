"""Every ``arph`` command against hostile arguments: a normal result or one ``error:`` line on stderr
with exit 1 or 2; never a traceback, a hang or a MemoryError.

The property test builds argument lists from the app itself (every command, a random subset of its
real options, values from a hostile grammar). Nothing it runs starts a swarm or leaves a process:
client commands are pointed at a loopback port where nothing listens, and what would run for long
(the supervisor of ``arph up``, the swarms of ``bench loop`` and ``bench track --swarm``, the batches,
the paper) is replaced by a stand-in or shrunk. The regression tests below pin each case a red-team
pass found.
"""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import threading
import typing
import uuid
from pathlib import Path

import psutil
import pytest
import typer.main
import zenoh
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from arph.bench import compare, loop, room_swarm
from arph.bench.harness import run_batch
from arph.bench.room import run_room
from arph.bench.track import run_track
from arph.bus import recording as bus_recording
from arph.bus.messages import Blackboard, EePose, encode
from arph.bus.session import config, free_port, open_session, reason
from arph.cli import bench, paper, recording, router, track
from arph.cli import room as room_cli
from arph.cli import swarm as swarm_cli
from arph.cli.app import full
from arph.cli.errors import fail
from arph.sim.workspace import reachable_grid

runner = CliRunner()
APP = full()
NOWHERE = "tcp/127.0.0.1:1"  # nothing listens on a privileged port no test binds: a client fails at once
LONG = "a" * 300
EXAMPLES = int(os.environ.get("ARPH_HOSTILE_EXAMPLES", "12"))  # per command; more for a longer hunt
PNG = b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR" + bytes(range(256))


def one_error_line(result) -> None:
    """Exit 1 or 2 with exactly one ``error:`` line on stderr (a typer usage error has its own panel)."""
    assert result.exit_code in (1, 2), result.output
    assert "Traceback" not in result.output
    lines = result.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), result.stderr


def typer_usage_error(result) -> bool:
    """Typer's own usage error: its panel with one message (and, where click knows the command, the usage line;
    a multi-value option given too few values, ``--rpy 1``, has none)."""
    return result.exit_code == 2 and ("Usage:" in result.stderr or result.stderr.lstrip().startswith("╭─ Error ─"))


def invoke(args: list[str]):
    result = runner.invoke(APP, args)
    assert result.exception is None or isinstance(result.exception, SystemExit), repr(result.exception)
    assert "Traceback" not in result.output
    return result


# --- the grammar -------------------------------------------------------------------------------------------------


def commands(group=None, path=()) -> list[tuple[tuple[str, ...], object]]:
    """(name path, click command) of every command of the app."""
    group = group or typer.main.get_command(APP)
    out = []
    for name, command in group.commands.items():
        if hasattr(command, "commands"):
            out += commands(command, (*path, name))
        else:
            out.append(((*path, name), command))
    return out


COMMANDS = dict(commands())


def kind(param) -> str:
    """flag, int, float or str: what a parameter's values are drawn as (paths are strings)."""
    if getattr(param, "is_flag", False):
        return "flag"
    annotation = param.type_descriptor.annotation
    if typing.get_origin(annotation) is list:
        annotation = typing.get_args(annotation)[0]
    return {int: "int", float: "float"}.get(annotation, "str")


INTS = ["-1", "0", "1", "3", str(2**63), str(2**64), str(-(2**63) - 1), str(10**12)]
FLOATS = ["nan", "inf", "-inf", "1e308", "5e-324", "-1e-300", "-1", "0", "0.5", "1", "100", "1e300"]
WORDS = ["", LONG, ":-1:", ":smile:", "[bold]x[/]", "../../etc/passwd", "x\ny", "\x1b[31m", "tcp/127.0.0.1:-1", "foo",
         "tcp/1.2.3.4.5:1", "planar5", "mobile-manus", "joint1", "joint2=30", "model", "blind", "msma", "locked", "60s",
         "0.1,0,0", "a=b"]  # fmt: skip


@pytest.fixture(scope="module")
def files(tmp_path_factory) -> list[str]:
    """Paths that are not what an option wants: a folder, /dev/full, a missing file, garbage as CSV, TOML,
    URDF, MCAP, PEM and JSON5."""
    root = tmp_path_factory.mktemp("hostile")
    made = []
    for name, data in [("garbage.csv", os.urandom(2000)), ("image.urdf", PNG), ("garbage.toml", os.urandom(500)),
                       ("garbage.mcap", os.urandom(3000)), ("garbage.pem", PNG), ("garbage.json5", os.urandom(300)),
                       ("empty", b""), ("nul.csv", b"x,y\n\x00,\x00\n")]:  # fmt: skip
        (root / name).write_bytes(data)
        made.append(str(root / name))
    (root / "folder").mkdir()
    return [*made, str(root / "folder"), "/dev/full", str(root / "missing.json"), str(root / "no" / "dir" / "x")]


@pytest.fixture(scope="module")
def stand_ins(tmp_path_factory):
    """Nothing long and no process: the supervisor does not run, swarms and batches are stand-ins or small;
    the working directory is a scratch folder (relative outputs land there, '../..' too)."""
    specs = []

    class Supervisor:
        def __init__(self, spec, log):
            specs.append(spec)

        def run(self, stop=None):
            pass

    def small_batch(model, ctl, goals, **kw):
        return run_batch(model, ctl, goals[:3], **(kw | {"max_ticks": min(kw.get("max_ticks", 20), 20)}))

    def no_swarm(*args, **kwargs):
        raise RuntimeError("no swarm in this test")

    def figures(*args, **kwargs):
        return loop.loop_figures([], [], 1) | {"processes": {}, "cpu_percent_total": 0.0}

    def stopped(stop, *args, **kwargs):
        stop.set()
        return lambda: None

    scratch = tmp_path_factory.mktemp("cwd") / "a" / "b" / "c"
    scratch.mkdir(parents=True)
    with pytest.MonkeyPatch.context() as mp:
        mp.chdir(scratch)
        mp.delenv("ARPH_USER", raising=False)
        mp.delenv("ARPH_PASSWORD", raising=False)
        mp.setattr(swarm_cli, "Supervisor", Supervisor)
        mp.setattr(router, "stop_on_signals", stopped)
        mp.setattr(loop, "measure_swarm", figures)
        mp.setattr(loop, "measure_raw", figures)
        mp.setattr(loop, "realtime_bus_threads", lambda priority: None)
        mp.setattr(compare, "_wall", lambda *args, **kwargs: 0.0)
        mp.setattr(compare, "run_batch", small_batch)
        mp.setattr(bench, "run_batch", small_batch)
        mp.setattr(bench, "reachable_grid", lambda m, locked, target, seed: reachable_grid(
            m, locked, target=min(target, 40), seed=seed, samples=2000))  # fmt: skip
        mp.setattr(track, "run_track", lambda *args, **kw: run_track(*args, **(kw | {"steps": 5})))
        mp.setattr(track, "run_track_swarm", no_swarm)
        mp.setattr(track, "run_goals", no_swarm)
        mp.setattr(bench, "run_coverage_swarm", no_swarm)
        mp.setattr(paper, "_regenerate", lambda out, sizes: None)
        mp.setattr(room_cli, "run_room", lambda body, scene, episodes, **kw: run_room(
            body, scene, min(episodes, 2), **(kw | {"max_seconds": min(kw.get("max_seconds", 0.05), 0.05)})))  # fmt: skip
        mp.setattr(room_swarm, "run_swarm_episodes", no_swarm)
        yield specs


def safe_prefix(command) -> list[str]:
    """Options put first so the hostile ones after them win: a client never reaches a real swarm (the
    default endpoint may have one), a router or ``up`` never listens on the default port."""
    names = {o for p in command.params for o in p.opts}
    prefix = ["--connect", NOWHERE] if "--connect" in names else []
    if "--listen" in names:
        prefix += ["--listen", f"tcp/127.0.0.1:{free_port()}"]
    return prefix


@st.composite
def argv(draw, command, files: list[str]) -> list[str]:
    values = {"int": st.sampled_from(INTS), "float": st.sampled_from(FLOATS),
              "str": st.sampled_from(WORDS + files)}  # fmt: skip
    args: list[str] = []
    for p in command.params:
        if p.param_type_name == "argument" and (p.required or draw(st.booleans())):
            args.append(draw(values["str" if kind(p) == "str" else kind(p)]))
    options = [p for p in command.params if p.param_type_name == "option" and p.opts[0] != "--help"]
    for p in draw(st.lists(st.sampled_from(options), max_size=5, unique_by=lambda p: p.name)) if options else []:
        k = kind(p)
        for _ in range(draw(st.integers(1, 2)) if p.multiple else 1):
            args += [p.opts[0]] if k == "flag" else [p.opts[0], draw(values[k])]
    return args


@pytest.mark.timeout(300)
@pytest.mark.parametrize("path", sorted(COMMANDS), ids=" ".join)
def test_any_arguments_give_a_result_or_one_error_line(path, files, stand_ins):
    command = COMMANDS[path]

    @settings(max_examples=EXAMPLES, deadline=None, suppress_health_check=list(HealthCheck), database=None)
    @given(args=argv(command, files))
    def check(args):
        result = invoke([*path, *safe_prefix(command), *args])
        assert result.exit_code in (0, 1, 2), result.output
        if result.exit_code and not typer_usage_error(result):
            one_error_line(result)

    check()
    assert not psutil.Process().children(recursive=True), "a command left a process running"


# --- regression tests: the red-team's list ---------------------------------------------------------------------


@pytest.mark.parametrize(
    "args, message",
    [
        (["track", "line", "1e300", "0"], "at most 1000 m long"),
        (["track", "line", "1", "0", "--speed", "1e-300"], "more than 3600 s"),
        (["track", "line", "1", "0", "--speed", "5e-324"], "more than 3600 s"),
        (["track", "line", "nan", "0"], "finite"),
    ],
)
def test_track_line_refuses_absurd_lines_before_asking_the_swarm(args, message):
    result = invoke([*args, "--connect", NOWHERE])
    one_error_line(result)
    assert result.exit_code == 2 and message in result.stderr


def test_goals_file_with_a_huge_field(tmp_path):
    f = tmp_path / "goals.csv"
    f.write_text("x,y\n" + "1" * 200_000 + ",0.1\n")
    result = invoke(["bench", "coverage", "--goals", str(f)])
    one_error_line(result)
    assert "line 2" in result.stderr and "field limit" in result.stderr


@pytest.mark.parametrize("n", ["100000000000", str(2**64), "-1"])
def test_random_goal_count_is_bounded(n):
    result = invoke(["bench", "coverage", "--random", n])
    one_error_line(result)
    assert "--random must be an integer from 0 to 1,000,000" in result.stderr


@pytest.mark.parametrize(
    "args",
    [
        ["bench", "coverage", "--max-ticks", str(10**12)],
        ["bench", "coverage", "--grid-points", str(10**12)],
        ["bench", "compare", "--goals", str(10**12)],
        ["bench", "compare", "--max-ticks", "0"],
    ],
)
def test_batch_sizes_are_bounded(args):
    one_error_line(invoke(args))


JSON_COMMANDS = [
    ["bench", "coverage"], ["bench", "compare"], ["bench", "track"], ["bench", "loop"],
    ["bench", "lag", "--connect", NOWHERE], ["chaos", "--connect", NOWHERE],
]  # fmt: skip


@pytest.mark.parametrize("command", JSON_COMMANDS, ids=" ".join)
@pytest.mark.parametrize("where", ["missing-dir", "a-dir"])
def test_unwritable_json_is_refused_before_the_work(command, where, tmp_path, monkeypatch):
    def no_work(*args, **kwargs):
        raise AssertionError("the work started")

    for module, name in [(bench, "run_batch"), (compare, "run_batch"), (loop, "measure_swarm"), (track, "run_track")]:
        monkeypatch.setattr(module, name, no_work)
    out = tmp_path / "none" / "x.json" if where == "missing-dir" else tmp_path
    result = invoke([*command, "--json", str(out)])
    one_error_line(result)
    assert result.exit_code == 2 and f"--json {out}: cannot write it" in result.stderr


def test_json_to_a_full_disk_is_one_line_after_the_work():
    result = invoke(["bench", "coverage", "--random", "2", "--max-ticks", "5", "--json", "/dev/full"])
    one_error_line(result)
    assert result.exit_code == 1 and "cannot write /dev/full: No space left on device" in result.stderr


def test_json_check_leaves_no_file_behind(tmp_path):
    out = tmp_path / "x.json"
    result = invoke(["bench", "coverage", "--random", "1", "--max-ticks", "1", "--tolerance", "1", "--json", str(out)])
    assert result.exit_code == 2 and not out.exists()


@pytest.fixture
def router_session():
    """A bare zenoh router in this process on a free loopback port (no swarm): what a recorder connects to."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    session = open_session(config("router", listen=[endpoint]))
    yield endpoint
    session.close()


def test_record_to_dev_full(router_session):
    result = invoke(["record", "/dev/full", "--connect", router_session, "--duration", "0.2"])
    one_error_line(result)
    assert result.exit_code == 1 and "cannot write /dev/full: No space left on device" in result.stderr


@pytest.mark.parametrize("where", ["dir", "missing-dir"])
def test_record_to_an_unwritable_path_is_refused_before_connecting(where, tmp_path):
    path = tmp_path if where == "dir" else tmp_path / "no" / "x.mcap"
    result = invoke(["record", str(path), "--connect", NOWHERE])
    one_error_line(result)
    assert result.exit_code == 2 and "cannot write it" in result.stderr


def test_up_record_to_dev_full(monkeypatch):
    monkeypatch.setattr(swarm_cli, "Supervisor", lambda spec, log: pytest.fail("the swarm started"))
    result = invoke(["up", "--listen", f"tcp/127.0.0.1:{free_port()}", "--record", "/dev/full"])
    one_error_line(result)
    assert "cannot record to /dev/full: No space left on device" in result.stderr


def zenoh_error(conf: zenoh.Config) -> Exception:
    try:
        open_session(conf).close()
    except Exception as exc:
        return exc
    raise AssertionError("zenoh opened it")


@pytest.mark.parametrize(
    "conf",
    [
        lambda: config("router", listen=["tcp/1.2.3.4.5:1"]),
        lambda: config("router", listen=["tcp/127.0.0.1:-1"]),
        lambda: config("router", listen=["tls/127.0.0.1:1"]),
        lambda: config("client", connect=["tcp/127.0.0.1:-1"]),
    ],
)
def test_reason_drops_zenohs_rust_source_paths(conf):
    exc = zenoh_error(conf())
    assert ".rs:" in str(exc)  # what zenoh says
    assert ".rs:" not in reason(exc) and "/.cargo/" not in reason(exc) and reason(exc)


@pytest.mark.parametrize(
    "args",
    [
        ["router", "--listen", "tcp/1.2.3.4.5:1", "--insecure"],
        ["router", "--listen", "tcp/127.0.0.1:-1", "--insecure"],
        ["status", "--connect", "tcp/127.0.0.1:-1"],
        ["status", "--connect", "foo"],
        ["goal", "0.1", "0.2", "--connect", "tcp/1.2.3.4.5:1"],
    ],
)
def test_connection_errors_carry_no_build_paths(args):
    result = invoke(args)
    one_error_line(result)
    assert ".rs:" not in result.stderr and "/.cargo/" not in result.stderr


def test_up_router_failure_carries_no_build_paths(monkeypatch):
    error = zenoh_error(config("router", listen=["tcp/1.2.3.4.5:1"]))

    class Failing:
        def __init__(self, spec, log):
            pass

        def run(self, stop=None):
            raise error

    monkeypatch.setattr(swarm_cli, "Supervisor", Failing)
    result = invoke(["up", "--listen", "tcp/1.2.3.4.5:1", "--insecure"])
    one_error_line(result)
    assert "cannot run the swarm: " in result.stderr
    assert ".rs:" not in result.stderr


def recording_file(path: Path) -> Path:
    log = recording.McapLog(path)
    log.sample("arph/rec/pose/ee", encode(EePose(tick=1, t=1.0, p=(0.1, 0.2), goal=(0.1, 0.2))), 1_000)
    log.close()
    return path


def test_replay_that_cannot_serve_a_router_carries_no_build_paths(tmp_path):
    with socket.socket() as taken:  # a port something holds (not listening: a client is refused at once)
        taken.bind(("127.0.0.1", 0))
        where = f"tcp/127.0.0.1:{taken.getsockname()[1]}"
        result = invoke(["replay", str(recording_file(tmp_path / "r.mcap")), "--connect", where])
    one_error_line(result)
    assert "cannot listen there" in result.stderr and ".rs:" not in result.stderr


@pytest.mark.parametrize("text", ["tcp/127.0.0.1:-1: refused", "[bold]x[/] :smile:", "a\nb"])
def test_fail_prints_user_text_as_it_is(text, capsys):
    assert fail(text, code=1).exit_code == 1
    err = capsys.readouterr().err
    assert err == f"error: {text.encode('unicode_escape').decode()}\n"


def test_fail_cuts_a_long_message_short(capsys):
    fail("x" * 100_000)
    err = capsys.readouterr().err
    assert err.startswith("error: xxx") and err.endswith("...\n") and len(err) < 700


def test_an_endpoint_is_not_an_emoji():
    result = invoke(["status", "--connect", "tcp/127.0.0.1:-1"])
    assert "tcp/127.0.0.1:-1" in result.stderr and "\N{THUMBS DOWN SIGN}" not in result.stderr


SEEDED = [
    ["up", "--listen", NOWHERE], ["agent", "joint1", "--connect", NOWHERE], ["bench", "coverage"], ["bench", "compare"],
    ["bench", "track"], ["chaos", "--connect", NOWHERE],
]  # fmt: skip


@pytest.mark.parametrize("command", SEEDED, ids=" ".join)
@pytest.mark.parametrize("seed", ["-1", str(2**63), "18446744073709551616"])
def test_seed_is_an_int64(command, seed, stand_ins):
    result = invoke([*command, "--seed", seed])
    one_error_line(result)
    assert result.exit_code == 2 and "--seed must be an integer in [0, 2**63 - 1]" in result.stderr
    assert all(s.seed != int(seed) for s in stand_ins)


SWARMED = [
    ["up", "--listen", NOWHERE], ["status", "--connect", NOWHERE], ["goal", "0.1", "0.1", "--connect", NOWHERE],
    ["agent", "joint1", "--connect", NOWHERE], ["record", "x.mcap", "--connect", NOWHERE],
    ["replay", "x.mcap", "--connect", NOWHERE], ["dash", "--connect", NOWHERE], ["chaos", "--connect", NOWHERE],
    ["bench", "lag", "--connect", NOWHERE], ["track", "line", "0.1", "0", "--connect", NOWHERE],
]  # fmt: skip


@pytest.mark.parametrize("command", SWARMED, ids=" ".join)
@pytest.mark.parametrize("name", [LONG, "a" * 65, "", "a/b"], ids=["300-chars", "65-chars", "empty", "slash"])
def test_swarm_name_is_checked_up_front(command, name, tmp_path, monkeypatch, stand_ins):
    monkeypatch.chdir(tmp_path)
    result = invoke([*command, "--swarm", name])
    one_error_line(result)
    assert result.exit_code == 2 and "invalid name" in result.stderr
    assert not (tmp_path / "x.mcap").exists()


def test_a_swarm_name_of_the_longest_kind_is_taken():
    result = invoke(["status", "--connect", NOWHERE, "--swarm", "a" * 64])
    one_error_line(result)
    assert result.exit_code == 1 and "no swarm answering" in result.stderr


@pytest.mark.parametrize("deadline", ["1e-9", "0.0009", "0", "nan"])
def test_lockstep_deadline_has_a_floor(deadline, stand_ins):
    before = len(stand_ins)
    result = invoke(["up", "--listen", NOWHERE, "--lockstep", "--deadline", deadline])
    one_error_line(result)
    assert "--deadline must be between 0.001 and 10 s" in result.stderr and len(stand_ins) == before


def test_lockstep_deadline_of_a_millisecond_is_taken(stand_ins):
    result = invoke(["up", "--listen", f"tcp/127.0.0.1:{free_port()}", "--lockstep", "--deadline", "0.001"])
    assert result.exit_code == 0, result.output
    assert stand_ins[-1].deadline == 0.001 and stand_ins[-1].lockstep


@pytest.mark.parametrize(
    "args, message",
    [
        (["1001", "0"], "goal 1e+03 m from the origin is beyond the 1000 m bound"),
        (["1e300", "1e300", "0"], "beyond the 1000 m bound"),
        (["-800", "0", "-800"], "goal 1.13e+03 m from the origin is beyond"),
        (["nan", "0"], "a goal coordinate must be a finite number"),
        (["0", "-inf"], "a goal coordinate must be a finite number"),
    ],
)
def test_goal_is_bounded_before_it_is_sent(args, message):
    result = invoke(["goal", *args, "--connect", NOWHERE])
    one_error_line(result)
    assert result.exit_code == 2 and message in result.stderr


@pytest.mark.parametrize("args", [["1000", "0"], ["-0.4", "0.2"], ["0.1", "-0.2", "-0.3"]])
def test_goal_within_the_bound_goes_to_the_swarm(args):
    result = invoke(["goal", *args, "--connect", NOWHERE])
    one_error_line(result)
    assert result.exit_code == 1 and "no swarm answering" in result.stderr


@pytest.mark.integration
def test_up_with_a_negative_seed_exits_at_once_in_a_real_process():
    argv = [sys.executable, "-m", "arph.cli.app", "up", "--headless", "--listen", f"tcp/127.0.0.1:{free_port()}",
            "--swarm", f"t{uuid.uuid4().hex[:8]}", "--seed", "-1"]  # fmt: skip
    done = subprocess.run(argv, capture_output=True, text=True, timeout=60, stdin=subprocess.DEVNULL)
    assert done.returncode == 2, done.stdout + done.stderr
    assert done.stderr.splitlines() == ["error: --seed must be an integer in [0, 2**63 - 1], not -1"]
    assert "Traceback" not in done.stdout + done.stderr


# --- what else the pass over every option found -----------------------------------------------------------------


@pytest.mark.parametrize(
    "args, message",
    [
        (["chaos", "--goal-timeout", "nan", "--connect", NOWHERE], "--goal-timeout must be between"),
        (["chaos", "--goal-timeout", "-1", "--connect", NOWHERE], "--goal-timeout must be between"),
        (["chaos", "--duration", LONG, "--connect", NOWHERE], "--duration takes e.g. 90s"),
        (["bench", "lag", "--seconds", "1e308", "--connect", NOWHERE], "--seconds must be between 0 and"),
        (["bench", "track", "--shift", "1e5,0,0"], "the line's last target is too far"),
        (["bench", "track", "--shift", "a,b,c"], "--shift wants three numbers"),
        (["bench", "loop", "--rate", "nan"], "--rate must be between 1 and 5000"),
        (["replay", "x.mcap", "--speed", "inf", "--connect", NOWHERE], "--speed must be between 0.01 and 1000"),
        (["router", "--config", "."], "a directory, not a file"),
        (["router", "--config", "/nonexistent.json5"], "no such file"),
        (["router", "--connect", "/dev/full"], "connect/endpoints: Endpoints must be of the form"),
        (["status", "--tls-ca", "/nonexistent.pem", "--connect", NOWHERE], "--tls-ca /nonexistent.pem: no such file"),
        (
            ["up", "--listen", "tls/127.0.0.1:7447", "--tls-cert", ".", "--tls-key", __file__, "--tls-ca", __file__],
            "--tls-cert .: a directory",
        ),
        (["bench", "paper", "--out", "/dev/full"], "/dev/full is not a directory"),
        (["plot", "x.mcap", "--out", "/dev/full/x"], "/dev/full is not a directory"),
        (["bench", "coverage", "--broken", "joint2=" + LONG], "is not a number of degrees"),
    ],
)
def test_more_arguments_refused_in_one_line(args, message, stand_ins):
    result = invoke(args)
    one_error_line(result)
    assert message in result.stderr


@pytest.mark.parametrize("where", ["missing-dir", "dev-full"])
def test_lag_trace_that_cannot_be_written(where, tmp_path):
    trace = tmp_path / "no" / "t.jsonl" if where == "missing-dir" else Path("/dev/full")
    result = invoke(["bench", "lag", "--trace", str(trace), "--connect", NOWHERE])
    one_error_line(result)  # refused before listening, or: no swarm to listen to (the full disk is found later)
    assert ("cannot write it" in result.stderr) == (where == "missing-dir")


def test_goals_file_that_is_a_folder_or_binary(tmp_path):
    (tmp_path / "g.csv").write_bytes(os.urandom(1000))
    for path, message in [(tmp_path, "a directory, not a file"), (tmp_path / "g.csv", "")]:
        result = invoke(["bench", "coverage", "--goals", str(path)])
        one_error_line(result)
        assert message in result.stderr


def test_replay_skips_recorded_keys_that_are_not_arphs(tmp_path):
    path = tmp_path / "r.mcap"
    log = recording.McapLog(path)
    log.sample("arph/rec/pose/ee", encode(EePose(tick=1, t=1.0, p=(0.1, 0.2))), 1_000)
    log.sample("arph/rec/blackboard/**", encode(Blackboard(q=0.1, tick=1, t=1.0)), 2_000)  # a wildcard: not put again
    log.close()
    rec = recording.load(path)
    assert [e.rel for e in rec.entries] == ["pose/ee"] and rec.raw == 1


def test_an_mcap_header_that_cannot_be_written_fails_at_once():
    with pytest.raises(OSError, match="No space left"):
        recording.McapLog("/dev/full")


@pytest.mark.skipif(os.geteuid() == 0, reason="root reads every file")
@pytest.mark.parametrize(
    "args",
    [["bench", "coverage", "--goals", "FILE"], ["up", "--auth", "FILE"], ["router", "--config", "FILE"],
     ["status", "--tls-ca", "FILE", "--connect", NOWHERE], ["replay", "FILE", "--connect", NOWHERE]],
)  # fmt: skip
def test_unreadable_files(args, tmp_path, stand_ins):
    f = tmp_path / "secret"
    f.write_text("x,y\n0.1,0.1\n")
    f.chmod(0)
    result = invoke([str(f) if a == "FILE" else a for a in args])
    one_error_line(result)
    assert "Permission denied" in result.stderr or "cannot read" in result.stderr


@pytest.mark.parametrize(
    "args",
    [["up", "--auth", "/dev/zero"], ["router", "--config", "/dev/full"],
     ["status", "--tls-ca", "/dev/zero", "--connect", NOWHERE], ["bench", "coverage", "--arm", "ZERO"]],
)  # fmt: skip
def test_files_read_whole_are_regular_files(args, tmp_path, stand_ins):
    """A users file, a configuration, a PEM or a model is read whole: /dev/zero would be read until memory ran out."""
    (tmp_path / "zero.toml").symlink_to("/dev/zero")
    result = invoke([str(tmp_path / "zero.toml") if a == "ZERO" else a for a in args])
    one_error_line(result)
    assert "not a regular file" in result.stderr


def test_up_recording_that_fails_later_is_one_warning(tmp_path, monkeypatch, capsys):
    """A disk that fills up while ``up --record`` runs: one line, the swarm runs on (no thread traceback)."""

    def full_disk(self):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(bus_recording.McapLog, "close", full_disk)
    stop = threading.Event()
    stop.set()
    bus_recording.start_recording(NOWHERE, "s", tmp_path / "r.mcap", stop).join(10)
    err = capsys.readouterr().err
    assert err == f"warning: recording to {tmp_path / 'r.mcap'} stopped: No space left on device\n"
