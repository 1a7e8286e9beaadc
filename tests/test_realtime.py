"""Opt-in real-time scheduling: a bad priority is refused plainly, a refusal by the system falls back."""

from __future__ import annotations

import os

import pytest

from arph.bus import realtime
from arph.bus.process import ProcessSpec


@pytest.mark.parametrize("bad", [-1, 100, True, 1.5, "10"])
def test_a_bad_priority_is_refused_with_the_range(bad):
    with pytest.raises(ValueError, match=r"0 \(off\) or a SCHED_FIFO priority 1\.\.99"):
        realtime.check_priority(bad)


def test_zero_asks_for_nothing(monkeypatch):
    monkeypatch.setattr(os, "sched_setscheduler", lambda *a: pytest.fail("asked for RT"), raising=False)
    assert realtime.request(0, "sim") is False


def test_a_refusal_falls_back_to_normal_scheduling_with_a_line(monkeypatch, capsys):
    def refuse(pid, policy, param):
        raise PermissionError(1, "Operation not permitted")

    monkeypatch.setattr(os, "sched_setscheduler", refuse, raising=False)
    assert realtime.request(10, "simulator") is False
    assert (
        "simulator: real-time priority 10 refused (Operation not permitted): normal scheduling"
        in capsys.readouterr().err
    )


def test_no_support_falls_back(monkeypatch, capsys):
    monkeypatch.delattr(os, "sched_setscheduler", raising=False)
    assert realtime.request(10, "joint1") is False
    assert "unavailable" in capsys.readouterr().err


@pytest.mark.skipif(not hasattr(os, "sched_setscheduler"), reason="Linux scheduling calls")
def test_granted_applies_to_the_calling_thread_only():
    """Granted (as root here) or refused, the request says which, and the main thread is left as it was: on
    Linux the policy is per thread, so it is asked for on a thread of its own here."""
    import threading

    seen = {}

    def worker():
        seen["granted"] = realtime.request(1, "test")
        seen["fifo"] = os.sched_getscheduler(0) == os.SCHED_FIFO

    t = threading.Thread(target=worker)
    t.start()
    t.join()
    assert seen["granted"] == seen["fifo"]
    assert os.sched_getscheduler(0) != os.SCHED_FIFO
    assert realtime.is_fifo(os.getpid()) is False
    assert realtime.is_fifo(2**22 + 12345) is False  # no such process: False, not an error


def test_the_process_flag_parses_and_refuses():
    assert ProcessSpec.parse([]).rt_priority == 0
    assert ProcessSpec.parse(["--rt-priority", "20"]).rt_priority == 20
    for bad in ("100", "x"):
        with pytest.raises(SystemExit):
            ProcessSpec.parse(["--rt-priority", bad])


@pytest.mark.skipif(not hasattr(os, "sched_setscheduler"), reason="Linux scheduling calls")
def test_during_gives_the_thread_back_the_policy_it_had():
    """Granted or refused, after the block the thread runs as it did before it (here: the normal scheduler)."""
    import threading

    seen = {}

    def worker():
        before = os.sched_getscheduler(0)
        with realtime.during(1, "test") as granted:
            seen["inside"] = os.sched_getscheduler(0) == os.SCHED_FIFO
        seen["granted"], seen["after"], seen["before"] = granted, os.sched_getscheduler(0), before

    t = threading.Thread(target=worker)
    t.start()
    t.join()
    assert seen["inside"] == seen["granted"]
    assert seen["after"] == seen["before"]
