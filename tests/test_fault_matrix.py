"""The fault matrix in the batch harness: which faults each sensing mode tolerates.

Locked joints: every single joint and every pair, at several angles, in both modes, on
goals reachable under that fault (all cases of a mode run as one batch, each episode
with its own locks).  Noisy motors and dead encoders: the paper's claim that blind
mode needs no encoder while model mode needs the encoders of the working joints, and
that a randomly moving motor is tolerated in both.
"""

import itertools

import numpy as np
import pytest

from arph.agents.team import msma_team
from arph.bench.harness import DT, run_batch
from arph.sim.robots import load_arm
from arph.sim.workspace import random_reachable_goals

ARM = load_arm("planar5")
MODES = ["model", "blind"]
SINGLE = [{j: a} for j in range(5) for a in (-150, -60, 45, 120)]
PAIRS = [dict(zip(p, a, strict=True)) for p in itertools.combinations(range(5), 2) for a in ((-100, 35), (80, -160))]
PER_CASE = 25


def _matrix(cases: list[dict[int, float]]) -> tuple[np.ndarray, dict[int, np.ndarray], list[int]]:
    """Goals for every case (reachable under its locks), and per-episode lock angles."""
    goals, locks, case_of = [], {j: [] for j in range(ARM.n)}, []
    for c, case in enumerate(cases):
        locked = {j: np.radians(a) for j, a in case.items()}
        goals.append(random_reachable_goals(ARM, locked, PER_CASE, seed=1000 + c))
        for j in range(ARM.n):
            locks[j] += [locked.get(j, np.nan)] * PER_CASE
        case_of += [c] * PER_CASE
    return np.concatenate(goals), {j: np.array(v) for j, v in locks.items()}, case_of


@pytest.mark.slow
@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("cases", [SINGLE, PAIRS], ids=["single", "pairs"])
def test_every_locked_joint_and_pair_every_reachable_goal(mode, cases):
    goals, locks, case_of = _matrix(cases)
    result = run_batch(ARM, msma_team(ARM, mode, DT), goals, sensing=mode, locked=locks)
    missed = sorted({str(cases[case_of[i]]) for i in np.flatnonzero(~result.reached)})
    assert result.reached.all(), f"{mode}: {(~result.reached).sum()} of {len(goals)} missed, in cases {missed}"
    for j, angles in locks.items():
        held = ~np.isnan(angles)
        assert np.all(result.final_q[held, j] == angles[held])


def _run(mode: str, **faults):
    goals = random_reachable_goals(ARM, {}, 60, seed=21)
    return run_batch(ARM, msma_team(ARM, mode, DT), goals, sensing=mode, max_ticks=6000, **faults)


@pytest.mark.parametrize("mode", MODES)
def test_noisy_motor_is_tolerated_in_both_modes(mode):
    result = _run(mode, noisy={2: np.radians(0.5)})
    assert result.reached.all()


def test_dead_encoder_is_tolerated_blind():
    assert _run("blind", encoder={2: 0.0}).reached.all()


def test_dead_encoder_defeats_model_mode():
    """The paper's caveat, measured: the blackboard lies, so the model agents aim wrong."""
    assert _run("model", encoder={2: 0.0}).reached.mean() < 0.2
