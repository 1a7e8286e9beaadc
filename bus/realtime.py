"""Real-time scheduling for a loop process, opt-in: SCHED_FIFO at a given priority, as robot controllers run
their control thread (ros2_control's ``thread_priority``, cyclictest).

Under the normal scheduler a loop thread that wakes on time may still wait behind other runnable processes
for milliseconds on a busy machine; a SCHED_FIFO thread preempts them.  On Linux the policy applies to the
calling thread and to the threads it creates afterwards, so a process asks for it first, before its zenoh
session starts its runtime threads: the threads that receive and send its samples are then real-time too.

Where it is refused (no privilege, no RT budget, not Linux) the process says so in one line on stderr and
runs under the normal scheduler.  A real-time thread must never spin: every loop that asks for this blocks
each tick (a tick that did not block sleeps ``MIN_PAUSE_S``), and the kernel's RT throttling
(``sched_rt_runtime_us``) is the last guard.
"""

from __future__ import annotations

import contextlib
import gc
import os
import sys
from collections.abc import Iterator

LOWEST, HIGHEST = 1, 99  # SCHED_FIFO priorities on Linux
MIN_PAUSE_S = 2e-4  # a real-time loop that did not block in a tick sleeps this long: at most about half a core


def check_priority(priority: int, flag: str = "--rt-priority") -> int:
    """0 (off) or a SCHED_FIFO priority; anything else is refused with the valid range."""
    if (
        isinstance(priority, bool)
        or not isinstance(priority, int)
        or not (priority == 0 or LOWEST <= priority <= HIGHEST)
    ):
        raise ValueError(f"{flag} must be 0 (off) or a SCHED_FIFO priority {LOWEST}..{HIGHEST}, not {priority!r}")
    return priority


def request(priority: int, who: str) -> bool:
    """SCHED_FIFO at ``priority`` for the calling thread and the threads it starts from now on; True if granted.
    0 asks for nothing; a refusal is said on stderr and the process goes on under the normal scheduler."""
    if not check_priority(priority):
        return False
    if not hasattr(os, "sched_setscheduler"):
        print(f"{who}: real-time priority {priority} unavailable on this system: normal scheduling", file=sys.stderr)
        return False
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except OSError as exc:  # EPERM without CAP_SYS_NICE or an RT budget (containers, cgroups)
        print(f"{who}: real-time priority {priority} refused ({exc.strerror}): normal scheduling", file=sys.stderr)
        return False
    return True


@contextlib.contextmanager
def during(priority: int, who: str) -> Iterator[bool]:
    """SCHED_FIFO for the calling thread during the block and for the threads it starts meanwhile, which keep
    it; the calling thread is back to normal after.  A router's process opens its session inside, so zenoh's
    runtime threads (shared by every session of the process, started at the first open) carry the bus in real
    time while its Python loop does not; the calling thread gets back the policy it had."""
    before = (os.sched_getscheduler(0), os.sched_getparam(0)) if priority and hasattr(os, "sched_getparam") else None
    granted = request(priority, who)
    try:
        yield granted
    finally:
        if granted and before is not None:
            os.sched_setscheduler(0, *before)


def freeze_heap() -> None:
    """Take every object made so far out of the cyclic collector's reach (``gc.freeze``), as a loop starts:
    a full collection then walks only what the loop made since, not the interpreter's modules and the
    set-up.  In a process holding a big heap (a client inside a test runner) one such pass lasted longer
    than a tick, and the ticks it covered went unanswered."""
    gc.freeze()


def is_fifo(pid: int) -> bool:
    """Whether process ``pid``'s main thread runs under SCHED_FIFO (False where it cannot be read)."""
    try:
        return os.sched_getscheduler(pid) == os.SCHED_FIFO
    except (AttributeError, OSError):
        return False


def argv(priority: int) -> list[str]:
    """``--rt-priority N`` for a child process's command line (nothing when off)."""
    return ["--rt-priority", str(priority)] if priority else []
