"""The arph key space, in one place, so no process ever spells a zenoh key by hand.

Everything lives under ``arph/<swarm>``; a swarm is one arm. Joints are ``joint1..jointN``
and the mobile base is ``base``. Functions that take a name also accept ``None`` or ``"*"``
and then return the one-chunk wildcard form for subscribers.
"""

from __future__ import annotations

import re

from arph.bus.limits import MAX_NAME
from arph.bus.messages import (
    BaseCommand,
    BasePose,
    Belt,
    Blackboard,
    Command,
    EePose,
    Fault,
    Goal,
    Message,
    State,
    Status,
)

PREFIX = "arph"
BASE = "base"
VERBS = ("break", "repair", "freeze", "thaw", "kill", "status", "goal", "down", "hang", "restart")  # hang: fault injection

_NAME = re.compile(r"[A-Za-z0-9_-]+")


def check_name(name: str) -> str:
    """Return ``name`` if it is a safe single key chunk of at most ``MAX_NAME`` characters, else raise
    ValueError saying why (in one line: the name is shown as a repr, cut short)."""
    if not isinstance(name, str):
        raise ValueError(f"name must be a string, got {type(name).__name__}")
    if len(name) > MAX_NAME:
        raise ValueError(f"invalid name {name[:20]!r}...: {len(name)} characters, at most {MAX_NAME}")
    if not _NAME.fullmatch(name):
        raise ValueError(
            f"invalid name {name!r}: use only letters, digits, '_' and '-' (no '/', '*', '$', '?', '#', spaces)"
        )
    return name


def joint(i: int) -> str:
    """Name of joint ``i`` (1-based): ``joint(3) == "joint3"``."""
    if isinstance(i, bool) or not isinstance(i, int) or i < 1:
        raise ValueError(f"joint index must be an int >= 1, got {i!r}")
    return f"joint{i}"


def _chunk(name: str | None) -> str:
    return "*" if name is None or name == "*" else check_name(name)


def root(swarm: str) -> str:
    return f"{PREFIX}/{check_name(swarm)}"


def all_keys(swarm: str) -> str:
    """Every key of a swarm (for monitors and recorders)."""
    return f"{root(swarm)}/**"


def blackboard(swarm: str, joint: str | None = None) -> str:
    return f"{root(swarm)}/blackboard/{_chunk(joint)}"


def ee(swarm: str) -> str:
    return f"{root(swarm)}/pose/ee"


def state(swarm: str) -> str:
    """The simulator's whole tick in one sample (every encoder, the end effector, the goal): the agents' fast feed."""
    return f"{root(swarm)}/state"


def base_pose(swarm: str) -> str:
    return f"{root(swarm)}/pose/base"


def belt(swarm: str) -> str:
    """The platform's ultrasonic ranges, each tick (mobile arms)."""
    return f"{root(swarm)}/sense/belt"


def goal(swarm: str) -> str:
    return f"{root(swarm)}/goal"


def cmd(swarm: str, name: str | None = None) -> str:
    """Command for a joint or for ``base``."""
    return f"{root(swarm)}/cmd/{_chunk(name)}"


def fault(swarm: str, joint: str | None = None) -> str:
    return f"{root(swarm)}/fault/{_chunk(joint)}"


def status(swarm: str, agent: str | None = None) -> str:
    return f"{root(swarm)}/status/{_chunk(agent)}"


def alive(swarm: str, agent: str | None = None) -> str:
    """Liveliness token key of an agent."""
    return f"{root(swarm)}/alive/{_chunk(agent)}"


def control(swarm: str, verb: str | None = None) -> str:
    """Queryable key of a control verb (one of VERBS), or the wildcard over all verbs."""
    if verb is not None and verb != "*" and verb not in VERBS:
        raise ValueError(f"unknown control verb {verb!r}; expected one of {', '.join(VERBS)}")
    return f"{root(swarm)}/control/{_chunk(verb)}"


def last(key: object) -> str:
    """Last chunk of a key: ``last("arph/x/cmd/joint3") == "joint3"``. Accepts str or a KeyExpr."""
    return str(key).rstrip("/").rsplit("/", 1)[-1]


def split_key(key: str) -> tuple[str, str] | None:
    """``arph/<swarm>/<rel>`` -> (swarm, rel); None for a key outside arph's space."""
    parts = key.split("/", 2)
    return (parts[1], parts[2]) if len(parts) == 3 and parts[0] == PREFIX and parts[1] and parts[2] else None


def message_class(rel: str) -> type[Message] | None:
    """The message class a key below ``arph/<swarm>/`` carries (docs/keys.md), or None."""
    if rel in ("pose/ee", "pose/base", "goal", "state", "sense/belt"):
        return {"pose/ee": EePose, "pose/base": BasePose, "goal": Goal, "state": State, "sense/belt": Belt}[rel]
    head, _, name = rel.partition("/")
    if not name or "/" in name:
        return None
    if head == "cmd":
        return BaseCommand if name == BASE else Command
    return {"blackboard": Blackboard, "fault": Fault, "status": Status}.get(head)
