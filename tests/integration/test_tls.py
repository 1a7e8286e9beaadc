"""TLS between hosts: a swarm on a tls/ endpoint, and the standalone router of deploy/zenohd/robot-tls.json5.

Each test makes a throw-away CA and a server certificate for 127.0.0.1/localhost in tmp_path, so
nothing depends on the machine's trust store. A client that does not speak TLS, or that does not
trust the CA, must not get a session at all.
"""

from __future__ import annotations

import datetime
import ipaddress
import json
import queue
import time
from pathlib import Path

import pytest
import zenoh
from cryptography import x509
from cryptography.hazmat.primitives import hashes, serialization
from cryptography.hazmat.primitives.asymmetric import ec
from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID
from typer.testing import CliRunner

from arph.bus import access, keys
from arph.bus.client import SwarmError, call
from arph.bus.messages import Goal, encode
from arph.bus.session import config, free_port, open_session
from arph.cli.app import app

from .conftest import Swarm

pytestmark = pytest.mark.integration
DEPLOY = Path(__file__).parents[2] / "deploy" / "zenohd" / "robot-tls.json5"


def _name(cn: str) -> x509.Name:
    return x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, cn)])


def _pem_key(key) -> bytes:
    return key.private_bytes(
        serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8, serialization.NoEncryption()
    )


def make_pki(folder: Path, ca_name: str = "arph test CA") -> dict[str, str]:
    """A CA and a router certificate for 127.0.0.1 and localhost, valid for a day: paths of ca, cert, key."""
    now = datetime.datetime.now(datetime.UTC)
    ca_key, key = ec.generate_private_key(ec.SECP256R1()), ec.generate_private_key(ec.SECP256R1())

    def cert(subject: str, public_key, ca: bool) -> x509.CertificateBuilder:
        return (
            x509.CertificateBuilder()
            .subject_name(_name(subject))
            .issuer_name(_name(ca_name))
            .public_key(public_key)
            .serial_number(x509.random_serial_number())
            .not_valid_before(now - datetime.timedelta(minutes=5))
            .not_valid_after(now + datetime.timedelta(days=1))
            .add_extension(x509.BasicConstraints(ca=ca, path_length=None), critical=True)
        )

    ca = cert(ca_name, ca_key.public_key(), ca=True).sign(ca_key, hashes.SHA256())
    server = (
        cert("localhost", key.public_key(), ca=False)
        .add_extension(
            x509.SubjectAlternativeName([x509.DNSName("localhost"), x509.IPAddress(ipaddress.ip_address("127.0.0.1"))]),
            critical=False,
        )
        .add_extension(x509.ExtendedKeyUsage([ExtendedKeyUsageOID.SERVER_AUTH]), critical=False)
        .sign(ca_key, hashes.SHA256())
    )
    paths = {"ca": folder / "ca.pem", "cert": folder / "router.pem", "key": folder / "router-key.pem"}
    paths["ca"].write_bytes(ca.public_bytes(serialization.Encoding.PEM))
    paths["cert"].write_bytes(server.public_bytes(serialization.Encoding.PEM))
    paths["key"].write_bytes(_pem_key(key))
    paths["key"].chmod(0o600)
    return {k: str(v) for k, v in paths.items()}


class TlsSwarm(Swarm):
    """A swarm whose embedded router listens on tls/ only; the fixture's own calls go over TLS."""

    def __init__(self, pki: dict[str, str]):
        self.port = free_port()
        self.tls_endpoint, self.ca = f"tls/127.0.0.1:{self.port}", pki["ca"]
        # the last --listen wins: it replaces the tcp/ endpoint the base class passes first
        super().__init__("--listen", self.tls_endpoint, "--tls-cert", pki["cert"], "--tls-key", pki["key"],
                         "--tls-ca", pki["ca"], "--lockstep")  # fmt: skip

    def call(self, verb: str, **args) -> dict:
        return call(verb, args, self.tls_endpoint, self.name, tls_ca=self.ca)


