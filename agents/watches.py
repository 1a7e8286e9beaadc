"""What an agent process watches besides its tick: the commands of the agents that answer before it (a
mobile arm's model-mode joint agents decide in turn: ``TurnWatch``), and whether ticks still come
(``LinkWatch``).
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Sequence
from typing import TYPE_CHECKING, NamedTuple

from arph.bus import keys
from arph.bus.messages import BaseCommand, Command
from arph.bus.node import Node

if TYPE_CHECKING:
    from arph.sim.mobile import MobileArm


def _turn(cmd: Command | BaseCommand) -> tuple[int, int]:
    """Where a command stands in the order of answers: its tick, then its round (the base answers once)."""
    return cmd.tick, getattr(cmd, "round", 0)


class CommandWatch:
    """One agent's latest command (``cmd/<name>``), waited for tick by tick (and round by round) by a
    model-mode joint agent of a mobile arm, which judges its step against what the agents that answer
    before it (the base, the joints before it; in a later round, every other joint) command this tick
    instead of guessing their motion (``Team(sequential=True)`` in the batch).  Waited for only while
    that agent keeps up: it answered the tick before, and its last command came before the wait for it
    ended (whether or not that wait was made), so a dead, frozen or slow agent costs one wait, then none
    until it is on time again.  It also keeps the agent's last few final steps (``last``)."""

    KEPT = 3  # final steps kept, one per tick

    def __init__(self, node: Node, name: str, kind: type[Command] | type[BaseCommand], wait_s: float):
        self.wait_s = wait_s
        self.cond = threading.Condition()
        self.cmd: Command | BaseCommand | None = None
        self.finals: dict[int, float] = {}  # tick -> the step of its final answer (joints)
        self.lagging = False  # the last wait timed out, and no command has come in time since
        self.asked = ((-1, 0), 0.0)  # the (tick, round) last asked for, and when its wait ended (monotonic)
        node.subscribe(keys.cmd(node.swarm, name), kind, self._put)

    def _put(self, cmd, key: str) -> None:
        with self.cond:  # the newest arrival (one publisher, in order): ticks go back when the simulator restarts
            self.cmd = cmd
            if getattr(cmd, "final", False):
                self.finals.pop(cmd.tick, None)
                self.finals[cmd.tick] = cmd.dq
                if len(self.finals) > self.KEPT:
                    del self.finals[next(iter(self.finals))]  # the oldest arrival
            want, until = self.asked
            if cmd.tick == want[0] and _turn(cmd) >= want and time.monotonic() <= until:
                self.lagging = False  # it would have been in time
            self.cond.notify_all()

    def get(self, tick: int, until: float | None = None, round: int = 0) -> Command | BaseCommand | None:
        """The newest command for ``tick``, of ``round`` or a later one, waited for until ``until``
        (monotonic; ``wait_s`` from now by default); None when none of the tick comes in time (an
        earlier round of the tick when that is all that came)."""
        until = time.monotonic() + self.wait_s if until is None else until
        want = (tick, round)
        with self.cond:
            self.asked = (want, until)
            if not self.lagging and self.cmd is not None and self.cmd.tick >= tick - 1:
                self.cond.wait_for(lambda: _turn(self.cmd) >= want, max(until - time.monotonic(), 0.0))
            cmd = self.cmd
            self.lagging = cmd is None or _turn(cmd) < want  # waited in vain: not again until it is on time
        return cmd if cmd is not None and cmd.tick == tick else None

    def last(self, tick: int) -> float:
        """The step of the agent's final answer to ``tick`` (nan: none came)."""
        with self.cond:
            return self.finals.get(tick, math.nan)


class BaseWatch(CommandWatch):
    """The base agent's command: the base answers each tick first, and the joint judges its step against
    where that command takes the platform this tick (the two carried the gripper twice when it guessed)."""

    def __init__(self, node: Node, body: MobileArm, dt: float, wait_s: float):
        self.body, self.dt = body, dt
        super().__init__(node, keys.BASE, BaseCommand, wait_s)

    def drive(self, tick: int, vw: Sequence[float], until: float | None = None) -> tuple[float, float] | None:
        """The (v, w) the platform drives during ``tick``: the base's command for it within the platform's
        limits from ``vw`` (the state's); None when it does not come in time."""
        cmd = self.get(tick, until) if len(vw) == 2 else None
        if cmd is None:
            return None
        v, w = self.body.limit(cmd.vw[0], cmd.vw[1], vw[0], vw[1], self.dt)
        return float(v), float(w)


class Shown(NamedTuple):
    """What a mobile arm's model-mode joint agent is shown of the others when it decides (nan: not known):
    the platform's (v, w) this tick, the other joints' steps this tick, and their final steps last tick."""

    base_cmd: tuple[float, float] | None
    dq_cmd: list[float]
    dq_last: list[float]


class TurnWatch:
    """What a mobile arm's model-mode joint agent is shown, within one wait for the whole tick: in the first
    round the base's command and the steps of the position joints before mine; in round r the steps of the
    joints before mine in round r and of those after mine in round r - 1 (what they answered after me)."""

    def __init__(self, node: Node, body: MobileArm, joint: int, dt: float, wait_s: float):
        self.n, self.joint, self.wait_s = body.arm.n, joint, wait_s
        self.base = BaseWatch(node, body, dt, wait_s)
        others = [j for j in body.arm.positions() if j != joint]
        self.joints = {j: CommandWatch(node, body.arm.joints[j], Command, wait_s) for j in others}
        self.until = 0.0  # the end of this tick's wait
        self.seen: Shown | None = None

    def shown(self, tick: int, vw: Sequence[float]) -> Shown:
        """The first round's view of ``tick``; the wait for the whole tick starts now."""
        self.until = time.monotonic() + self.wait_s
        base_cmd = self.base.drive(tick, vw, self.until)
        dq_last = [math.nan] * self.n
        for j, watch in self.joints.items():
            dq_last[j] = watch.last(tick - 1)
        self.seen = Shown(base_cmd, self._steps(tick, 0), dq_last)
        return self.seen

    def again(self, tick: int, round: int) -> Shown:
        """Round ``round``'s view of ``tick`` (after ``shown``), within what is left of the tick's wait."""
        return self.seen._replace(dq_cmd=self._steps(tick, round))

    def _steps(self, tick: int, round: int) -> list[float]:
        dq_cmd = [math.nan] * self.n
        for j, watch in self.joints.items():
            if j > self.joint and round == 0:
                continue  # they answer after me
            cmd = watch.get(tick, self.until, round if j < self.joint else round - 1)
            if cmd is not None:
                dq_cmd[j] = cmd.dq
        return dq_cmd


LOST_S = 1.0  # no tick for this long: the agent says it lost the simulator (the link, or the swarm, is down)


class LinkWatch:
    """Says (on stdout) when ticks stop coming and when they come back: on another host than
    the simulator, that is how the operator side reports a lost link."""

    def __init__(self, name: str):
        self.name, self.silent_from = name, None

    def check(self, now: float, last_tick_at: float) -> None:
        if self.silent_from is None and now - last_tick_at > LOST_S:
            self.silent_from = last_tick_at
            print(f"{self.name}: no tick for {LOST_S:g} s: lost the simulator (its deadman holds my joint)", flush=True)
        elif self.silent_from is not None and last_tick_at > self.silent_from:
            print(f"{self.name}: ticks back after {last_tick_at - self.silent_from:.1f} s", flush=True)
            self.silent_from = None
