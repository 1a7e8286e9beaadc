"""Zenoh configuration in one place: the only module of arph that imports zenoh.

The swarm runs on loopback with one router; multicast scouting is always off so nothing leaks
to, or is discovered from, the LAN. A short link lease makes a stopped process (SIGSTOP) lose
its liveliness token within about a second, which is how the supervisor notices it. Beyond
loopback the router takes a user/password dictionary and access rules (``bus/access.py``) and
a ``tls/`` endpoint with its certificate; clients then give their credentials and the CA.
"""

from __future__ import annotations

import ipaddress
import json
import re
import socket
import threading
from collections.abc import Sequence
from typing import Any

import zenoh

from arph.bus import memory

DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"
PEER_LISTEN = "tcp/127.0.0.1:0"  # zenoh's own peer default would listen on every interface
MODES = ("router", "peer", "client")
# A router (or peer) retries a lost --connect link every second at most (zenoh's default backs off to 4 s):
# after a cut, the mesh is whole again about a second after the link is.
RECONNECT = {"period_init_ms": 250, "period_max_ms": 1000, "period_increase_factor": 2}

_once_lock = threading.Lock()
_once_done = False


def _endpoints(what: str, endpoints: Sequence[str]) -> list[str]:
    if isinstance(endpoints, str):
        raise ValueError(f"{what} endpoints must be a list of strings, not a single string")
    out = list(endpoints)
    for ep in out:
        if not isinstance(ep, str) or "/" not in ep:
            raise ValueError(f"invalid {what} endpoint {ep!r}: expected '<proto>/<address>', e.g. {DEFAULT_ENDPOINT}")
    return out


def config(
    mode: str,
    listen: Sequence[str] = (),
    connect: Sequence[str] = (),
    lease_ms: int = 1000,
    user: str | None = None,
    password: str | None = None,
    *,
    tls_ca: str | None = None,
    tls_cert: str | None = None,
    tls_key: str | None = None,
    dictionary_file: str | None = None,
    access_control: dict[str, Any] | None = None,
) -> zenoh.Config:
    """Build a zenoh.Config for a router, peer or client.

    Defaults: a router listens on DEFAULT_ENDPOINT, a peer on an ephemeral loopback port, a client
    connects to DEFAULT_ENDPOINT. Multicast scouting is off; gossip is off for clients.

    Security: ``user``/``password`` are this session's credentials; ``tls_ca`` is the CA that signs
    the certificate of a ``tls/`` router (for a router: of mTLS clients); ``tls_cert``/``tls_key`` are
    a router's own certificate chain and key (PEM files); ``dictionary_file`` (``user:password`` lines)
    makes a router admit only those users and ``access_control`` is zenoh's ACL section.
    """
    if mode not in MODES:
        raise ValueError(f"unknown zenoh mode {mode!r}; expected one of {', '.join(MODES)}")
    if isinstance(lease_ms, bool) or not isinstance(lease_ms, int) or lease_ms <= 0:
        raise ValueError(f"lease_ms must be a positive int, got {lease_ms!r}")
    if (user is None) != (password is None):
        raise ValueError("user and password must be given together")
    if (tls_cert is None) != (tls_key is None):
        raise ValueError("a TLS certificate and its private key must be given together")
    listen = _endpoints("listen", listen)
    connect = _endpoints("connect", connect)
    if not listen:
        listen = {"router": [DEFAULT_ENDPOINT], "peer": [PEER_LISTEN], "client": []}[mode]
    if not connect and mode == "client":
        connect = [DEFAULT_ENDPOINT]

    settings: dict[str, Any] = {
        "mode": mode,
        "scouting/multicast/enabled": False,
        "listen/endpoints": listen,
        "connect/endpoints": connect,
        "transport/link/tx/lease": lease_ms,
        "connect/retry": RECONNECT,
    }
    if mode == "client":
        settings["scouting/gossip/enabled"] = False
    if user is not None:
        settings["transport/auth/usrpwd/user"] = user
        settings["transport/auth/usrpwd/password"] = password
    if dictionary_file is not None:
        settings["transport/auth/usrpwd/dictionary_file"] = dictionary_file
    if access_control is not None:
        settings["access_control"] = access_control
    if tls_ca is not None:
        settings["transport/link/tls/root_ca_certificate"] = tls_ca
    if tls_cert is not None:
        settings["transport/link/tls/listen_certificate"] = tls_cert
        settings["transport/link/tls/listen_private_key"] = tls_key
    conf = zenoh.Config()
    for key, value in settings.items():
        _insert(conf, key, value)
    return conf


