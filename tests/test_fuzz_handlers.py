"""Hostile input never crashes a process: fuzz the codec and the bus handlers, no processes needed.

Anyone on the bus can put anything on any key (a viewer is stopped by the router, an operator
or a bug is not), so every sample is untrusted. The codec must turn garbage into a counted drop,
and what the codec lets through (any schema-valid values: huge ticks, extreme angles, any fault
kind string) must not crash the simulator's inbox, the agent's tick assembly, the world's fault
injection or the supervisor's control verbs.
"""

from __future__ import annotations

import math
import threading
import time

import msgpack
import msgspec
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from arph.agents.host import Episode, goal_of, telemetry
from arph.agents.msma import MsmaParams
from arph.agents.policies import policy_for
from arph.agents.supervisor import Supervisor
from arph.bus import keys
from arph.bus.messages import (
    MESSAGE_TYPES,
    VERSION,
    Blackboard,
    Command,
    DropCounter,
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
from arph.bus.process import SwarmSpec
from arph.sim.clocks import STALE_TICKS
from arph.sim.inbox import Inbox
from arph.sim.robots import load_arm
from arph.sim.world import FAULTS, World

ARM = load_arm("planar5")
FUZZ = settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow])
# A handler that overflows answers anyway, but its warning lands in a process's log on every hostile sample.
pytestmark = pytest.mark.filterwarnings("error::RuntimeWarning")

# What msgpack can carry, hostile numbers included: NaN, ±inf, huge ints, deep nesting, binary, odd keys.
numbers = st.one_of(
    st.integers(min_value=-(2**63), max_value=2**64 - 1),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([math.nan, math.inf, -math.inf, 1e308, -1e308, 5e-324, 2**63, 2**64 - 1, -(2**63)]),
)
scalars = st.one_of(st.none(), st.booleans(), numbers, st.text(max_size=300), st.binary(max_size=64))
trees = st.recursive(
    scalars,
    lambda inner: st.one_of(
        st.lists(inner, max_size=6), st.dictionaries(st.one_of(st.text(max_size=8), st.integers()), inner, max_size=6)
    ),
    max_leaves=30,
)
versions = st.one_of(st.just(VERSION), st.sampled_from([0, 1, 3, -1, 2.0, "2", True, None, 2**64 - 1]), scalars)


def _pack(obj) -> bytes | None:
    try:
        return msgpack.packb(obj, use_bin_type=True, strict_types=False)
    except (OverflowError, TypeError, ValueError):
        return None


@st.composite
def message_shaped(draw, cls):
    """A map with the schema's field names (some), a version, random values and extra keys."""
    names = [f.name for f in msgspec.structs.fields(cls)]
    obj = {name: draw(trees) for name in draw(st.lists(st.sampled_from(names), unique=True))}
    if draw(st.booleans()):
        obj["v"] = draw(versions)
    obj.update(draw(st.dictionaries(st.text(max_size=6), scalars, max_size=3)))
    return obj


def _finite(value) -> bool:
    """Every number inside a decoded message is finite (the codec's promise)."""
    if isinstance(value, float):
        return math.isfinite(value)
    if isinstance(value, dict):
        return all(_finite(v) for v in value.values())
    if isinstance(value, list | tuple):
        return all(_finite(v) for v in value)
    return True


def _check_decode(cls, data) -> None:
    drops = DropCounter()
    msg = decode_or_drop(cls, data, drops, "fuzz")
    if msg is None:
        assert drops.total == 1 and drops.by_reason() == {"fuzz": 1}
        assert drops.last_error and "\n" not in drops.last_error
    else:
        assert isinstance(msg, cls) and drops.total == 0
        assert all(_finite(getattr(msg, f.name)) for f in msgspec.structs.fields(cls))
        assert decode(cls, encode(msg)) == msg  # what got through can be sent on unchanged


