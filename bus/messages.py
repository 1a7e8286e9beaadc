"""Typed bus messages and a validating msgpack codec.

Every payload on the bus is a msgpack map carrying ``"v": 1``. Anything a process receives is
untrusted: ``decode`` turns any bad input into a ``MessageError`` with a one-line reason, so a
garbled or hostile sample can be counted and dropped instead of crashing an agent or poisoning
the control loop with NaN. Validation is driven by one field-spec per dataclass field (the
``check`` in its metadata); constructing a message runs the same checks, so a sender cannot
publish what a receiver would reject. Units: radians, metres, seconds.

The hot messages (every class whose fields are all numbers, short strings, bools or number
vectors: ``State``, ``Command``...) also have a fast path: each check names its msgspec type
(``wire``) and msgspec decodes a payload into a struct of those types in C. It only ever
accepts: anything it refuses, or that it cannot be sure of, takes the checks above, which give
the verdict and the reason. So a payload is accepted, with the same values, exactly when the
checks accept it (``tests/test_bus_codec.py`` holds the two paths to that).
"""

from __future__ import annotations

import functools
import math
import numbers
import operator
import sys
import threading
from collections.abc import Callable
from dataclasses import MISSING, dataclass, field, fields
from typing import Annotated, Any, Literal, TypeVar

import msgpack
import msgspec

VERSION = 1
MAX_PAYLOAD = 64 * 1024  # bytes; larger payloads are rejected before unpacking
MAX_STR = 256  # characters, for every string including map keys
MAX_DEPTH = 8  # nesting of free-form maps (Request.args, Reply.data)
MAX_JOINTS = 64  # joint values in one State
FAULT_KINDS = ("none", "locked", "noisy", "encoder")
ROLES = ("agent", "simulator", "supervisor")

_UNPACK_LIMITS = {
    "max_str_len": 4 * MAX_STR,  # bytes: room for MAX_STR characters of UTF-8
    "max_bin_len": MAX_PAYLOAD,
    "max_array_len": 4096,
    "max_map_len": 1024,
    "max_ext_len": 64,
}


class MessageError(ValueError):
    """A payload or message that does not fit the schema; the text is a one-line reason."""


# --- field checks: each takes (value, where) and returns the normalised value or raises --------------------------

Check = Callable[[Any, str], Any]


def _fail(where: str, what: str, value: Any) -> MessageError:
    return MessageError(f"{where}: expected {what}, got {type(value).__name__}")


_INT64 = (-(2**63), 2**63)


def real(value: Any, where: str) -> float:
    """A finite number; ints are accepted, bools are not."""
    if type(value) is float and math.isfinite(value):  # the common case, first: this runs on every hot message
        return value
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise _fail(where, "a number", value)
    try:
        out = float(value)
    except (OverflowError, ValueError) as exc:
        raise MessageError(f"{where}: number out of range") from exc
    if not math.isfinite(out):
        raise MessageError(f"{where}: number must be finite, got {out}")
    return out


_FINITE = Annotated[float, msgspec.Meta(ge=-sys.float_info.max, le=sys.float_info.max)]  # NaN fails both
_INT = Annotated[int, msgspec.Meta(ge=_INT64[0], le=_INT64[1] - 1)]  # msgspec refuses bools for ints, as here
real.wire = _FINITE  # the msgspec type of what the check accepts: see the fast path below


def integer(value: Any, where: str) -> int:
    """An int in the msgpack range; bools are not ints here."""
    if type(value) is int and _INT64[0] <= value < _INT64[1]:  # the common case, first
        return value
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise _fail(where, "an int", value)
    out = int(value)
    if not -(2**63) <= out < 2**63:  # int64: what every receiver's arrays hold
        raise MessageError(f"{where}: int out of range")
    return out


integer.wire = _INT


def text(value: Any, where: str) -> str:
    if not isinstance(value, str):
        raise _fail(where, "a string", value)
    if len(value) > MAX_STR:
        raise MessageError(f"{where}: string longer than {MAX_STR} characters")
    return value


