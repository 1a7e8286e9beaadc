"""Typed bus messages and the msgpack codec that validates them: each message defined once.

A message is a ``msgspec.Struct`` whose annotations carry its bounds (finite floats, int64 ticks,
vector lengths, string sizes, the choices of a field); ``__post_init__`` says what bounds cannot
(a vector of 0, 2 or 3 numbers, a free-form tree's depth).  On the wire a payload is a msgpack map
whose first key ``v`` is the schema version, then the fields in order.  Anything a process receives
is untrusted: ``decode`` turns any bad input into a ``MessageError`` with a one-line reason naming the
field, so a garbled or hostile sample is counted and dropped instead of crashing an agent or poisoning
the loop with NaN.  ``encode`` sends only what a receiver would accept, exactly as it would read it.
Units: radians, metres, seconds.
"""

from __future__ import annotations

import functools
import math
import re
import sys
import threading
from typing import Annotated, Any, Literal, TypeVar

import msgspec

VERSION = 2  # 2: one name per concept (the goal sequence is ``seq``, the base's velocity ``vw``)
MAX_PAYLOAD = 64 * 1024  # bytes; larger payloads are rejected before unpacking
MAX_STR = 256  # characters, for every string including map keys
MAX_DEPTH = 8  # nesting of free-form maps (Request.args, Reply.data)
MAX_JOINTS = 64  # joint values in one State
MAX_BELT = 32  # ranges of one belt
FAULT_KINDS = ("none", "locked", "noisy", "encoder")
ROLES = ("agent", "simulator", "supervisor")

Finite = Annotated[float, msgspec.Meta(ge=-sys.float_info.max, le=sys.float_info.max)]  # NaN fails both
NonNegative = Annotated[float, msgspec.Meta(ge=0.0, le=sys.float_info.max)]
Int = Annotated[int, msgspec.Meta(ge=-(2**63), le=2**63 - 1)]  # int64: what every receiver's arrays hold
Count = Annotated[int, msgspec.Meta(ge=0, le=2**63 - 1)]
Text = Annotated[str, msgspec.Meta(max_length=MAX_STR)]


def Vector(most: int, least: int = 0) -> Any:  # noqa: N802 (a type, spelled as one)
    return Annotated[tuple[Finite, ...], msgspec.Meta(min_length=least, max_length=most)]


Point = Vector(3, 2)  # a 2-D or 3-D position
Telemetry = dict[Text, Int | Finite | Text | bool | None | tuple[Finite, ...]]


class MessageError(ValueError):
    """A payload or message that does not fit the schema; the text is a one-line reason."""


class Message(msgspec.Struct, frozen=True, gc=False, tag_field="v"):
    """Base of all bus messages."""


class _Unsent(Message, tag=-1):
    """A version no sender uses: decoding a message as a union with it makes ``v`` required."""


def _no_position_of_one(name: str, value: tuple[float, ...]) -> None:
    if len(value) == 1:
        raise MessageError(f"{name}: expected 0, 2 or 3 numbers, got 1")


def _quaternions(name: str, *values: tuple[float, ...]) -> None:
    if any(len(v) not in (0, 4) for v in values):
        raise MessageError(f"{name}: an orientation is 0 or 4 numbers (a quaternion w, x, y, z)")


Quat = Vector(4)  # an orientation, a quaternion w, x, y, z; empty for none


class Blackboard(Message, tag=VERSION):
    """A joint's measured angle, published by the simulator each tick."""

    q: Finite
    tick: Int
    t: Finite
    seq: Count = 0  # the simulator's goal sequence number in effect at this tick


class EePose(Message, tag=VERSION):
    """End-effector position (2-D or 3-D)."""

    p: Point
    tick: Int
    t: Finite
    seq: Count = 0  # the goal sequence number in effect at this tick ...
    goal: Vector(3) = ()  # ... and that goal (it moves within an episode: follow)
    quat: Quat = ()  # the end effector's orientation (spatial arms) ...
    goal_quat: Quat = ()  # ... and the goal's (a pose goal)
    clearance: Finite | None = None  # mobile arms: metres between the arm and everything else (negative: contact)

    def __post_init__(self) -> None:
        _no_position_of_one("EePose.goal", self.goal)
        _quaternions("EePose", self.quat, self.goal_quat)


