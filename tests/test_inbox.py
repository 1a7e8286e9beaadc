"""The simulator's lockstep hand-off: exactly one thread runs each tick."""

from __future__ import annotations

import threading
import time

from arph.bus.messages import Command
from arph.sim.clocks import STALE_TICKS
from arph.sim.inbox import Inbox


def test_the_last_awaited_answer_hands_its_caller_the_next_tick():
    inbox = Inbox(3)
    assert not inbox.expect({0, 1, 2}, 5, time.monotonic() + 60)
    assert not inbox.put(0, Command(dq=0.1, tick=5))
    assert not inbox.put(1, Command(dq=0.2, tick=4))  # an old tick's answer does not count
    assert not inbox.put(1, Command(dq=0.2, tick=5))
    assert inbox.put(2, Command(dq=0.3, tick=5))
    assert not inbox.put(2, Command(dq=0.3, tick=5))  # handed over once
    assert inbox.claim(0.0) is None  # the main thread has nothing to run
    assert inbox.take(5, 5)[0].tolist() == [0.1, 0.2, 0.3]


def test_a_joint_answering_in_rounds_has_answered_with_its_final_round_and_the_newest_is_driven():
    inbox = Inbox(2)
    assert not inbox.expect({0, 1}, 7, time.monotonic() + 60)
    assert not inbox.put(0, Command(dq=0.1, tick=7, round=0, final=False))
    assert not inbox.put(1, Command(dq=0.2, tick=7))  # a joint that answers once (a wrist, holding)
    assert inbox.take(7, 7)[0].tolist() == [0.1, 0.2]  # a deadline now would drive the first round
    assert not inbox.expect({0, 1}, 8, time.monotonic() + 60)
    assert not inbox.put(1, Command(dq=0.2, tick=8))
    assert not inbox.put(0, Command(dq=0.1, tick=8, round=0, final=False))  # not yet: a round to come
    assert inbox.put(0, Command(dq=0.15, tick=8, round=1, final=True))
    assert inbox.take(8, 8)[0].tolist() == [0.15, 0.2]


def test_a_round_that_comes_after_its_tick_was_driven_is_not_driven_again():
    """Real time: the first round of tick 3 was driven when the tick ended; its second round, late, would
    move the joint a second time for the same tick, the tick after.  A late answer to a tick not yet driven
    still is (within the stale window)."""
    inbox = Inbox(2)
    inbox.put(0, Command(dq=0.1, tick=3, round=0, final=False))
    assert inbox.take(3, 3 - STALE_TICKS)[0].tolist() == [0.1, 0.0]
    inbox.put(0, Command(dq=0.12, tick=3, round=1, final=True))  # late
    inbox.put(1, Command(dq=0.2, tick=3))  # late too, but its tick's first answer
    assert inbox.take(4, 4 - STALE_TICKS)[0].tolist() == [0.0, 0.2]


def test_an_answer_before_the_tick_is_awaited_counts_and_nobody_awaited_is_said():
    inbox = Inbox(2)
    inbox.put(0, Command(dq=0.0, tick=3))
    inbox.put(1, Command(dq=0.0, tick=3))
    assert inbox.expect({0, 1}, 3, time.monotonic() + 60)  # nobody missing: the caller runs the next tick
    assert inbox.expect(set(), 4, time.monotonic() + 60)


def test_the_main_thread_claims_a_tick_at_its_deadline_with_the_late_joints():
    inbox = Inbox(3)
    inbox.expect({0, 1, 2}, 1, time.monotonic() + 0.05)
    inbox.put(1, Command(dq=0.0, tick=1))
    start = time.monotonic()
    assert inbox.claim(5.0) == {0, 2}
    assert 0.03 < time.monotonic() - start < 4.0
    assert not inbox.put(0, Command(dq=0.0, tick=1))  # too late: the tick is the main thread's


def test_a_handed_over_or_newly_awaited_tick_wakes_the_waiting_main_thread():
    inbox = Inbox(1)
    got: list = []
    waiter = threading.Thread(target=lambda: got.append(inbox.claim(5.0)))
    waiter.start()
    time.sleep(0.05)
    inbox.expect({0}, 1, time.monotonic() + 0.05)  # the busy tick ends: the watch moves to this deadline
    waiter.join(3.0)
    assert got == [{0}]
    waiter = threading.Thread(target=lambda: got.append(inbox.claim(5.0)))
    waiter.start()
    time.sleep(0.05)
    inbox.hand_over()
    waiter.join(3.0)
    assert got == [{0}, set()]