def _insert(conf: zenoh.Config, key: str, value: Any) -> None:
    """One setting; a value zenoh refuses (an endpoint it cannot parse) is a ValueError saying why."""
    try:
        conf.insert_json5(key, json.dumps(value))
    except zenoh.ZError as exc:
        raise ValueError(f"{key}: {reason(exc)}") from None


def router_config(listen: Sequence[str], connect: Sequence[str], file: str | None = None) -> zenoh.Config:
    """A standalone router's configuration (``arph router``): a zenohd JSON5 file taken as written,
    its endpoints replaced by ``listen``/``connect`` when given; without a file, arph's defaults."""
    if file is None:
        return config("router", listen=listen, connect=connect)
    try:
        conf = zenoh.Config.from_file(file)
    except Exception as exc:
        lines = (line.strip(" |=^-") for line in str(exc).split(" at /")[0].splitlines())
        raise ValueError(f"{file}: not a zenoh configuration: {' '.join(line for line in lines if line)}") from None
    for key, endpoints in (("listen/endpoints", listen), ("connect/endpoints", connect)):
        if endpoints:
            _insert(conf, key, _endpoints(key.split("/")[0], endpoints))
    return conf


def open_session(conf: zenoh.Config) -> zenoh.Session:
    """Open a session; zenoh's logging is initialised once from RUST_LOG if set, and glibc's arenas
    are capped before zenoh starts its threads (bus/memory.py)."""
    global _once_done
    with _once_lock:
        if not _once_done:
            zenoh.try_init_log_from_env()
            memory.limit_arenas()
            _once_done = True
    return zenoh.open(conf)


def is_loopback(endpoint: str, protocols: Sequence[str] = ("tcp", "udp")) -> bool:
    """True for endpoints of ``protocols`` on 127.x.x.x, localhost or [::1]; False for anything else or malformed."""
    if not isinstance(endpoint, str):
        return False
    proto, _, address = endpoint.partition("/")
    address = address.split("#", 1)[0].split("?", 1)[0]
    host, sep, port = address.rpartition(":")
    if proto not in protocols or not sep or not port.isdigit() or int(port) > 65535:
        return False
    if host.startswith("[") and host.endswith("]"):
        host = host[1:-1]
    elif ":" in host:
        return False  # bare IPv6 without brackets is not a valid zenoh locator
    if host.lower() == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def free_port() -> int:
    """An ephemeral TCP port on 127.0.0.1 that was free a moment ago (for tests)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def fast_publisher(session: zenoh.Session, key: str, priority: zenoh.Priority | None = None) -> zenoh.Publisher:
    """A publisher that drops rather than blocks under congestion, so it can never stall the simulator."""
    return session.declare_publisher(
        key, congestion_control=zenoh.CongestionControl.DROP, express=False, priority=priority
    )


_JSON5_MESSAGE = re.compile(r'Json5Err\(Message \{ msg: "(.*?)", location')
_RUST_SOURCE = re.compile(r"\s*\bat \S+\.rs:\d+\.?")  # zenoh's build paths: "... at /home/.../src/lib.rs:62."


def reason(exc: BaseException) -> str:
    """What a zenoh error says, for people: its first line, without the Rust source locations it carries
    (a configuration error's own message, not the parser's record around it)."""
    lines = str(exc).strip().splitlines()
    text = _RUST_SOURCE.sub("", lines[0] if lines else "")
    if inner := _JSON5_MESSAGE.search(text):
        text = inner.group(1)
    return text.strip().rstrip("!").strip() or type(exc).__name__
