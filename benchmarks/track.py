"""The paper's straight-line task (its Table 1 and section 4.2) for the mobile MANUS.

400 steps of 60 ms; the target starts at the gripper and moves (0.42, 0.12, 0) cm per
step in the paper's frame (x along the floor, y up, z across).  Our world frame has
z up, so the paper's (x, y, z) is our (x, z, -y): the target moves 4.2 mm right and
1.2 mm up per step, i.e. perpendicular to the platform's initial heading (+y).

Initial conditions mapped onto our conventions (see sim/models/manus.toml):
platform at the paper's (0, 0, 15) cm = our (0, -0.15) m, heading +y; MANUS joint1
270 deg = our 0 (arm plane facing the platform's front); joint2 120 deg = our 120
(upper arm raised 120 deg from the forward horizontal); joint3 -125 deg = our -125
(relative to the upper arm); wrist at 0.  Our mount puts the gripper where the paper
says: 18 cm right of, 35 cm ahead of and 79 cm above the platform's reference point.
A broken joint is at its angle from t = 0 (the start pose uses it).
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from arph.agents.base import BaseAgent, BaseParams
from arph.agents.mim import MimController, MimParams
from arph.agents.msma import MsmaParams
from arph.agents.policy import Observation
from arph.agents.team import msma_team
from arph.sim.joints import advance
from arph.sim.mobile import MobileArm

STEPS = 400
DT = 0.06
SHIFT = np.array([0.0042, 0.0, 0.0012])  # m per step, our frame
START_Q_DEG = (0.0, 120.0, -125.0, 0.0, 0.0, 0.0)
START_BASE = (0.0, -0.15, np.pi / 2)
SCENARIOS = ("paper",)


@dataclass
class TrackResult:
    t: np.ndarray  # (S,)
    ee: np.ndarray  # (S, 3)
    target: np.ndarray  # (S, 3)
    base: np.ndarray  # (S, 3)
    q: np.ndarray  # (S, n)
    v: np.ndarray  # (S,) forward speed commanded

    def summary(self) -> dict:
        err = np.linalg.norm(self.ee - self.target, axis=1)
        moved = np.diff(self.base[:, :2], axis=0)
        heading = np.stack([np.cos(self.base[:-1, 2]), np.sin(self.base[:-1, 2])], axis=1)
        along = np.einsum("ij,ij->i", moved, heading)
        return {
            "max_error_m": float(err.max()),
            "rms_error_m": float(np.sqrt(np.mean(err**2))),
            "base_backward_m": float(abs(along[along < 0].sum())),
            "base_forward_m": float(along[along > 0].sum()),
            "final_alignment_deg": float(np.degrees(abs(self.q[-1, 0]))),
            "j23_deg_final": float(np.degrees(abs(self.q[-1, 2]))),
            "j23_deg_min": float(np.degrees(np.abs(self.q[:, 2]).min())),
        }

    def after(self, t: float) -> TrackResult:
        """The samples after time ``t``."""
        keep = self.t > t
        return TrackResult(*(getattr(self, f.name)[keep] for f in fields(self)))

    def samples(self) -> list[dict]:
        return [
            {"t": float(t), "ee": e.tolist(), "target": g.tolist(), "base": b.tolist(), "q": q.tolist()}
            for t, e, g, b, q in zip(self.t, self.ee, self.target, self.base, self.q, strict=True)
        ]


def start(body: MobileArm, locked: dict[int, float], q_deg=START_Q_DEG) -> tuple[np.ndarray, np.ndarray]:
    q = np.radians(q_deg)
    for j, angle in locked.items():
        q[j] = angle
    return body.arm.clip(q), np.array(START_BASE)


def run_track(
    body: MobileArm, method: str = "msma", locked: dict[int, float] | None = None, mode: str = "model",
    steps: int = STEPS, dt: float = DT, seed: int = 0, shift: np.ndarray = SHIFT, mim: MimParams | None = None,
    base_params: BaseParams | None = None, start_q_deg: tuple[float, ...] = START_Q_DEG,
) -> TrackResult:  # fmt: skip
    locked = locked or {}
    q, base = start(body, locked, start_q_deg)
    lock_mask = np.array([j in locked for j in range(body.arm.n)])
    origin = body.fk(q, base)
    # MSMA's agents are shown the line's first point, the gripper, a tick before step 1 (nothing to do
    # then), so from step 1 on they have seen the target move, as the swarm's follow goals show it
    # (cli/track_swarm.py); MIM is told the target's velocity.
    lead = int(method == "msma")
    targets = [origin + k * np.asarray(shift) for k in range(1 - lead, steps + 1)]
    if method == "msma":
        act = _msma(body, mode, dt, seed, base_params)
    elif method == "mim":
        central = MimController(body, dt, mim or MimParams())

        def act(i, q, base, target, vw):
            return central.act(q, base, target, np.asarray(shift) / dt)

    else:
        raise ValueError(f"unknown method {method!r}; valid: msma, mim")
    return _close_loop(body, q, base, targets, act, dt, lock_mask, q.copy(), first=1 - lead).after(0)


def run_goal(body: MobileArm, goal, ticks: int = 3000, dt: float = 0.01, seed: int = 0, held: int = 0,
             tolerance: float = 1e-3, start: tuple | None = None) -> TrackResult:  # fmt: skip
    """A goal that stands still, from ``start`` (q, base; default the body's home), with the MSMA team and the
    base agent as the swarm runs them (one tick = ``dt``): near goals are the arm's, far ones the base brings
    within reach.  With ``held``, it ends once the gripper has stayed within ``tolerance`` of the goal that many
    ticks."""
    q, base = body.home() if start is None else (np.asarray(start[0], dtype=float), np.asarray(start[1], dtype=float))
    targets = [np.asarray(goal, dtype=float)] * ticks
    return _close_loop(body, q, base, targets, _msma(body, "model", dt, seed), dt, held=held, tolerance=tolerance)


def run_path(
    body: MobileArm, targets, dt: float = 0.01, seed: int = 0, base_params: BaseParams | None = None
) -> TrackResult:
    """A goal along ``targets``, one point a tick (a ``follow`` goal, as ``arph teleop`` drives it), from the body's
    home, with the MSMA team and the base agent as the swarm runs them."""
    q, base = body.home()
    return _close_loop(body, q, base, list(targets), _msma(body, "model", dt, seed, base_params), dt)


def _msma(body: MobileArm, mode: str, dt: float, seed: int, base_params: BaseParams | None = None):
    """The MSMA team and the base agent as one step function: (tick, q, base, target, the platform's (v, w)
    now) -> (v, w, dq).  The base agent answers first and the joint agents are shown what its command
    drives this tick, then decide in turn, each shown the steps of the joints before it, and go round
    again, each shown the others' newer steps (``team.ROUNDS``), as in the swarm, where they read them off
    ``cmd/base`` and ``cmd/<joint>`` (``agents/host.py``)."""
    team = msma_team(body.arm, mode, dt, MsmaParams(seed=seed), body=body)
    team.reset(1)
    base_agent = BaseAgent(body, dt, base_params or BaseParams())
    base_agent.reset(1)

    def act(i: int, q: np.ndarray, base: np.ndarray, target: np.ndarray, vw: np.ndarray):
        obs = Observation(
            goal=target[None], episode=np.zeros(1, int), tick=np.array([i]),
            ee=body.fk(q, base)[None], q=q[None], base=base[None], vw=np.asarray(vw, dtype=float)[None],
        )  # fmt: skip
        v, w = base_agent.act(obs)[0]
        obs.base_cmd = np.array([body.limit(v, w, *vw, dt)], dtype=float)
        dq = team.act(obs)[0]
        return v, w, dq

    return act


def _close_loop(body, q, base, targets, act, dt: float, lock_mask=None, lock_at=None, first: int = 1, held: int = 0,
                tolerance: float = 1e-3) -> TrackResult:  # fmt: skip
    """Tick i = 0, 1, ... (step i + ``first``): the controller's (v, w, dq) for ``targets[i]``, the platform
    under its limits, the joints under theirs (and their locks); one sample after each step."""
    arm = body.arm
    v_prev = w_prev = 0.0
    rows = {k: [] for k in ("t", "ee", "target", "base", "q", "v")}
    within = 0  # ticks in a row the gripper has been on the target
    for i, target in enumerate(targets):
        v, w, dq = act(i, q, base, target, np.array([v_prev, w_prev]))
        v, w = body.limit(v, w, v_prev, w_prev, dt)
        q = advance(arm, q, dq, dt, lock_mask, lock_at)
        base = body.drive(base, np.float64(v), np.float64(w), dt)
        v_prev, w_prev = v, w
        for key, val in zip(rows, ((i + first) * dt, body.fk(q, base), target, base, q, v), strict=True):
            rows[key].append(np.array(val, dtype=float))
        within = within + 1 if np.linalg.norm(rows["ee"][-1] - target) < tolerance else 0
        if held and within >= held:
            break
    return TrackResult(*(np.array(rows[key]) for key in rows))
