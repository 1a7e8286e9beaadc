"""The codec is the trust boundary: anything off the wire is either a valid message or a MessageError."""

import math
import re
import threading
from dataclasses import fields

import msgpack
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from arph.bus.messages import (
    MAX_PAYLOAD,
    MESSAGE_TYPES,
    BaseCommand,
    BasePose,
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
    _checked,
    _checks,
    _wire,
    decode,
    decode_or_drop,
    encode,
    payload,
    read_or_drop,
)

SAMPLES = [
    Blackboard(q=0.5, tick=3, t=0.03),
    EePose(p=(0.1, 0.2), tick=1, t=0.01),
    EePose(p=(0.1, 0.2, 0.3), tick=1, t=0.01),
    State(tick=4, t=0.04, q=(0.1, -0.2, 0.3, 0.0, 1.5), ee=(0.5, 0.3), g=2, goal=(0.4, 0.5), since=1),
    State(tick=0, t=0.0, q=(0.0,), ee=(0.1, 0.2, 0.3)),
    State(tick=5, t=0.3, q=(0.0, 2.1), ee=(0.1, 0.2, 0.3), base=(0.0, -0.15, 1.57), vw=(0.03, -0.09)),
    BasePose(p=(1.0, -2.0, math.pi), tick=7, t=0.7),
    Goal(p=(0.4, 0.5)),
    Goal(p=(0.4, 0.5, 0.6)),
    Command(dq=-0.01, tick=42),
    BaseCommand(lin=0.2, ang=-0.1, tick=42),
    Fault(kind="none"),
    Fault(kind="locked", q=1.2),
    Fault(kind="noisy", amp=0.05),
    Fault(kind="encoder"),
    Status(
        name="joint1",
        role="agent",
        pid=123,
        tick=9,
        t=1.5,
        state="running",
        dropped=2,
        info={"direction": -1, "step": 0.01, "mode": "climb", "stuck": False, "last": None, "dq": [0.1, 2]},
    ),
    Status(name="sim", role="simulator", pid=1, tick=0, t=0.0, state="idle"),
    Request(args={"joint": "joint2", "kind": "locked", "nested": {"a": [1, 2.5, "x", None, {"b": True}]}}),
    Reply(ok=True),
    Reply(ok=False, reason="no such joint", data={"known": ["joint1", "joint2"]}),
]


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
    assert msgpack.unpackb(data)["v"] == 1
    back = decode(type(msg), data)
    assert back == msg and type(back) is type(msg) and repr(back) == repr(msg)
    with pytest.raises(AttributeError):  # decode builds it without __init__: still frozen
        back.tick = 0


def test_wire_format_contract():
    """The contract fields are on the wire as specified; arph's additions (``g``, ``seq``, ``since``)
    are optional, so a payload written by any zenoh client with just the contract fields decodes."""
    contract = [
        (Blackboard(q=1, tick=2, t=3), {"v": 1, "q": 1.0, "tick": 2, "t": 3.0}),
        (EePose(p=[1, 2], tick=2, t=3), {"v": 1, "p": [1.0, 2.0], "tick": 2, "t": 3.0}),
        (Goal(p=[1, 2, 3]), {"v": 1, "p": [1.0, 2.0, 3.0]}),
    ]
    for msg, wire in contract:
        assert wire.items() <= msgpack.unpackb(encode(msg)).items()
        assert decode(type(msg), msgpack.packb(wire)) == msg
    assert msgpack.unpackb(encode(Fault(kind="locked"))) == {"v": 1, "kind": "locked", "q": None, "amp": 0.0}


def test_normalisation():
    g = decode(Goal, msgpack.packb({"v": 1, "p": [1, 2]}))
    assert g.p == (1.0, 2.0) and all(type(x) is float for x in g.p)
    assert type(decode(Blackboard, msgpack.packb({"v": 1, "q": 1, "tick": 0, "t": 0})).q) is float


def test_vector_fast_path_keeps_the_checks_verdict():
    """Finite floats whose sum overflows are still accepted; ints are normalised to floats."""
    s = decode(State, msgpack.packb({"v": 1, "tick": 0, "t": 0.0, "q": [1e308, 1e308, 1], "ee": [0, 0.5]}))
    assert s.q == (1e308, 1e308, 1.0) and all(type(x) is float for x in s.q + s.ee)


def test_a_state_without_the_platforms_motion_decodes():
    """``vw`` came after ``base``: a sample from a simulator that does not send it still decodes (empty)."""
    wire = {"v": 1, "tick": 3, "t": 0.1, "q": [0.0], "ee": [0.0, 0.0, 0.0], "base": [0.0, 0.0, 0.0]}
    assert decode(State, msgpack.packb(wire)).vw == ()


