"""``arph viz``: the live swarm in the Foxglove app, over the Foxglove WebSocket protocol (the official
``foxglove-sdk``, an optional extra: ``pip install 'arph[viz]'``).

Every tick the swarm publishes on ``state`` becomes, on the SDK's own schemas: ``/tf``
(``foxglove.FrameTransforms``: the base in the world, every joint frame and the gripper in the base),
``/joint_states`` (``foxglove.JointStates``) and ``/arph/tick`` (JSON: the distance, tick, goal, gripper:
plottable); ``/scene`` (``foxglove.SceneUpdate``: links as cylinders, joints as spheres, a broken joint red, a
frozen agent's grey, the goal, the gripper's path; a mobile arm's room: the scene's boxes and cylinders, the belt's
ranges as rays from the platform, the platform red and the count shown while a contact is being stopped) follows at
a lower rate.  Messages of one tick share one
log time.  Nothing is computed while no client listens.  docs/viz.md says how to connect.
"""

from __future__ import annotations

import contextlib
import importlib.util
import json
import math
import threading
import time
from collections import deque
from typing import Annotated, Any

import numpy as np
import typer
from rich.console import Console

from arph.bus.client import SwarmError
from arph.bus.feed import StateFeed
from arph.bus.messages import State
from arph.bus.node import stop_on_signals
from arph.bus.session import is_loopback
from arph.cli.errors import fail
from arph.cli.options import SwarmAddress, client_options
from arph.cli.viz_scene import BASE, WORLD, Pose, Robot, segment, yaw
from arph.sim.arm import ArmError
from arph.sim.robots import load_robot
from arph.sim.scene import Scene, SceneError, load_scene

console = Console(highlight=False, emoji=False)
MAX_TF_HZ = 240.0  # transforms of every tick up to this rate (a lockstep swarm may tick faster)
SCENE_HZ = 20.0
STATUS_S = 0.5  # how often faults and frozen agents are asked for
PATH_POINTS = 2000  # the gripper's path: its last this many positions ...
PATH_STEP_M = 0.002  # ... each this far from the one before
LINK_M, JOINT_M, GOAL_M = 0.04, 0.06, 0.04  # diameters
COLOURS = {"ok": (0.25, 0.55, 0.95, 1.0), "broken": (0.9, 0.1, 0.1, 1.0), "frozen": (0.5, 0.5, 0.5, 1.0),
           "fault": (1.0, 0.6, 0.1, 1.0), "link": (0.8, 0.8, 0.85, 1.0), "goal": (0.1, 0.85, 0.3, 0.8),
           "path": (1.0, 0.8, 0.1, 1.0), "base": (0.3, 0.3, 0.35, 1.0), "obstacle": (0.65, 0.5, 0.35, 0.6),
           "contact": (0.95, 0.1, 0.1, 1.0), "belt": (0.2, 0.9, 0.9, 0.8), "near": (1.0, 0.3, 0.1, 0.9)}  # fmt: skip
NEAR_M = 0.3  # a belt ray this short is drawn as a warning
TF, JOINTS, SCENE, TICK = "/tf", "/joint_states", "/scene", "/arph/tick"
TICK_SCHEMA = {"title": "arph.Tick", "type": "object", "properties": {"tick": {"type": "integer"}, "t": {"type": "number"},
               "distance_m": {"type": "number"}, "goal": {"type": "array"}, "ee": {"type": "array"},
               "base": {"type": "array"}, "clearance_m": {"type": "number"}, "collisions": {"type": "integer"}}}  # fmt: skip


