"""Agent process states and the supervisor's decisions about them: pure, the clock passed in.

``Watch`` is one supervised process (an agent or the simulator).  The supervisor feeds
it what it saw (the process exited, a heartbeat arrived, the operator froze it) and
asks ``due(now)`` what to do; nothing here touches a process, so histories are tested
with a fake clock (``tests/test_lifecycle.py``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import StrEnum


class State(StrEnum):
    STARTING = "starting"  # spawned, no heartbeat yet
    RUNNING = "running"
    FROZEN = "frozen"  # stopped (SIGSTOP): alive but silent
    HUNG = "hung"  # alive, not stopped, but its heartbeat stopped
    DEAD = "dead"  # exited; a restart may be scheduled
    RESTARTING = "restarting"  # a restart is scheduled (backoff)
    GAVE_UP = "gave-up"  # crashed too often: not restarted again
    EXTERNAL = "external"  # joined on its own (another host): seen, not managed


# What each state may become; anything else is a bug in the supervisor.
ALLOWED = {
    State.STARTING: {State.RUNNING, State.DEAD, State.RESTARTING, State.GAVE_UP, State.FROZEN, State.HUNG},
    State.RUNNING: {State.FROZEN, State.HUNG, State.DEAD, State.RESTARTING, State.GAVE_UP},
    State.FROZEN: {State.RUNNING, State.DEAD, State.RESTARTING, State.GAVE_UP, State.HUNG},
    State.HUNG: {State.RUNNING, State.DEAD, State.RESTARTING, State.GAVE_UP, State.FROZEN},
    State.DEAD: {State.RESTARTING, State.GAVE_UP, State.STARTING, State.EXTERNAL},
    State.RESTARTING: {State.STARTING, State.GAVE_UP},
    State.GAVE_UP: {State.STARTING, State.RESTARTING},
    State.EXTERNAL: {State.EXTERNAL, State.DEAD},
}


@dataclass(frozen=True)
class RestartPolicy:
    """When to restart a process that ended: ``always`` | ``on-failure`` | ``never``; exponential
    backoff from ``backoff_s`` up to ``backoff_max_s``; at most ``max_restarts`` within ``window_s``."""

    restart: str = "always"
    backoff_s: float = 0.05
    backoff_max_s: float = 5.0
    max_restarts: int = 5
    window_s: float = 30.0
    heartbeat_s: float = 0.5  # silent this long while alive: frozen or hung
    hang_restart_s: float = 2.0  # hung this long (not frozen by the operator): kill and restart
    startup_s: float = 5.0  # a process that ends sooner after its start died of its start (of what it resumed)
    first_heartbeat_s: float = 20.0  # a starting process (importing, connecting) is not hung before this


@dataclass
class Watch:
    name: str
    policy: RestartPolicy = field(default_factory=RestartPolicy)
    state: State = State.STARTING
    restarts: int = 0
    started_at: float = 0.0
    last_heartbeat: float | None = None
    restart_at: float | None = None
    silent_since: float | None = None
    frozen_by_operator: bool = False
    history: list[float] = field(default_factory=list)  # restart times after failures, for the crash-loop cap
    events: list[tuple[float, str]] = field(default_factory=list)  # (time, "state") transitions
    died_young: bool = False  # the last exit came within its start-up (before a heartbeat, or startup_s)
    _counts: bool = True  # the restart due counts toward the cap (not after an operator's kill)

    def _go(self, state: State, now: float) -> None:
        if state is self.state:
            return
        if state not in ALLOWED[self.state]:
            raise AssertionError(f"{self.name}: {self.state.value} -> {state.value} is not allowed")
        self.state = state
        self.events.append((now, state.value))
        del self.events[:-50]

    def started(self, now: float) -> None:
        self._go(State.STARTING, now)
        self.started_at = now
        self.last_heartbeat = None
        self.silent_since = None
        self.frozen_by_operator = False
        self.restart_at = None

    def heartbeat(self, now: float) -> None:
        self.last_heartbeat = now
        self.silent_since = None
        if self.state in (State.STARTING, State.HUNG, State.FROZEN) and not self.frozen_by_operator:
            self._go(State.RUNNING, now)

    def frozen(self, now: float) -> None:
        """The operator stopped it (SIGSTOP)."""
        self.frozen_by_operator = True
        self._go(State.FROZEN, now)

    def thawed(self, now: float) -> None:
        self.frozen_by_operator = False
        self.last_heartbeat = now  # give it a heartbeat period to speak again
        self._go(State.RUNNING, now)

    def joined(self, now: float) -> None:
        """An agent this supervisor did not start is on the bus (``arph agent`` on another host)."""
        self.last_heartbeat = now
        self._go(State.EXTERNAL, now)

    def left(self, now: float) -> None:
        """That external agent's liveliness token is gone: it stopped, or its link did."""
        if self.state is State.EXTERNAL:
            self._go(State.DEAD, now)

    def exited(self, now: float, code: int | None, by_operator: bool = False) -> None:
        """The process ended (code None: killed by a signal).  ``by_operator``: ended to be started afresh
        (``arph restart``), not a failure: restarted at once, not counted toward the crash-loop cap (a
        kill, ``arph kill``, stands for a crash and counts)."""
        if self.state in (State.DEAD, State.RESTARTING, State.GAVE_UP):
            return
        self.died_young = self.last_heartbeat is None or now - self.started_at < self.policy.startup_s
        self._go(State.DEAD, now)
        failed = code != 0
        if not by_operator and (self.policy.restart == "never" or (self.policy.restart == "on-failure" and not failed)):
            return
        self.history = [t for t in self.history if now - t < self.policy.window_s]
        self._counts = not by_operator
        if self._counts and len(self.history) >= self.policy.max_restarts:
            self._go(State.GAVE_UP, now)
            return
        # Quick first restart; back off only while it keeps dying young.
        young = now - self.started_at < self.policy.window_s
        delay = self.policy.backoff_s * (2 ** len(self.history) if young and self._counts else 1)
        self.restart_at = now + min(delay, self.policy.backoff_max_s)
        self._go(State.RESTARTING, now)

    def revive(self, now: float) -> None:
        """The operator asks for a process that gave up (or ended for good) back: restart it now, the
        crash-loop count started afresh."""
        if self.state not in (State.GAVE_UP, State.DEAD):
            raise ValueError(f"{self.name} is {self.state.value}, not ended")
        self.history, self._counts, self.died_young = [], False, False
        self.restart_at = now
        self._go(State.RESTARTING, now)

    def silent(self, now: float) -> bool:
        """Alive and without a heartbeat for ``heartbeat_s``: the only case in which ``due`` asks whether the OS
        reports the process stopped (a question that reads /proc, so the caller asks it only then)."""
        if self.state not in (State.RUNNING, State.HUNG, State.FROZEN, State.STARTING):
            return False
        last = self.last_heartbeat if self.last_heartbeat is not None else self.started_at
        return now - last >= self.policy.heartbeat_s

    def due(self, now: float, stopped: bool = False) -> str | None:
        """What to do now: ``"start"`` (restart time reached), ``"kill"`` (hung too long), or None.
        ``stopped`` says whether the OS reports the process as stopped (SIGSTOP by anyone)."""
        if self.state is State.RESTARTING and self.restart_at is not None and now >= self.restart_at:
            if self._counts:
                self.history.append(now)
            self._counts = True
            self.restarts += 1
            return "start"
        if self.state in (State.RUNNING, State.HUNG, State.FROZEN, State.STARTING):
            last = self.last_heartbeat if self.last_heartbeat is not None else self.started_at
            if now - last < self.policy.heartbeat_s:
                return None
            if self.silent_since is None:
                self.silent_since = now
            if stopped or self.frozen_by_operator:
                self._go(State.FROZEN, now)
                return None
            if self.state is State.STARTING and now - self.started_at < self.policy.first_heartbeat_s:
                return None  # still importing and connecting: many at once on a loaded machine take long
            self._go(State.HUNG, now)
            if now - self.silent_since >= self.policy.hang_restart_s:
                return "kill"
        return None
