"""``arph up``: a swarm in the foreground (router, simulator, one process per agent), with its dashboard; the commands
that talk to a running swarm are ``cli/control.py``'s."""

from __future__ import annotations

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
from arph.bus import access, realtime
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
    Tip,
    TlsCa,
    arm_option,
    checked,
    output_option,
    pem_file,
    seed_option,
)
from arph.sim.arm import ArmError
from arph.sim.placement import scene_for
from arph.sim.robots import load_robot

console = Console(highlight=False, emoji=False)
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
        rate: Annotated[
            float, typer.Option(help="Tick rate, Hz: real time ticks at it; a lockstep tick stands for 1/rate s.")
        ] = 100.0,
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
