"""What a swarm process is started with, typed: one definition each, shared by whoever starts it (the
supervisor, ``arph agent``) and by the process that reads it (its ``main``), so argv is written and read
in one place and the tick period is derived once (``Clock.dt``).

The password never travels in argv: a process reads it from ``$ARPH_PASSWORD`` (``security``).
"""

from __future__ import annotations

import argparse
import os
from dataclasses import dataclass, field, fields
from typing import Any

from arph.bus import access, realtime
from arph.bus.access import PASSWORD_ENV, USER_ENV, credentials
from arph.bus.limits import GOAL_BOUND_M


@dataclass(frozen=True)
class Clock:
    """Real time at ``rate`` Hz, or lockstep (a tick when every live agent answered, or ``deadline`` s); either
    way a tick stands for 1/``rate`` s of the world's time."""

    rate: float = 100.0
    lockstep: bool = False
    deadline: float = 0.05

    @property
    def dt(self) -> float:
        """The simulated time of one tick (s)."""
        return 1.0 / self.rate


@dataclass(frozen=True)
class ProcessSpec:
    """What every swarm process takes: where the bus is, which swarm and robot, its clock, its priority."""

    swarm: str = "default"
    connect: tuple[str, ...] = ()
    arm: str = "planar5"
    clock: Clock = field(default_factory=Clock)
    seed: int = 0
    rt_priority: int = 0
    user: str | None = None
    tls_ca: str | None = None
    scene: str = ""  # the room (a built-in scene's name or a scene file; empty: the empty room)

    def argv(self) -> list[str]:
        """This spec as the flags its process's ``main`` reads."""
        out = [*self._lead(), "--swarm", self.swarm, "--arm", self.arm, "--seed", str(self.seed)]
        for endpoint in self.connect:
            out += ["--connect", endpoint]
        c = self.clock
        out += ["--rate", repr(c.rate)] + (["--lockstep", "--deadline", repr(c.deadline)] if c.lockstep else [])
        out += realtime.argv(self.rt_priority)
        if self.user:
            out += ["--user", self.user]
        if self.tls_ca:
            out += ["--tls-ca", self.tls_ca]
        if self.scene:
            out += ["--scene", self.scene]
        return out + self._own_argv()

    def _lead(self) -> list[str]:
        return []

    def _own_argv(self) -> list[str]:
        return []

    def security(self) -> dict[str, Any]:
        """``Node``/``session.config`` arguments: the user's credentials (password from the environment), TLS."""
        out = credentials(self.user, os.environ.get(PASSWORD_ENV)) if self.user else {}
        if self.tls_ca:
            out["tls_ca"] = self.tls_ca
        return out

    @classmethod
    def parse(cls, argv: list[str] | None = None, description: str = "") -> ProcessSpec:
        """The spec of the flags in ``argv`` (argparse's one-line error and exit 2 on a bad one)."""
        p = argparse.ArgumentParser(prog=f"arph-{cls.__name__.removesuffix('Spec').lower()}", description=description)
        p.add_argument("--swarm", default="default")
        p.add_argument("--connect", action="append", default=[])
        p.add_argument("--arm", default="planar5")
        p.add_argument("--rate", type=float, default=100.0)
        p.add_argument("--lockstep", action="store_true")
        p.add_argument("--deadline", type=float, default=0.05, help="lockstep: seconds to wait for a late agent")
        p.add_argument("--seed", type=int, default=0)
        p.add_argument("--rt-priority", type=int, default=0, help="SCHED_FIFO priority (0: normal scheduling)")
        p.add_argument("--user", default=os.environ.get(USER_ENV), help=f"bus user; its password is ${PASSWORD_ENV}")
        p.add_argument("--tls-ca", default=None, help="CA certificate that signs the router's TLS certificate")
        p.add_argument("--scene", default="", help="the room: a built-in scene or a scene file (default: empty)")
        cls._add_own(p)
        a = vars(p.parse_args(argv))
        try:
            realtime.check_priority(a["rt_priority"])
        except ValueError as exc:
            p.error(str(exc))
        a = {k: tuple(v) if isinstance(v, list) else v for k, v in a.items()}
        a["clock"] = Clock(rate=a.pop("rate"), lockstep=a.pop("lockstep"), deadline=a.pop("deadline"))
        return cls(**{f.name: a[f.name] for f in fields(cls)})

    @classmethod
    def _add_own(cls, p: argparse.ArgumentParser) -> None:
        pass


@dataclass(frozen=True)
class SimulatorSpec(ProcessSpec):
    """The simulator process (``python -m arph.sim.simulator``)."""

    state: str = ""  # JSON of the saved state to resume from (``sim.world.Resume``)
    goal_bound: float = GOAL_BOUND_M  # goals farther from the origin are dropped (m)
    start: tuple[float, float, float] | None = None  # the platform's start pose: x, y (m), heading (rad)

    def _own_argv(self) -> list[str]:
        start = ["--start", *map(repr, self.start)] if self.start is not None else []
        return ["--goal-bound", repr(self.goal_bound)] + (["--state", self.state] if self.state else []) + start

    @classmethod
    def _add_own(cls, p: argparse.ArgumentParser) -> None:
        p.add_argument("--state", default="", help="JSON state to resume from")
        p.add_argument("--goal-bound", type=float, default=GOAL_BOUND_M, help="goals farther are dropped (m)")
        p.add_argument("--start", type=float, nargs=3, default=None, help="the platform's start: x y (m) heading (rad)")


@dataclass(frozen=True)
class AgentSpec(ProcessSpec):
    """One agent process (``python -m arph.agents.host NAME``)."""

    name: str = "joint1"
    mode: str = "model"
    standalone: bool = False  # started by hand (``arph agent``): outlives its parent

    def _lead(self) -> list[str]:
        return [self.name]

    def _own_argv(self) -> list[str]:
        return ["--mode", self.mode] + (["--standalone"] if self.standalone else [])

    @classmethod
    def _add_own(cls, p: argparse.ArgumentParser) -> None:
        p.add_argument("name", help="joint1 ... jointN, or base")
        p.add_argument("--mode", default="model", help="model | blind")
        p.add_argument("--standalone", action="store_true", help="started by hand (arph agent): outlive the parent")


@dataclass
class SwarmSpec:
    """Everything ``arph up`` was asked for."""

    arm: str = "planar5"
    mode: str = "model"
    rate: float = 100.0
    lockstep: bool = False
    swarm: str = "default"
    listen: list[str] = field(default_factory=lambda: ["tcp/127.0.0.1:7447"])
    connect: list[str] = field(default_factory=list)
    seed: int = 0
    deadline: float = 0.05
    exclude: list[str] = field(default_factory=list)
    users: list[access.User] | None = None  # --auth: the embedded router admits only these (and the run's own user)
    tls_ca: str | None = None  # CA of the router's TLS certificate (the children verify it)
    tls_cert: str | None = None  # embedded router: certificate chain and key of a tls/ endpoint
    tls_key: str | None = None
    rt_priority: int = 0  # SCHED_FIFO priority of the simulator, the agents and the router's threads (0: off)
    goal_bound: float = GOAL_BOUND_M  # goals farther from the origin are refused (m)
    scene: str = ""  # the room (``sim.placement.scene_for``): checked before anything starts
    start: tuple[float, float, float] | None = None  # the platform's start pose (rad); None: the scene's, else home

    @property
    def clock(self) -> Clock:
        return Clock(rate=self.rate, lockstep=self.lockstep, deadline=self.deadline)
