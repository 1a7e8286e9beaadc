"""The simulator's inbox: the latest command of each joint (and, last, of the base), written by the bus's
callbacks and taken by the tick; in lockstep it also keeps who has still to answer the tick in progress.

Lockstep: the callback that delivers the last awaited answer runs the next tick itself (one thread hop
fewer than waking the main thread, the hop a tick's latency is made of); the main thread only claims a
tick whose deadline passed, or one with nobody to wait for (``claim``).
"""

from __future__ import annotations

import threading
import time

import numpy as np

from arph.bus.messages import BaseCommand, Command

AWAITING, MAIN, BUSY = "awaiting", "main", "busy"  # lockstep: whose turn it is to run the next tick


class Inbox:
    """The latest command per joint (and, last, of the base), and in lockstep who still has to answer."""

    def __init__(self, n: int, base: bool = False):
        self.n = n
        self.lock = threading.Condition()
        self.commands: list[Command | BaseCommand | None] = [None] * (n + base)
        self.answered_at = [-1] * (n + base)  # last tick each joint (and the base) answered
        self.driven = [-1] * (n + base)  # the tick of the last command of each that was driven
        self._awaited: set[int] = set()  # expect: the joints that have not answered yet ...
        self._tick = 0  # ... the tick they are to answer ...
        self._deadline = 0.0  # ... until when
        self._turn = BUSY  # AWAITING: the last answer's callback or the deadline runs the next tick
        self._watching = False  # the main thread waits for a busy tick to end

    def put(self, j: int, cmd: Command | BaseCommand) -> bool:
        """Keep ``cmd`` (the newest is driven); True when it was the last awaited answer: the caller now runs
        the next tick.  A joint that answers in rounds has answered with its final one."""
        with self.lock:
            self.commands[j] = cmd
            if j < self.n and not cmd.final:
                return False
            self.answered_at[j] = max(self.answered_at[j], cmd.tick)
            if self._turn is AWAITING and j in self._awaited and cmd.tick >= self._tick:
                self._awaited.discard(j)
                if not self._awaited:
                    self._turn = BUSY
                    return True
            return False

    def take(self, tick: int, oldest: int) -> tuple[np.ndarray, np.ndarray | None]:
        """Joint steps, and the base's (v, w) (None: none), of the commands answering ticks in [oldest,
        tick]; a joint's is consumed, and each tick's answer is driven once: a later round of a tick already
        driven (it came after the tick ended) is not driven again the tick after.  The base's is a velocity:
        it holds until a newer one comes or it is older than ``oldest`` (the deadman), so a tick the base
        agent missed in real time keeps the platform going instead of braking it."""
        with self.lock:
            dq, vw = np.zeros(self.n), None
            for j, cmd in enumerate(self.commands):
                if j == self.n:  # the base
                    if cmd is not None and oldest <= cmd.tick <= tick:
                        self.driven[j] = max(self.driven[j], cmd.tick)
                        vw = np.array(cmd.vw)
                    elif cmd is not None and cmd.tick < oldest:
                        self.commands[j] = None
                    continue
                if cmd is not None and max(oldest, self.driven[j] + 1) <= cmd.tick <= tick:
                    self.driven[j] = cmd.tick
                    dq[j] = cmd.dq
                self.commands[j] = None
            return dq, vw

    def expect(self, joints: set[int], tick: int, deadline: float) -> bool:
        """After publishing ``tick``: await the answers of ``joints`` until ``deadline``. True when none is
        missing: the caller runs the next tick itself."""
        with self.lock:
            self._tick, self._deadline = tick, deadline
            self._awaited = {j for j in joints if self.answered_at[j] < tick}
            if self._watching:
                self.lock.notify_all()
            if not self._awaited:
                return True
            self._turn = AWAITING
            return False

    def hand_over(self) -> None:
        """A callback's tick had nobody to wait for: the main thread runs the next one (a callback must not loop)."""
        with self.lock:
            self._turn = MAIN
            self.lock.notify_all()

    def claim(self, limit: float) -> set[int] | None:
        """Main thread: wait at most ``limit`` s for a tick to run, handed over or past its deadline;
        the joints that did not answer it (None: no tick to run yet)."""
        with self.lock:
            end = time.monotonic() + limit
            while True:
                now = time.monotonic()
                if self._turn is MAIN or (self._turn is AWAITING and now >= self._deadline):
                    self._turn = BUSY
                    late, self._awaited = self._awaited, set()
                    return late
                if now >= end:
                    return None
                self._watching = self._turn is BUSY  # expect() wakes us with the tick's deadline
                self.lock.wait((min(end, self._deadline) if self._turn is AWAITING else end) - now)
                self._watching = False
