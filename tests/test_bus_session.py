"""Zenoh config sanity, and a real router + client pair on loopback inside this process."""

import contextlib
import json
import queue
import signal
import time

import pytest
import zenoh

from arph.bus import keys
from arph.bus.messages import Goal, decode, encode
from arph.bus.session import (
    DEFAULT_ENDPOINT,
    config,
    fast_publisher,
    free_port,
    is_loopback,
    open_session,
)


def _get(conf, key):
    return json.loads(conf.get_json(key))


def test_router_defaults():
    conf = config("router")
    assert _get(conf, "mode") == "router"
    assert _get(conf, "scouting/multicast/enabled") is False
    assert _get(conf, "listen/endpoints") == [DEFAULT_ENDPOINT]
    assert _get(conf, "transport/link/tx/lease") == 1000


def test_client_defaults_and_auth():
    conf = config("client", lease_ms=500, user="arph", password="secret")
    assert _get(conf, "connect/endpoints") == [DEFAULT_ENDPOINT]
    assert _get(conf, "scouting/gossip/enabled") is False
    assert _get(conf, "scouting/multicast/enabled") is False
    assert _get(conf, "transport/link/tx/lease") == 500
    assert _get(conf, "transport/auth/usrpwd/user") == "arph"
    assert _get(conf, "transport/auth/usrpwd/password") == "secret"


def test_peer_listens_on_loopback_only():
    conf = config("peer", connect=["tcp/127.0.0.1:9000"])
    assert all(is_loopback(ep) for ep in _get(conf, "listen/endpoints"))
    assert _get(conf, "connect/endpoints") == ["tcp/127.0.0.1:9000"]


@pytest.mark.parametrize(
    "kwargs",
    [
        {"mode": "broker"},
        {"mode": "client", "lease_ms": 0},
        {"mode": "client", "user": "u"},
        {"mode": "client", "connect": "tcp/127.0.0.1:1"},
        {"mode": "router", "listen": ["nonsense"]},
    ],
)
def test_config_rejects(kwargs):
    with pytest.raises(ValueError):
        config(**kwargs)


@pytest.mark.parametrize(
    "endpoint, expected",
    [
        ("tcp/127.0.0.1:7447", True),
        ("tcp/127.1.2.3:1", True),
        ("udp/127.0.0.1:7447", True),
        ("tcp/localhost:7447", True),
        ("tcp/[::1]:7447", True),
        ("udp/[::1]:0", True),
        ("tcp/127.0.0.1:7447#iface=lo", True),
        ("tcp/0.0.0.0:7447", False),
        ("tcp/[::]:7447", False),
        ("tcp/192.168.1.5:7447", False),
        ("tcp/example.com:7447", False),
        ("tls/127.0.0.1:7447", False),
        ("tcp/127.0.0.1", False),
        ("tcp/127.0.0.1:99999", False),
        ("127.0.0.1:7447", False),
        ("", False),
    ],
)
def test_is_loopback(endpoint, expected):
    assert is_loopback(endpoint) is expected


def test_free_port():
    port = free_port()
    assert 0 < port < 65536


def _wait(q, timeout=2.0):
    try:
        return q.get(timeout=timeout)
    except queue.Empty:
        pytest.fail(f"nothing received within {timeout} s")


