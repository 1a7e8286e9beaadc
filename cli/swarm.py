"""Swarm commands: ``arph up`` runs one; the others talk to a running one through ``arph.bus.client``."""

from __future__ import annotations

import json
import math
import sys
import threading
import time
from collections import deque
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
from rich.markup import escape

from arph.agents.supervisor import Supervisor
from arph.agents.team import AGENTS
from arph.bus import access, limits, realtime
from arph.bus.process import SwarmSpec
from arph.bus.recording import start_recording
from arph.bus.session import DEFAULT_ENDPOINT, is_loopback, reason
from arph.cli import parse
from arph.cli.errors import fail
from arph.cli.options import (
    Base,
    RtPriority,
    Scene,
    Swarm,
    SwarmAddress,
    Tip,
    TlsCa,
    arm_option,
    checked,
    client_options,
    output_option,
    pem_file,
    seed_option,
)
from arph.sim.arm import ArmError
from arph.sim.placement import scene_for
from arph.sim.robots import load_robot

console = Console(highlight=False, emoji=False)
NUMBERS = {"ignore_unknown_options": True}  # so `arph goal -0.4 0.2` reads -0.4 as a number
DASHBOARD_RETRIES = 5  # failures of the live dashboard before `arph up` goes on with plain log lines
DASHBOARD_PAUSE_S = 0.5
DASHBOARD_CLOSE_S = 6.0  # the live dashboard ends within ~5 s of `stop` (a status call in flight, its session)
MIN_DEADLINE_S = 1e-3  # lockstep: below this no agent answers in time, so every tick is a deadline's (free-running)


