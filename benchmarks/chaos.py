"""Random faults and goals against a running swarm, and what survived them (``arph chaos``).

A goal is judged when the next one is set: reached (within 1 mm before the goal timeout) or missed.  A
goal set before a joint was disabled is superseded, not judged.  Every period it injects one thing, drawn
from a seeded generator: a goal, a locked joint, a repair, a freeze, a thaw, a kill -9 (of an agent or the
simulator).  It keeps at most two joints disabled at once (locked, frozen or dead), so every goal it sets
is reachable: the forward kinematics of random values of the working joints, the disabled ones at their
current angles.  It reports goals set and reached, faults injected, restarts, the worst kill detection and
recovery times, every process's memory at the start and the end, and deadlocks (the tick standing still).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from arph.bus.client import Client, SwarmError
from arph.sim.robots import is_mobile, load_arm
from arph.sim.workspace import random_configurations

KILL_SPACING_S = 10.0


RSS_EVERY_S = 30.0


ACTIONS = ("goal", "goal", "goal", "break", "repair", "freeze", "thaw", "kill", "kill-simulator")


@dataclass
class Report:
    goals_set: int = 0
    goals_reached: int = 0
    goals_superseded: int = 0
    goals_missed: list = field(default_factory=list)
    faults: dict = field(default_factory=dict)
    kill_detect_s: list = field(default_factory=list)
    kill_back_s: list = field(default_factory=list)
    deadlocks: int = 0
    errors: list = field(default_factory=list)
    rss_start: dict = field(default_factory=dict)
    rss_end: dict = field(default_factory=dict)
    rss_timeline: list = field(default_factory=list)  # [seconds, {process: bytes}] every RSS_EVERY_S
    restarts: dict = field(default_factory=dict)
    seconds: float = 0.0

    def summary(self) -> dict:
        return {
            "goals_set": self.goals_set, "goals_reached": self.goals_reached, "goals_superseded": self.goals_superseded,
            "goals_missed": self.goals_missed,
            "faults_injected": self.faults, "restarts": self.restarts,
            "worst_kill_detection_s": max(self.kill_detect_s, default=None),
            "worst_kill_recovery_s": max(self.kill_back_s, default=None),
            "deadlocks": self.deadlocks, "errors": self.errors[:20],
            "rss_start": self.rss_start, "rss_end": self.rss_end, "rss_timeline": self.rss_timeline,
            "seconds": round(self.seconds, 1),
        }  # fmt: skip


class Chaos:
    def __init__(self, client: Client, seed: int, goal_timeout: float):
        self.client = client  # one session for the whole run: chaos, not session churn
        self.connect, self.swarm = client.connect, client.swarm
        self.rng = np.random.default_rng(seed)
        self.goal_timeout = goal_timeout
        self.report = Report()
        status = self.status()
        if is_mobile(status["arm"]):  # its goals would be world points and its faults the base's too
            raise ValueError(f"arph chaos drives fixed-base arms; {status['arm']} is a mobile manipulator")
        self.arm = load_arm(status["arm"])
        self.frozen: set[str] = set()
        self.locked: set[str] = set()
        self.goal: list[float] | None = None
        self.goal_set_at = 0.0
        self.killed_at: dict[str, float] = {}
        self.last_tick = (status["tick"], time.monotonic())

    def call(self, verb: str, **args) -> dict:
        return self.client.call(verb, args)

    def status(self) -> dict:
        return self.call("status")

    def disabled(self, status: dict) -> set[str]:
        dead = {a["name"] for a in status["agents"] if a["role"] == "agent" and a["state"] != "running"}
        return self.locked | self.frozen | dead

    def step(self) -> None:
        status = self.status()
        self.watch(status)
        action = str(self.rng.choice(ACTIONS))
        joints = list(self.arm.joints)
        room = len(self.disabled(status)) < 2
        if action == "goal" or self.goal is None:
            self.set_goal(status)
        elif action == "break" and room:
            joint = str(self.rng.choice([j for j in joints if j not in self.disabled(status)]))
            j = self.arm.index(joint)
            deg = float(np.degrees(self.rng.uniform(self.arm.lower[j], self.arm.upper[j])))
            self.call("break", joint=joint, kind="locked", deg=deg)
            self.locked.add(joint)
            self.count("break")
            self.supersede()
        elif action == "repair" and self.locked:
            joint = str(self.rng.choice(sorted(self.locked)))
            self.call("repair", joint=joint)
            self.locked.discard(joint)
            self.count("repair")
        elif action == "freeze" and room:
            joint = str(self.rng.choice([j for j in joints if j not in self.disabled(status)]))
            self.call("freeze", agent=joint)
            self.frozen.add(joint)
            self.count("freeze")
            self.supersede()
        elif action == "thaw" and self.frozen:
            joint = str(self.rng.choice(sorted(self.frozen)))
            self.call("thaw", agent=joint)
            self.frozen.discard(joint)
            self.count("thaw")
        elif action in ("kill", "kill-simulator"):
            # Not the same process twice within KILL_SPACING_S: that is a crash loop, which the
            # restart policy rightly gives up on (tested on its own), not chaos to survive.
            now = time.monotonic()
            names = [j for j in joints if j not in self.frozen] if action == "kill" else ["simulator"]
            names = [n for n in names if now - self.killed_at.get(n, -1e9) > KILL_SPACING_S]
            if names:
                name = str(self.rng.choice(names))
                self.killed_at[name] = now
                self.kill(name)

    def supersede(self) -> None:
        """A joint was just disabled: the current goal may no longer be reachable, so it is
        not judged; a new one, reachable without that joint, replaces it."""
        if self.goal is not None:
            self.report.goals_superseded += 1
            self.goal = None
        self.set_goal(self.status())

    def count(self, what: str) -> None:
        self.report.faults[what] = self.report.faults.get(what, 0) + 1

    def set_goal(self, status: dict) -> None:
        q = np.array(status["q"])
        held = {self.arm.index(j): q[self.arm.index(j)] for j in self.disabled(status) if j in self.arm.joints}
        for joint, fault in status["faults"].items():  # a locked joint may still be on its way to its angle
            if fault["kind"] == "locked" and fault["q"] is not None:
                held[self.arm.index(joint)] = fault["q"]
        target = self.arm.fk(random_configurations(self.arm, held, 1, self.rng)[0])
        self.check_goal(status)
        self.goal = [float(v) for v in target]
        self.call("goal", p=self.goal)
        self.goal_set_at = time.monotonic()
        self.report.goals_set += 1

    def check_goal(self, status: dict) -> None:
        """Before a new goal: was the last one reached (within its timeout)?"""
        if self.goal is None:
            return
        deadline = self.goal_set_at + self.goal_timeout
        while True:
            d = status.get("distance")
            if d is not None and status.get("goal") == self.goal and d < 1e-3:
                self.report.goals_reached += 1
                return
            if time.monotonic() > deadline:
                self.report.goals_missed.append(
                    {"goal": self.goal, "distance": d, "disabled": sorted(self.disabled(status))}
                )
                return
            time.sleep(0.05)
            status = self.status()

    def kill(self, name: str) -> None:
        before = next(a for a in self.status()["agents"] if a["name"] == name)
        t0 = time.monotonic()
        self.call("kill", agent=name)
        self.count("kill" if name != "simulator" else "kill-simulator")
        seen = back = None
        while time.monotonic() - t0 < 10 and back is None:
            a = next(a for a in self.status()["agents"] if a["name"] == name)
            if seen is None and (a["pid"] != before["pid"] or a["state"] != "running"):
                seen = time.monotonic() - t0
            if a["pid"] != before["pid"] and a["state"] == "running":
                back = time.monotonic() - t0
            time.sleep(0.01)
        if seen is not None:
            self.report.kill_detect_s.append(round(seen, 3))
        if back is None:
            self.report.errors.append(f"{name} not back within 10 s of kill -9")
        else:
            self.report.kill_back_s.append(round(back, 3))
        self.frozen.discard(name)

    def watch(self, status: dict) -> None:
        tick, since = self.last_tick
        if status["tick"] != tick:
            self.last_tick = (status["tick"], time.monotonic())
        elif time.monotonic() - since > 2.0:
            self.report.deadlocks += 1
            self.last_tick = (tick, time.monotonic())

    def rss(self) -> dict:
        """Resident memory of every process; restarted ones start afresh, the supervisor (and its
        router) lives through the whole run, so its figure is the one that shows a leak."""
        status = self.status()
        return {"supervisor": status["supervisor"]["rss"]} | {a["name"]: a["rss"] for a in status["agents"]}

    def run(self, duration: float, period: float) -> Report:
        started = time.monotonic()
        self.report.rss_start = self.rss()
        sampled = started
        while time.monotonic() - started < duration:
            if time.monotonic() - sampled >= RSS_EVERY_S:
                sampled = time.monotonic()
                self.report.rss_timeline.append([round(sampled - started), self.rss()])
            try:
                self.step()
            except SwarmError as exc:
                self.report.errors.append(str(exc))
            time.sleep(period)
        for joint in sorted(self.frozen):  # leave the swarm as found
            self.call("thaw", agent=joint)
        self.check_goal(self.status())
        status = self.status()
        self.report.rss_end = self.rss()
        self.report.restarts = {a["name"]: a["restarts"] for a in status["agents"]}
        self.report.seconds = time.monotonic() - started
        self.client.close()
        return self.report


def parse_duration(text: str) -> float:
    """``90``, ``90s``, ``10m``, ``1h`` -> seconds."""
    units = {"s": 1, "m": 60, "h": 3600}
    try:
        value = float(text[:-1]) * units[text[-1]] if text and text[-1] in units else float(text)
    except ValueError:
        raise ValueError(f"--duration takes e.g. 90s, 10m or 1h, not {text!r:.40}") from None
    if not 0 < value <= 24 * 3600:
        raise ValueError(f"--duration must be between 0 and 24 h, not {text!r:.40}")
    return value