def test_extra_keys_ignored():
    data = msgpack.packb({"v": 1, "p": [0, 0], "future": {"x": float("nan")}, "more": [1, 2]})
    assert decode(Goal, data) == Goal(p=(0.0, 0.0))


@pytest.mark.parametrize(
    "cls, overrides, reason",
    [
        (Blackboard, {"q": float("nan")}, "finite"),
        (Blackboard, {"q": float("inf")}, "finite"),
        (Blackboard, {"t": -float("inf")}, "finite"),
        (Goal, {"p": [0.0, float("nan")]}, "finite"),
        (Status, {"info": {"x": float("inf")}}, "finite"),
        (Status, {"info": {"x": [1.0, float("nan")]}}, "finite"),
        (Request, {"args": {"a": [{"b": float("nan")}]}}, "finite"),
        (Blackboard, {"v": 2}, "version"),
        (Blackboard, {"v": True}, "version"),
        (Blackboard, {"v": 1.0}, "version"),
        (Blackboard, {"v": _DELETE}, "missing field 'v'"),
        (Blackboard, {"tick": _DELETE}, "missing field 'tick'"),
        (Blackboard, {"q": True}, "number"),
        (Blackboard, {"q": "1.0"}, "number"),
        (Blackboard, {"tick": 1.0}, "int"),
        (Blackboard, {"tick": False}, "int"),
        (EePose, {"p": [1.0]}, "2 or 3"),
        (EePose, {"p": [1.0, 2.0, 3.0, 4.0]}, "2 or 3"),
        (EePose, {"p": 1.0}, "list"),
        (BasePose, {"p": [1.0, 2.0]}, "3 numbers"),
        (Goal, {"p": [1.0, True]}, "number"),
        (Fault, {"kind": "melted"}, "not one of"),
        (Fault, {"amp": -0.1}, ">= 0"),
        (Fault, {"q": "x"}, "number"),
        (Status, {"role": "god"}, "not one of"),
        (Status, {"name": "x" * 257}, "longer than 256"),
        (Status, {"info": {"x": {"nested": 1}}}, "number"),
        (Status, {"info": {"x" * 300: 1}}, "longer than 256"),
        (Status, {"dropped": -1}, ">= 0"),
        (Reply, {"ok": 1}, "bool"),
        (Reply, {"data": []}, "map"),
        (Request, {"args": {"a": [[[[[[[[[[1]]]]]]]]]]}}, "nested deeper"),
        (State, {"q": []}, "1 to 64"),
        (State, {"q": [0.0] * 65}, "1 to 64"),
        (State, {"q": [0.1, float("nan")]}, "finite"),
        (State, {"q": [1e308, 1e308, float("inf")]}, "finite"),
        (State, {"q": [0.1, True]}, "number"),
        (State, {"ee": [1.0]}, "2 or 3"),
        (State, {"goal": [1.0]}, "0 or 2 or 3"),
        (State, {"since": -1}, ">= 0"),
        (State, {"vw": [0.1]}, "0 or 2"),
        (State, {"vw": [0.1, float("nan")]}, "finite"),
        (State, {"q": _DELETE}, "missing field 'q'"),
    ],
)
def test_rejects(cls, overrides, reason):
    with pytest.raises(MessageError, match=reason):
        decode(cls, _raw(cls, **overrides))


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
        msgpack.packb({"v": 1, "p": [0, 0]}) + b"\x00",
        msgpack.packb({1: 2}),
        b"\xa3\xff\xfe\xfd",
        b"\xdd\xff\xff\xff\xff",
        b"\xdf\xff\xff\xff\xff",
        b"\x91" * 5000,
    ],
)
def test_garbage_rejected(data):
    with pytest.raises(MessageError):
        decode(Goal, data)


def test_huge_payload_rejected_before_unpacking():
    data = msgpack.packb({"v": 1, "p": [0, 0], "pad": "x" * MAX_PAYLOAD})
    with pytest.raises(MessageError, match="exceeds"):
        decode(Goal, data)
    with pytest.raises(MessageError, match="exceeds"):
        encode(Request(args={str(i): "x" * 256 for i in range(300)}))


def test_not_bytes_rejected():
    with pytest.raises(MessageError, match="bytes"):
        decode(Goal, "not bytes")  # type: ignore[arg-type]
    assert decode(Goal, bytearray(encode(Goal(p=(1, 2))))) == Goal(p=(1.0, 2.0))


def test_construction_validates():
    with pytest.raises(MessageError, match="finite"):
        Command(dq=float("nan"), tick=1)
    with pytest.raises(MessageError, match="2 or 3"):
        Goal(p=(1.0,))
    with pytest.raises(MessageError):
        encode({"v": 1})  # type: ignore[arg-type]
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


def _check_decode(cls, data):
    try:
        msg = decode(cls, data)
    except MessageError:
        return
    assert isinstance(msg, cls)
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