class Viewer:
    """The Foxglove messages of one swarm, a tick at a time (``publish``), on four channels: each takes
    ``log(message, log_time=ns)`` (the SDK's channels of a live server, or ``McapChannel``)."""

    def __init__(self, fg: Any, robot: Robot, tf: Any, joints: Any, scene: Any, tick: Any):
        self.m, self.robot = fg.messages, robot
        self.tf, self.joints, self.scene, self.tick = tf, joints, scene, tick
        self.path: deque[np.ndarray] = deque(maxlen=PATH_POINTS)
        self.looks: dict[str, str] = {}  # joint -> broken | frozen | fault (from the status reply)
        self.last_scene = -math.inf
        self.room: Scene | None = None  # the swarm's scene, drawn with a mobile arm
        self.collisions = 0  # the count at the last scene drawn: a higher one is a contact being stopped

    @classmethod
    def live(cls, fg: Any, context: Any, robot: Robot) -> Viewer:
        """On the SDK's channels in ``context`` (a server's)."""
        from foxglove import channels

        return cls(fg, robot, channels.FrameTransformsChannel(TF, context=context),
                   channels.JointStatesChannel(JOINTS, context=context),
                   channels.SceneUpdateChannel(SCENE, context=context),
                   fg.Channel(TICK, schema=TICK_SCHEMA, context=context))  # fmt: skip

    def listened(self) -> bool:
        return any(getattr(c, "base", c).has_sinks() for c in (self.tf, self.joints, self.scene, self.tick))

    def publish(self, s: State, now: float, stamp: int | None = None) -> None:
        """Every channel's message of tick ``s`` at ``now`` (s), stamped ``stamp`` (ns; default the wall clock,
        which Foxglove plays a live connection by)."""
        base = tuple(s.base) if s.base else None
        if len(s.q) != self.robot.arm.n or len(s.ee) != self.robot.dim:
            return  # not this robot: another one runs under the swarm's name now
        try:
            with np.errstate(all="ignore"):
                poses = self.robot.poses(s.q, base)
        except (ValueError, ArithmeticError):  # angles beyond what sin and cos take
            return
        if not all(math.isfinite(v) for p in poses for v in (*p.p, *p.q)):
            return  # a tick whose numbers overflow the kinematics: nothing to draw
        stamp = time.time_ns() if stamp is None else stamp
        ts = self.m.Timestamp(sec=stamp // 1_000_000_000, nsec=stamp % 1_000_000_000)
        ee = np.array(s.ee + (0.0,) * (3 - len(s.ee)))
        if not self.path or np.linalg.norm(ee - self.path[-1]) >= PATH_STEP_M:
            self.path.append(ee)
        self.tf.log(self.m.FrameTransforms(transforms=[self._transform(p, ts) for p in poses]),
                    log_time=stamp)  # fmt: skip
        names = self.robot.arm.joints
        self.joints.log(self.m.JointStates(timestamp=ts, joints=[self.m.JointState(name=n, position=float(v))
                                                                  for n, v in zip(names, s.q, strict=False)]),
                        log_time=stamp)  # fmt: skip
        distance = float(np.linalg.norm(np.subtract(s.ee, s.goal))) if len(s.goal) == len(s.ee) else None
        room = {} if s.clearance is None else {"clearance_m": s.clearance, "collisions": s.collisions}
        self.tick.log({"tick": s.tick, "t": s.t, "distance_m": distance, "goal": list(s.goal), "ee": list(s.ee),
                       "base": list(s.base)} | room, log_time=stamp)  # fmt: skip
        if now - self.last_scene >= 1.0 / SCENE_HZ:
            self.last_scene = now
            self.scene.log(self._scene(s, ts), log_time=stamp)

    def _transform(self, p: Pose, ts: Any) -> Any:
        m = self.m
        return m.FrameTransform(timestamp=ts, parent_frame_id=p.parent, child_frame_id=p.child,
                                translation=m.Vector3(x=p.p[0], y=p.p[1], z=p.p[2]),
                                rotation=m.Quaternion(x=p.q[0], y=p.q[1], z=p.q[2], w=p.q[3]))  # fmt: skip

    def _pose(self, p: Any, q: Any = (0.0, 0.0, 0.0, 1.0)) -> Any:
        m = self.m
        return m.Pose(position=m.Vector3(x=float(p[0]), y=float(p[1]), z=float(p[2])),
                      orientation=m.Quaternion(x=q[0], y=q[1], z=q[2], w=q[3]))  # fmt: skip

    def _colour(self, name: str) -> Any:
        r, g, b, a = COLOURS[name]
        return self.m.Color(r=r, g=g, b=b, a=a)

    def _scene(self, s: State, ts: Any) -> Any:
        m, robot = self.m, self.robot
        pts = robot.points(s.q)
        links, joints = [], []
        for a, b in zip(pts[:-1], pts[1:], strict=True):
            centre, rot, length = segment(a, b)
            links.append(m.CylinderPrimitive(pose=self._pose(centre, rot), size=m.Vector3(x=LINK_M, y=LINK_M, z=length),
                                             bottom_scale=1.0, top_scale=1.0, color=self._colour("link")))  # fmt: skip
        for name, p in zip(robot.arm.joints, pts, strict=False):
            joints.append(m.SpherePrimitive(pose=self._pose(p), size=m.Vector3(x=JOINT_M, y=JOINT_M, z=JOINT_M),
                                            color=self._colour(self.looks.get(name, "ok"))))  # fmt: skip
        arm = m.SceneEntity(timestamp=ts, frame_id=BASE, id="arm", spheres=joints, cylinders=links)
        entities = [arm]
        if robot.body is not None:
            fp = robot.body.footprint
            touching = s.collisions > self.collisions or (s.clearance is not None and s.clearance <= 0)
            self.collisions = s.collisions
            deck = m.CubePrimitive(pose=self._pose(((fp.front + fp.rear) / 2, 0.0, fp.height / 2)),
                                   size=m.Vector3(x=fp.front - fp.rear, y=2 * fp.half_width, z=fp.height),
                                   color=self._colour("contact" if touching else "base"))  # fmt: skip
            texts = [m.TextPrimitive(pose=self._pose((0.0, 0.0, fp.height + 0.3)), billboard=True, font_size=14,
                                     scale_invariant=True, color=self._colour("contact"),
                                     text=f"collisions {s.collisions}")] if s.collisions else []  # fmt: skip
            entities.append(m.SceneEntity(timestamp=ts, frame_id=BASE, id="base", cubes=[deck], texts=texts,
                                          lines=self._belt(s.belt)))  # fmt: skip
            if self.room is not None:
                entities.append(self._room(self.room, ts))
        world = []
        if len(s.goal) == len(s.ee):
            goal = (*s.goal, 0.0) if len(s.goal) == 2 else s.goal
            world.append(m.SceneEntity(timestamp=ts, frame_id=WORLD, id="goal", spheres=[m.SpherePrimitive(
                pose=self._pose(goal), size=m.Vector3(x=GOAL_M, y=GOAL_M, z=GOAL_M), color=self._colour("goal"))]))
        if len(self.path) > 1:
            line = m.LinePrimitive(thickness=0.005, points=[m.Point3(x=float(p[0]), y=float(p[1]), z=float(p[2]))
                                                            for p in self.path], color=self._colour("path"))
            world.append(m.SceneEntity(timestamp=ts, frame_id=WORLD, id="path", lines=[line]))  # fmt: skip
        return m.SceneUpdate(entities=entities + world)


    def _belt(self, ranges: tuple[float, ...]) -> list[Any]:
        """The belt's ranges as rays from its sensors along their looks, in the platform's frame."""
        belt, m = self.robot.body.belt, self.m
        if len(ranges) != belt.count:
            return []
        lines = []
        for (x, y), a, r in zip(belt.origins(), belt.angles(), ranges, strict=True):
            ends = [m.Point3(x=float(x), y=float(y), z=belt.height),
                    m.Point3(x=float(x + r * math.cos(a)), y=float(y + r * math.sin(a)), z=belt.height)]
            lines.append(m.LinePrimitive(type=m.LinePrimitiveLineType.LineStrip, thickness=0.01, points=ends,
                                         color=self._colour("near" if r < NEAR_M else "belt")))  # fmt: skip
        return lines

    def _room(self, scene: Scene, ts: Any) -> Any:
        """The scene's shapes in the world: boxes (walls too) as cubes turned about z, cylinders standing."""
        m, cubes, cylinders = self.m, [], []
        for shape in scene.shapes:
            turn = yaw(shape.yaw)
            if shape.kind == "cylinder":
                d = 2 * shape.radius
                cylinders.append(m.CylinderPrimitive(pose=self._pose(shape.center), size=m.Vector3(x=d, y=d, z=shape.size[2]),
                                                     bottom_scale=1.0, top_scale=1.0, color=self._colour("obstacle")))
            else:
                x, y, z = shape.size
                cubes.append(m.CubePrimitive(pose=self._pose(shape.center, turn), size=m.Vector3(x=x, y=y, z=z),
                                             color=self._colour("obstacle")))  # fmt: skip
        return m.SceneEntity(timestamp=ts, frame_id=WORLD, id="room", cubes=cubes, cylinders=cylinders)


def room_of(name: Any) -> Scene | None:
    """The scene a swarm names (its status or a recording's metadata), if this host can load it."""
    if not isinstance(name, str) or name in ("", "empty"):
        return None
    try:
        return load_scene(name)
    except SceneError:
        return None


class McapChannel:
    """A ``Viewer`` channel into a recording (``arph record``): the same schemas as a live view."""

    def __init__(self, mcap: Any, topic: str):
        self.mcap, self.topic = mcap, topic

    def has_sinks(self) -> bool:
        return True

    def log(self, msg: Any, log_time: int) -> None:
        if isinstance(msg, dict):
            self.mcap.encoded(self.topic, ("arph.Tick", "jsonschema", json.dumps(TICK_SCHEMA).encode()), "json",
                              json.dumps(msg, separators=(",", ":")).encode(), log_time)  # fmt: skip
        else:
            schema = type(msg).get_schema()
            self.mcap.encoded(self.topic, (schema.name, schema.encoding, schema.data), "protobuf", msg.encode(),
                              log_time)  # fmt: skip


class McapView:
    """``McapLog.view``: a recording's ticks drawn as ``arph viz`` draws them, once the recording knows its robot
    (the swarm's metadata); a robot it cannot load is recorded without them."""

    def __init__(self) -> None:
        self.robot: Robot | None = None
        self.room: Scene | None = None
        self.viewer: Viewer | None = None
        self.last_ns = -(2**63)

    def describe(self, info: dict) -> None:
        with contextlib.suppress(ArmError):
            self.robot = Robot(*load_robot(str(info.get("arm"))))
        self.room = room_of(info.get("scene"))

    def state(self, log: Any, s: State, log_ns: int) -> None:
        if self.viewer is None and self.robot is not None:
            import foxglove

            self.viewer = Viewer(foxglove, self.robot, *(McapChannel(log, t) for t in (TF, JOINTS, SCENE, TICK)))
            self.viewer.room = self.room
        if self.viewer is not None and log_ns - self.last_ns >= 1e9 / MAX_TF_HZ:  # as many as a live view's
            self.last_ns = log_ns
            self.viewer.publish(s, log_ns / 1e9, stamp=log_ns)


def recording_view() -> McapView | None:
    """The view a recording gets: None without foxglove-sdk (the recording keeps arph's own channels)."""
    return McapView() if importlib.util.find_spec("foxglove") is not None else None


def looks_of(status: dict) -> dict[str, str]:
    """How each joint is drawn, from a status reply: a locked joint ``broken``, another fault ``fault``, a
    frozen (or dead) agent ``frozen``."""
    out: dict[str, str] = {}
    for joint, fault in (status.get("faults") or {}).items():
        if isinstance(fault, dict) and fault.get("kind") not in (None, "none"):
            out[str(joint)] = "broken" if fault.get("kind") == "locked" else "fault"
    for agent in status.get("agents") or []:
        if isinstance(agent, dict) and agent.get("state") in ("frozen", "dead"):
            out[str(agent.get("name"))] = "frozen"
    return out


def serve(at: SwarmAddress, host: str, port: int, stop: threading.Event, ready=print) -> None:
    """Serve swarm ``at`` on ``host:port`` until ``stop``."""
    import foxglove

    status = at.call("status")
    try:
        arm, body = load_robot(str(status.get("arm")))
    except ArmError as exc:
        raise fail(f"cannot draw {status.get('arm')!r}: {exc}", code=1) from None
    context = foxglove.Context()
    try:
        server = foxglove.start_server(name=f"arph {at.swarm}", host=host, port=port, context=context)
    except RuntimeError as exc:
        if "in use" in str(exc):
            raise fail(f"port {port} is in use on {host}: stop what serves there, or give --port", code=1) from None
        raise fail(f"cannot serve on {host}:{port}: {exc}", code=1) from None
    try:
        client = at.client()
    except (SwarmError, ValueError) as exc:
        server.stop()
        raise fail(str(exc), code=1) from None
    viewer = Viewer.live(foxglove, context, Robot(arm, body))
    viewer.looks = looks_of(status)
    viewer.room = room_of(status.get("scene"))
    with client:
        feed = StateFeed(client.session, at.swarm)
        ready(f"serving swarm {at.swarm} ({status.get('arm')}) to Foxglove at ws://{host}:{server.port}")
        seen, asked, published = 0, time.monotonic(), 0.0
        try:
            while not stop.is_set():
                seen = feed.wait(seen, 0.2)
                now = time.monotonic()
                if now - asked >= STATUS_S:
                    asked = now
                    with contextlib.suppress(SwarmError):
                        viewer.looks = looks_of(client.call("status"))
                state, _ = feed.latest()
                if state is None or now - published < 1.0 / MAX_TF_HZ or not viewer.listened():
                    continue
                published = now
                viewer.publish(state, now)
        finally:
            feed.close()
            server.stop()


def register(app: typer.Typer) -> None:
    @app.command()
    @client_options
    def viz(
        port: Annotated[int, typer.Option(help="WebSocket port the Foxglove app connects to.")] = 8765,
        host: Annotated[str, typer.Option(help="Address to listen on (beyond loopback: anyone who reaches it sees the robot).")] = "127.0.0.1",
        insecure: Annotated[bool, typer.Option(help="Allow --host beyond loopback.")] = False,
        *,
        at: SwarmAddress,
    ) -> None:
        """Serve the live swarm to the Foxglove app (3-D robot, transforms, joint states, distance) over WebSocket."""
        if importlib.util.find_spec("foxglove") is None:
            raise fail("arph viz serves with foxglove-sdk, which is not installed: pip install 'arph[viz]'", code=1)
        if not 0 <= port <= 65535:
            raise fail(f"--port must be in 0..65535, not {port}")
        if not insecure and not is_loopback(f"tcp/{f'[{host}]' if ':' in host else host}:{port}", ("tcp",)):
            raise fail(f"refusing to serve beyond loopback on {host} without --insecure")
        stop = threading.Event()
        restore = stop_on_signals(stop)
        try:
            with contextlib.suppress(KeyboardInterrupt):
                serve(at, host, port, stop, ready=lambda line: console.print(line))
        finally:
            restore()


def alongside(endpoint: str, swarm: str, port: int, stop: threading.Event, log) -> threading.Thread:
    """``arph up --viz``: ``arph viz`` as its own process (the supervisor hosts the router and must stay light),
    started once the swarm answers, ended with it."""
    import subprocess
    import sys

    from arph.bus.client import call

    def run() -> None:
        while not stop.is_set():
            try:
                call("status", {}, endpoint, swarm)
                break
            except SwarmError:
                stop.wait(0.5)
        if stop.is_set():
            return
        viewer = subprocess.Popen([sys.executable, "-m", "arph.cli.app", "viz", "--connect", endpoint, "--swarm",
                                   swarm, "--port", str(port)], stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                                  stderr=subprocess.PIPE, text=True)  # fmt: skip
        log(f"Foxglove viewer (pid {viewer.pid}) at ws://127.0.0.1:{port}")
        while not stop.wait(0.5):
            if viewer.poll() is not None:
                log(f"the Foxglove viewer ended: {(viewer.stderr.read() or '').strip().splitlines()[-1:]}")
                return
        viewer.terminate()
        try:
            viewer.wait(5)
        except subprocess.TimeoutExpired:
            viewer.kill()
            viewer.wait(5)

    thread = threading.Thread(target=run, name="viz", daemon=True)
    thread.start()
    return thread
