"""The supervisor's decisions as pure histories with a fake clock: no processes."""

import pytest

from arph.agents.lifecycle import RestartPolicy, State, Watch


def running(now=0.0, **policy) -> Watch:
    w = Watch("joint1", RestartPolicy(**policy))
    w.started(now)
    w.heartbeat(now + 0.3)
    assert w.state is State.RUNNING
    return w


def test_killed_agent_restarts_quickly():
    w = running()
    w.exited(10.0, None)
    assert w.state is State.RESTARTING
    assert w.due(10.01) is None
    assert w.due(10.06) == "start" and w.restarts == 1
    w.started(10.06)
    w.heartbeat(10.4)
    assert w.state is State.RUNNING


def test_crash_loop_backs_off_then_gives_up():
    w = running(max_restarts=3, window_s=30)
    now, delays = 1.0, []
    while w.state is not State.GAVE_UP:
        w.exited(now, 1)
        if w.state is State.GAVE_UP:
            break
        start = now
        while w.due(now) != "start":
            now += 0.01
        delays.append(round(now - start, 2))
        w.started(now)
        now += 0.1  # dies young
    assert delays == sorted(delays) and delays[-1] > delays[0]  # exponential backoff
    assert w.restarts == 3
    assert w.due(now + 100) is None  # never again


def test_restart_policies():
    never = running(restart="never")
    never.exited(1.0, None)
    assert never.state is State.DEAD and never.due(100) is None
    on_failure = running(restart="on-failure")
    on_failure.exited(1.0, 0)
    assert on_failure.state is State.DEAD
    on_failure2 = running(restart="on-failure")
    on_failure2.exited(1.0, 3)
    assert on_failure2.state is State.RESTARTING


def test_silent_and_stopped_is_frozen_within_the_heartbeat_timeout():
    w = running(heartbeat_s=0.5)
    assert w.due(0.5, stopped=True) is None and w.state is State.RUNNING
    assert w.due(0.81, stopped=True) is None and w.state is State.FROZEN
    w.heartbeat(2.0)  # continued by someone: speaks again
    assert w.state is State.RUNNING


def test_silent_but_not_stopped_is_hung_then_killed():
    w = running(heartbeat_s=0.5, hang_restart_s=2.0)
    assert w.due(1.0) is None and w.state is State.HUNG
    assert w.due(2.5) is None
    assert w.due(3.01) == "kill"
    w.exited(3.05, None)
    assert w.state is State.RESTARTING


def test_operator_freeze_and_thaw():
    w = running()
    w.frozen(1.0)
    assert w.state is State.FROZEN
    w.heartbeat(1.1)  # a heartbeat in flight does not undo the operator's freeze
    assert w.state is State.FROZEN
    assert w.due(5.0) is None and w.state is State.FROZEN  # not hung: never killed while frozen on purpose
    w.thawed(6.0)
    assert w.state is State.RUNNING


def test_slow_start_is_not_hung():
    w = Watch("joint1")
    w.started(0.0)
    assert w.due(3.0) is None and w.state is State.STARTING


def test_illegal_transition_is_a_bug():
    w = Watch("joint1")
    with pytest.raises(AssertionError):
        w._go(State.EXTERNAL, 0.0)


def test_external_agent_joins_leaves_and_rejoins_without_restarts():
    w = Watch("joint5", state=State.DEAD)
    w.joined(1.0)
    assert w.state is State.EXTERNAL and w.last_heartbeat == 1.0
    assert w.due(100.0) is None  # never restarted, never called hung: not ours to manage
    w.left(101.0)
    assert w.state is State.DEAD and w.due(200.0) is None and w.restarts == 0
    w.joined(201.0)
    assert w.state is State.EXTERNAL
    assert [e for _, e in w.events] == ["external", "dead", "external"]


def test_an_exit_within_the_start_up_is_young_and_an_operator_restart_does_not_count():
    w = running(max_restarts=2, startup_s=5.0)
    w.exited(3.0, 1)  # 3 s after its start: it may have died of what it resumed
    assert w.died_young and w.state is State.RESTARTING
    assert w.due(10.0) == "start"
    w.started(10.0)
    w.heartbeat(10.2)
    w.exited(20.0, None, by_operator=True)  # `arph restart`: not a failure
    assert not w.died_young and w.state is State.RESTARTING and w.restart_at == pytest.approx(20.05)
    assert w.due(20.1) == "start" and len(w.history) == 1


def test_a_process_that_gave_up_is_revived_with_its_count_started_afresh():
    w = running(max_restarts=1)
    w.exited(1.0, 1)
    w.due(2.0)
    w.started(2.0)
    w.exited(2.5, 1)
    assert w.state is State.GAVE_UP
    w.revive(3.0)
    assert w.state is State.RESTARTING and w.due(3.0) == "start" and w.history == []
    with pytest.raises(ValueError, match="not ended"):
        running().revive(1.0)
