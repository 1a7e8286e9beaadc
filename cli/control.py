"""The commands that talk to a running swarm (``arph goal``, ``arph break``, ``arph kill``, ``arph status``, ...):
each one request through ``arph.bus.client``, so each starts in a fraction of ``arph up``'s time (it imports no
supervisor, agent or arm)."""

from __future__ import annotations

import json
import math
import sys
from typing import Annotated

import typer
from rich.console import Console
from rich.markup import escape

from arph.bus import limits
from arph.cli.errors import fail
from arph.cli.options import NUMBERS, SwarmAddress, client_options

console = Console(highlight=False, emoji=False)


def register(app: typer.Typer) -> None:
    @app.command(context_settings=NUMBERS)
    @client_options
    def goal(
        x: Annotated[float, typer.Argument(help="metres")],
        y: Annotated[float, typer.Argument(help="metres")],
        z: Annotated[float | None, typer.Argument(help="metres (spatial arms)")] = None,
        rpy: Annotated[
            tuple[float, float, float] | None,
            typer.Option(help="A pose goal: the gripper's roll, pitch, yaw in degrees (about fixed x, y, z, as URDF's rpy)."),
        ] = None,
        quat: Annotated[
            tuple[float, float, float, float] | None,
            typer.Option(help="A pose goal: the gripper's orientation as a quaternion W X Y Z (made unit)."),
        ] = None,
        *,
        at: SwarmAddress,
    ) -> None:
        """Set the goal of the end effector: a position, or with --rpy or --quat a full pose (fixed-base spatial arms)."""
        p = [x, y] if z is None else [x, y, z]
        try:  # finite and within the bound; the supervisor checks the arm's dimension
            limits.check_goal(p, len(p))
            orientation = _orientation(rpy, quat, len(p))
        except ValueError as exc:
            raise fail(str(exc)) from None
        data = at.call("goal", {"p": p} | ({"quat": orientation} if orientation else {}))
        turned = f", oriented {[round(v, 4) for v in data['quat']]} (w, x, y, z)" if data.get("quat") else ""
        console.print(f"goal set to {p}{turned}")
        if data.get("beyond_m", 0) > 0 and data.get("mobile"):
            console.print(f"beyond the arm's reach by {data['beyond_m']:.3f} m: the base drives toward it")
        elif data.get("beyond_m", 0) > 0:
            console.print(
                f"[yellow]out of reach by {data['beyond_m']:.3f} m[/]: the agents will get as close as they can"
            )

    @app.command("break", context_settings=NUMBERS)
    @client_options
    def break_(
        joint: Annotated[str, typer.Argument(help="joint1 ... jointN")],
        deg: Annotated[float | None, typer.Argument(help="Lock at this angle (degrees); default: where it is.")] = None,
        fault: Annotated[str, typer.Option(help="locked | noisy | encoder")] = "locked",
        *,
        at: SwarmAddress,
    ) -> None:
        """Break a joint: locked (motor dead), noisy (random motion added) or encoder (stale reading)."""
        if deg is not None and not math.isfinite(deg):
            raise fail("the angle must be a finite number of degrees")
        data = at.call("break", {"joint": joint, "kind": fault, "deg": deg})
        where = "" if data.get("q") is None else f" at {math.degrees(data['q']):.1f} deg"
        console.print(escape(f"{data['joint']}: {data['kind']}{where}"))

    @app.command()
    @client_options
    def repair(
        joint: str,
        *,
        at: SwarmAddress,
    ) -> None:
        """Clear a joint's fault."""
        data = at.call("repair", {"joint": joint})
        console.print(escape(f"{data['joint']}: repaired"))

    def _signal_verb(verb: str, doc: str) -> None:
        def command(
            agent: str,
            *,
            at: SwarmAddress,
        ) -> None:
            data = at.call(verb, {"agent": agent})
            pid = "" if data.get("pid") is None else f" (pid {data['pid']})"
            console.print(escape(f"{verb}: {data['agent']}{pid}"))

        command.__doc__ = doc
        app.command(verb)(client_options(command))

    _signal_verb("freeze", "Stop an agent's process (SIGSTOP), as a frozen controller would.")
    _signal_verb("thaw", "Continue a frozen agent's process (SIGCONT).")
    _signal_verb("kill", "Kill an agent's process (SIGKILL); the restart policy decides what follows.")
    _signal_verb("hang", "Hang an agent: its loop stops while its process lives (fault injection, SIGUSR1).")
    _signal_verb("restart", "Start a process afresh: one that gave up now, a running one by a kill (not a crash).")

    @app.command()
    @client_options
    def down(
        *,
        at: SwarmAddress,
    ) -> None:
        """Stop the swarm: every process it started ends."""
        at.call("down", {})
        console.print(f"swarm {at.swarm!r} going down")

    @app.command()
    @client_options
    def status(
        as_json: Annotated[bool, typer.Option("--json", help="Machine-readable.")] = False,
        *,
        at: SwarmAddress,
    ) -> None:
        """One snapshot of the swarm: agents, faults, goal, end effector."""
        data = at.call("status", {})
        if as_json:
            sys.stdout.write(json.dumps(data) + "\n")
            return
        console.print(render_status(data))


def render_status(data: dict):
    from rich.table import Table

    table = Table(title=f"swarm {data['swarm']}: {data['arm']}, {data['mode']}, {data['clock']}, tick {data['tick']}")
    for col in ("agent", "pid", "state", "restarts", "heartbeat", "dq", "dropped"):
        table.add_column(col)
    for a in data["agents"]:
        info = a.get("info", {})
        age = a.get("heartbeat_age_s")
        table.add_row(
            a["name"], str(a["pid"]), a["detail"] + ("" if a.get("managed", True) else " *"), str(a["restarts"]),
            "-" if age is None else f"{age:.2f} s",
            f"{info['dq']:+.4f}" if isinstance(info.get("dq"), float) else "", str(info.get("dropped", 0)),
        )  # fmt: skip
    d = data.get("distance")
    table.caption = f"goal {data['goal']}  ee {_fmt(data['ee'])}  distance {'-' if d is None else f'{d * 1000:.2f} mm'}"
    if data.get("base") is not None:
        x, y, heading = data["base"]
        table.caption += f"\nbase x {x:.3f} y {y:.3f} m, heading {math.degrees(heading):.1f} deg"
        if data.get("out_of_reach"):
            table.caption += (
                f"; goal beyond the arm's reach by {data['beyond_reach_m']:.3f} m: the base drives toward it"
            )
    if not all(a.get("managed", True) for a in data["agents"]):
        table.caption += "\n* runs elsewhere (`arph agent`): watched, never restarted by this supervisor"
    if data["faults"]:
        table.caption += "  faults " + ", ".join(f"{j}: {f['kind']}" for j, f in data["faults"].items())
    for alarm in data.get("alarms") or ():
        table.caption += f"\n[bold red]ALARM[/] {escape(str(alarm))}"
    return table


def _fmt(p) -> str:
    return "-" if p is None else "[" + ", ".join(f"{v:.4f}" for v in p) + "]"


def _orientation(rpy, quat, dim: int) -> list[float]:
    """``goals.orientation`` where one is given (its module brings numpy in: a position goal does without)."""
    if rpy is None and quat is None:
        return []
    from arph.cli.goals import orientation

    return orientation(rpy, quat, dim)
