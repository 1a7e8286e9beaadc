"""Recordings without a bus: the MCAP written from hand-made samples, read back, plotted, and bad files refused."""

from __future__ import annotations

import json
import math
import os
import time

import pytest
from mcap.reader import make_reader
from mcap.writer import Writer
from typer.testing import CliRunner

from arph.bench.plots import plot
from arph.bus.keys import message_class
from arph.bus.messages import BaseCommand, BasePose, Blackboard, Command, EePose, Fault, Goal, Reply, Status, encode
from arph.bus.recording import RAW, McapLog, json_schema
from arph.bus.replay import RecordingError, ReplayStatus, load
from arph.cli.app import app

runner = CliRunner()
T0 = 1_700_000_000.0
JOINTS = ("joint1", "joint2")


def _samples() -> list[tuple[str, object]]:
    """Two seconds of a two-joint swarm at 100 Hz: a goal, a lock, status heartbeats, commands."""
    out: list[tuple[str, object]] = [("goal", Goal(p=(0.3, 0.2)))]
    for k in range(200):
        t = T0 + k / 100
        q = (0.5 * k / 200, -0.2 * k / 200)
        out += [(f"blackboard/{j}", Blackboard(q=v, tick=k, t=t, seq=1)) for j, v in zip(JOINTS, q, strict=True)]
        out += [("pose/ee", EePose(p=(0.6 - k / 1000, k / 1000), tick=k, t=t, seq=1))]
        out += [(f"cmd/{j}", Command(dq=0.001, tick=k)) for j in JOINTS]
        if k % 10 == 0:
            out += [("status/sim", Status(name="sim", role="simulator", pid=10, tick=k, t=t, state="running",
                                          info={"goal": (0.3, 0.2), "rate_hz": 100.0, "q": q}))]  # fmt: skip
            out += [("status/joint1", Status(name="joint1", role="agent", pid=11, tick=k, t=t, state="running",
                                             info={"mode": "model", "dq": 0.001, "direction": 1}))]  # fmt: skip
        if k == 50:
            out += [("fault/joint2", Fault(kind="locked", q=-0.05))]
        if k == 150:
            out += [("fault/joint2", Fault(kind="none"))]
    return out


@pytest.fixture
def recording(tmp_path):
    path = tmp_path / "run.mcap"
    log = McapLog(path)
    start = time.time_ns()
    log.alive("arph/s1/alive/joint1", True, start)
    for i, (rel, msg) in enumerate(_samples()):
        log.sample(f"arph/s1/{rel}", encode(msg), start + i * 2_000_000)
    log.sample("arph/s1/pose/ee", b"\xc1 not msgpack", start + 1)
    log.sample("arph/s1/blackboard/joint1", encode(EePose(p=[0, 0], tick=0, t=T0)), start + 2)  # wrong class
    log.metadata("arph.swarm", {"arm": "planar5", "mode": "model", "joints": list(JOINTS)})
    log.close()
    return path, log


def test_message_classes_by_key():
    assert message_class("blackboard/joint3") is Blackboard
    assert message_class("pose/ee") is EePose and message_class("pose/base") is BasePose
    assert message_class("goal") is Goal and message_class("fault/joint1") is Fault
    assert message_class("cmd/joint2") is Command and message_class("cmd/base") is BaseCommand
    assert message_class("status/supervisor") is Status
    for rel in ("control/status", "blackboard", "blackboard/a/b", "pose/other", "whatever"):
        assert message_class(rel) is None


def test_json_schemas_name_every_field():
    schema = json_schema(Fault)
    assert schema["title"] == "arph.Fault" and schema["type"] == "object"
    assert [s["type"] for s in schema["properties"]["q"]["anyOf"]] == ["number", "null"]
    assert schema["required"] == ["kind"] and set(schema["properties"]) == {"kind", "q", "amp"}
    assert json_schema(EePose)["properties"]["p"]["type"] == "array"


def test_written_as_foxglove_json(recording):
    path, log = recording
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        first = {}
        for schema, channel, message in reader.iter_messages():
            first.setdefault(channel.topic, (schema, channel, message))
    ee_schema, ee_channel, ee_msg = first["arph/s1/pose/ee"]
    assert ee_channel.message_encoding == "json" and ee_schema.encoding == "jsonschema"
    assert json.loads(ee_schema.data)["title"] == "arph.EePose"
    assert json.loads(ee_msg.data) == {"p": [0.6, 0.0], "tick": 0, "t": T0, "seq": 1, "goal": [], "quat": [], "goal_quat": [], "clearance": None}
    assert ee_msg.publish_time == int(T0 * 1e9)  # the sender's t ...
    assert ee_msg.log_time != ee_msg.publish_time  # ... the recorder's receipt time
    raw_schema, raw_channel, raw_msg = first["arph/s1/pose/ee" + RAW]
    assert raw_channel.message_encoding == "json" and "not valid msgpack" in json.loads(raw_msg.data)["error"]
    assert log.raw == 2 and log.counts["arph/s1/pose/ee"] == 200
    assert sum(summary.statistics.channel_message_counts.values()) == sum(log.counts.values())


