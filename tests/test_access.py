"""Access control without a swarm: the users file, the zenoh rules it becomes, and `arph up`'s checks.

The router enforces the rules, so what matters here is that zenoh accepts the generated section
and that, read with zenoh's own semantics (a matching deny wins, then a matching allow, else the
default), it lets operators do everything and viewers only read.
"""

from __future__ import annotations

import argparse
import json
import os
import stat
from pathlib import Path

import pytest
import zenoh
from typer.testing import CliRunner

from arph.bus import access, keys
from arph.bus.session import config
from arph.cli import swarm as swarm_cli
from arph.cli.app import app

USERS = """
# operators move the arm, viewers watch
alice : a-secret : operator
bob:b:secret:with:colons:viewer

carol:c-secret:viewer
"""


def _users():
    return access.parse_users(USERS)


def test_parse_users():
    users = _users()
    assert [(u.name, u.password, u.role) for u in users] == [
        ("alice", "a-secret", "operator"),
        ("bob", "b:secret:with:colons", "viewer"),  # the user ends at the first ':', the role starts after the last
        ("carol", "c-secret", "viewer"),
    ]


@pytest.mark.parametrize(
    "text, message",
    [
        ("alice", "line 1: bad format, expected user:password:role"),
        ("alice:pw", "line 1: bad format"),
        ("# ok\nal ice:pw:operator", "line 2: bad format, user 'al ice'"),
        (":pw:operator", "line 1: bad format, user ''"),
        ("alice:pw:admin", "line 1: unknown role 'admin' for user 'alice'; expected operator or viewer"),
        ("alice::viewer", "line 1: empty password for user 'alice'"),
        ("alice:  :viewer", "line 1: empty password"),
        ("alice:a:operator\n\nalice:b:viewer", "line 3: duplicate user 'alice' (first on line 1)"),
        ("# nobody\n\n", "no users"),
    ],
)
def test_users_file_errors_name_the_line(text, message):
    with pytest.raises(access.UsersError) as err:
        access.parse_users(text, "users.txt")
    assert message in str(err.value)
    assert str(err.value).startswith("users.txt")
    assert "\n" not in str(err.value)


def test_load_users(tmp_path):
    path = tmp_path / "users.txt"
    path.write_text(USERS)
    assert access.load_users(path) == _users()
    with pytest.raises(access.UsersError, match="cannot read users file"):
        access.load_users(tmp_path / "missing.txt")


# --- the rules, read the way zenoh reads them --------------------------------------------------------------------


def _zenoh_acl(swarm: str, users) -> dict:
    """The section as zenoh parsed it (an unknown field or value would raise here)."""
    conf = config("router", dictionary_file="/dev/null", access_control=access.access_control(swarm, users))
    return json.loads(conf.get_json("access_control"))


def allowed(acl: dict, user: str, message: str, flow: str, key: str) -> bool:
    """zenoh's decision for one message: any matching deny rule wins; else a matching allow; else the default."""
    subjects = {s["id"] for s in acl["subjects"] if user in (s["usernames"] or [])}
    rule_ids = {r for p in acl["policies"] if subjects & set(p["subjects"]) for r in p["rules"]}
    matching = [
        r["permission"]
        for r in acl["rules"]
        if r["id"] in rule_ids
        and message in r["messages"]
        and flow in r["flows"]
        and any(zenoh.KeyExpr(k).includes(zenoh.KeyExpr(key)) for k in r["key_exprs"])
    ]
    if "deny" in matching:
        return False
    return "allow" in matching or acl["default_permission"] == "allow"


def test_generated_acl_is_accepted_by_zenoh():
    acl = _zenoh_acl("s1", _users())
    assert acl["enabled"] is True and acl["default_permission"] == "deny"
    assert {s["id"]: s["usernames"] for s in acl["subjects"]} == {"operators": ["alice"], "viewers": ["bob", "carol"]}
    assert {r["id"] for r in acl["rules"]} == {r for p in acl["policies"] for r in p["rules"]}
    assert all(set(r["messages"]) <= set(access.MESSAGES) for r in acl["rules"])


def test_operators_may_do_everything_in_their_swarm_only():
    acl = _zenoh_acl("s1", _users())
    for message in access.MESSAGES:
        for flow in ("ingress", "egress"):
            for key in ("arph/s1/goal", "arph/s1/cmd/joint1", "arph/s1/control/kill", "arph/s1/**"):
                assert allowed(acl, "alice", message, flow, key), (message, flow, key)
            assert not allowed(acl, "alice", message, flow, "arph/other/goal")
            assert not allowed(acl, "alice", message, flow, "@/admin")


