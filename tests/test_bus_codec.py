"""The codec is the trust boundary: anything off the wire is either a valid message or a MessageError."""

import math
import threading

import msgpack
import msgspec
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from arph.bus.messages import (
    MAX_PAYLOAD,
    MESSAGE_TYPES,
    VERSION,
    BaseCommand,
    BasePose,
    Belt,
    Blackboard,
    Command,
    DropCounter,
    EePose,
    Fault,
    Goal,
    MessageError,
    Reply,
    Request,
    State,
    Status,
    decode,
    decode_or_drop,
    encode,
)

SAMPLES = [
    Blackboard(q=0.5, tick=3, t=0.03),
    EePose(p=(0.1, 0.2), tick=1, t=0.01),
    EePose(p=(0.1, 0.2, 0.3), tick=1, t=0.01),
    State(tick=4, t=0.04, q=(0.1, -0.2, 0.3, 0.0, 1.5), ee=(0.5, 0.3), seq=2, goal=(0.4, 0.5), since=1),
    State(tick=0, t=0.0, q=(0.0,), ee=(0.1, 0.2, 0.3)),
    State(tick=5, t=0.3, q=(0.0, 2.1), ee=(0.1, 0.2, 0.3), base=(0.0, -0.15, 1.57), vw=(0.03, -0.09)),
    State(tick=6, t=0.3, q=(0.0, 2.1), ee=(0.1, 0.2, 0.3), base=(0.0, -0.15, 1.57), vw=(0.03, -0.09), clearance=0.12,
          collisions=2, belt=(3.0, 1.25, 0.05)),
    EePose(p=(0.1, 0.2, 0.3), tick=1, t=0.01, clearance=-0.004),
    BasePose(p=(1.0, -2.0, math.pi), tick=7, t=0.7),
    Belt(ranges=(3.0, 2.5, 0.4, 3.0, 3.0, 0.05, 1.0, 3.0), tick=7, t=0.7),
    Goal(p=(0.4, 0.5)),
    Goal(p=(0.4, 0.5, 0.6)),
    Command(dq=-0.01, tick=42),
    BaseCommand(vw=(0.2, -0.1), tick=42),
    Fault(kind="none"),
    Fault(kind="locked", q=1.2),
    Fault(kind="noisy", amp=0.05),
    Fault(kind="encoder"),
    Status(name="joint1", role="agent", pid=123, tick=9, t=1.5, state="running", dropped=2, zid="ab12",
           info={"direction": -1, "step": 0.01, "mode": "climb", "stuck": False, "last": None, "dq": (0.1, 2.0)}),
    Status(name="sim", role="simulator", pid=1, tick=0, t=0.0, state="idle"),
    Request(args={"joint": "joint2", "kind": "locked", "nested": {"a": [1, 2.5, "x", None, {"b": True}]}}),
    Reply(ok=True),
    Reply(ok=False, reason="no such joint", data={"known": ["joint1", "joint2"]}),
]  # fmt: skip

# The bytes each message is on the wire: a change here breaks every process of another version.
GOLDEN = {
    "Blackboard": "85a17602a171cb3fe0000000000000a47469636b03a174cb3f9eb851eb851eb8a373657100",
    "Goal": "86a17602a17092cb3fd999999999999acb3fe0000000000000a373657100a573696e636500a6666f6c6c6f77c2a47175617490",
    "Command": "85a17602a26471cbbf847ae147ae147ba47469636b2aa5726f756e6400a566696e616cc3",
    "BaseCommand": "83a17602a2767792cb3fc999999999999acbbfb999999999999aa47469636b2a",
    "Fault": "84a17602a46b696e64a46e6f6e65a171c0a3616d70cb0000000000000000",
}


def test_a_goal_without_an_orientation_is_the_position_goal_it_was():
    """A field added with a default is read from a sender that does not write it, and ignored by a receiver
    that does not know it: the goal of the version before (no ``quat``) is the same position goal."""
    before = bytes.fromhex("85a17602a17092cb3fd999999999999acb3fe0000000000000a373657100a573696e636500a6666f6c6c6f77c2")
    goal = decode(Goal, before)
    assert goal.p == (0.4, 0.5) and goal.quat == ()
    assert decode(Goal, encode(Goal(p=(0.1, 0.2, 0.3), quat=(1.0, 0, 0, 0)))).quat == (1.0, 0, 0, 0)
    with pytest.raises(MessageError, match="Goal: an orientation is 0 or 4 numbers"):
        decode(Goal, encode(Goal(p=(0.1, 0.2, 0.3))).replace(b"\xa4quat\x90", b"\xa4quat\x91\x00"))


