"""The client half of every control verb: one zenoh query to the supervisor, a uniform reply.

Any failure to reach a swarm becomes ``SwarmError`` with a message for people, well
within 2 s: the client session fails at once when no router listens or when the router
refuses the session (wrong or missing credentials, TLS mismatch), and the query has a
short timeout when a router answers but no swarm of that name does, or when the access
rules do not let this user ask for the verb (the router drops the query silently).
"""

from __future__ import annotations

import socket

from arph.bus import access, keys
from arph.bus.messages import MessageError, Reply, Request, decode, encode
from arph.bus.session import config, open_session, reason

TIMEOUT_S = 1.5
PROBE_S = 0.3  # how long to try a plain TCP connection when the zenoh session was refused


class SwarmError(RuntimeError):
    """No swarm answered, or it refused the request (the reason is in the message)."""


class Client:
    """One client session to a swarm, for many verbs (``arph chaos``, dashboards); ``call`` below
    is the one-shot form every CLI command uses."""

    def __init__(
        self, connect: str, swarm: str, *, user: str | None = None, password: str | None = None,
        tls_ca: str | None = None,
    ):  # fmt: skip
        self.connect, self.swarm, self.user = connect, keys.check_name(swarm), user
        security = access.credentials(user, password)
        if tls_ca:
            security["tls_ca"] = tls_ca
        try:
            self.session = open_session(config("client", connect=[connect], **security))
        except Exception as exc:
            if _listening(connect):
                raise SwarmError(_refused(connect, user)) from None
            raise SwarmError(f"no swarm answering at {connect}: {reason(exc)}") from None

    def __enter__(self) -> Client:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        self.session.close()

    def call(self, verb: str, args: dict | None = None, timeout: float = TIMEOUT_S) -> dict:
        """Send ``verb`` with ``args`` to the swarm's supervisor and return the reply's data."""
        payload = encode(Request(args=args or {}))
        for reply in self.session.get(keys.control(self.swarm, verb), payload=payload, timeout=timeout):
            if reply.ok is None:
                continue
            try:
                answer = decode(Reply, reply.ok.payload.to_bytes())
            except MessageError as exc:
                raise SwarmError(f"malformed reply from swarm {self.swarm!r}: {exc}") from None
            if not answer.ok:
                raise SwarmError(answer.reason)
            return dict(answer.data)
        where = f"no swarm {self.swarm!r} answering at {self.connect}"
        if self.user:
            raise SwarmError(f"{where}: it is not running, or user {self.user!r} may not use {verb!r}")
        raise SwarmError(f"{where} (is `arph up --swarm {self.swarm}` running?)")


def call(
    verb: str,
    args: dict | None,
    connect: str,
    swarm: str,
    timeout: float = TIMEOUT_S,
    *,
    user: str | None = None,
    password: str | None = None,
    tls_ca: str | None = None,
) -> dict:
    """One verb in its own session: what a CLI command needs."""
    with Client(connect, swarm, user=user, password=password, tls_ca=tls_ca) as client:
        return client.call(verb, args, timeout)


def _refused(connect: str, user: str | None) -> str:
    """Why a router that listens would refuse a session, as far as a client can tell."""
    if user:
        why = f"user {user!r}: wrong password, or a swarm without --auth (it takes no credentials)"
    else:
        why = f"a session without credentials (give --user/--password or ${access.USER_ENV}/${access.PASSWORD_ENV})"
    if connect.startswith("tls/"):
        why += ", or the TLS handshake (is --tls-ca the CA that signed the router's certificate?)"
    else:
        why += "; a TLS router needs a tls/ endpoint and --tls-ca"
    return f"authentication failed at {connect}: the router refused {why}"


def _listening(endpoint: str) -> bool:
    """Does anything accept a TCP connection at a tcp/ or tls/ endpoint (to tell a refusal from no router)?"""
    proto, _, address = endpoint.partition("/")
    host, sep, port = address.split("#", 1)[0].split("?", 1)[0].rpartition(":")
    if proto not in ("tcp", "tls") or not sep or not port.isdigit():
        return False
    try:
        with socket.create_connection((host.strip("[]"), int(port)), timeout=PROBE_S):
            return True
    except (OSError, ValueError):
        return False