@pytest.mark.parametrize("cls", MESSAGE_TYPES, ids=lambda c: c.__name__)
class TestCodec:
    @FUZZ
    @given(data=st.binary(max_size=512))
    def test_random_bytes(self, cls, data):
        _check_decode(cls, data)

    @FUZZ
    @given(obj=trees)
    def test_random_msgpack(self, cls, obj):
        data = _pack(obj)
        if data is not None:
            _check_decode(cls, data)

    @FUZZ
    @given(data=st.data())
    def test_message_shaped_maps(self, cls, data):
        packed = _pack(data.draw(message_shaped(cls)))
        if packed is not None:
            _check_decode(cls, packed)

    @given(st.sampled_from([math.nan, math.inf, -math.inf, 10**30, 2**64, "0.1", [1.0], None]))
    @settings(deadline=None)
    def test_bad_values_and_versions_are_dropped(self, cls, bad):
        """A valid message with one field spoiled, or with another version, is dropped."""
        good = msgpack.unpackb(encode(_sample(cls)))
        drops = DropCounter()
        for name in [f.name for f in msgspec.structs.fields(cls) if f.name in good]:
            spoiled = {**good, name: bad}
            if _accepts(cls, name, bad):
                continue
            assert decode_or_drop(cls, _pack(spoiled) or b"\xc1", drops) is None
        for version in (0, 1, VERSION + 1, "2", 2.0, None):
            assert decode_or_drop(cls, msgpack.packb({**good, "v": version}), drops) is None
        assert decode_or_drop(cls, b"\x00" * 70_000, drops) is None  # too big
        assert drops.total >= 6


def _sample(cls):
    """One valid message of each type, with a value in every field."""
    return {
        "Blackboard": lambda: Blackboard(q=0.1, tick=3, t=1.0, seq=1),
        "EePose": lambda: cls(p=(0.1, 0.2), tick=3, t=1.0, seq=1, clearance=0.2),
        "State": lambda: cls(tick=3, t=1.0, q=(0.1, -0.2, 0.3), ee=(0.1, 0.2), seq=1, goal=(0.4, 0.5), since=2,
                             clearance=0.1, collisions=1, belt=(3.0, 0.5)),
        "BasePose": lambda: cls(p=(0.1, 0.2, 0.3), tick=3, t=1.0),
        "Belt": lambda: cls(ranges=(3.0, 0.4, 1.2), tick=3, t=1.0, max_m=3.0),
        "Goal": lambda: cls(p=(0.1, 0.2), seq=1, since=2),
        "Command": lambda: Command(dq=0.01, tick=3),
        "BaseCommand": lambda: cls(vw=(0.1, 0.2), tick=3),
        "Fault": lambda: Fault(kind="locked", q=0.5, amp=0.0),
        "Status": lambda: cls(name="j", role="agent", pid=1, tick=1, t=1.0, state="running", dropped=0, info={"a": 1}),
        "Request": lambda: Request(args={"joint": "joint1"}),
        "Reply": lambda: Reply(ok=True, reason="", data={"x": [1, 2]}),
    }[cls.__name__]()


def _accepts(cls, name, value) -> bool:
    """Whether the schema itself allows ``value`` in field ``name`` (then it is no spoiler)."""
    try:
        encode(cls(**{**{f.name: getattr(_sample(cls), f.name) for f in msgspec.structs.fields(cls)}, name: value}))
        return True
    except (ValueError, TypeError):
        return False


# --- handlers that receive what the codec let through -----------------------------------------------------------

ticks = st.integers(min_value=-(2**63), max_value=2**63 - 1)  # all the codec lets through (int64)
int64_ticks = st.integers(min_value=-(2**63), max_value=2**63 - 1)
angles = st.floats(min_value=-1e300, max_value=1e300, allow_nan=False)


def _drive_inbox(puts, tick, back) -> None:
    inbox = Inbox(ARM.n)
    for j, cmd in puts:
        inbox.put(j, cmd)
    dq, _ = inbox.take(tick, back)
    assert dq.shape == (ARM.n,) and np.isfinite(dq).all()
    if not inbox.expect(set(range(ARM.n)), tick, time.monotonic()):  # lockstep: a tick awaits answers
        ours = [inbox.put(j, cmd) for j, cmd in puts]
        assert sum(ours) <= 1  # one caller at most is handed the next tick
        if not any(ours):
            assert inbox.claim(0.0) <= set(range(ARM.n))  # the deadline passed: the main thread's
    inbox.take(tick, tick - STALE_TICKS)


