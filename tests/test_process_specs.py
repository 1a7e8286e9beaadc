"""A process's spec is written by whoever starts it and read by the process itself, in one definition:
what goes in comes out, and the tick period is derived once."""

from __future__ import annotations

import pytest

from arph.bus.process import AgentSpec, Clock, ProcessSpec, SimulatorSpec


@pytest.mark.parametrize(
    "spec",
    [
        SimulatorSpec(),
        SimulatorSpec(swarm="s1", connect=("tcp/127.0.0.1:1", "tcp/127.0.0.1:2"), arm="mobile-manus", seed=7,
                      clock=Clock(lockstep=True, deadline=0.02), rt_priority=10, tls_ca="/ca.pem",
                      state='{"tick": 3}', goal_bound=12.5),
        AgentSpec(name="joint3", mode="blind", clock=Clock(rate=250.0), standalone=True, user="alice"),
        AgentSpec(name="base", arm="mobile-manus", clock=Clock(lockstep=True)),
    ],
)  # fmt: skip
def test_what_is_written_is_what_is_read(spec):
    assert type(spec).parse(spec.argv()) == spec


def test_the_tick_period_is_derived_once():
    assert Clock(rate=250.0).dt == pytest.approx(0.004)
    assert Clock(rate=250.0, lockstep=True).dt == pytest.approx(0.004)  # lockstep: paced by the agents, same world time


def test_the_password_never_travels_in_argv(monkeypatch):
    monkeypatch.setenv("ARPH_PASSWORD", "secret")
    spec = AgentSpec(name="joint1", user="alice")
    assert "secret" not in spec.argv() and spec.security() == {"user": "alice", "password": "secret"}
    with pytest.raises(SystemExit):
        ProcessSpec.parse(["--password", "x"])
