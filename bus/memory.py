"""Native-memory hygiene for long-lived processes.

zenoh's runtime threads allocate through glibc, which gives each thread its own arena (up to
8 per core) and keeps the pages freed in it.  A router that serves sessions coming and going
for hours (the supervisor, ``arph router``) therefore grew under a chaos soak: +1.9 MB in the
last 2 of 3 minutes.  Two arenas and a periodic ``malloc_trim`` kept it flat (+/-0.3 MB over
the same run, seed 42; README "Memory").  Elsewhere than glibc both calls do nothing.
"""

from __future__ import annotations

import ctypes
import time

M_ARENA_MAX = -8  # glibc's mallopt parameter
ARENAS = 2
TRIM_PERIOD_S = 5.0


def _glibc() -> ctypes.CDLL | None:
    """The C library this process runs on (the symbols it already has: ``ctypes.util.find_library`` would load
    subprocess, tempfile and shutil into every arph process to look for it)."""
    try:
        libc = ctypes.CDLL(None)
    except OSError:
        return None
    return libc if libc is not None and hasattr(libc, "gnu_get_libc_version") else None


_LIBC = _glibc()


def limit_arenas(arenas: int = ARENAS) -> None:
    """Cap glibc's malloc arenas; effective for arenas created after the call (zenoh's threads,
    started when the session opens)."""
    if _LIBC is not None:
        _LIBC.mallopt(M_ARENA_MAX, arenas)


class Trimmer:
    """Give freed heap pages back to the system every ``period`` seconds (call it from a loop)."""

    def __init__(self, period: float = TRIM_PERIOD_S):
        self.period = period
        self._last = time.monotonic()

    def __call__(self, now: float | None = None) -> None:
        now = time.monotonic() if now is None else now
        if _LIBC is not None and now - self._last >= self.period:
            self._last = now
            _LIBC.malloc_trim(0)