@FUZZ
@given(
    puts=st.lists(st.tuples(st.integers(0, ARM.n - 1), st.builds(Command, dq=angles, tick=int64_ticks)), max_size=20),
    tick=int64_ticks,
    back=int64_ticks,
)
def test_simulator_inbox_survives_any_command(puts, tick, back):
    _drive_inbox(puts, tick, back)


@settings(deadline=None, max_examples=20)
@given(tick=st.integers(min_value=2**63, max_value=2**64 - 1))
def test_ticks_beyond_int64_are_rejected_by_the_codec(tick):
    """Found by fuzzing: a uint64 tick overflowed the simulator's int64 arrays in its callback.
    The codec now stops it at the door, where it is counted as a drop."""
    payload = msgpack.packb({"v": VERSION, "dq": 0.0, "tick": tick})
    with pytest.raises(MessageError, match="<= 9223372036854775807"):
        decode(Command, payload)
    counter = DropCounter()
    assert decode_or_drop(Command, payload, counter) is None and counter.total == 1


states = st.builds(
    State, tick=ticks, t=st.floats(allow_nan=False, allow_infinity=False),
    q=st.lists(angles, min_size=1, max_size=8).map(tuple),
    ee=st.lists(angles, min_size=2, max_size=3).map(tuple), seq=st.integers(0, 2**63 - 1),
    goal=st.one_of(st.just(()), st.lists(angles, min_size=2, max_size=3)), since=st.integers(0, 2**63 - 1),
    quat=st.one_of(st.just(()), st.lists(angles, min_size=4, max_size=4).map(tuple)),
    goal_quat=st.one_of(st.just(()), st.lists(angles, min_size=4, max_size=4).map(tuple)),
)  # fmt: skip
MANUS = load_arm("manus")


@FUZZ
@given(samples=st.lists(states, max_size=20), mode=st.sampled_from(["model", "blind"]),
       agent=st.sampled_from([(ARM, 2), (MANUS, 1), (MANUS, 4)]))  # fmt: skip
def test_agent_survives_any_state(samples, mode, agent):
    """Whatever the codec lets through (other arm sizes, goals of another dimension, orientations for a
    planar arm or not unit, any ticks) is answered with a finite step, or 0 where it does not fit the arm;
    never an exception.  (A position joint, and a wrist that acts only on pose goals.)"""
    arm, j = agent
    episode = Episode(arm, policy_for(arm, None, arm.joints[j], mode, 0.01, MsmaParams()), posable=arm.dim == 3)
    for m in samples:
        if m.seq and (episode.goal is None or episode.goal.seq != m.seq):
            episode.adopt(goal_of(m))
        episode.follow(m.seq, m.goal, m.goal_quat)
        ee = m.ee + m.quat if m.goal_quat else m.ee
        answer = episode.answer(m.tick, m.seq, q=m.q) if mode == "model" else episode.answer(m.tick, m.seq, ee=ee)
        dq = 0.0 if answer is None else answer
        assert math.isfinite(dq) and abs(dq) <= arm.max_speed[j] * 0.01 + 1e-12
        encode(Status(name="joint3", role="agent", pid=1, tick=m.tick, t=0.0, state="running",
                      info=telemetry(episode, mode, dq)))  # the heartbeat encodes  # fmt: skip


@pytest.mark.parametrize("mode", ["model", "blind"])
def test_a_pose_goal_whose_square_overflows_is_answered_without_a_warning(mode):
    """Found by fuzzing: a pose goal 1.3e154 m up (its square past float's range) made the model agent's pose
    trials overflow, a RuntimeWarning in the agent's log.  No motion, and nothing in the log."""
    episode = Episode(MANUS, policy_for(MANUS, None, "joint2", mode, 0.01, MsmaParams()), posable=True)
    episode.adopt(Goal(p=(0.0, 0.0, 1.3407807929942597e154), seq=1, since=0, quat=(0.0, 0.0, 0.0, 1.0)))
    seen = dict(q=(0.0,) * MANUS.n) if mode == "model" else dict(ee=(0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0))
    for tick in range(3):
        answer = episode.answer(tick, 1, **seen)
        assert answer is None or (math.isfinite(answer) and abs(answer) <= MANUS.max_speed[1] * 0.01 + 1e-12)