@pytest.fixture
def pair():
    """A router on a free loopback port and a client connected to it."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    router = open_session(config("router", listen=[endpoint]))
    client = None
    try:
        client = open_session(config("client", connect=[endpoint]))
        yield router, client
    finally:
        if client is not None and not client.is_closed():
            client.close()
        router.close()


@pytest.mark.integration
def test_goal_from_client_reaches_router(pair):
    router, client = pair
    got: queue.Queue = queue.Queue()
    sub = router.declare_subscriber(keys.goal("t1"), lambda s: got.put(s.payload.to_bytes()))
    try:
        pub = fast_publisher(client, keys.goal("t1"))
        goal = Goal(p=(0.3, -0.2, 0.1))
        deadline = time.monotonic() + 2.0
        data = None
        while data is None and time.monotonic() < deadline:  # the first put can race the subscriber's declaration
            pub.put(encode(goal))
            with contextlib.suppress(queue.Empty):
                data = got.get(timeout=0.1)
        assert data is not None, "goal not received within 2 s"
        assert decode(Goal, data) == goal
        pub.undeclare()
    finally:
        sub.undeclare()


@pytest.mark.integration
def test_liveliness_token_seen_by_router(pair):
    router, client = pair
    events: queue.Queue = queue.Queue()
    sub = router.liveliness().declare_subscriber(keys.alive("t1"), lambda s: events.put((s.kind, str(s.key_expr))))
    try:
        token = client.liveliness().declare_token(keys.alive("t1", "joint2"))
        assert _wait(events) == (zenoh.SampleKind.PUT, "arph/t1/alive/joint2")

        replies = list(router.liveliness().get(keys.alive("t1"), timeout=2.0))
        alive = {keys.last(r.ok.key_expr) for r in replies if r.ok is not None}
        assert alive == {"joint2"}

        token.undeclare()
        assert _wait(events) == (zenoh.SampleKind.DELETE, "arph/t1/alive/joint2")

        client.liveliness().declare_token(keys.alive("t1", "joint3"))
        assert _wait(events) == (zenoh.SampleKind.PUT, "arph/t1/alive/joint3")
        client.close()  # a vanished process loses its token without undeclaring it
        assert _wait(events) == (zenoh.SampleKind.DELETE, "arph/t1/alive/joint3")
    finally:
        sub.undeclare()


@pytest.mark.integration
def test_one_subscription_decodes_each_key_as_its_class_and_counts_strangers():
    """The simulator's one command subscription: a joint's Command, the base's BaseCommand, any other
    sender on the wildcard dropped and counted."""
    from arph.bus.messages import BaseCommand, Command
    from arph.bus.node import Node

    endpoint = f"tcp/127.0.0.1:{free_port()}"
    router = open_session(config("router", listen=[endpoint]))
    got: queue.Queue = queue.Queue()
    saved = {sig: signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM)}  # Node sets its own
    try:
        with Node("sim", "simulator", "t3", connect=[endpoint], watch_parent=False) as node:
            node.subscribe(keys.cmd("t3"), {"joint1": Command, keys.BASE: BaseCommand}, lambda m, k: got.put((m, k)))
            sent = {
                keys.cmd("t3", "joint1"): Command(dq=0.1, tick=3),
                keys.cmd("t3", keys.BASE): BaseCommand(vw=(0.2, 0.3), tick=3),
            }
            heard: dict = {}
            deadline = time.monotonic() + 2.0
            while len(heard) < 2 and time.monotonic() < deadline:  # the first puts can race the declaration
                for key, msg in sent.items():
                    router.put(key, encode(msg))
                router.put(keys.cmd("t3", "stranger"), encode(Command(dq=0.0, tick=3)))
                with contextlib.suppress(queue.Empty):
                    while True:
                        m, k = got.get(timeout=0.1)
                        heard[k] = m
            assert heard == sent
            assert node.drops.by_reason().get(keys.cmd("t3", "stranger"), 0) >= 1
    finally:
        for sig, handler in saved.items():
            signal.signal(sig, handler)
        router.close()


@pytest.mark.integration
def test_listened_follows_the_subscribers_as_they_come_and_go():
    """The simulator builds a contract sample only while someone listens: ``listened`` must see a subscriber
    that comes after the first ask, and see it go."""
    from arph.bus.node import Node

    endpoint = f"tcp/127.0.0.1:{free_port()}"
    router = open_session(config("router", listen=[endpoint]))
    saved = {sig: signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM)}  # Node sets its own

    def becomes(pub, value: bool) -> bool:
        deadline = time.monotonic() + 2.0
        while pub.listened is not value and time.monotonic() < deadline:
            time.sleep(0.01)
        return pub.listened is value

    try:
        with Node("sim", "simulator", "t4", connect=[endpoint], watch_parent=False) as node:
            pub = node.publisher(keys.ee("t4"))
            assert pub.listened is False
            sub = router.declare_subscriber(keys.ee("t4"), lambda s: None)
            assert becomes(pub, True)
            sub.undeclare()
            assert becomes(pub, False)
            wide = router.declare_subscriber(keys.all_keys("t4"), lambda s: None)
            assert becomes(pub, True)
            wide.undeclare()
            assert becomes(pub, False)
    finally:
        for sig, handler in saved.items():
            signal.signal(sig, handler)
        router.close()


# A process that spins on `stop.wait(0)` (as `arph replay` does when behind its pacing) and signals
# itself at a random moment, many times: each round must end. With a handler that calls `stop.set()`
# itself, about half the rounds deadlock inside the main thread's own wait.
_SIGNAL_ROUNDS = """
import os, random, signal, threading
from arph.bus.node import stop_on_signals
for _ in range({rounds}):
    stop = threading.Event()
    restore = stop_on_signals(stop)
    threading.Timer(random.uniform(0, 0.01), os.kill, (os.getpid(), random.choice((signal.SIGTERM, signal.SIGINT)))).start()
    while not stop.wait(0.0):
        pass
    restore()
print("all ended")
"""


def test_a_signal_that_lands_inside_the_main_threads_own_wait_still_stops_it():
    import subprocess
    import sys

    proc = subprocess.Popen([sys.executable, "-c", _SIGNAL_ROUNDS.format(rounds=40)], stdout=subprocess.PIPE, text=True)
    try:
        out, _ = proc.communicate(timeout=60)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.communicate()
        raise AssertionError("a signal left the process waiting forever") from None
    assert proc.returncode == 0 and "all ended" in out