def register(app: typer.Typer) -> None:
    @app.command()
    def up(
        arm: Annotated[str, arm_option("Built-in arm or model file.")] = "planar5",
        base: Base = None,
        tip: Tip = None,
        mode: Annotated[str, typer.Option(help="Sensing mode: model | blind.")] = "model",
        rate: Annotated[float, typer.Option(help="Real-time tick rate, Hz.")] = 100.0,
        lockstep: Annotated[bool, typer.Option(help="Tick when every live agent answered (or a deadline).")] = False,
        deadline: Annotated[float, typer.Option(help="Lockstep: seconds to wait for a late agent.")] = 0.05,
        listen: Annotated[str, typer.Option(help="Endpoint the embedded router listens on.")] = DEFAULT_ENDPOINT,
        connect: Annotated[str | None, typer.Option(help="Join this router instead of embedding one.")] = None,
        headless: Annotated[bool, typer.Option(help="Plain log lines, no dashboard.")] = False,
        swarm: Swarm = "default",
        seed: Annotated[int, seed_option("Seed of the agents' random choices.")] = 0,
        insecure: Annotated[bool, typer.Option(help="Allow listening beyond loopback without auth.")] = False,
        auth: Annotated[
            Path | None,
            typer.Option(
                help="Users file (user:password:role lines, role operator|viewer).", callback=checked(parse.whole_file)
            ),
        ] = None,
        tls_cert: Annotated[str | None, typer.Option(help="Router certificate (PEM) of a tls/ --listen.")] = None,
        tls_key: Annotated[str | None, typer.Option(help="Its private key (PEM).")] = None,
        tls_ca: TlsCa = None,
        record: Annotated[
            Path | None, output_option("--record", help="Record the swarm's bus traffic to this MCAP file.")
        ] = None,
        leave_out: Annotated[
            list[str] | None,
            typer.Option("--except", help="Start every agent but this one (repeat); run it elsewhere: `arph agent`."),
        ] = None,
        rt_priority: RtPriority = 0,
        viz: Annotated[bool, typer.Option(help="Serve it to the Foxglove app too (arph viz, on loopback).")] = False,
        viz_port: Annotated[int, typer.Option(help="--viz: the WebSocket port.")] = 8765,
        scene: Scene = None,
        start: Annotated[
            tuple[float, float, float] | None,
            typer.Option(help="Mobile arms: the platform's start pose X Y (m) HEADING (deg) [default: the scene's, else home]."),
        ] = None,
    ) -> None:
        """Launch the swarm (router, simulator, one process per agent) in the foreground until Ctrl-C or `arph down`."""
        try:
            arm = parse.arm_spec(arm, base, tip, resolve=True)  # its processes (and a restarted one) find it from anywhere
            model, body = load_robot(arm)
            joints = model.joints + (("base",) if body is not None else ())
            leave_out = list(dict.fromkeys(leave_out or []))
            if unknown := [j for j in leave_out if j not in joints]:
                raise ValueError(f"--except {', '.join(unknown)}: not an agent of {arm}; valid: {', '.join(joints)}")
            if mode not in AGENTS:
                raise ValueError(f"unknown mode {mode!r}; valid: {', '.join(sorted(AGENTS))}")
            parse.between(rate, "--rate", 1, 5000, " Hz")
            parse.between(deadline, "--deadline", MIN_DEADLINE_S, 10, " s")
            if auth is not None and connect is not None:
                raise ValueError("--auth configures the embedded router: it cannot be used with --connect")
            users = None if auth is None else access.load_users(auth)
            if connect is None and not is_loopback(listen, ("tcp", "udp", "tls")) and not (auth or insecure):
                raise ValueError(f"refusing to listen on {listen} beyond loopback without --auth or --insecure")
            tls = connect is None and listen.startswith("tls/")
            if tls and not (tls_cert and tls_key and tls_ca):
                raise ValueError(f"--listen {listen} needs --tls-cert, --tls-key and --tls-ca (the CA clients trust)")
            if not tls and (tls_cert or tls_key):
                raise ValueError("--tls-cert/--tls-key are for the embedded router's tls/ --listen endpoint")
            tls_cert, tls_key = pem_file(tls_cert, "--tls-cert"), pem_file(tls_key, "--tls-key")
            realtime.check_priority(rt_priority)
            start = parse.start_pose(start, body)
            scene_for(scene, model, body, start)  # a scene that does not fit this robot: nothing starts
        except (ArmError, ValueError) as exc:
            raise fail(str(exc)) from None
        spec = SwarmSpec(arm=arm, mode=mode, rate=rate, lockstep=lockstep, swarm=swarm, listen=[listen],
                         connect=[connect] if connect else [], seed=seed, deadline=deadline, users=users,
                         tls_ca=tls_ca, tls_cert=tls_cert, tls_key=tls_key, exclude=leave_out,
                         rt_priority=rt_priority, scene=scene or "", start=start)  # fmt: skip
        # In a terminal: the live dashboard (on a thread: the supervisor keeps the main thread,
        # where its signal handlers live); log lines are kept and printed when it ends.
        live = sys.stdout.isatty() and not headless and users is None
        drawing = threading.Event()  # the dashboard draws (set while it is on): log lines are kept for later
        kept: deque[str] = deque(maxlen=40)
        stop = threading.Event()

        def log(line: str) -> None:
            stamp = time.strftime("%H:%M:%S")
            if drawing.is_set():
                kept.append(f"[dim]{stamp}[/] {escape(line)}")
            else:  # a log file or journald: plain lines, never wrapped, and none of rich's per-line caches
                print(f"{stamp} {line}", flush=True)  # (they held ~1.5 MB after 2000 lines: README "Memory")

        security = {"tls_ca": tls_ca} if tls_ca else None
        endpoint = connect or listen.replace("0.0.0.0", "127.0.0.1")
        recorder = None
        if record is not None:
            if users is not None:
                raise fail("--record with --auth is not supported yet: run `arph record` with your credentials")
            try:
                from arph.cli.viz import recording_view

                recorder = start_recording(endpoint, swarm, record, stop, security, view=recording_view())
            except OSError as exc:
                raise fail(f"cannot record to {record}: {exc.strerror}") from None
        viewer = None
        if viz:
            if users is not None or tls_ca:
                raise fail("--viz with --auth or TLS is not supported yet: run `arph viz` with your credentials")
            from arph.cli.viz import alongside

            viewer = alongside(endpoint, swarm, viz_port, stop, log)
        dashboard = threading.Thread(target=_dashboard, args=(endpoint, swarm, stop, security, log, drawing),
                                     daemon=True)  # fmt: skip
        if live:
            drawing.set()
            dashboard.start()
        try:
            Supervisor(spec, log=log).run(stop=stop)
        except Exception as exc:  # the router could not start (port taken...): say so plainly
            raise fail(f"cannot run the swarm: {reason(exc)}", code=1) from None
        finally:
            stop.set()
            if live:  # its session closed before the interpreter finalizes (a zenoh call then aborts it)
                dashboard.join(DASHBOARD_CLOSE_S)
            if recorder is not None:
                recorder.join(5)
            if viewer is not None:
                viewer.join(DASHBOARD_CLOSE_S)
            for line in kept:
                console.print(line)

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
            orientation = parse.orientation(rpy, quat, len(p))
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


def _dashboard(
    endpoint: str, swarm: str, stop: threading.Event, security: dict | None, log, drawing: threading.Event
) -> None:
    """The dashboard of ``arph up``: quitting it (q) takes the swarm down too.  It can never stop the swarm
    otherwise: a failure is logged and the dashboard drawn again; after DASHBOARD_RETRIES failures the
    swarm goes on with plain log lines (``drawing`` cleared)."""
    from arph.cli.dashboard.live import run_dashboard

    for failure in range(1, DASHBOARD_RETRIES + 1):
        try:
            run_dashboard(endpoint, swarm, stop=stop, security=security)
        except Exception as exc:  # a bug in the view: seen, and the swarm goes on
            again = failure < DASHBOARD_RETRIES
            log(
                f"dashboard failed ({type(exc).__name__}: {exc}); {'drawing it again' if again else 'log lines from now on'}"
            )
            if stop.wait(DASHBOARD_PAUSE_S):
                return
            continue
        stop.set()  # q (or Ctrl-C in the view): the swarm goes down
        return
    drawing.clear()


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