def test_read_back(recording):
    path, _ = recording
    rec = load(path)
    assert rec.swarm == "s1" and rec.raw == 2
    assert rec.swarm_info() == {"arm": "planar5", "mode": "model", "joints": list(JOINTS)}
    got = [(e.rel, e.msg) for e in rec.entries if e.msg is not None]
    assert got == _samples()  # the messages themselves, in order
    assert [e.rel for e in rec.entries if e.msg is None] == ["alive/joint1"]


def test_replay_status_is_a_dashboard_reply(recording):
    rec = load(recording[0])
    status = ReplayStatus(rec, "other", speed=4)
    for e in rec.entries:
        if e.msg is not None:
            status.update(e.rel, e.msg)
    data = status.reply()
    assert (data["swarm"], data["arm"], data["mode"], data["clock"]) == ("other", "planar5", "model", "replay x4")
    assert data["joints"] == list(JOINTS) and data["q"] == pytest.approx([0.5 * 199 / 200, -0.2 * 199 / 200])
    assert data["goal"] == (0.3, 0.2) and math.isclose(data["distance"], math.dist(data["ee"], data["goal"]))
    assert {a["name"] for a in data["agents"]} == {"sim", "joint1"} and data["faults"] == {}
    assert "q" not in next(a for a in data["agents"] if a["name"] == "sim")["info"]
    assert encode(Reply(ok=True, data=data))  # the reply fits the codec


def test_plot(recording, tmp_path):
    files = plot(load(recording[0]), tmp_path / "png")
    assert sorted(f.name for f in files) == ["distance.png", "ee_trajectory.png", "joints.png"]
    for f in files:
        assert f.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and f.stat().st_size > 5000


def test_plot_command(recording, tmp_path):
    result = runner.invoke(app, ["plot", str(recording[0]), "--out", str(tmp_path / "cli")])
    assert result.exit_code == 0, result.output
    assert "joints.png" in result.output and (tmp_path / "cli" / "ee_trajectory.png").is_file()


def _foreign_mcap(path):
    with open(path, "wb") as f:
        w = Writer(f)
        w.start()
        channel = w.register_channel("/camera/info", "json", 0)
        w.add_message(channel, log_time=1, data=b'{"width": 640}', publish_time=1)
        w.finish()


@pytest.mark.parametrize(
    ("make", "message"),
    [
        (lambda p, good: p.write_bytes(good.read_bytes()[: good.stat().st_size // 2]), "truncated or corrupt"),
        (lambda p, good: p.write_bytes(os.urandom(4096)), "not an MCAP file"),
        (lambda p, good: p.write_bytes(good.read_bytes()[:8] + os.urandom(4096)), "truncated or corrupt"),
        (lambda p, good: p.write_bytes(b""), "empty file"),
        (lambda p, good: _foreign_mcap(p), "no arph messages in this MCAP file (its topics: /camera/info)"),
        (lambda p, good: None, "No such file or directory"),
    ],
    ids=["truncated", "random", "garbled", "empty", "foreign-mcap", "missing"],
)
@pytest.mark.parametrize("command", ["plot", "replay"])
def test_bad_files_are_one_clear_error(recording, tmp_path, make, message, command):
    bad = tmp_path / "bad.mcap"
    make(bad, recording[0])
    with pytest.raises(RecordingError, match="bad.mcap: "):
        load(bad)
    args = [command, str(bad)] + (["--out", str(tmp_path)] if command == "plot" else ["--connect", "tcp/127.0.0.1:1"])
    result = runner.invoke(app, args)
    assert result.exit_code == 1, result.output
    assert "error:" in result.output and message in result.output
    assert "Traceback" not in result.output


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["replay", "x.mcap", "--speed", "0"], "--speed must be between"),
        (["record", "x.mcap", "--duration", "-1"], "--duration must be a positive"),
        (["record", "x.mcap", "--swarm", "a/b"], "invalid name"),
        (["record", "x.mcap", "--connect", "tcp/127.0.0.1:1"], "no router at tcp/127.0.0.1:1"),
    ],
)
def test_bad_options(tmp_path, monkeypatch, args, message):
    monkeypatch.chdir(tmp_path)  # whatever a refused command may leave, it leaves here
    result = runner.invoke(app, args)
    assert result.exit_code != 0 and message in result.output and "Traceback" not in result.output


def test_load_rejects_arph_topics_with_wrong_content(tmp_path):
    path = tmp_path / "odd.mcap"
    with open(path, "wb") as f:
        w = Writer(f)
        w.start()
        channel = w.register_channel("arph/s/pose/ee", "json", 0)
        w.add_message(channel, log_time=1, data=b'{"p": "nowhere"}', publish_time=1)
        w.finish()
    with pytest.raises(RecordingError, match="no arph messages"):
        load(path)