# --- the fast path (msgspec) against the checks ----------------------------------------------------------------------

FAST = [cls for cls in MESSAGE_TYPES if _wire(cls) is not None]
hostile = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(min_value=-(2**63), max_value=2**64 - 1),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([-0.0, 5e-324, 1e308, 2**63, 2**63 - 1, -(2**63), 2**64 - 1]),
    st.text(max_size=300),
    st.sampled_from(["none", "locked", "é" * 256, "é" * 257]),
    st.binary(max_size=8),
)
vectors = st.lists(hostile | st.floats(-10, 10), max_size=6) | st.lists(st.floats(-10, 10), min_size=0, max_size=66)


def _by_checks(cls, data):
    """The checks' verdict alone: the fields, or the MessageError."""
    try:
        return repr(_checked(cls, data))
    except MessageError as exc:
        return exc


@st.composite
def wire_payloads(draw):
    """Raw msgpack maps for a fast-path class: fields kept, dropped, repeated (duplicate keys), replaced by
    hostile values or vectors, unknown keys (some with non-str keys or values msgpack's limits refuse)."""
    cls = draw(st.sampled_from(FAST))
    good = msgpack.unpackb(encode(next(m for m in SAMPLES if type(m) is cls)))
    pairs = []
    for k, v in good.items():
        for _ in range(draw(st.sampled_from([1, 1, 1, 0, 2]))):
            pairs.append((k, draw(st.just(v) | st.just(v) | hostile | vectors)))
    if draw(st.integers(0, 4)) == 0:
        pairs.insert(draw(st.integers(0, len(pairs))), draw(st.sampled_from([
            ("future", 1), ("future", {1: 2}), (b"tick", 1), (1, 2), ("pad", [0] * 5000), ("x" * 2000, 1),
        ])))  # fmt: skip
    body = b"".join(msgpack.packb(k, use_bin_type=True) + msgpack.packb(v, use_bin_type=True) for k, v in pairs)
    n = len(pairs)
    head = bytes([0x80 | n]) if n < 16 else b"\xde" + n.to_bytes(2, "big")
    return cls, head + body + draw(st.sampled_from([b"", b"", b"", b"\x00"]))


@settings(max_examples=3000, deadline=None)
@given(case=wire_payloads())
def test_the_fast_path_accepts_only_what_the_checks_accept_with_the_same_values(case):
    cls, data = case
    fast = _wire(cls).accept(data)
    if fast is not None:  # repr: -0.0 and 0.0, 1 and 1.0 differ
        assert repr(fast) == _by_checks(cls, data)
    verdict = _by_checks(cls, data)
    try:
        assert repr(vars(decode(cls, data))) == verdict
    except MessageError as exc:  # refused: with the checks' reason
        assert str(exc) == str(verdict)


def _fields(cls, msg):
    return repr({f.name: getattr(msg, f.name) for f in fields(cls)})


@settings(max_examples=2000, deadline=None)
@given(case=wire_payloads() | st.tuples(st.sampled_from(MESSAGE_TYPES), st.binary(max_size=200)))
def test_read_or_drop_gives_decode_or_drops_verdict_and_values(case):
    """The simulator's commands and an agent's tick are read as the codec's struct of their fields: a payload is
    read exactly when decode_or_drop accepts it, with the same values, and a refused one is counted alike."""
    cls, data = case
    drops, expected_drops = DropCounter(), DropCounter()
    expected = decode_or_drop(cls, data, expected_drops, "k")
    got = read_or_drop(cls, data, drops, "k")
    assert (got is None) == (expected is None)
    assert drops.by_reason() == expected_drops.by_reason() and drops.last_error == expected_drops.last_error
    if expected is not None:
        assert _fields(cls, got) == _fields(cls, expected)


def test_read_or_drop_takes_the_checks_beyond_the_fast_path():
    state = next(m for m in SAMPLES if type(m) is State)
    assert type(read_or_drop(State, encode(state), DropCounter())) is not State  # the struct: no message built
    assert read_or_drop(State, bytearray(encode(state)), DropCounter()) == state  # not bytes: the checks
    status = next(m for m in SAMPLES if type(m) is Status)
    assert read_or_drop(Status, encode(status), DropCounter()) == status  # no fast path: the message


@pytest.mark.parametrize(
    "extra",
    [{1: 2}, {"future": {1: 2}}, {"pad": [0] * 5000}, {"x" * 2000: 1}, {f"k{i}": 0 for i in range(1100)}],
)
def test_what_msgpack_limits_refuse_stays_refused(extra):
    """Unknown keys are ignored, but not past the unpacker's limits: the fast path leaves those to the checks."""
    wire = msgpack.unpackb(encode(Command(dq=0.1, tick=3)))
    data = msgpack.packb(wire | extra, use_bin_type=True, strict_types=False)
    with pytest.raises(MessageError, match="not valid msgpack"):
        decode(Command, data)