def test_swarm_over_tls(tmp_path):
    pki = make_pki(tmp_path)
    swarm = TlsSwarm(pki)  # it only comes up if every child process got a TLS session too
    try:
        assert all(a["state"] == "running" for a in swarm.status()["agents"])
        swarm.call("goal", p=[0.3, 0.4])
        swarm.wait_until(lambda s: s["goal"] == [0.3, 0.4], 5, "goal adopted")

        where = ["--connect", swarm.tls_endpoint, "--swarm", swarm.name]
        result = CliRunner().invoke(app, ["status", "--json", *where, "--tls-ca", pki["ca"]])
        assert result.exit_code == 0 and json.loads(result.output)["goal"] == [0.3, 0.4], result.output

        refused = [
            (f"tcp/127.0.0.1:{swarm.port}", None),  # plain tcp to the TLS port
            (swarm.tls_endpoint, None),  # TLS without trusting the CA
            (swarm.tls_endpoint, make_pki(_folder(tmp_path, "other"), "another CA")["ca"]),
        ]
        for endpoint, ca in refused:
            t0 = time.monotonic()
            with pytest.raises(SwarmError, match="authentication failed at"):
                call("status", {}, endpoint, swarm.name, tls_ca=ca)
            assert time.monotonic() - t0 < 2.0
    finally:
        swarm.close()


def _folder(parent: Path, name: str) -> Path:
    (parent / name).mkdir()
    return parent / name


DEPLOY_USERS = "alice:a-secret:operator\nbob:b-secret:viewer\n"  # the users the example's rules name ...
ROBOT = access.User("robot", "r-secret", access.SWARM_ROLE)  # ... and the login of the swarm's own processes


def deploy_users() -> list[access.User]:
    return [*access.parse_users(DEPLOY_USERS), ROBOT]


def test_deploy_config_has_arphs_rules():
    conf = zenoh.Config.from_file(str(DEPLOY))
    generated = config("router", access_control=access.access_control("default", deploy_users()))
    assert json.loads(conf.get_json("access_control")) == json.loads(generated.get_json("access_control"))
    assert json.loads(conf.get_json("listen/endpoints"))[0].startswith("tls/")
    assert json.loads(conf.get_json("scouting/multicast/enabled")) is False


@pytest.fixture
def deploy_router(tmp_path):
    """deploy/zenohd/robot-tls.json5 as a router on a free port, its files swapped for throw-away ones."""
    conf = zenoh.Config.from_file(str(DEPLOY))
    pki = make_pki(tmp_path)
    endpoint = f"tls/127.0.0.1:{free_port()}"
    with access.dictionary_file(deploy_users()) as dictionary:
        for key, value in {
            "listen/endpoints": [endpoint],
            "transport/link/tls/listen_certificate": pki["cert"],
            "transport/link/tls/listen_private_key": pki["key"],
            "transport/link/tls/root_ca_certificate": pki["ca"],
            "transport/auth/usrpwd/dictionary_file": dictionary,
        }.items():
            conf.insert_json5(key, json.dumps(value))
        router = open_session(conf)
        try:
            yield router, endpoint, pki["ca"]
        finally:
            router.close()


def test_deploy_router_admits_users_over_tls_only(deploy_router):
    router, endpoint, ca = deploy_router
    got: queue.SimpleQueue = queue.SimpleQueue()
    router.declare_subscriber(keys.goal("default"), lambda s: got.put(s.payload.to_bytes()))
    marker = encode(Goal(p=(0.25, 0.5)))
    for user, password, allowed in (("bob", "b-secret", False), ("alice", "a-secret", True)):
        client = open_session(config("client", connect=[endpoint], user=user, password=password, tls_ca=ca))
        try:
            client.put(keys.goal("default"), marker)
            assert _arrives(got, marker, within=1.0 if allowed else 0.5) is allowed, user
        finally:
            client.close()
    plain = config("client", connect=[endpoint.replace("tls/", "tcp/")], user="alice", password="a-secret")
    wrong = config("client", connect=[endpoint], user="alice", password="wrong", tls_ca=ca)
    for bad in (plain, wrong):
        with pytest.raises(Exception, match="Unable to connect"):
            open_session(bad).close()