text.wire = Annotated[str, msgspec.Meta(max_length=MAX_STR)]  # in characters, as len()


def boolean(value: Any, where: str) -> bool:
    if not isinstance(value, bool):
        raise _fail(where, "a bool", value)
    return value


boolean.wire = bool
_NONNEG = {
    integer: Annotated[int, msgspec.Meta(ge=0, le=_INT64[1] - 1)],
    real: Annotated[float, msgspec.Meta(ge=0, le=sys.float_info.max)],
}


def nonneg(check: Check) -> Check:
    def run(value: Any, where: str) -> Any:
        out = check(value, where)
        if out < 0:
            raise MessageError(f"{where}: must be >= 0, got {out}")
        return out

    run.wire = _NONNEG.get(check)
    return run


def optional(check: Check) -> Check:
    def run(value: Any, where: str) -> Any:
        return None if value is None else check(value, where)

    inner = getattr(check, "wire", None)
    run.wire = None if inner is None else inner | None
    return run


def choice(*options: str) -> Check:
    def run(value: Any, where: str) -> str:
        if text(value, where) not in options:
            raise MessageError(f"{where}: {value!r} is not one of {', '.join(options)}")
        return value

    run.wire = Literal[options] if all(len(o) <= MAX_STR for o in options) else None
    return run


def _numbers(value: list | tuple, where: str) -> tuple[float, ...]:
    # Fast path: all floats with a finite sum are all finite (NaN or inf anywhere makes the sum NaN or inf);
    # anything else (ints, an overflowing sum, garbage) takes the element-wise check and its reason.
    if all(type(x) is float for x in value) and math.isfinite(sum(value)):
        return tuple(value)
    return tuple(real(x, f"{where}[{i}]") for i, x in enumerate(value))


def _vector_wire(lengths: tuple[int, ...]) -> Any:
    """Finite floats, as many as the shortest to the longest of ``lengths`` (the gaps between: ``run.gaps``)."""
    return Annotated[tuple[_FINITE, ...], msgspec.Meta(min_length=min(lengths), max_length=max(lengths))]


def vector(*lengths: int) -> Check:
    """A list or tuple of finite numbers whose length is one of ``lengths``; normalised to a tuple of floats."""

    def run(value: Any, where: str) -> tuple[float, ...]:
        if not isinstance(value, list | tuple):
            raise _fail(where, "a list of numbers", value)
        if len(value) not in lengths:
            allowed = " or ".join(map(str, lengths))
            raise MessageError(f"{where}: expected {allowed} numbers, got {len(value)}")
        return _numbers(value, where)

    run.wire = _vector_wire(lengths)
    run.gaps = frozenset(lengths) if len(set(lengths)) <= max(lengths) - min(lengths) else None  # e.g. 0, 2 or 3
    return run


def floats(most: int) -> Check:
    """A list or tuple of 1 to ``most`` finite numbers; normalised to a tuple of floats."""

    def run(value: Any, where: str) -> tuple[float, ...]:
        if not isinstance(value, list | tuple):
            raise _fail(where, "a list of numbers", value)
        if not 1 <= len(value) <= most:
            raise MessageError(f"{where}: expected 1 to {most} numbers, got {len(value)}")
        return _numbers(value, where)

    run.wire, run.gaps = _vector_wire((1, most)), None
    return run


def _mapping(value: Any, where: str, item: Callable[[Any, str, int], Any], depth: int) -> dict[str, Any]:
    if not isinstance(value, dict):
        raise _fail(where, "a map", value)
    return {text(k, f"{where} key"): item(v, f"{where}[{k!r}]", depth + 1) for k, v in value.items()}


def _scalar(value: Any, where: str) -> Any:
    if value is None or isinstance(value, bool):
        return value
    if isinstance(value, str):
        return text(value, where)
    return integer(value, where) if isinstance(value, numbers.Integral) else real(value, where)


