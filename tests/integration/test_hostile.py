"""Hostile input through real processes: the state machine of ``arph.bench.hostile`` against live swarms.

Each swarm is a real ``arph up`` (supervisor, router, simulator, one process per agent) in lockstep on a
free loopback port; the machine's client is one more zenoh session, as an attacker's would be.  After
every step every process has its pid, status answers, no alarm, and a fresh goal is reached; the
dashboard's store, subscribed through all of it, still draws."""

from __future__ import annotations

import io
import os

import pytest
from hypothesis import HealthCheck, Phase, settings
from hypothesis.stateful import invariant, run_state_machine_as_test
from rich.console import Console

from arph.bench.hostile import HostileSwarm, Target
from arph.bus.client import Client
from arph.cli.dashboard.render import render
from arph.cli.dashboard.store import DashStore

pytestmark = [pytest.mark.integration, pytest.mark.slow]

# Rounds (steps) per swarm in CI; ARPH_HOSTILE_SCALE multiplies them for a longer local run.  Generation
# only: a failure that takes a swarm down cannot be replayed on it, so it is reported as found, unshrunk.
SCALE = int(os.environ.get("ARPH_HOSTILE_SCALE", "1"))


class Watched(HostileSwarm):
    """The dashboard's store, subscribed to every key while the rules run, draws every snapshot."""

    store: DashStore

    @invariant()
    def dashboard_draws(self) -> None:
        console = Console(file=io.StringIO(), width=120, height=40)
        console.print(render(self.store.snapshot(), 120, 40))


@pytest.mark.parametrize(
    ("args", "examples", "steps"),
    [
        (("--arm", "planar5", "--mode", "model"), 8, 12),
        (("--arm", "planar5", "--mode", "blind"), 4, 12),
        (("--arm", "mobile-manus", "--mode", "model"), 4, 12),
    ],
    ids=["planar5-model", "planar5-blind", "mobile-manus-model"],
)
def test_no_input_takes_a_process_down(swarm_factory, args, examples, steps):
    swarm = swarm_factory(*args, "--lockstep")
    target = Target(Client(swarm.endpoint, swarm.name))
    machine = Watched.against(target)
    try:
        with DashStore(swarm.endpoint, swarm.name) as store:
            store.start()
            machine.store = store
            run_state_machine_as_test(
                machine,
                settings=settings(
                    max_examples=examples * SCALE, stateful_step_count=steps, deadline=None, database=None,
                    suppress_health_check=list(HealthCheck), phases=(Phase.generate,),
                ),
            )  # fmt: skip
            print(f"\n{swarm.name} {' '.join(args)}: {machine.rounds} rounds, nothing found")
            assert machine.rounds >= examples * steps // 2
    finally:
        target.close()
        assert not machine.failures, machine.failures[0]  # as first seen, not as a replay saw it
