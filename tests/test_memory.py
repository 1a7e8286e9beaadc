"""bus/memory.py: a session opened through arph caps glibc's arenas for zenoh's threads."""

import re
import subprocess
import sys

import pytest

from arph.bus import memory

pytestmark = pytest.mark.skipif(memory._LIBC is None, reason="glibc only (mallopt, malloc_info)")

ARENA_COUNT = r"""
import ctypes, re, sys, tempfile
import zenoh
from arph.bus.session import config, free_port, open_session

def arenas():
    libc = ctypes.CDLL("libc.so.6")
    libc.fopen.restype = ctypes.c_void_p
    with tempfile.NamedTemporaryFile("r") as out:
        fp = ctypes.c_void_p(libc.fopen(out.name.encode(), b"w"))
        libc.malloc_info(0, fp)
        libc.fclose(fp)
        return len(re.findall("<heap nr=", out.read()))

through_arph = sys.argv[1] == "arph"
conf = config("router", listen=[f"tcp/127.0.0.1:{free_port()}"])
session = open_session(conf) if through_arph else zenoh.open(conf)
subs = [session.declare_subscriber(f"t/{i}", lambda s: None) for i in range(20)]
for i in range(3000):
    session.put(f"t/{i % 20}", bytes(i % 700))
print(arenas())
session.close()
"""


def _arenas(how: str) -> int:
    out = subprocess.run([sys.executable, "-c", ARENA_COUNT, how], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    return int(re.findall(r"^\d+$", out.stdout, re.M)[-1])


def test_arph_sessions_cap_the_arenas_zenoh_would_multiply():
    assert _arenas("arph") <= memory.ARENAS
    assert _arenas("bare") > memory.ARENAS  # the premise: zenoh's threads alone take more


def test_trimmer_waits_its_period():
    trim = memory.Trimmer(period=10.0)
    start = trim._last
    trim(start + 1.0)
    assert trim._last == start
    trim(start + 10.0)
    assert trim._last == start + 10.0