def _raw(cls, **overrides):
    """A well-formed payload for ``cls`` with some fields replaced (``_DELETE`` removes one)."""
    base = next(m for m in SAMPLES if type(m) is cls)
    payload = msgpack.unpackb(encode(base))
    for k, v in overrides.items():
        if v is _DELETE:
            payload.pop(k, None)
        else:
            payload[k] = v
    return msgpack.packb(payload, use_bin_type=True)


_DELETE = object()


@pytest.mark.parametrize("msg", SAMPLES, ids=lambda m: type(m).__name__)
def test_round_trip(msg):
    data = encode(msg)
    assert isinstance(data, bytes)
    assert next(iter(msgpack.unpackb(data))) == "v" and msgpack.unpackb(data)["v"] == VERSION  # the version first
    back = decode(type(msg), data)
    assert back == msg and type(back) is type(msg) and encode(back) == data
    with pytest.raises(AttributeError):  # frozen
        back.tick = 0


@pytest.mark.parametrize("name", sorted(GOLDEN))
def test_golden_bytes(name):
    msg = next(m for m in SAMPLES if type(m).__name__ == name)
    assert encode(msg).hex() == GOLDEN[name]


def test_every_message_has_golden_bytes_of_what_msgpack_makes_of_its_map():
    """The wire is the plain msgpack map of the fields in order, the version first: any msgpack library
    reads and writes it."""
    for msg in SAMPLES:
        fields = {f.encode_name: getattr(msg, f.name) for f in msgspec.structs.fields(type(msg))}
        plain = msgpack.packb({"v": VERSION} | _lists(fields), use_bin_type=True)
        assert encode(msg) == plain, type(msg).__name__