class State(Message, tag=VERSION):
    """One whole tick in one sample, published by the simulator beside ``blackboard/*`` and ``pose/ee``:
    an agent then decodes one message per tick instead of one per joint, and needs no goal query."""

    tick: Int
    t: Finite
    q: Vector(MAX_JOINTS, 1)  # every joint as its blackboard reads it (encoder faults too)
    ee: Point  # as on pose/ee
    seq: Count = 0  # the goal sequence number in effect at this tick ...
    goal: Vector(3) = ()  # ... that goal (empty before the first) ...
    since: Count = 0  # ... and the tick from which it holds (as the goal queryable says)
    base: Vector(3) = ()  # mobile arms: the base pose x, y, heading ...
    vw: Vector(2) = ()  # ... and the (v, w) that drove it to this tick
    quat: Quat = ()  # the end effector's orientation (spatial arms) ...
    goal_quat: Quat = ()  # ... and the goal's (a pose goal)
    clearance: Finite | None = None  # mobile arms: as on pose/ee ...
    collisions: Count = 0  # ... the contacts the simulator has stopped ...
    belt: Vector(MAX_BELT) = ()  # ... and the belt's ranges (m), as on sense/belt

    def __post_init__(self) -> None:
        _no_position_of_one("State.goal", self.goal)
        _quaternions("State", self.quat, self.goal_quat)
        if len(self.base) not in (0, 3) or len(self.vw) not in (0, 2):
            raise MessageError("State: base is 0 or 3 numbers, vw 0 or 2")


class BasePose(Message, tag=VERSION):
    """Mobile base pose: x, y, heading."""

    p: Vector(3, 3)
    tick: Int
    t: Finite


class Belt(Message, tag=VERSION):
    """The ultrasonic belt's ranges (m), sensor by sensor from the right; ``max_m`` where it heard no echo."""

    ranges: Vector(MAX_BELT, 1)
    tick: Int
    t: Finite
    max_m: NonNegative = 3.0


class Goal(Message, tag=VERSION):
    p: Point
    seq: Count = 0  # set by the simulator when it answers a goal query ...
    since: Count = 0  # ... with the tick from which that goal holds
    follow: bool = False  # put by a trajectory: move the goal, same episode (no new seq)
    quat: Quat = ()  # a pose goal: the gripper's orientation too (spatial arms)

    def __post_init__(self) -> None:
        _quaternions("Goal", self.quat)


class Command(Message, tag=VERSION):
    """A joint's angle step (rad) for the next tick, answering simulator tick ``tick``.  A mobile arm's joint
    agents answer a tick in rounds (``agents/team.py`` ROUNDS), each revising the last: ``round`` counts
    them, ``final`` marks the last (the simulator drives the newest; in lockstep it waits for the final)."""

    dq: Finite
    tick: Int
    round: Count = 0
    final: bool = True


class BaseCommand(Message, tag=VERSION):
    """Base velocity (v, w): linear m/s, angular rad/s, answering simulator tick ``tick``."""

    vw: Vector(2, 2)
    tick: Int


class Fault(Message, tag=VERSION):
    """Injected joint fault. ``q`` is the locked target angle (None: where it is); ``amp`` is noise rad/tick."""

    kind: Literal[FAULT_KINDS]
    q: Finite | None = None
    amp: NonNegative = 0.0


class Status(Message, tag=VERSION):
    """Periodic self-report of any process; ``info`` holds free telemetry (direction, step, ...)."""

    name: Text
    role: Literal[ROLES]
    pid: Count
    tick: Int
    t: Finite
    state: Text
    dropped: Count = 0
    info: Telemetry = {}
    zid: Text = ""  # the sender's zenoh session id (the supervisor binds a process to it)


class Request(Message, tag=VERSION):
    """Arguments of a control query."""

    args: dict[Text, Any] = {}

    def __post_init__(self) -> None:
        _tree(self.args, "Request.args", 0)


class Reply(Message, tag=VERSION):
    """Answer to a control query; ``reason`` is empty when ``ok``."""

    ok: bool
    reason: Text = ""
    data: dict[Text, Any] = {}

    def __post_init__(self) -> None:
        _tree(self.data, "Reply.data", 0)


def _tree(value: Any, where: str, depth: int) -> None:
    """A JSON-like value: nil, bool, int64, finite float, short string, list or str-keyed map, bounded depth."""
    if depth > MAX_DEPTH:
        raise MessageError(f"{where}: nested deeper than {MAX_DEPTH}")
    if isinstance(value, dict):
        for k, v in value.items():
            if not isinstance(k, str) or len(k) > MAX_STR:
                raise MessageError(f"{where}: keys are strings of at most {MAX_STR} characters")
            _tree(v, f"{where}[{k!r:.40}]", depth + 1)
    elif isinstance(value, list | tuple):
        for i, v in enumerate(value):
            _tree(v, f"{where}[{i}]", depth + 1)
    elif isinstance(value, float):
        if not math.isfinite(value):
            raise MessageError(f"{where}: number must be finite, got {value}")
    elif isinstance(value, str):
        if len(value) > MAX_STR:
            raise MessageError(f"{where}: string longer than {MAX_STR} characters")
    elif isinstance(value, int) and not isinstance(value, bool):
        if not -(2**63) <= value < 2**63:
            raise MessageError(f"{where}: int out of range")
    elif value is not None and not isinstance(value, bool):
        raise MessageError(f"{where}: expected a JSON-like value, got {type(value).__name__}")


