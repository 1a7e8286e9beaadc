"""The simulator's two clocks: what decides when tick k+1 starts.

``RealTime``: a tick every period whoever answered (the latest unconsumed command of a joint wins, the
base's latest (v, w) holds; one answering a tick more than ``STALE_TICKS`` old is no motion: the deadman).  ``Lockstep``: tick k+1 once
every live agent answered k, or after the deadline; an agent that missed a deadline is not waited for
again until it answers, so a dead or frozen agent costs one deadline, not a stall.  The callback that
delivers the last awaited answer runs the next tick (``answered``); the main thread watches the deadline.

Under ``--rt-priority`` a tick that did not block (an overrun, or nobody to wait for) still sleeps
``realtime.MIN_PAUSE_S``: a real-time loop must never spin.
"""

from __future__ import annotations

import threading
import time
from typing import Protocol

from arph.bus import realtime
from arph.sim.inbox import Inbox

STALE_TICKS = 3  # real time: a command answering a tick older than this is ignored (deadman)
LOCKSTEP_WATCH_S = 0.1  # lockstep: how often the main thread looks up from the deadline watch (to stop)


class Ticking(Protocol):
    """What a clock drives (``sim.simulator.Simulator``)."""

    inbox: Inbox
    stop: threading.Event
    tick: int

    def publish(self) -> int: ...

    def step(self, tick: int, oldest: int) -> None: ...

    def live(self, tick: int) -> set[int]: ...

    def recovered(self, tick: int) -> set[int]: ...


SLEEP_S = 0.05  # real time: a pause up to this long is a plain sleep, a longer one a wait that a stop ends


def rest(stop: threading.Event, pause: float) -> None:
    """Pause between two ticks.  ``Event.wait`` with a timeout builds a lock and a condition each call, about
    as much CPU as a tick's own publish at 100 Hz; a plain sleep costs a system call.  A stop is then seen at
    the next tick, at most SLEEP_S late."""
    if pause <= SLEEP_S:
        time.sleep(pause)
    else:
        stop.wait(pause)


class RealTime:
    def __init__(self, sim: Ticking, dt: float, rt: bool):
        self.sim, self.dt, self.rt = sim, dt, rt

    def run(self) -> None:
        sim = self.sim
        period_start = time.monotonic()
        while not sim.stop.is_set():
            k = sim.publish()
            period_start += self.dt
            pause = period_start - time.monotonic()
            if pause > 0:
                rest(sim.stop, pause)
            else:
                period_start = time.monotonic()  # overrun: do not try to catch up
                if self.rt:
                    time.sleep(realtime.MIN_PAUSE_S)
            sim.step(k, k - STALE_TICKS)


class Lockstep:
    def __init__(self, sim: Ticking, deadline: float, rt: bool):
        self.sim, self.deadline, self.rt = sim, deadline, rt
        self.waited: set[int] | None = None  # who we still wait for (None: everyone, before the first tick)
        self.lock = threading.Lock()  # one tick at a time, whichever thread runs it
        self.failed: list[Exception] = []  # an error in a tick a command callback ran

    def answered(self) -> None:
        """The last awaited answer came (from a bus callback): run the next tick on this thread."""
        try:
            idle = self._next(set())
        except Exception as exc:  # raised in the main thread, as a tick's error is
            self.failed.append(exc)
            idle = True
        if idle:
            self.sim.inbox.hand_over()

    def run(self) -> None:
        sim = self.sim
        with self.lock:
            mine = self._publish_and_expect()
        while not sim.stop.is_set() and not self.failed:
            if mine:  # nobody to wait for: a real-time loop must still block
                if self.rt:
                    time.sleep(realtime.MIN_PAUSE_S)
                mine = self._next(set())
            elif (late := sim.inbox.claim(LOCKSTEP_WATCH_S)) is not None and not self.failed:
                mine = self._next(late)
        with self.lock:  # a callback's tick in progress ends before the session closes
            pass
        if self.failed:  # no tick after the one that failed
            raise self.failed[0]

    def _publish_and_expect(self) -> bool:
        """Publish the tick and await its answers; True when there is nobody to wait for."""
        k = self.sim.publish()
        live = self.sim.live(k)
        if self.waited is None:
            self.waited = set(range(len(self.sim.inbox.answered_at)))
        return self.sim.inbox.expect(live & self.waited, k, time.monotonic() + self.deadline)

    def _next(self, late: set[int]) -> bool:
        """Apply the answers to the tick (``late``: who missed it), publish the next one and await its answers;
        True when there is nobody to wait for."""
        sim = self.sim
        with self.lock:
            if sim.stop.is_set():  # closing: the publishers may be gone
                return False
            k = sim.tick
            # Wait again for an agent as soon as it answers the tick before: a late agent is always one
            # tick behind when it recovers, and would never catch up otherwise.
            self.waited = (self.waited - late) | sim.recovered(k)
            sim.step(k, k)
            return self._publish_and_expect()
