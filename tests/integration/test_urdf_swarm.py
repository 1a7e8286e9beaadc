"""``arph up --arm robot.urdf``: one process per URDF joint, all started in time, a goal reached."""

from __future__ import annotations

import pytest

from arph.sim.robots import load_arm
from arph.sim.workspace import random_reachable_goals

pytestmark = pytest.mark.integration
pytest.importorskip("yourdfpy")

URDF = """<?xml version="1.0"?>
<robot name="tri">
  <link name="base"/><link name="l1"/><link name="l2"/><link name="l3"/><link name="tool"/>
  <joint name="yaw" type="revolute"><parent link="base"/><child link="l1"/>
    <origin xyz="0 0 0.2"/><axis xyz="0 0 1"/><limit lower="-1.5" upper="1.5" effort="1" velocity="2"/></joint>
  <joint name="shoulder" type="revolute"><parent link="l1"/><child link="l2"/>
    <origin xyz="0 0 0.1"/><axis xyz="0 1 0"/><limit lower="-1.5" upper="1.5" effort="1" velocity="2"/></joint>
  <joint name="elbow" type="revolute"><parent link="l2"/><child link="l3"/>
    <origin xyz="0.3 0 0"/><axis xyz="0 1 0"/><limit lower="-1.5" upper="1.5" effort="1" velocity="2"/></joint>
  <joint name="tip" type="fixed"><parent link="l3"/><child link="tool"/><origin xyz="0.3 0 0"/></joint>
</robot>
"""


def test_urdf_arm_swarm_starts_and_reaches(swarm_factory, tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))  # a cold cache: the supervisor parses
    f = tmp_path / "tri.urdf"
    f.write_text(URDF)
    swarm = swarm_factory("--arm", str(f), "--lockstep")
    s = swarm.status()
    assert s["arm"] == "tri"  # the URDF robot name
    assert [a["name"] for a in s["agents"]] == ["simulator", "yaw", "shoulder", "elbow"]
    assert all(a["restarts"] == 0 for a in s["agents"]), s["agents"]
    goal = random_reachable_goals(load_arm(str(f)), {}, 1, seed=3)[0]
    assert swarm.reach(goal)["distance"] < 1e-3