@FUZZ
@given(
    faults=st.lists(
        st.tuples(
            st.integers(0, ARM.n - 1),
            st.one_of(st.sampled_from(FAULTS), st.text(max_size=10)),
            st.one_of(st.none(), angles),
            st.floats(min_value=0, max_value=1e300),
        ),
        max_size=8,
    ),
    dq=st.lists(angles, min_size=ARM.n, max_size=ARM.n),
)
def test_world_faults_survive_any_fault_message(faults, dq):
    """Known kinds with any values keep the arm within its limits; unknown kinds are refused plainly."""
    world = World(ARM, 0.01)
    for j, kind, q, amp in faults:
        if kind not in FAULTS:  # the codec drops such a Fault; called directly, the world refuses it plainly
            with pytest.raises(ValueError, match="unknown fault"):
                world.set_fault(j, kind, q, amp)
            continue
        world.set_fault(j, kind, q, amp)
        for _ in range(3):
            world.step(np.array(dq))
        assert np.isfinite(world.q).all()
        assert (world.q >= ARM.lower - 1e-12).all() and (world.q <= ARM.upper + 1e-12).all()
        assert np.isfinite(world.ee()).all() and np.isfinite(world.encoders()).all()
        assert world.reading() == (world.encoders().tolist(), world.ee().tolist(), [])  # what a tick publishes


class FakeNode:
    """What the supervisor's verbs use of its Node: put, stop, drops."""

    def __init__(self) -> None:
        self.stop = threading.Event()
        self.drops = DropCounter()
        self.sent: list[tuple[str, object]] = []

    def put(self, key: str, msg) -> None:
        encode(msg)  # what would go on the bus must be encodable
        self.sent.append((key, msg))


@pytest.fixture(scope="module")
def supervisor():
    sup = Supervisor(SwarmSpec(swarm="fuzz"), log=lambda _line: None)  # children are built, never started
    sup.node = FakeNode()
    return sup


arg_values = st.one_of(trees, st.sampled_from([*ARM.joints, "joint0", "../x", "*", ""]))
arg_maps = st.dictionaries(st.sampled_from(["p", "joint", "kind", "deg", "amp_deg", "agent", "x"]), arg_values)


@FUZZ
@given(
    verb=st.sampled_from([v for v in keys.VERBS if v != "down"]), args=arg_maps, raw=st.one_of(st.none(), st.binary())
)
def test_supervisor_verbs_always_answer(supervisor, verb, args, raw):
    """Any control query gets exactly one well-formed reply: a result or a one-line refusal."""
    for payload in (_pack({"v": VERSION, "args": args}), raw):
        answer = supervisor._serve(verb)(keys.control("fuzz", verb), payload)
        reply = decode(Reply, answer)
        assert reply.ok or reply.reason


@pytest.mark.parametrize("selector", ["arph/**", "arph/fuzz/**", "arph/fuzz/control/*", "arph/*/control/down"])
def test_a_wildcard_query_runs_no_verb(supervisor, selector):
    """A selector that merely overlaps a verb's key (``arph/**`` overlaps ``control/down``) runs nothing."""
    supervisor.node.sent.clear()
    for verb in keys.VERBS:
        assert (
            supervisor._serve(verb)(selector, _pack({"v": VERSION, "args": {"joint": "joint1", "p": [0.1, 0.2]}}))
            is None
        )
    assert supervisor.node.sent == [] and not supervisor.node.stop.is_set()


@pytest.mark.parametrize("verb", keys.VERBS)
def test_a_query_without_its_request_is_refused(supervisor, verb):
    reply = decode(Reply, supervisor._serve(verb)(keys.control("fuzz", verb), None))
    assert not reply.ok and "without its request" in reply.reason
    assert not supervisor.node.stop.is_set()