def _telemetry_value(value: Any, where: str, depth: int) -> Any:
    if isinstance(value, list | tuple):
        return tuple(real(x, f"{where}[{i}]") for i, x in enumerate(value))
    return _scalar(value, where)


def _tree_value(value: Any, where: str, depth: int) -> Any:
    """Any JSON-like value: nil, bool, int, finite float, short string, list or str-keyed map, bounded depth."""
    if depth > MAX_DEPTH:
        raise MessageError(f"{where}: nested deeper than {MAX_DEPTH}")
    if isinstance(value, dict):
        return _mapping(value, where, _tree_value, depth)
    if isinstance(value, list | tuple):
        return [_tree_value(x, f"{where}[{i}]", depth + 1) for i, x in enumerate(value)]
    return _scalar(value, where)


def telemetry(value: Any, where: str) -> dict[str, Any]:
    """Flat map str -> int|float|str|bool|nil|list of numbers (lists become tuples)."""
    return _mapping(value, where, _telemetry_value, 0)


def tree(value: Any, where: str) -> dict[str, Any]:
    """Free-form map for control queries and replies."""
    return _mapping(value, where, _tree_value, 0)


# --- messages -------------------------------------------------------------------------------------------------------


def spec(check: Check, **kw: Any) -> Any:
    """Declare a message field with the check that validates it on construction and on decode."""
    return field(metadata={"check": check}, **kw)


class Message:
    """Base of all bus messages: validates and normalises every field on construction."""

    def __post_init__(self) -> None:
        wire = _wire(type(self))
        if wire is not None and wire.vectors:  # what a receiver would decode of it, when the fast path is sure
            values = wire.accept(wire.pack(self))
            if values is not None:
                self.__dict__.update(values)
                return
        for name, check, where in _checks(type(self)):
            object.__setattr__(self, name, check(getattr(self, name), where))


@functools.cache
def _checks(cls: type) -> tuple[tuple[str, Check, str], ...]:
    """Each field's name, check and error prefix, computed once per class (``fields`` is slow per message)."""
    return tuple((f.name, f.metadata["check"], f"{cls.__name__}.{f.name}") for f in fields(cls))


@functools.cache
def _required(cls: type) -> tuple[str, ...]:
    return tuple(f.name for f in fields(cls) if f.default is MISSING and f.default_factory is MISSING)


@functools.cache
def _defaults(cls: type) -> dict[str, Callable[[], Any]]:
    return {f.name: f.default_factory if f.default is MISSING else functools.partial(lambda v: v, f.default)
            for f in fields(cls) if f.default is not MISSING or f.default_factory is not MISSING}  # fmt: skip


@dataclass(frozen=True)
class Blackboard(Message):
    """A joint's measured angle, published by the simulator each tick."""

    q: float = spec(real)
    tick: int = spec(integer)
    t: float = spec(real)
    g: int = spec(nonneg(integer), default=0)  # the simulator's goal sequence number in effect at this tick


@dataclass(frozen=True)
class EePose(Message):
    """End-effector position (2-D or 3-D)."""

    p: tuple[float, ...] = spec(vector(2, 3))
    tick: int = spec(integer)
    t: float = spec(real)
    g: int = spec(nonneg(integer), default=0)  # the simulator's goal sequence number in effect at this tick
    goal: tuple[float, ...] = spec(vector(0, 2, 3), default=())  # that goal (it moves within an episode: follow)