def test_viewers_only_read():
    acl = _zenoh_acl("s1", _users())
    root = keys.root("s1")
    for key in (keys.goal("s1"), keys.cmd("s1", "joint1"), keys.cmd("s1"), keys.fault("s1", "joint2"), f"{root}/**"):
        for message in ("put", "delete"):
            assert not allowed(acl, "bob", message, "ingress", key), (message, key)
        assert allowed(acl, "bob", "put", "egress", key)  # receiving what others publish is reading
    for verb in keys.VERBS:
        assert allowed(acl, "bob", "query", "ingress", keys.control("s1", verb)) is (verb == "status")
        assert allowed(acl, "alice", "query", "ingress", keys.control("s1", verb))
    assert allowed(acl, "bob", "reply", "egress", keys.control("s1", "status"))
    assert allowed(acl, "bob", "query", "ingress", keys.goal("s1"))
    assert not allowed(acl, "bob", "query", "ingress", keys.control("s1"))  # a wildcard would reach every verb
    assert not allowed(acl, "bob", "query", "ingress", f"{root}/**")
    for message in ("declare_subscriber", "declare_liveliness_subscriber", "liveliness_query"):
        assert allowed(acl, "carol", message, "ingress", keys.all_keys("s1"))
    for message in ("declare_queryable", "liveliness_token"):
        assert not allowed(acl, "bob", message, "ingress", keys.control("s1", "goal"))  # cannot pose as the swarm
    assert not allowed(acl, "mallory", "declare_subscriber", "ingress", keys.all_keys("s1"))


def test_explicit_denials_survive_an_allow_default():
    acl = _zenoh_acl("s1", _users()) | {"default_permission": "allow"}
    assert not allowed(acl, "bob", "put", "ingress", keys.goal("s1"))
    assert not allowed(acl, "bob", "put", "ingress", keys.cmd("s1", "joint3"))
    assert not allowed(acl, "bob", "put", "ingress", keys.fault("s1", "joint3"))
    assert not allowed(acl, "bob", "query", "ingress", keys.control("s1", "kill"))
    assert allowed(acl, "bob", "query", "ingress", keys.control("s1", "status"))


def test_only_present_roles_get_a_subject():
    acl = _zenoh_acl("s1", access.parse_users("alice:a:operator"))  # zenoh refuses an empty usernames list
    assert [s["id"] for s in acl["subjects"]] == ["operators"]
    assert [p["id"] for p in acl["policies"]] == ["operators"]


def test_router_config_keys():
    users = _users()
    conf = config("router", **access.router_security("s1", users, "/tmp/dict.txt"), tls_cert="c.pem", tls_key="k.pem",
                  tls_ca="ca.pem")  # fmt: skip
    get = lambda key: json.loads(conf.get_json(key))  # noqa: E731
    assert get("transport/auth/usrpwd/dictionary_file") == "/tmp/dict.txt"
    assert get("access_control/enabled") is True
    assert get("transport/link/tls/listen_certificate") == "c.pem"
    assert get("transport/link/tls/listen_private_key") == "k.pem"
    assert get("transport/link/tls/root_ca_certificate") == "ca.pem"
    client = config("client", user="alice", password="a-secret", tls_ca="ca.pem")
    assert json.loads(client.get_json("transport/link/tls/root_ca_certificate")) == "ca.pem"
    with pytest.raises(ValueError, match="together"):
        config("router", tls_cert="c.pem")


# --- the swarm's own user, its dictionary file and its children's environment -------------------------------------


def test_dictionary_file_is_private_and_removed(tmp_path):
    users = _users()
    with access.dictionary_file(users) as path:
        assert stat.S_IMODE(os.stat(path).st_mode) == 0o600
        assert Path(path).read_text().splitlines() == [f"{u.name}:{u.password}" for u in users]
    assert not os.path.exists(path)
    with pytest.raises(RuntimeError), access.dictionary_file(users) as path:
        raise RuntimeError("router failed to start")
    assert not os.path.exists(path)


def test_run_user_and_child_env():
    users = _users()
    me = access.run_user(users, joining=False)
    assert me.role == "operator" and me.name.startswith("arph-run-") and len(me.password) >= 24
    assert me.name not in {u.name for u in users} and access.run_user(users, joining=False) != me
    assert access.run_user(None, joining=False, environ={"ARPH_USER": "alice", "ARPH_PASSWORD": "x"}) is None
    env = {"ARPH_USER": "alice", "ARPH_PASSWORD": "a-secret"}
    assert access.run_user(None, joining=True, environ=env) == access.User("alice", "a-secret", "operator")
    inherited = {"PATH": "/bin", "ARPH_USER": "alice", "ARPH_PASSWORD": "a-secret"}
    assert access.child_env(None, inherited) == {"PATH": "/bin"}  # a router without --auth refuses credentials
    assert access.child_env(me, inherited) == {"PATH": "/bin", "ARPH_USER": me.name, "ARPH_PASSWORD": me.password}


