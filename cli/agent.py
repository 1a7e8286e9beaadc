"""``arph agent NAME``: one joint agent as its own command, on any host, joining a running swarm.

The swarm (``arph up --except NAME``) watches it join and leave through its liveliness
token and shows it in status as external: it cannot restart a process it did not start,
so a service manager (``deploy/systemd/arph-agent@.service``) should. The arm, sensing
mode, clock, seed and scene (the room its model agents are told) are the swarm's own unless given, so the agent
matches the others.
"""

from __future__ import annotations

import os
from typing import Annotated

import typer

from arph.agents import host
from arph.agents.team import AGENTS
from arph.bus import access, realtime
from arph.bus.process import AgentSpec, Clock
from arph.cli import parse
from arph.cli.errors import fail
from arph.cli.options import (
    Base,
    RtPriority,
    Scene,
    SwarmAddress,
    Tip,
    arm_option,
    client_options,
    seed_option,
)
from arph.sim.arm import ArmError
from arph.sim.placement import scene_for
from arph.sim.robots import load_robot


@client_options
def agent(
    name: Annotated[str, typer.Argument(help="The joint whose agent this is: joint1 ... jointN.")],
    arm: Annotated[str | None, arm_option("Arm model (default: the swarm's).")] = None,
    base: Base = None,
    tip: Tip = None,
    mode: Annotated[str | None, typer.Option(help="Sensing mode model | blind (default: the swarm's).")] = None,
    seed: Annotated[int | None, seed_option("Seed of its random choices (default: the swarm's).")] = None,
    scene: Scene = None,
    *,
    at: SwarmAddress,
    rt_priority: RtPriority = 0,
) -> None:
    """Run one joint agent in the foreground, joining a swarm started with `arph up --except NAME`."""
    swarm = at.swarm
    try:
        realtime.check_priority(rt_priority)
    except ValueError as exc:
        raise fail(str(exc)) from None
    status = at.call("status")
    try:
        if arm is None and (base or tip):
            raise ValueError("--base and --tip choose the chain of the --arm given with them")
        arm = parse.arm_spec(arm, base, tip) if arm else status["arm"]
        model, body = load_robot(arm)
        name_of = body.name if body is not None else model.name
        if name_of != status["arm"]:
            raise ValueError(f"swarm {swarm!r} runs {status['arm']}, not {name_of}")
        joints = model.joints + (("base",) if body is not None else ())
        if name not in joints:
            raise ValueError(f"unknown agent {name!r}; valid: {', '.join(joints)}")
        scene = scene or str(status.get("scene") or "empty")  # the swarm's, unless its file is elsewhere: --scene
        scene_for(scene, model, body, drivable=False)  # the swarm's supervisor refuses the goals it cannot take
        mode = mode or status["mode"]
        if mode not in AGENTS:
            raise ValueError(f"unknown mode {mode!r}; valid: {', '.join(sorted(AGENTS))}")
        present = next((a for a in status["agents"] if a["name"] == name), None)
        if present is not None and present["state"] != "dead":
            where = "under its supervisor" if present.get("managed", True) else "already (external)"
            hint = "" if not present.get("managed", True) else f"; start the swarm with `arph up --except {name}`"
            raise ValueError(f"{name} runs {where}, pid {present['pid']}: one agent per joint{hint}")
    except (ArmError, ValueError) as exc:
        raise fail(str(exc)) from None
    if at.password is not None:
        os.environ[access.PASSWORD_ENV] = at.password  # the host reads it from the environment, never argv
    clock = Clock(rate=float(status.get("rate", 100.0)), lockstep=bool(status.get("lockstep", False)),
                  deadline=float(status.get("deadline", 0.05)))  # fmt: skip
    spec = AgentSpec(swarm=swarm, connect=(at.connect,), arm=arm, clock=clock, rt_priority=rt_priority,
                     user=at.user, tls_ca=at.tls_ca, seed=status.get("seed", 0) if seed is None else seed, name=name, mode=mode,
                     standalone=True, scene="" if scene == "empty" else scene)  # fmt: skip
    typer.echo(f"{name}: joining swarm {swarm!r} at {at.connect} ({arm}, {mode}); Ctrl-C to stop")
    host.run(spec)
    typer.echo(f"{name}: stopped")