@dataclass(frozen=True)
class State(Message):
    """One whole tick in one sample, published by the simulator beside ``blackboard/*`` and ``pose/ee``:
    an agent then decodes one message per tick instead of one per joint, and needs no goal query."""

    tick: int = spec(integer)
    t: float = spec(real)
    q: tuple[float, ...] = spec(floats(MAX_JOINTS))  # every joint as its blackboard reads it (encoder faults too)
    ee: tuple[float, ...] = spec(vector(2, 3))  # as on pose/ee
    g: int = spec(nonneg(integer), default=0)  # the goal sequence number in effect at this tick ...
    goal: tuple[float, ...] = spec(vector(0, 2, 3), default=())  # ... that goal (empty before the first) ...
    since: int = spec(nonneg(integer), default=0)  # ... and the tick from which it holds (as the goal queryable says)
    base: tuple[float, ...] = spec(vector(0, 3), default=())  # mobile arms: the base pose x, y, heading ...
    vw: tuple[float, ...] = spec(vector(0, 2), default=())  # ... and the (v, w) that drove it to this tick


@dataclass(frozen=True)
class BasePose(Message):
    """Mobile base pose: x, y, heading."""

    p: tuple[float, ...] = spec(vector(3))
    tick: int = spec(integer)
    t: float = spec(real)


@dataclass(frozen=True)
class Goal(Message):
    p: tuple[float, ...] = spec(vector(2, 3))
    seq: int = spec(nonneg(integer), default=0)  # set by the simulator when it answers a goal query ...
    since: int = spec(nonneg(integer), default=0)  # ... with the tick from which that goal holds
    follow: bool = spec(boolean, default=False)  # put by a trajectory: move the goal, same episode (no new seq)


@dataclass(frozen=True)
class Command(Message):
    """A joint's angle step (rad) for the next tick, answering simulator tick ``tick``.  A mobile arm's joint
    agents answer a tick in rounds (``agents/msma.py`` ROUNDS), each revising the last: ``round`` counts
    them, ``final`` marks the last (the simulator drives the newest; in lockstep it waits for the final)."""

    dq: float = spec(real)
    tick: int = spec(integer)
    round: int = spec(nonneg(integer), default=0)
    final: bool = spec(boolean, default=True)


@dataclass(frozen=True)
class BaseCommand(Message):
    """Base velocity: linear m/s, angular rad/s."""

    lin: float = spec(real)
    ang: float = spec(real)
    tick: int = spec(integer)


@dataclass(frozen=True)
class Fault(Message):
    """Injected joint fault. ``q`` is the locked target angle (None: where it is); ``amp`` is noise rad/tick."""

    kind: str = spec(choice(*FAULT_KINDS))
    q: float | None = spec(optional(real), default=None)
    amp: float = spec(nonneg(real), default=0.0)


@dataclass(frozen=True)
class Status(Message):
    """Periodic self-report of any process; ``info`` holds free telemetry (direction, step, ...)."""

    name: str = spec(text)
    role: str = spec(choice(*ROLES))
    pid: int = spec(nonneg(integer))
    tick: int = spec(integer)
    t: float = spec(real)
    state: str = spec(text)
    dropped: int = spec(nonneg(integer), default=0)
    info: dict[str, Any] = spec(telemetry, default_factory=dict)
    zid: str = spec(text, default="")  # the sender's zenoh session id (the supervisor binds a process to it)


@dataclass(frozen=True)
class Request(Message):
    """Arguments of a control query."""

    args: dict[str, Any] = spec(tree, default_factory=dict)


@dataclass(frozen=True)
class Reply(Message):
    """Answer to a control query; ``reason`` is empty when ``ok``."""

    ok: bool = spec(boolean)
    reason: str = spec(text, default="")
    data: dict[str, Any] = spec(tree, default_factory=dict)


# --- the fast path ----------------------------------------------------------------------------------------------


_ENCODER = msgspec.msgpack.Encoder()
_asdict = msgspec.structs.asdict