def _flags(*argv: str) -> dict:
    p = argparse.ArgumentParser()
    access.add_bus_flags(p)
    return access.bus_security(p.parse_args(argv))


def test_process_flags_take_the_password_from_the_environment(monkeypatch):
    monkeypatch.setenv("ARPH_USER", "alice")
    monkeypatch.setenv("ARPH_PASSWORD", "a-secret")
    assert _flags() == {"user": "alice", "password": "a-secret"}
    assert _flags("--tls-ca", "ca.pem")["tls_ca"] == "ca.pem"
    with pytest.raises(SystemExit):
        _flags("--password", "x")  # no such flag: argv is visible to every local user
    monkeypatch.delenv("ARPH_USER")
    assert _flags() == {}


# --- `arph up` and the client commands ----------------------------------------------------------------------------

runner = CliRunner()


@pytest.fixture
def launched(monkeypatch):
    """`arph up` with a stand-in supervisor: records the spec instead of starting processes."""
    specs = []

    class Recorder:
        def __init__(self, spec, log):
            specs.append(spec)

        def run(self, stop=None):
            pass

    monkeypatch.setattr(swarm_cli, "Supervisor", Recorder)
    return specs


@pytest.fixture
def users_file(tmp_path):
    path = tmp_path / "users.txt"
    path.write_text(USERS)
    return path


def test_up_auth_loads_users_and_allows_listening_beyond_loopback(launched, users_file):
    result = runner.invoke(app, ["up", "--auth", str(users_file), "--listen", "tcp/192.0.2.1:7447"])
    assert result.exit_code == 0, result.output
    assert launched[0].users == _users() and launched[0].listen == ["tcp/192.0.2.1:7447"]
    assert runner.invoke(app, ["up", "--listen", "tcp/192.0.2.1:7447", "--insecure"]).exit_code == 0
    assert launched[1].users is None


def test_up_tls_passes_absolute_paths(launched, tmp_path, monkeypatch):
    for name in ("c.pem", "k.pem", "ca.pem"):
        (tmp_path / name).write_text("x")
    monkeypatch.chdir(tmp_path)
    result = runner.invoke(app, ["up", "--listen", "tls/127.0.0.1:7447", "--tls-cert", "c.pem", "--tls-key", "k.pem",
                                 "--tls-ca", "ca.pem"])  # fmt: skip
    assert result.exit_code == 0, result.output
    assert launched[0].tls_cert == str(tmp_path / "c.pem") and launched[0].tls_ca == str(tmp_path / "ca.pem")


@pytest.mark.parametrize(
    "args, message",
    [
        (["--listen", "tcp/192.0.2.1:7447"], "beyond loopback without --auth or --insecure"),
        (["--listen", "tls/192.0.2.1:7447"], "beyond loopback without --auth or --insecure"),
        (["--auth", "USERS", "--connect", "tcp/127.0.0.1:7447"], "cannot be used with --connect"),
        (["--auth", "MISSING"], "no such file"),
        (["--auth", "BAD"], "line 2: unknown role 'admin'"),
        (["--listen", "tls/127.0.0.1:7447"], "needs --tls-cert, --tls-key and --tls-ca"),
        (["--tls-cert", "c.pem", "--tls-key", "k.pem"], "are for the embedded router's tls/ --listen"),
        (["--listen", "tls/127.0.0.1:7447", "--tls-cert", "no.pem", "--tls-key", "k", "--tls-ca", "c"], "no such file"),
    ],
)
def test_up_refuses_clearly(launched, users_file, tmp_path, args, message):
    bad = tmp_path / "bad.txt"
    bad.write_text("alice:a:operator\nbob:b:admin\n")
    swap = {"USERS": str(users_file), "MISSING": str(tmp_path / "nope.txt"), "BAD": str(bad)}
    result = runner.invoke(app, ["up", *[swap.get(a, a) for a in args]])
    assert result.exit_code == 2, result.output
    assert message in result.output and "Traceback" not in result.output
    assert not launched


@pytest.mark.parametrize("verb", [["status"], ["goal", "0.1", "0.2"], ["kill", "joint1"], ["down"]])
def test_client_credentials_from_flags_or_env(verb):
    nowhere = ["--connect", "tcp/127.0.0.1:1"]
    result = runner.invoke(app, [*verb, *nowhere, "--user", "alice", "--password", "a-secret"])
    assert result.exit_code == 1 and "no swarm answering at tcp/127.0.0.1:1" in result.output
    result = runner.invoke(app, [*verb, *nowhere], env={"ARPH_USER": "alice", "ARPH_PASSWORD": "a-secret"})
    assert result.exit_code == 1 and "no swarm answering" in result.output
    result = runner.invoke(app, [*verb, *nowhere, "--user", "alice"], env={"ARPH_PASSWORD": None})
    assert result.exit_code == 1 and "give both a user and a password" in result.output
