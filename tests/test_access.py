"""Access control without a swarm: the users file, the zenoh rules it becomes, and `arph up`'s checks.

The router enforces the rules, so what matters here is that zenoh accepts the generated section
and that, read with zenoh's own semantics (``allowed``), only the swarm's own processes write its
telemetry, operators move the arm, agents run a joint and viewers only read.
"""

from __future__ import annotations

import json
import os
import stat
from pathlib import Path

import pytest
import zenoh
from typer.testing import CliRunner

from arph.bus import access, keys
from arph.bus.process import ProcessSpec
from arph.bus.session import config
from arph.cli import swarm as swarm_cli
from arph.cli.app import app

USERS = """
# operators move the arm, viewers watch, agents run a joint from another host
alice : a-secret : operator
bob:b:secret:with:colons:viewer

carol:c-secret:viewer
dave:d-secret:agent
"""


def _users():
    return access.parse_users(USERS)


def test_parse_users():
    users = _users()
    assert [(u.name, u.password, u.role) for u in users] == [
        ("alice", "a-secret", "operator"),
        ("bob", "b:secret:with:colons", "viewer"),  # the user ends at the first ':', the role starts after the last
        ("carol", "c-secret", "viewer"),
        ("dave", "d-secret", "agent"),
    ]


@pytest.mark.parametrize(
    "text, message",
    [
        ("alice", "line 1: bad format, expected user:password:role"),
        ("alice:pw", "line 1: bad format"),
        ("# ok\nal ice:pw:operator", "line 2: bad format, user 'al ice'"),
        (":pw:operator", "line 1: bad format, user ''"),
        ("alice:pw:admin", "line 1: unknown role 'admin' for user 'alice'; expected operator, viewer or agent"),
        ("robot:pw:swarm", "line 1: unknown role 'swarm'"),  # the swarm's own role is made up for a run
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

S = "s1"
ME = access.User("arph-run-0000", "not-a-secret", access.SWARM_ROLE)  # the swarm's own processes
ROLE_OF = {"alice": "operator", "bob": "viewer", "dave": "agent", ME.name: access.SWARM_ROLE}
# One key of every family under arph/<swarm>/, by family.
FAMILY = {
    "goal": keys.goal(S), "cmd": keys.cmd(S, "joint1"), "fault": keys.fault(S, "joint2"),
    "status": keys.status(S, "simulator"), "state": keys.state(S), "pose": keys.ee(S), "base": keys.base_pose(S),
    "blackboard": keys.blackboard(S, "joint1"), "alive": keys.alive(S, "joint3"),
    "control/status": keys.control(S, "status"), "control/kill": keys.control(S, "kill"),
}  # fmt: skip
READ = {"declare_subscriber", "declare_liveliness_subscriber", "liveliness_query"}
VIEWER_MAY = {(m, f) for m in READ for f in FAMILY} | {("query", "goal"), ("query", "control/status")}
# What each role may send the router (ingress), as (message kind, family); the rest of MESSAGES x FAMILY is denied.
MAY = {
    access.SWARM_ROLE: {(m, f) for m in access.MESSAGES for f in FAMILY},
    "operator": {(m, f) for m in READ | {"query", "reply"} for f in FAMILY}
    | {(m, f) for m in ("put", "delete") for f in ("goal", "cmd", "fault")},
    "viewer": VIEWER_MAY,
    "agent": VIEWER_MAY | {("put", "cmd"), ("put", "status"), ("liveliness_token", "alive")},
}
RECEIVES = {  # what the router may send each role (egress), on every family
    access.SWARM_ROLE: set(access.MESSAGES),
    "operator": set(access.MESSAGES),
    "viewer": {"put", "delete", "reply", "declare_subscriber", "declare_queryable", "liveliness_token"},
}
RECEIVES["agent"] = RECEIVES["viewer"]


def _zenoh_acl(swarm: str, users) -> dict:
    """The section as zenoh parsed it (an unknown field or value would raise here)."""
    conf = config("router", dictionary_file="/dev/null", access_control=access.access_control(swarm, users))
    return json.loads(conf.get_json("access_control"))


def _acl(default: str = "deny") -> dict:
    return _zenoh_acl(S, [*_users(), ME]) | {"default_permission": default}


def allowed(acl: dict, user: str, message: str, flow: str, key: str) -> bool:
    """zenoh 1.x's decision for one message, as its router makes it (``policy_decision_point`` in
    zenoh/src/net/routing/interceptor/authorization.rs, ``AclActionMethods::action`` in access_control.rs).

    A rule applies when one of its key expressions includes the message's key (a rule on ``a/b`` says
    nothing of a message on ``a/*``). For each subject the user matches: a matching deny, else (under a
    default of allow) allow, else a matching allow, else deny. The user may when any of its subjects
    allows; a user of no subject gets the default.
    """
    subjects = [s["id"] for s in acl["subjects"] if user in (s["usernames"] or [])]
    default = acl["default_permission"] == "allow"

    def decides(subject: str) -> bool:
        rule_ids = {r for p in acl["policies"] if subject in p["subjects"] for r in p["rules"]}
        matching = {
            r["permission"]
            for r in acl["rules"]
            if r["id"] in rule_ids
            and message in r["messages"]
            and flow in r["flows"]
            and any(zenoh.KeyExpr(k).includes(zenoh.KeyExpr(key)) for k in r["key_exprs"])
        }
        return "deny" not in matching and (default or "allow" in matching)

    return any(decides(s) for s in subjects) if subjects else default


def test_the_model_reads_rules_as_zenoh_does():
    rule = lambda i, permission, key: {"id": i, "permission": permission, "messages": ["put"],  # noqa: E731
                                       "flows": ["ingress"], "key_exprs": [key]}  # fmt: skip
    acl = {
        "default_permission": "deny",
        "rules": [rule("all", "allow", "a/**"), rule("no-b", "deny", "a/b"), rule("b", "allow", "a/b")],
        "subjects": [{"id": "x", "usernames": ["u", "v"]}, {"id": "y", "usernames": ["v"]}],
        "policies": [{"id": "x", "rules": ["all", "no-b"], "subjects": ["x"]}, {"id": "y", "rules": ["b"], "subjects": ["y"]}],
    }  # fmt: skip
    assert allowed(acl, "u", "put", "ingress", "a/c") and not allowed(acl, "u", "put", "ingress", "a/b")  # deny wins
    assert allowed(acl, "u", "put", "ingress", "a/*")  # no deny includes a/*, though it reaches a/b
    assert allowed(acl, "v", "put", "ingress", "a/b")  # another subject of v allows it
    assert not allowed(acl, "u", "put", "egress", "a/c") and not allowed(acl, "w", "put", "ingress", "a/c")
    assert allowed(acl | {"default_permission": "allow"}, "u", "delete", "ingress", "a/c")
    assert not allowed(acl | {"default_permission": "allow"}, "u", "put", "ingress", "a/b")


def test_generated_acl_is_accepted_by_zenoh():
    acl = _acl()
    assert acl["enabled"] is True and acl["default_permission"] == "deny"
    assert {s["id"]: s["usernames"] for s in acl["subjects"]} == {
        "swarms": [ME.name], "operators": ["alice"], "viewers": ["bob", "carol"], "agents": ["dave"],
    }  # fmt: skip
    assert {r["id"] for r in acl["rules"]} == {r for p in acl["policies"] for r in p["rules"]}
    assert all(set(r["messages"]) <= set(access.MESSAGES) for r in acl["rules"])


@pytest.mark.parametrize("user", sorted(ROLE_OF), ids=ROLE_OF.get)
def test_every_role_on_every_family(user):
    """What each role may send and receive on one key of each family, under the generated default (deny)."""
    acl, role = _acl(), ROLE_OF[user]
    for message in access.MESSAGES:
        for family, key in FAMILY.items():
            assert allowed(acl, user, message, "ingress", key) is ((message, family) in MAY[role]), (message, key)
            assert allowed(acl, user, message, "egress", key) is (message in RECEIVES[role]), (message, key)
        assert not allowed(acl, user, message, "ingress", "arph/other/goal")  # another swarm
        assert not allowed(acl, user, message, "ingress", "@/admin")


@pytest.mark.parametrize("user", ["alice", "bob", "dave"], ids=ROLE_OF.get)
def test_explicit_denials_survive_an_allow_default(user):
    """Under a default of allow, each role is still refused what it must never do."""
    acl, role = _acl("allow"), ROLE_OF[user]
    never = [("put", f) for f in ("goal", "cmd", "fault", "status", "state", "pose", "base", "blackboard")]
    never += [("delete", f) for _, f in never] + [("liveliness_token", "alive"), ("query", "control/kill")]
    never += [("declare_queryable", f) for f in FAMILY]
    for message, family in never:
        if (message, family) not in MAY[role]:
            assert not allowed(acl, user, message, "ingress", FAMILY[family]), (message, family)
    assert allowed(acl, user, "query", "ingress", keys.control(S, "status"))
    for key in (keys.control(S), keys.all_keys(S), "**"):  # a wildcard queryable would catch queries too
        assert not allowed(acl, user, "declare_queryable", "ingress", key)


def test_writes_on_wildcard_keys_are_denied():
    """A put on a wildcard key reaches every subscriber it intersects, and no deny on a narrower key
    applies to it: only the default stops it, so no role but the swarm is allowed a write on the whole swarm."""
    acl, root = _acl(), keys.root(S)
    for key in (f"{root}/**", f"{root}/*", f"{root}/*/simulator", f"{root}/st$*", "arph/**", "**"):
        for user in ("alice", "bob", "dave"):
            for message in ("put", "delete", "liveliness_token"):
                assert not allowed(acl, user, message, "ingress", key), (user, message, key)
        assert allowed(acl, ME.name, "put", "ingress", key) is zenoh.KeyExpr(keys.all_keys(S)).includes(
            zenoh.KeyExpr(key))  # fmt: skip
    for key in (keys.cmd(S), keys.status(S), keys.alive(S)):  # within what agents write: allowed
        assert allowed(acl, "dave", "liveliness_token" if "alive" in key else "put", "ingress", key)
    assert not allowed(acl, "dave", "put", "ingress", f"{root}/*/joint1")
    assert not allowed(acl, "bob", "query", "ingress", keys.control(S))  # a wildcard would reach every verb
    assert allowed(acl, "alice", "query", "ingress", keys.control(S))


def test_only_present_roles_get_a_subject():
    acl = _zenoh_acl("s1", access.parse_users("alice:a:operator"))  # zenoh refuses an empty usernames list
    assert [s["id"] for s in acl["subjects"]] == ["operators"]
    assert [p["id"] for p in acl["policies"]] == ["operators"]


def test_standalone_rules_with_a_swarm_user(tmp_path, capsys):
    users = tmp_path / "users.txt"
    users.write_text(USERS)
    dictionary = tmp_path / "dict.txt"
    access.main([str(users), "--swarm", S, "--dictionary", str(dictionary), "--swarm-user", "robot"])
    acl = json.loads(capsys.readouterr().out)["access_control"]
    assert {s["id"]: s["usernames"] for s in acl["subjects"]}["swarms"] == ["robot"]
    lines = dictionary.read_text().splitlines()
    assert stat.S_IMODE(dictionary.stat().st_mode) == 0o600 and len(lines) == 5
    robot = lines[-1].split(":", 1)
    assert robot[0] == "robot" and len(robot[1]) >= 24
    assert allowed(acl, "robot", "put", "ingress", keys.status(S, "simulator"))
    assert not allowed(acl, "alice", "put", "ingress", keys.status(S, "simulator"))
    for argv, message in [(["--swarm-user", "robot"], "needs --dictionary"),
                          (["--swarm-user", "alice", "--dictionary", str(dictionary)], "must be a new name")]:  # fmt: skip
        with pytest.raises(SystemExit):
            access.main([str(users), *argv])
        assert message in capsys.readouterr().err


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
    assert me.role == "swarm" and me.name.startswith("arph-run-") and len(me.password) >= 24
    assert me.name not in {u.name for u in users} and access.run_user(users, joining=False) != me
    assert access.run_user(None, joining=False, environ={"ARPH_USER": "alice", "ARPH_PASSWORD": "x"}) is None
    env = {"ARPH_USER": "alice", "ARPH_PASSWORD": "a-secret"}
    assert access.run_user(None, joining=True, environ=env) == access.User("alice", "a-secret", "swarm")
    inherited = {"PATH": "/bin", "ARPH_USER": "alice", "ARPH_PASSWORD": "a-secret"}
    assert access.child_env(None, inherited) == {"PATH": "/bin"}  # a router without --auth refuses credentials
    assert access.child_env(me, inherited) == {"PATH": "/bin", "ARPH_USER": me.name, "ARPH_PASSWORD": me.password}


def _flags(*argv: str) -> dict:
    return ProcessSpec.parse(list(argv)).security()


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