class _Wire:
    """A message class as a msgspec struct of its checks' types (``"v"`` first, then the fields in order):
    decodes in C what the checks would accept, and packs a message into the very bytes ``msgpack.packb``
    makes of its map (the same keys in the same order, floats as float64, ints in their shortest form)."""

    def __init__(self, cls: type, checks: tuple[tuple[str, Check, str], ...]):
        found = {f.name: f for f in fields(cls)}
        spec = [("v", Annotated[int, msgspec.Meta(ge=VERSION, le=VERSION)])]
        for name, check, _ in checks:
            f = found[name]
            if f.default is not MISSING:
                spec.append((name, check.wire, f.default))
            elif f.default_factory is not MISSING:
                spec.append((name, check.wire, msgspec.field(default_factory=f.default_factory)))
            else:
                spec.append((name, check.wire))
        # unknown keys go the slow way (which ignores them, however odd they are); gc: structs of numbers
        self.struct = msgspec.defstruct(f"{cls.__name__}Wire", spec, forbid_unknown_fields=True, gc=False)
        self.decode = msgspec.msgpack.Decoder(self.struct).decode
        self.encode = _ENCODER.encode
        self.names = tuple(name for name, _, _ in checks)
        get = operator.attrgetter(*self.names)
        self.values = get if len(self.names) > 1 else lambda m: (get(m),)
        # Built from vectors, a message is checked by a round trip through msgspec (State: 8 -> 4 us); a few
        # numbers alone cost less checked in Python (Command: 1.1 us against 1.5).
        self.vectors = any(hasattr(check, "gaps") for _, check, _ in checks)  # every vector check has gaps (or None)
        # vectors whose lengths have gaps (0, 2 or 3): msgspec checks the range, this the gaps
        self.gaps = tuple((name, check.gaps) for name, check, _ in checks if getattr(check, "gaps", None))

    def pack(self, msg: Message) -> bytes | None:
        """The payload of ``msg``'s fields as they are (None: a value msgspec does not pack, e.g. a numpy scalar)."""
        try:
            return self.encode(self.struct(VERSION, *self.values(msg)))
        except Exception:
            return None

    def payload(self, fields: dict[str, Any]) -> bytes | None:
        """The payload of a message built from ``fields``, as construction checks it and ``encode`` packs it
        (None: ask the message itself): one pack and one check, without building the message."""
        try:
            values = self.accept(self.encode(self.struct(VERSION, **fields)))
        except Exception:  # a value msgspec does not pack (a numpy scalar), an unknown field...
            return None
        return None if values is None else self.encode(self.struct(VERSION, **values))

    def view(self, data: Any) -> msgspec.Struct | None:
        """The payload as the struct of its fields (``v`` first) when the checks certainly accept it, with the
        values they would give; None: ask the checks. Only a fixmap (at most 15 entries) is taken: no limit of
        ``_UNPACK_LIMITS`` can bind on it before a field's type does (a field holds at most MAX_JOINTS numbers
        or MAX_STR characters)."""
        if not data or not 0x80 <= data[0] <= 0x8F:
            return None
        try:
            fields = self.decode(data)
        except Exception:  # malformed, a wrong type, an unknown key...: the checks decide, and say why
            return None
        for name, lengths in self.gaps:
            if len(getattr(fields, name)) not in lengths:
                return None
        return fields

    def accept(self, data: Any) -> dict[str, Any] | None:
        """``view``'s fields by name (without ``v``), normalised as the checks would; None: ask the checks."""
        fields = self.view(data)
        if fields is None:
            return None
        values = _asdict(fields)
        del values["v"]
        return values


@functools.cache
def _wire(cls: type) -> _Wire | None:
    """``cls``'s fast path, or None when a field has no msgspec type (free-form maps: Status, Request, Reply)."""
    checks = _checks(cls)
    if not checks or any(getattr(check, "wire", None) is None for _, check, _ in checks):
        return None
    return _Wire(cls, checks)


MESSAGE_TYPES: tuple[type[Message], ...] = (
    Blackboard, EePose, State, BasePose, Goal, Command, BaseCommand, Fault, Status, Request, Reply,
)  # fmt: skip

M = TypeVar("M", bound=Message)


# --- codec ----------------------------------------------------------------------------------------------------------


