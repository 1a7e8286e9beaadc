"""The mobile manipulator as processes: ``arph up --arm mobile-manus`` runs six joint agents,
the base agent and the simulator; a near goal is the arm's, a far one the base drives toward
(status says it is beyond the arm's reach until it is not), and a killed base agent or a
killed simulator comes back with the base where it was."""

from __future__ import annotations

import numpy as np
import pytest

pytestmark = pytest.mark.integration


def test_mobile_manus_swarm_reaches_near_and_far_goals(swarm_factory):
    swarm = swarm_factory("--arm", "mobile-manus", "--lockstep", "--deadline", "0.5")  # a loaded machine: still lockstep
    status = swarm.status()
    assert [a["name"] for a in status["agents"]][-1] == "base" and status["arm"] == "mobile-manus"
    home = status["base"]

    near = swarm.reach([0.25, 0.45, 0.7], timeout=60)
    assert np.linalg.norm(np.subtract(near["base"][:2], home[:2])) < 0.01  # the arm's goal: the base stayed

    far = [1.5, 2.0, 0.6]
    swarm.call("goal", p=far)
    seen = swarm.wait_until(lambda s: s["goal"] == far and s["out_of_reach"], 10, "the far goal out of the arm's reach")
    assert seen["beyond_reach_m"] > 0.1
    swarm.call("kill", agent="base")  # restarted by policy; the simulator keeps the base where it is
    done = swarm.wait_until(lambda s: s["goal"] == far and s["distance"] is not None and s["distance"] < 1e-3, 120, f"far goal {far}")
    assert not done["out_of_reach"] and np.linalg.norm(np.subtract(done["base"][:2], home[:2])) > 1.0
    assert swarm.agent(done, "base")["restarts"] >= 1

    before = done["base"]
    swarm.call("kill", agent="simulator")
    back = swarm.wait_until(lambda s: swarm.agent(s, "simulator")["restarts"] >= 1
                            and swarm.agent(s, "simulator")["state"] == "running", 30, "simulator back")  # fmt: skip
    assert np.allclose(back["base"], before, atol=0.02)  # restored, not back at home
