"""The one-button HMI measured: ``arph teleop`` in a pseudo-terminal drives mobile-manus's gripper around a
square in a real-time swarm by scripted key repeats, one side per arrow key, a pause after each.

Per side: the tracking error while the key repeats (the gripper against the goal in effect at its tick, from
the ``state`` samples), and the stop latency: from the last key until the gripper stays within
``STILL_M`` of where it comes to rest.  The terminal reports key releases (the kitty keyboard protocol), or,
with ``--repeats-only``, only repeats, and the stop waits for teleop's deadman.
``python -m arph.bench.drive_square [SIDE_M [SPEED_CM_S]] [--repeats-only] [--rt-priority N]``.
"""

from __future__ import annotations

import json
import sys
import threading
import time

import numpy as np

from arph.bench.launcher import LocalSwarm, wait_for
from arph.bench.terminal import DOWN, LEFT, RIGHT, UP, Terminal
from arph.bus import keys, realtime
from arph.bus.messages import DropCounter, State, decode_or_drop

STILL_M = 1e-3
PAUSE_S = 1.5  # after each side: the gripper comes to rest
SKIP_S = 0.5  # the start of a side (the goal jumps from still to its speed) is not steady tracking


SQUARE = (UP, LEFT, DOWN, RIGHT)  # one arrow key per side: world +y, -x, -y, +x


def run_square(side: float = 1.0, speed_cm_s: int = 5, rate: float = 100.0, releases: bool = True,
               rt_priority: int = 0) -> dict:  # fmt: skip
    """Drive the square's sides (``side`` metres each) and measure each as the module says."""
    samples: list[tuple[float, np.ndarray, np.ndarray]] = []
    lock, drops = threading.Lock(), DropCounter()

    def on_state(sample) -> None:
        m = decode_or_drop(State, sample.payload.to_bytes(), drops)
        if m is not None and len(m.goal) == 3:
            with lock:
                samples.append((time.monotonic(), np.array(m.ee), np.array(m.goal)))

    with LocalSwarm("--arm", "mobile-manus", "--rate", f"{rate:g}", *realtime.argv(rt_priority)) as swarm:
        sub = swarm.client().session.declare_subscriber(keys.state(swarm.name), on_state)
        term = Terminal("teleop", "--connect", swarm.endpoint, "--swarm", swarm.name, "--speed", str(speed_cm_s),
                        kitty=releases)  # fmt: skip
        try:
            wait_for(lambda: "gripper" in term.text(), 30, "teleop drawn")
            time.sleep(PAUSE_S)
            driven = []
            for key in SQUARE:
                began = time.monotonic()
                last = term.hold(key, side / (speed_cm_s / 100))
                time.sleep(PAUSE_S)
                driven.append((began, last))
        finally:
            term.close()
            sub.undeclare()
    with lock:
        rows = list(samples)
    t = np.array([r[0] for r in rows])
    ee, goal = np.array([r[1] for r in rows]), np.array([r[2] for r in rows])
    error = np.linalg.norm(ee - goal, axis=1)
    out = []
    for began, last in driven:
        moving = (t >= began + SKIP_S) & (t <= last)
        after = np.flatnonzero((t > last) & (t <= last + PAUSE_S))
        rest = ee[after[-1]]
        away = after[np.linalg.norm(ee[after] - rest, axis=1) > STILL_M]
        still_at = t[away[-1] + 1] if len(away) else t[after[0]]
        out.append({"rms_mm": float(np.sqrt(np.mean(error[moving] ** 2)) * 1e3), "max_mm": float(error[moving].max() * 1e3),
                    "samples": int(moving.sum()), "stop_latency_ms": float((still_at - last) * 1e3),
                    "moved_m": float(np.linalg.norm(ee[after[-1]] - ee[np.flatnonzero(t >= began)[0]]))})  # fmt: skip
    everything = np.concatenate([error[(t >= b + SKIP_S) & (t <= e)] for b, e in driven])
    return {"side_m": side, "speed_cm_s": speed_cm_s, "rate_hz": rate, "key_releases": releases, "sides": out,
            "rms_mm": float(np.sqrt(np.mean(everything**2)) * 1e3), "max_mm": float(everything.max() * 1e3)}  # fmt: skip


if __name__ == "__main__":
    argv = sys.argv[1:]
    rt = int(argv.pop(argv.index("--rt-priority") + 1)) if "--rt-priority" in argv else 0
    args = [float(a) for a in argv if not a.startswith("--")]
    print(json.dumps(run_square(*(args[:1] or [1.0]), *(int(a) for a in args[1:2]),
                                releases="--repeats-only" not in argv, rt_priority=rt), indent=1))  # fmt: skip