def encode(msg: Message) -> bytes:
    """Pack a message as a msgpack map with the schema version; raises MessageError if it would be too big."""
    if not isinstance(msg, Message):
        raise MessageError(f"cannot encode {type(msg).__name__}: not a bus message")
    wire = _wire(type(msg))
    data = None if wire is None else wire.pack(msg)
    if data is None:
        payload = {"v": VERSION}
        for name, _, _ in _checks(type(msg)):
            payload[name] = getattr(msg, name)
        data = msgpack.packb(payload, use_bin_type=True)
    if len(data) > MAX_PAYLOAD:
        raise MessageError(f"{type(msg).__name__}: encoded size {len(data)} exceeds {MAX_PAYLOAD} bytes")
    return data


def payload(cls: type[Message], **fields: Any) -> bytes:
    """``encode(cls(**fields))``, the same bytes and the same errors, without building the message when the
    fast path is sure of it (a simulator's ``State`` a tick: one pack and one check instead of two of each)."""
    wire = _wire(cls)
    data = None if wire is None else wire.payload(fields)
    if data is None or len(data) > MAX_PAYLOAD:
        return encode(cls(**fields))
    return data


def decode(cls: type[M], data: bytes | bytearray | memoryview) -> M:
    """Unpack and validate ``data`` as a ``cls``; any bad input raises MessageError. Unknown keys are ignored."""
    name = cls.__name__
    if not isinstance(data, bytes | bytearray | memoryview):
        raise MessageError(f"{name}: payload must be bytes, got {type(data).__name__}")
    if len(data) > MAX_PAYLOAD:
        raise MessageError(f"{name}: payload of {len(data)} bytes exceeds {MAX_PAYLOAD}")
    wire = _wire(cls)
    values = None if wire is None else wire.accept(data)
    if values is None:
        values = _checked(cls, data)
    # The fields as cls(**values) would hold them, checked once: its __init__ would check them all again.
    msg = object.__new__(cls)
    msg.__dict__.update(values)
    return msg


def _checked(cls: type[Message], data: bytes | bytearray | memoryview) -> dict[str, Any]:
    """The fields of a payload by the checks: every verdict of the codec, and the reason of every refusal."""
    name = cls.__name__
    try:
        obj = msgpack.unpackb(data, raw=False, strict_map_key=True, **_UNPACK_LIMITS)
    except Exception as exc:  # msgpack raises many types (ValueError, TypeError, UnicodeDecodeError, StackError...)
        raise MessageError(f"{name}: not valid msgpack ({type(exc).__name__})") from exc
    if not isinstance(obj, dict):
        raise MessageError(f"{name}: payload is not a map")
    if "v" not in obj:
        raise MessageError(f"{name}: missing field 'v'")
    version = obj["v"]
    if type(version) is not int or version != VERSION:
        raise MessageError(f"{name}: unknown schema version {version!r:.40}")
    for key in _required(cls):
        if key not in obj:
            raise MessageError(f"{name}: missing field {key!r}")
    defaults = _defaults(cls)
    values = {}
    try:
        for key, check, where in _checks(cls):
            values[key] = check(obj[key] if key in obj else defaults[key](), where)
    except MessageError:
        raise
    except Exception as exc:  # defensive: a check must never leak another error type
        raise MessageError(f"{name}: invalid payload ({type(exc).__name__})") from exc
    return values


def read_or_drop(cls: type[M], data: Any, counter: DropCounter, reason: str | None = None) -> Any:
    """``decode_or_drop`` for a hot path that only reads the fields (the simulator's commands, an agent's tick):
    the same verdict and the same values, as the fast path's struct of them when it is sure of the payload
    (no message built: 0.9 against 1.8 µs for a ``State``), else as the message the checks build."""
    wire = _wire(cls)
    if wire is not None and type(data) is bytes and len(data) <= MAX_PAYLOAD:
        fields = wire.view(data)
        if fields is not None:
            return fields
    return decode_or_drop(cls, data, counter, reason)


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
    except Exception as exc:
        counter.count(reason or cls.__name__, str(exc))
        return None