class JoiningSwarm(Swarm):
    """`arph up --connect` to the deploy router as the swarm's own login (credentials in the environment);
    its verbs asked as operator alice."""

    def __init__(self, endpoint: str, ca: str):
        self.router, self.ca = endpoint, ca
        # the last --swarm wins: the example's rules are for swarm "default"
        super().__init__("--connect", endpoint, "--tls-ca", ca, "--swarm", "default", "--lockstep")

    def call(self, verb: str, **args) -> dict:
        return call(verb, args, self.router, "default", user="alice", password="a-secret", tls_ca=self.ca)


def test_swarm_joins_the_deploy_router(deploy_router, monkeypatch):
    _, endpoint, ca = deploy_router
    monkeypatch.setenv("ARPH_USER", ROBOT.name)
    monkeypatch.setenv("ARPH_PASSWORD", ROBOT.password)
    swarm = JoiningSwarm(endpoint, ca)  # up only once the supervisor and every child authenticated over TLS
    try:
        swarm.call("goal", p=[0.3, 0.4])
        status = call("status", {}, endpoint, "default", user="bob", password="b-secret", tls_ca=ca)
        assert status["goal"] == [0.3, 0.4]
        with pytest.raises(SwarmError, match="user 'bob' may not use 'goal'"):
            call("goal", {"p": [0.1, 0.6]}, endpoint, "default", user="bob", password="b-secret", tls_ca=ca)
    finally:
        swarm.close()


def _arrives(got: queue.SimpleQueue, payload: bytes, within: float) -> bool:
    deadline = time.monotonic() + within
    while (left := deadline - time.monotonic()) > 0:
        try:
            if got.get(timeout=left) == payload:
                return True
        except queue.Empty:
            break
    return False


@pytest.mark.parametrize("user, password, may_command", [("alice", "a-secret", True), ("bob", "b-secret", False)])
def test_operator_router_meshes_over_tls_as_its_user(deploy_router, tmp_path, user, password, may_command):
    """deploy/zenohd/operator-tls.json5 dials the robot's TLS router and logs in as its user: the
    operator host's own processes (its own users, on loopback) read through it, and command only
    when that login is an operator: the robot's router enforces it."""
    router, endpoint, ca = deploy_router
    conf = zenoh.Config.from_file(str(DEPLOY.parent / "operator-tls.json5"))
    local = f"tcp/127.0.0.1:{free_port()}"
    carol = access.User("carol", "c-secret", "operator")  # a user of the operator host's own router
    dictionary = tmp_path / "local-users.txt"
    dictionary.write_text(f"{carol.name}:{carol.password}\n")
    for key, value in {
        "listen/endpoints": [local], "connect/endpoints": [endpoint], "transport/link/tls/root_ca_certificate": ca,
        "transport/auth/usrpwd/user": user, "transport/auth/usrpwd/password": password,
        "transport/auth/usrpwd/dictionary_file": str(dictionary),
    }.items():  # fmt: skip
        conf.insert_json5(key, json.dumps(value))
    at_robot, at_operator = queue.SimpleQueue(), queue.SimpleQueue()
    router.declare_subscriber(keys.goal("default"), lambda s: at_robot.put(s.payload.to_bytes()))
    operator = open_session(conf)
    try:
        client = open_session(config("client", connect=[local], user=carol.name, password=carol.password))
        try:
            client.declare_subscriber(keys.goal("default"), lambda s: at_operator.put(s.payload.to_bytes()))
            from_robot = encode(Goal(p=(0.5, 0.5)))
            deadline = time.monotonic() + 10
            while not _arrives(at_operator, from_robot, within=0.2):  # the mesh is up once the robot's data arrives
                assert time.monotonic() < deadline, "the operator's router never meshed with the robot's"
                router.put(keys.goal("default"), from_robot)
            from_operator = encode(Goal(p=(0.1, 0.2)))
            client.put(keys.goal("default"), from_operator)
            assert _arrives(at_robot, from_operator, within=1.0 if may_command else 0.5) is may_command
        finally:
            client.close()
    finally:
        operator.close()