def _lists(value):
    if isinstance(value, dict):
        return {k: _lists(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_lists(v) for v in value]
    return value


def test_wire_format_contract():
    """The contract fields are on the wire as specified; arph's additions (``seq``, ``since``...) are
    optional, so a payload written by any zenoh client with just the contract fields decodes."""
    contract = [
        (Blackboard(q=1.0, tick=2, t=3.0), {"v": VERSION, "q": 1.0, "tick": 2, "t": 3.0}),
        (EePose(p=(1.0, 2.0), tick=2, t=3.0), {"v": VERSION, "p": [1.0, 2.0], "tick": 2, "t": 3.0}),
        (Goal(p=(1.0, 2.0, 3.0)), {"v": VERSION, "p": [1.0, 2.0, 3.0]}),
    ]
    for msg, wire in contract:
        assert wire.items() <= msgpack.unpackb(encode(msg)).items()
        assert decode(type(msg), msgpack.packb(wire)) == msg
    assert msgpack.unpackb(encode(Fault(kind="locked"))) == {"v": VERSION, "kind": "locked", "q": None, "amp": 0.0}


def test_what_is_sent_is_what_is_read():
    """Ints in float fields, lists for tuples, numpy values: encoded as the receiver will decode them."""
    assert encode(Goal(p=[1, 2])) == encode(Goal(p=(1.0, 2.0)))
    assert encode(Command(dq=np.float32(0.5), tick=np.int64(3))) == encode(Command(dq=0.5, tick=3))
    assert encode(Goal(p=np.array([0.1, 0.2]))) == encode(Goal(p=(0.1, 0.2)))
    g = decode(Goal, msgpack.packb({"v": VERSION, "p": [1, 2]}))
    assert g.p == (1.0, 2.0) and all(type(x) is float for x in g.p)


def test_finite_floats_whose_sum_overflows_are_accepted():
    s = decode(State, msgpack.packb({"v": VERSION, "tick": 0, "t": 0.0, "q": [1e308, 1e308, 1], "ee": [0, 0.5]}))
    assert s.q == (1e308, 1e308, 1.0) and all(type(x) is float for x in s.q + s.ee)


def test_extra_keys_ignored():
    data = msgpack.packb({"v": VERSION, "p": [0, 0], "future": {"x": float("nan")}, "more": [1, 2]})
    assert decode(Goal, data) == Goal(p=(0.0, 0.0))


@pytest.mark.parametrize(
    "cls, overrides, reason",
    [
        (Blackboard, {"q": float("nan")}, "finite"),
        (Blackboard, {"q": float("inf")}, "finite"),
        (Blackboard, {"t": -float("inf")}, "finite"),
        (Goal, {"p": [0.0, float("nan")]}, "finite"),
        (Status, {"info": {"x": float("inf")}}, r"finite number - at `\$.info"),
        (Status, {"info": {"x": [1.0, float("nan")]}}, "finite"),
        (Request, {"args": {"a": [{"b": float("nan")}]}}, "finite"),
        (Blackboard, {"v": 1}, "Invalid value 1 - at `\\$.v`"),
        (Blackboard, {"v": -1}, "unknown schema version"),
        (Blackboard, {"v": True}, "at `\\$.v`"),
        (Blackboard, {"v": 2.0}, "at `\\$.v`"),
        (Blackboard, {"v": _DELETE}, "missing required field `v`"),
        (Blackboard, {"tick": _DELETE}, "missing required field `tick`"),
        (Blackboard, {"q": True}, "got `bool`"),
        (Blackboard, {"q": "1.0"}, "got `str`"),
        (Blackboard, {"tick": 1.0}, "Expected `int`, got `float`"),
        (Blackboard, {"tick": False}, "got `bool`"),
        (Blackboard, {"tick": 2**63}, "<= 9223372036854775807"),
        (EePose, {"p": [1.0]}, "length >= 2"),
        (EePose, {"p": [1.0, 2.0, 3.0, 4.0]}, "length <= 3"),
        (EePose, {"p": 1.0}, "Expected `array`"),
        (BasePose, {"p": [1.0, 2.0]}, "length >= 3"),
        (Goal, {"p": [1.0, True]}, "got `bool`"),
        (Fault, {"kind": "melted"}, "Invalid enum value 'melted'"),
        (Fault, {"amp": -0.1}, ">= 0.0"),
        (Fault, {"q": "x"}, "got `str`"),
        (Status, {"role": "god"}, "Invalid enum value 'god'"),
        (Status, {"name": "x" * 257}, "length <= 256"),
        (Status, {"info": {"x": {"nested": 1}}}, "got `object`"),
        (Status, {"info": {"x" * 300: 1}}, "length <= 256"),
        (Status, {"dropped": -1}, ">= 0"),
        (Reply, {"ok": 1}, "Expected `bool`"),
        (Reply, {"data": []}, "Expected `object`"),
        (Request, {"args": {"a": [[[[[[[[[[1]]]]]]]]]]}}, "nested deeper"),
        (Request, {"args": {"a": 2**64 - 1}}, "int out of range"),
        (State, {"q": []}, "length >= 1"),
        (State, {"q": [0.0] * 65}, "length <= 64"),
        (State, {"q": [0.1, float("nan")]}, "finite"),
        (State, {"q": [1e308, 1e308, float("inf")]}, "finite"),
        (State, {"q": [0.1, True]}, "got `bool`"),
        (State, {"ee": [1.0]}, "length >= 2"),
        (State, {"goal": [1.0]}, "0, 2 or 3"),
        (State, {"since": -1}, ">= 0"),
        (State, {"vw": [0.1]}, "vw 0 or 2"),
        (State, {"vw": [0.1, float("nan")]}, "finite"),
        (State, {"q": _DELETE}, "missing required field `q`"),
    ],
)
def test_rejects(cls, overrides, reason):
    with pytest.raises(MessageError, match=reason) as err:
        decode(cls, _raw(cls, **overrides))
    assert str(err.value).startswith(cls.__name__) and "\n" not in str(err.value)


def test_string_of_256_chars_is_fine():
    assert decode(Status, _raw(Status, name="é" * 256)).name == "é" * 256


@pytest.mark.parametrize(
    "data",
    [
        b"",
        b"\xc1",
        b"\x92\x01\x02",
        msgpack.packb([1, 2]),
        msgpack.packb("x"),
        msgpack.packb(None),
        msgpack.packb({"v": VERSION, "p": [0, 0]}) + b"\x00",
        msgpack.packb({1: 2}),
        b"\xa3\xff\xfe\xfd",
        b"\xdd\xff\xff\xff\xff",
        b"\xdf\xff\xff\xff\xff",
        b"\x91" * 5000,
        b"\x82\xa1v\x02\xa4args\x81\xa1a" + b"\x91" * 60000 + b"\x01",  # nesting deeper than the stack
    ],
)
def test_garbage_rejected(data):
    for cls in (Goal, Request):
        with pytest.raises(MessageError):
            decode(cls, data)


def test_huge_payload_rejected_before_unpacking():
    data = msgpack.packb({"v": VERSION, "p": [0, 0], "pad": "x" * MAX_PAYLOAD})
    with pytest.raises(MessageError, match="exceeds"):
        decode(Goal, data)
    with pytest.raises(MessageError, match="exceeds"):
        encode(Request(args={str(i): "x" * 256 for i in range(300)}))


def test_not_bytes_rejected():
    with pytest.raises(MessageError, match="bytes"):
        decode(Goal, "not bytes")  # type: ignore[arg-type]
    assert decode(Goal, bytearray(encode(Goal(p=(1, 2))))) == Goal(p=(1.0, 2.0))


def test_a_sender_cannot_send_what_a_receiver_would_refuse():
    for msg in (Command(dq=float("nan"), tick=1), Goal(p=(1.0,)), Command(dq=0.0, tick=2**64),
                Status(name="x" * 300, role="agent", pid=1, tick=0, t=0.0, state=""), Fault(kind="x")):  # fmt: skip
        with pytest.raises(MessageError):
            encode(msg)
    with pytest.raises(MessageError, match="0, 2 or 3"):
        State(tick=1, t=0.0, q=(1.0,), ee=(0.1, 0.2), goal=(1.0,))  # what a bound cannot say: refused at once
    with pytest.raises(MessageError):
        encode({"v": VERSION})  # type: ignore[arg-type]
    assert issubclass(MessageError, ValueError)


def test_decode_or_drop_counts():
    counter = DropCounter()
    assert decode_or_drop(Goal, encode(Goal(p=(1, 2))), counter) == Goal(p=(1.0, 2.0))
    assert counter.total == 0
    assert decode_or_drop(Goal, b"\xc1", counter) is None
    assert decode_or_drop(Goal, encode(Command(dq=0.0, tick=1)), counter, reason="arph/s/goal") is None
    assert decode_or_drop(Goal, None, counter) is None
    assert counter.total == 3
    assert counter.by_reason() == {"Goal": 2, "arph/s/goal": 1}
    assert "bytes" in counter.last_error  # the last failure was the None payload


def test_drop_counter_threads():
    counter = DropCounter()

    def work():
        for _ in range(1000):
            counter.count("r")

    threads = [threading.Thread(target=work) for _ in range(4)]
    for th in threads:
        th.start()
    for th in threads:
        th.join()
    assert counter.total == 4000 and counter.by_reason() == {"r": 4000}


def test_the_json_schema_of_every_message():
    """What a recording stores beside each channel: from the same definition as the codec."""
    for cls in MESSAGE_TYPES:
        schema = msgspec.json.schema(cls)
        body = schema["$defs"][cls.__name__]
        assert body["required"][0] == "v" and body["properties"]["v"] == {"enum": [VERSION]}
        assert set(body["properties"]) == {"v"} | {f.encode_name for f in msgspec.structs.fields(cls)}


# --- property tests --------------------------------------------------------------------------------------------------

scalars = (
    st.none()
    | st.booleans()
    | st.integers(min_value=-(2**63), max_value=2**64 - 1)
    | st.floats(allow_nan=True, allow_infinity=True)
    | st.text(max_size=300)
)
values = st.recursive(
    scalars,
    lambda inner: st.lists(inner, max_size=6) | st.dictionaries(st.text(max_size=8), inner, max_size=6),
    max_leaves=30,
)


def _finite(value) -> bool:
    if isinstance(value, float):
        return math.isfinite(value)
    if isinstance(value, dict):
        return all(_finite(v) for v in value.values())
    if isinstance(value, list | tuple):
        return all(_finite(v) for v in value)
    return True


def _check_decode(cls, data):
    try:
        msg = decode(cls, data)
    except MessageError as exc:
        assert "\n" not in str(exc)
        return
    assert isinstance(msg, cls)
    assert all(_finite(getattr(msg, f.name)) for f in msgspec.structs.fields(cls))
    assert decode(cls, encode(msg)) == msg  # anything accepted re-encodes to the same message


@settings(max_examples=300, deadline=None)
@given(cls=st.sampled_from(MESSAGE_TYPES), data=st.binary(max_size=10_000))
def test_random_bytes(cls, data):
    _check_decode(cls, data)


@settings(max_examples=300, deadline=None)
@given(cls=st.sampled_from(MESSAGE_TYPES), obj=values)
def test_random_objects(cls, obj):
    _check_decode(cls, msgpack.packb(obj, use_bin_type=True))


@st.composite
def near_miss(draw):
    """A payload with the right field names, a likely version and random values: exercises the field checks."""
    cls = draw(st.sampled_from(MESSAGE_TYPES))
    good = msgpack.unpackb(encode(next(m for m in SAMPLES if type(m) is cls)))
    payload = {}
    for k, v in good.items():
        if draw(st.integers(0, 9)) == 0:
            continue  # drop the field
        payload[k] = draw(st.just(v) | values | st.lists(st.floats(), min_size=1, max_size=4))
    return cls, msgpack.packb(payload, use_bin_type=True)


@settings(max_examples=500, deadline=None)
@given(case=near_miss())
def test_near_miss_payloads(case):
    _check_decode(*case)


@settings(max_examples=300, deadline=None)
@given(case=near_miss())
def test_a_message_built_from_any_values_is_sent_only_if_it_is_received(case):
    """Build a message from near-miss values (as a buggy sender would): either encode refuses it, or what
    it sends decodes to the same message."""
    cls, data = case
    values = msgpack.unpackb(data)
    values.pop("v", None)
    try:
        msg = cls(**values)
    except (TypeError, MessageError):
        return
    try:
        sent = encode(msg)
    except MessageError:
        return
    assert encode(decode(cls, sent)) == sent
