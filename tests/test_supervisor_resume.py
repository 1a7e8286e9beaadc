"""What a restarted simulator resumes, decided without processes: the supervisor's copy, checked, and less
of it after each death within the start-up (``full`` -> ``safe`` -> ``bare``) so that a poisoned state
never crash-loops it into giving up."""

from __future__ import annotations

import json

import pytest

from arph.agents.lifecycle import RestartPolicy, State
from arph.agents.supervisor import Supervisor
from arph.bus.messages import Fault
from arph.bus.process import SwarmSpec
from arph.sim.world import Resume


@pytest.fixture
def sup():
    s = Supervisor(SwarmSpec(swarm="resume"), log=lambda line: None, policy=RestartPolicy(max_restarts=5))
    s.goal = [0.4, 0.3]
    s.faults = {"joint2": Fault(kind="locked", q=1.0)}
    s.q = [0.1, 1.0, -0.2, 0.3, 0.0]
    return s


def resumed(sup: Supervisor) -> dict:
    args = sup._resume_args(sup.simulator)
    assert args[0] == "--state"
    return json.loads(args[1])


def die_young(sup: Supervisor, resumed_state: bool = True) -> None:
    sim = sup.simulator
    sim.resumed, sim.killed, sim.restart_asked = resumed_state, False, False
    sim.watch.state = State.RUNNING
    sim.watch.started_at, sim.watch.last_heartbeat = 0.0, None
    sim.watch.exited(1.0, 1)
    sup._next_resume(sim)


def test_each_death_at_start_up_resumes_less(sup):
    full = resumed(sup)
    assert full["goal"] == [0.4, 0.3] and full["faults"]["joint2"]["kind"] == "locked" and full["q"] == sup.q
    die_young(sup)
    safe = resumed(sup)
    assert safe["goal"] is None and safe["faults"]["joint2"]["kind"] == "locked" and sup.goal is None
    die_young(sup)
    bare = resumed(sup)
    assert bare["goal"] is None and bare["faults"] == {} and bare["q"] is None
    die_young(sup)
    assert resumed(sup)["faults"] == {}  # bare stays bare while it keeps dying young


def test_a_kill_or_a_first_start_is_not_a_poisoned_state(sup):
    die_young(sup, resumed_state=False)  # nothing resumed: it cannot have died of it
    assert resumed(sup)["goal"] == [0.4, 0.3]
    sup.simulator.killed = True
    sup.simulator.resumed = True
    sup.simulator.watch.state = State.RUNNING
    sup.simulator.watch.exited(1.0, None)
    sup._next_resume(sup.simulator)
    assert sup.simulator.resume == "full"


def test_what_is_resumed_is_what_the_simulator_accepts(sup):
    state = resumed(sup)
    checked = Resume.checked(sup.arm, sup.body, state)
    assert checked.goal == (0.4, 0.3) and checked.q == tuple(sup.q)


@pytest.mark.parametrize(
    "poison",
    [{"goal_seq": "x"}, {"q": [0.1, 0.2]}, {"q": [float("nan")] * 5}, {"goal": [1e308, 0.0]}, {"goal": [0.1, 0.2, 0.3]},
     {"tick": -1}, {"tick": 2**63}, {"faults": {"joint9": {"kind": "locked"}}}, {"faults": {"joint1": {"kind": "x"}}},
     {"faults": {"joint1": {"kind": "locked", "q": "a"}}}, [], "x"],
)  # fmt: skip
def test_a_poisoned_saved_state_is_refused_with_a_reason(sup, poison):
    raw = resumed(sup) | poison if isinstance(poison, dict) else poison
    with pytest.raises(ValueError) as err:
        Resume.checked(sup.arm, sup.body, raw)
    assert "\n" not in str(err.value)
