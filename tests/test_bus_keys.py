"""The key space is a contract between processes: pin every key's spelling."""

import pytest

from arph.bus import keys
from arph.bus.limits import MAX_NAME


def test_concrete_keys():
    assert keys.root("s1") == "arph/s1"
    assert keys.blackboard("s1", "joint2") == "arph/s1/blackboard/joint2"
    assert keys.ee("s1") == "arph/s1/pose/ee"
    assert keys.state("s1") == "arph/s1/state"
    assert keys.base_pose("s1") == "arph/s1/pose/base"
    assert keys.goal("s1") == "arph/s1/goal"
    assert keys.cmd("s1", "joint3") == "arph/s1/cmd/joint3"
    assert keys.cmd("s1", keys.BASE) == "arph/s1/cmd/base"
    assert keys.fault("s1", "joint1") == "arph/s1/fault/joint1"
    assert keys.status("s1", "sim") == "arph/s1/status/sim"
    assert keys.alive("s1", "joint4") == "arph/s1/alive/joint4"
    assert keys.control("s1", "break") == "arph/s1/control/break"
    assert keys.all_keys("s1") == "arph/s1/**"
    assert keys.joint(3) == "joint3"


@pytest.mark.parametrize("fn", [keys.blackboard, keys.cmd, keys.fault, keys.status, keys.alive, keys.control])
def test_wildcards(fn):
    expected = fn("s1", None)
    assert expected.endswith("/*")
    assert fn("s1", "*") == expected
    if fn is not keys.control:
        assert fn("s1") == expected


def test_verbs():
    contract = ("break", "repair", "freeze", "thaw", "kill", "status", "goal", "down")
    assert keys.VERBS[: len(contract)] == contract and keys.VERBS[len(contract) :] == ("hang", "restart")
    for verb in keys.VERBS:
        assert keys.last(keys.control("sw", verb)) == verb
    with pytest.raises(ValueError, match="unknown control verb"):
        keys.control("sw", "explode")


def test_last():
    assert keys.last("arph/x/cmd/joint3") == "joint3"
    assert keys.last(keys.goal("x")) == "goal"
    assert keys.last("single") == "single"
    assert keys.last("arph/x/status/sim/") == "sim"


@pytest.mark.parametrize("name", ["a", "Swarm_1", "arm-2", "0", "x" * MAX_NAME])
def test_check_name_ok(name):
    assert keys.check_name(name) == name


@pytest.mark.parametrize(
    "name", ["", "a/b", "a*", "**", "$x", "a?", "#", "a b", "é", "a\n", None, 3, "x" * (MAX_NAME + 1)]
)
def test_check_name_rejects(name):
    with pytest.raises(ValueError, match="name") as err:
        keys.check_name(name)
    assert "\n" not in str(err.value)


def test_check_name_says_how_long_a_name_may_be():
    with pytest.raises(ValueError, match=f"{MAX_NAME + 1} characters, at most {MAX_NAME}"):
        keys.check_name("x" * (MAX_NAME + 1))


@pytest.mark.parametrize("fn", [keys.root, keys.goal, keys.ee, keys.state])
def test_bad_swarm_rejected(fn):
    with pytest.raises(ValueError):
        fn("a/b")


def test_bad_agent_rejected():
    with pytest.raises(ValueError):
        keys.status("s", "x/**")
    with pytest.raises(ValueError):
        keys.joint(0)
