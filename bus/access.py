"""Who may do what on a swarm's bus: the users file of ``arph up --auth`` and the zenoh rules it becomes.

The embedded router does the enforcing (zenoh's ``transport/auth/usrpwd`` and ``access_control``), so
a hostile or careless client is stopped before any arph process sees its message. Only the swarm's
own processes, which authenticate as an internal ``swarm`` user made up for the run (its password
travels in the environment), may write its telemetry (``status/**``, ``state``, ``pose/**``,
``blackboard/**``), declare liveliness tokens and serve queryables. Operators read everything, use
every control verb and write what moves the arm (``goal``, ``cmd/**``, ``fault/**``); agents (one
joint's ``arph agent`` on another host) read what viewers read, ask for the goal and write their
commands, heartbeats and liveliness tokens; viewers only read. Everything else is denied by default,
and what a role must never do is also denied by explicit rules, so the intent survives a change of
the default. zenoh applies a rule to a message only when the rule's key expression includes the
message's, so a write on a wildcard key (``arph/<swarm>/**``) would pass every deny on the keys it
reaches: writes are therefore allowed on the families a role writes, never on the whole swarm.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import re
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from arph.bus import keys

ROLES = ("operator", "viewer", "agent")  # of a users file
SWARM_ROLE = "swarm"  # the swarm's own processes: never in a users file
USER_ENV = "ARPH_USER"
PASSWORD_ENV = "ARPH_PASSWORD"
_USER = re.compile(r"[A-Za-z0-9._@-]+")

# zenoh 1.10's ACL message kinds (zenoh-config AclMessage), all of them for the swarm.
MESSAGES = (
    "put", "delete", "declare_subscriber", "query", "declare_queryable", "reply",
    "liveliness_token", "declare_liveliness_subscriber", "liveliness_query",
)  # fmt: skip
READS = ("declare_subscriber", "declare_liveliness_subscriber", "liveliness_query")  # ingress: reading
RECEIVES = ("put", "delete", "reply", "declare_subscriber", "declare_queryable", "liveliness_token")  # egress
ARM_WRITES = ("goal", "cmd/**", "fault/**")  # what moves the arm
SWARM_WRITES = ("status/**", "state", "pose/**", "blackboard/**")  # the swarm's own telemetry
TOKENS = "alive/**"
READER_QUERIES = ("control/status", "goal")  # the only queryables a viewer or an agent may ask
_READER = (
    ("read", READS, "ingress", ("**",)),
    ("query", ("query",), "ingress", READER_QUERIES),
    ("receive", RECEIVES, "egress", ("**",)),
)
# What each role of a users file may do: (rule name, message kinds, flow, keys under arph/<swarm>/).
GRANTS = {
    "operator": (
        ("read", (*READS, "query", "reply"), "ingress", ("**",)),
        ("write", ("put", "delete"), "ingress", ARM_WRITES),
        ("receive", MESSAGES, "egress", ("**",)),
    ),
    "viewer": _READER,
    "agent": (
        *_READER,
        ("write", ("put",), "ingress", ("cmd/**", "status/**")),
        ("token", ("liveliness_token",), "ingress", (TOKENS,)),
    ),
}


class UsersError(ValueError):
    """A users file that cannot be used; the text names the file and line."""


@dataclass(frozen=True)
class User:
    name: str
    password: str
    role: str


def parse_users(text: str, source: str = "users file") -> list[User]:
    """Parse ``user:password:role`` lines (blank lines and ``#`` comments skipped).

    The password may itself contain ``:`` (the user ends at the first, the role starts after the
    last); surrounding spaces of each field are ignored, as zenoh ignores them in its dictionary.
    """
    users: list[User] = []
    seen: dict[str, int] = {}
    for n, raw in enumerate(text.splitlines(), start=1):
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        where = f"{source} line {n}"
        name, sep1, rest = line.partition(":")
        password, sep2, role = rest.rpartition(":")
        name, password, role = name.strip(), password.strip(), role.strip()
        if not (sep1 and sep2):
            raise UsersError(f"{where}: bad format, expected user:password:role")
        if not _USER.fullmatch(name):
            raise UsersError(f"{where}: bad format, user {name!r} must be letters, digits, '.', '_', '@' or '-'")
        if not password:
            raise UsersError(f"{where}: empty password for user {name!r}")
        if role not in ROLES:
            expected = f"{', '.join(ROLES[:-1])} or {ROLES[-1]}"
            raise UsersError(f"{where}: unknown role {role!r} for user {name!r}; expected {expected}")
        if name in seen:
            raise UsersError(f"{where}: duplicate user {name!r} (first on line {seen[name]})")
        seen[name] = n
        users.append(User(name, password, role))
    if not users:
        raise UsersError(f"{source}: no users (expected user:password:role lines)")
    return users


def load_users(path: str | os.PathLike) -> list[User]:
    try:
        text = Path(path).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise UsersError(f"cannot read users file {os.fspath(path)}: {exc}") from None
    return parse_users(text, os.fspath(path))


def internal_user(users: list[User]) -> User:
    """The user the swarm's own processes authenticate as: fresh name and password for this run."""
    import secrets  # here, not at the top: the agents import this module for their credentials, not OpenSSL

    taken = {u.name for u in users}
    while (name := f"arph-run-{secrets.token_hex(4)}") in taken:
        pass
    return User(name, secrets.token_urlsafe(24), SWARM_ROLE)


def _rule(rule_id: str, permission: str, messages, flows, key_exprs) -> dict[str, Any]:
    return {"id": rule_id, "permission": permission, "messages": list(messages), "flows": list(flows),
            "key_exprs": list(key_exprs)}  # fmt: skip


def role_rules(swarm: str, role: str) -> list[dict[str, Any]]:
    """The rules of one role: its grants, then explicit denials of what it is not granted and must never do
    (write the arm's or the swarm's keys, declare a liveliness token, use a verb, serve a queryable)."""
    root = keys.root(swarm)
    under = lambda ks: [f"{root}/{k}" for k in ks]  # noqa: E731
    if role == SWARM_ROLE:
        return [_rule("swarm-all", "allow", MESSAGES, ("ingress", "egress"), under(["**"]))]
    grants = GRANTS[role]

    def granted(message: str) -> set[str]:
        return {k for _, messages, flow, ks in grants if message in messages and flow == "ingress" for k in ks}

    verbs = [f"control/{v}" for v in keys.VERBS if v != "status"]
    puts, deletes = granted("put"), granted("delete")
    denials = [
        ("no-writes", ("put", "delete"), [k for k in ARM_WRITES + SWARM_WRITES if k not in puts | deletes]),
        ("no-deletes", ("delete",), sorted(puts - deletes)),
        ("no-tokens", ("liveliness_token",), [] if TOKENS in granted("liveliness_token") else [TOKENS]),
        ("no-verbs", ("query",), [] if "**" in granted("query") else verbs),
    ]
    return [
        *(_rule(f"{role}-{name}", "allow", messages, [flow], under(ks)) for name, messages, flow, ks in grants),
        *(_rule(f"{role}-{name}", "deny", messages, ["ingress"], under(ks)) for name, messages, ks in denials if ks),
        _rule(f"{role}-no-queryables", "deny", ["declare_queryable"], ["ingress"], ["**"]),  # cannot pose as the swarm
    ]


def access_control(swarm: str, users: list[User]) -> dict[str, Any]:
    """The zenoh ``access_control`` section for a swarm: default deny, rules keyed by username."""
    by_role = {role: [u.name for u in users if u.role == role] for role in (SWARM_ROLE, *ROLES)}
    present = [role for role, names in by_role.items() if names]  # zenoh refuses a subject with no usernames
    rules = {role: role_rules(swarm, role) for role in present}
    return {
        "enabled": True,
        "default_permission": "deny",
        "rules": [r for role in present for r in rules[role]],
        "subjects": [{"id": f"{role}s", "usernames": by_role[role]} for role in present],
        "policies": [
            {"id": f"{role}s", "rules": [r["id"] for r in rules[role]], "subjects": [f"{role}s"]} for role in present
        ],
    }


@contextlib.contextmanager
def dictionary_file(users: list[User]) -> Iterator[str]:
    """A ``user:password`` file for the router (mode 0600), removed when the block ends."""
    import tempfile  # here, as secrets: only a router writes one

    fd, path = tempfile.mkstemp(prefix="arph-users-", suffix=".txt")  # mkstemp creates it 0600
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.writelines(f"{u.name}:{u.password}\n" for u in users)
        yield path
    finally:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(path)


def router_security(swarm: str, users: list[User], dictionary: str) -> dict[str, Any]:
    """``session.config`` arguments for a router that admits only these users, under these rules."""
    return {"dictionary_file": dictionary, "access_control": access_control(swarm, users)}


def credentials(user: str | None, password: str | None) -> dict[str, Any]:
    """``session.config`` arguments for a client's user/password (nothing when neither is given)."""
    if user is None and password is None:
        return {}
    if not user or not password:
        raise ValueError(f"give both a user and a password (--user/--password or {USER_ENV}/{PASSWORD_ENV})")
    return {"user": user, "password": password}


def run_user(users: list[User] | None, joining: bool, environ: Mapping[str, str] | None = None) -> User | None:
    """Who the swarm's own processes are on the bus.

    With ``--auth`` (the embedded router admits ``users``): a fresh internal swarm user. Joining another
    router: the user of ``$ARPH_USER``/``$ARPH_PASSWORD`` if set, which that router must grant the swarm's
    rights (``--swarm-user`` of ``main``). Otherwise nobody (a router without a dictionary refuses a
    session that offers credentials).
    """
    environ = os.environ if environ is None else environ
    if users is not None and not joining:
        return internal_user(users)
    if joining and environ.get(USER_ENV):
        creds = credentials(environ.get(USER_ENV), environ.get(PASSWORD_ENV))
        return User(creds["user"], creds["password"], SWARM_ROLE)
    return None


@contextlib.contextmanager
def swarm_security(spec: Any, user: User | None) -> Iterator[dict[str, Any]]:
    """``Node`` security of the supervisor for the block's duration.

    ``spec`` is an ``agents.supervisor.SwarmSpec`` (swarm, connect, users, tls_ca, tls_cert, tls_key).
    For an embedded router with users it admits them and ``user``, under ``access_control``; the
    dictionary file exists only inside the block.
    """
    out: dict[str, Any] = {} if user is None else credentials(user.name, user.password)
    if spec.tls_ca:
        out["tls_ca"] = spec.tls_ca
    if spec.tls_cert and not spec.connect:
        out |= {"tls_cert": spec.tls_cert, "tls_key": spec.tls_key}
    if spec.connect or spec.users is None or user is None:
        yield out
        return
    admitted = [*spec.users, user]
    with dictionary_file(admitted) as path:
        yield out | router_security(spec.swarm, admitted, path)


def child_env(user: User | None, base: Mapping[str, str] | None = None) -> dict[str, str]:
    """The environment of a swarm process: the run's credentials, or none (never inherited ones)."""
    env = dict(os.environ if base is None else base)
    env.pop(USER_ENV, None)
    env.pop(PASSWORD_ENV, None)
    if user is not None:
        env[USER_ENV], env[PASSWORD_ENV] = user.name, user.password
    return env


def main(argv: list[str] | None = None) -> None:
    """Print the ``access_control`` section for a standalone router (see deploy/README.md)."""
    p = argparse.ArgumentParser(prog="python -m arph.bus.access", description=main.__doc__)
    p.add_argument("users", help="users file: user:password:role lines")
    p.add_argument("--swarm", default="default")
    p.add_argument("--dictionary", help="also write the router's user:password file here (mode 0600)")
    p.add_argument("--swarm-user", metavar="NAME", help="the login of the swarm's own processes (arph up --connect): "
                   "every right on the swarm, a fresh password written only to --dictionary")  # fmt: skip
    args = p.parse_args(argv)
    try:
        users = load_users(args.users)
    except UsersError as exc:
        raise SystemExit(f"error: {exc}") from None
    if args.swarm_user is not None:
        if not args.dictionary:
            p.error("--swarm-user needs --dictionary: its password is written only there")
        if not _USER.fullmatch(args.swarm_user) or args.swarm_user in {u.name for u in users}:
            p.error(f"--swarm-user {args.swarm_user!r} must be a new name of letters, digits, '.', '_', '@' or '-'")
        import secrets

        users.append(User(args.swarm_user, secrets.token_urlsafe(24), SWARM_ROLE))
    if args.dictionary:
        fd = os.open(args.dictionary, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.writelines(f"{u.name}:{u.password}\n" for u in users)
    print(json.dumps({"access_control": access_control(args.swarm, users)}, indent=2))


if __name__ == "__main__":
    main()