MESSAGE_TYPES = (Blackboard, EePose, State, BasePose, Belt, Goal, Command, BaseCommand, Fault, Status, Request, Reply)

M = TypeVar("M", bound=Message)


# --- codec ----------------------------------------------------------------------------------------------------------


def _plain(obj: Any) -> Any:
    """numpy scalars and arrays as the Python numbers and lists they hold (the only foreign types sent)."""
    for convert in ("tolist", "item"):
        if hasattr(obj, convert):
            return getattr(obj, convert)()
    raise TypeError(f"cannot send a {type(obj).__name__}")


_ENCODER = msgspec.msgpack.Encoder(enc_hook=_plain)
_FINITE_BOUND = re.compile(r"`float` [<>]= -?1\.7976931348623157e\+308")


@functools.cache
def _decoder(cls: type[M]) -> msgspec.msgpack.Decoder:
    return msgspec.msgpack.Decoder(cls | _Unsent)


def refusal(cls: type, exc: Exception) -> MessageError:
    """``exc`` of msgspec as the one-line MessageError of a ``cls``."""
    text = _FINITE_BOUND.sub("a finite number", " ".join(str(exc).split()))
    return MessageError((text if text.startswith(cls.__name__) else f"{cls.__name__}: {text}")[: 2 * MAX_STR])


def encode(msg: Message) -> bytes:
    """The payload of ``msg`` as a receiver will decode it; MessageError if a receiver would refuse it."""
    cls = type(msg)
    if not isinstance(msg, Message) or cls is _Unsent:
        raise MessageError(f"cannot encode {cls.__name__}: not a bus message")
    try:
        checked = _decoder(cls).decode(_ENCODER.encode(msg))
    except (msgspec.ValidationError, TypeError, OverflowError, ValueError) as exc:
        raise refusal(cls, exc) from None
    data = _ENCODER.encode(checked)  # as it is read: ints of float fields as floats, lists as tuples
    if len(data) > MAX_PAYLOAD:
        raise MessageError(f"{cls.__name__}: encoded size {len(data)} exceeds {MAX_PAYLOAD} bytes")
    return data


def decode(cls: type[M], data: bytes | bytearray | memoryview) -> M:
    """Unpack and validate ``data`` as a ``cls``; any bad input raises MessageError. Unknown keys are ignored."""
    name = cls.__name__
    if not isinstance(data, bytes | bytearray | memoryview):
        raise MessageError(f"{name}: payload must be bytes, got {type(data).__name__}")
    if len(data) > MAX_PAYLOAD:
        raise MessageError(f"{name}: payload of {len(data)} bytes exceeds {MAX_PAYLOAD}")
    try:
        msg = _decoder(cls).decode(data)
    except msgspec.ValidationError as exc:
        raise refusal(cls, exc) from None
    except Exception as exc:  # malformed msgpack, nesting too deep for the stack...
        raise MessageError(f"{name}: not valid msgpack ({type(exc).__name__})") from None
    if type(msg) is not cls:
        raise MessageError(f"{name}: unknown schema version")
    return msg


class DropCounter:
    """Thread-safe tally of dropped messages by reason (e.g. a key or a message type)."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._counts: dict[str, int] = {}
        self.last_error = ""

    def count(self, reason: str, error: str = "") -> None:
        with self._lock:
            self._counts[reason] = self._counts.get(reason, 0) + 1
            if error:
                self.last_error = error

    @property
    def total(self) -> int:
        with self._lock:
            return sum(self._counts.values())

    def by_reason(self) -> dict[str, int]:
        with self._lock:
            return dict(self._counts)


def decode_or_drop(cls: type[M], data: Any, counter: DropCounter, reason: str | None = None) -> M | None:
    """Decode, or count the drop under ``reason`` (default: the class name) and return None. Never raises."""
    try:
        return decode(cls, data)
    except MessageError as exc:
        counter.count(reason or cls.__name__, str(exc))
        return None