def test_duplicate_keys_take_the_last_value_as_msgpack_does():
    head = msgpack.packb("v") + msgpack.packb(1) + msgpack.packb("tick") + msgpack.packb(3)
    dq = [msgpack.packb("dq") + msgpack.packb(x) for x in (0.5, 0.7, True)]
    assert decode(Command, b"\x84" + head + dq[0] + dq[1]).dq == 0.7
    with pytest.raises(MessageError, match="number"):
        decode(Command, b"\x84" + head + dq[0] + dq[2])
    assert decode(Command, b"\x84" + head + dq[2] + dq[0]).dq == 0.5
    # 1100 entries, all known keys: longer than the unpacker's max_map_len, refused however valid each one is
    with pytest.raises(MessageError, match="not valid msgpack"):
        decode(Command, b"\xde" + (1100).to_bytes(2, "big") + head + dq[0] * 1098)


@st.composite
def constructions(draw):
    """Keyword arguments for a fast-path class: the sample's fields, some replaced by hostile values,
    vectors as lists or tuples, numpy scalars (which msgspec does not pack)."""
    cls = draw(st.sampled_from(FAST))
    sample = next(m for m in SAMPLES if type(m) is cls)
    kw = {}
    for f in fields(cls):
        v = getattr(sample, f.name)
        kw[f.name] = draw(st.just(v) | hostile | vectors | vectors.map(tuple) | st.just(np.float64(0.25))
                          | st.just(np.int64(3)) | st.just([np.float64(0.5), 1]))  # fmt: skip
    return cls, kw


@settings(max_examples=2000, deadline=None)
@given(case=constructions())
def test_construction_takes_the_checks_verdict_and_values(case):
    cls, kw = case
    try:
        expected = repr({name: check(kw[name], where) for name, check, where in _checks(cls)})
    except MessageError as exc:
        with pytest.raises(MessageError, match=re.escape(str(exc))):
            cls(**kw)
        return
    assert repr(vars(cls(**kw))) == expected


@pytest.mark.parametrize("msg", [m for m in SAMPLES if _wire(type(m)) is not None])
def test_the_fast_encoder_writes_the_bytes_msgpack_writes(msg):
    payload = {"v": 1} | {f.name: getattr(msg, f.name) for f in fields(msg)}
    assert encode(msg) == msgpack.packb(payload, use_bin_type=True)


@settings(max_examples=500, deadline=None)
@given(case=constructions())
def test_the_fast_encoder_writes_the_bytes_msgpack_writes_for_any_valid_message(case):
    cls, kw = case
    try:
        msg = cls(**kw)
    except MessageError:
        return
    payload = {"v": 1} | {f.name: getattr(msg, f.name) for f in fields(msg)}
    assert encode(msg) == msgpack.packb(payload, use_bin_type=True)


@settings(max_examples=2000, deadline=None)
@given(case=constructions())
def test_payload_is_encode_of_the_message_byte_for_byte_with_the_same_errors(case):
    """``payload(cls, **kw)`` (the simulator's State a tick, an agent's Command) skips building the message:
    the same bytes as ``encode(cls(**kw))``, or the same error with the same reason."""
    cls, kw = case
    try:
        expected = encode(cls(**kw))
    except MessageError as exc:
        with pytest.raises(MessageError, match=re.escape(str(exc))):
            payload(cls, **kw)
        return
    assert payload(cls, **kw) == expected


def test_payload_of_a_message_without_a_fast_path_or_with_a_wrong_field():
    status = {"name": "sim", "role": "simulator", "pid": 1, "tick": 0, "t": 0.0, "state": "idle"}
    assert payload(Status, **status) == encode(Status(**status))
    with pytest.raises(TypeError):
        payload(Command, dq=0.1, tick=1, nope=2)
    with pytest.raises(TypeError):
        payload(Command, dq=0.1)  # a required field missing: as Command(dq=0.1)


def test_the_fast_path_is_shared_by_threads():
    """Every process decodes on zenoh's callback threads and its own: one msgspec encoder and decoder per class
    serve them all (under the GIL, with no Python code of ours called in between)."""
    msgs = [State(tick=i, t=i * 0.01, q=(0.1 * i, -0.2), ee=(0.5, 0.3), g=i, goal=(0.4, 0.5)) for i in range(200)]
    wrong: list = []

    def work(offset: int) -> None:
        for _ in range(20):
            for m in msgs[offset::4]:
                if (
                    decode(State, encode(m)) != m
                    or decode(Command, encode(Command(dq=0.1, tick=m.tick))).tick != m.tick
                ):
                    wrong.append(m)

    threads = [threading.Thread(target=work, args=(i,)) for i in range(4)]
    for th in threads:
        th.start()
    for th in threads:
        th.join()
    assert wrong == []
