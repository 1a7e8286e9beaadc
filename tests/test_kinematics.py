"""Kinematics against hand-computed poses, and properties over random configurations."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from arph.sim.arm import ArmError
from arph.sim.jacobian import jacobian
from arph.sim.joints import advance
from arph.sim.robots import builtin_arms, load_arm

ARM = load_arm("planar5")
angles = arrays(np.float64, (5,), elements=st.floats(-3.0, 3.0))


def test_planar5_contract():
    assert ARM.joints == ("joint1", "joint2", "joint3", "joint4", "joint5")
    assert ARM.dim == 2
    np.testing.assert_allclose(ARM.chain.lengths, 0.2)
    np.testing.assert_allclose(np.degrees(ARM.lower), -170)
    np.testing.assert_allclose(np.degrees(ARM.upper), 170)
    assert "planar5" in builtin_arms()


def test_zero_pose_is_stretched_along_x():
    np.testing.assert_allclose(ARM.fk(np.zeros(5)), [1.0, 0.0], atol=1e-12)


def test_hand_computed_poses():
    # joint1 at 90 deg: the stretched arm points along +y.
    np.testing.assert_allclose(ARM.fk(np.radians([90, 0, 0, 0, 0])), [0.0, 1.0], atol=1e-12)
    # joint3 at 90 deg: two links along x, three along y (angles are relative).
    np.testing.assert_allclose(ARM.fk(np.radians([0, 0, 90, 0, 0])), [0.4, 0.6], atol=1e-12)
    # folded back at joint2 by 180 deg-ish: 0.2 forward, then the rest back.
    q = np.radians([0, 90, -90, 90, -90])
    np.testing.assert_allclose(ARM.fk(q), [0.6, 0.4], atol=1e-12)
    pts = ARM.points(np.radians([0, 0, 90, 0, 0]))
    np.testing.assert_allclose(pts[2], [0.4, 0.0], atol=1e-12)
    np.testing.assert_allclose(pts[-1], ARM.fk(np.radians([0, 0, 90, 0, 0])))


@given(st.lists(angles, min_size=1, max_size=8))
def test_batch_equals_loop(qs):
    batch = np.array(qs)
    out = ARM.fk(batch)
    assert out.shape == (len(qs), 2)
    for q, p in zip(qs, out, strict=True):
        np.testing.assert_allclose(ARM.fk(q), p, atol=1e-12)


@pytest.mark.parametrize("n", [5, 12])
def test_a_row_alone_equals_the_row_in_a_batch_bit_for_bit(n):
    """The batch harness's claim that one goal's run does not depend on the goals beside it: each row is
    summed on its own, whatever the batch's size and shape (a big batch sums by ``scan``'s loop over
    the joints, a row alone by np.add.accumulate: the same additions)."""
    from arph.sim.kinematics import SCAN_LOOP_ROWS, PlanarChain

    rng = np.random.default_rng(n)
    chain = PlanarChain(rng.uniform(0.05, 0.4, n), origin=(0.1, -0.2))
    batch = rng.uniform(-3.0, 3.0, (1000, n))
    assert len(batch) >= SCAN_LOOP_ROWS
    out = chain.fk(batch)
    assert out.tobytes() == np.stack([chain.fk(row[None]) for row in batch]).tobytes()
    assert out.tobytes() == chain.fk(batch.reshape(40, 25, n)).tobytes()


@pytest.mark.parametrize("dim", [2, 3])
def test_distance_is_the_norm_bit_for_bit(dim):
    """``kinematics.distance`` (the batch's distance to the goal) at every batch size, against the norm
    the scalar twin follows (np.add.reduce sums 2 or 3 squares in order)."""
    from arph.sim.kinematics import distance

    rng = np.random.default_rng(dim)
    for shape in [(1, dim), (7, 11, dim), (500, 11, dim)]:
        a, b = rng.normal(size=shape), rng.normal(size=shape)
        assert distance(a, b).tobytes() == np.sqrt(np.add.reduce((a - b) ** 2, axis=-1)).tobytes()


@pytest.mark.parametrize("n", [1, 5, 12])
def test_fk_one_is_fk_of_the_row_bit_for_bit(n):
    """The agent process's Python forward model (numpy's cos and sin are libm's here, as math's are)."""
    from arph.sim.kinematics import PlanarChain

    rng = np.random.default_rng(10 + n)
    chain = ARM.chain if n == 5 else PlanarChain(rng.uniform(0.05, 0.4, n), origin=(0.3, 0.0))
    rows = np.concatenate([rng.uniform(-3.0, 3.0, (2000, n)), rng.uniform(-1e3, 1e3, (200, n)), np.zeros((1, n))])
    want = chain.fk(rows)
    got = np.array([chain.fk_one(tuple(r)) for r in rows.tolist()])
    assert np.array_equal(got, want)
    assert all(type(v) is float for v in chain.fk_one(tuple(rows[0].tolist())))


@given(angles)
def test_shapes_and_reach(q):
    assert ARM.fk(q).shape == (2,)
    assert ARM.fk(np.broadcast_to(q, (3, 4, 5))).shape == (3, 4, 2)
    assert np.linalg.norm(ARM.fk(q)) <= ARM.reach() + 1e-12


@given(angles)
@settings(max_examples=50)
def test_jacobian_matches_finite_differences(q):
    eps = 1e-6
    numeric = np.stack([(ARM.fk(q + eps * e) - ARM.fk(q - eps * e)) / (2 * eps) for e in np.eye(5)], axis=-1)
    np.testing.assert_allclose(jacobian(ARM, q), numeric, atol=1e-6)


@given(angles, arrays(np.float64, (5,), elements=st.floats(-10, 10)))
def test_advance_respects_speed_and_position_limits(q, dq):
    q = ARM.clip(q)
    dt = 0.01
    nxt = advance(ARM, q, dq, dt)
    assert np.all(nxt >= ARM.lower) and np.all(nxt <= ARM.upper)
    assert np.all(np.abs(nxt - q) <= ARM.max_speed * dt + 1e-12)


def test_locked_joint_is_driven_to_its_angle_then_held():
    q = np.zeros(5)
    locked = np.array([False, True, False, False, False])
    at = np.array([0, math.radians(60), 0, 0, 0])
    for _ in range(200):
        q = advance(ARM, q, np.full(5, 1.0), 0.01, locked, at)
    assert q[1] == pytest.approx(math.radians(60))
    assert q[0] == pytest.approx(ARM.upper[0])  # the others moved as commanded, up to their limit


def test_spatial_chain_matches_planar_when_flat():
    """A spatial chain of z-axis joints with x offsets is the planar arm."""
    from arph.sim.model_files import arm_from_toml

    text = (
        "name='flat'\nkind='spatial'\n"
        + "".join(
            f"[[joint]]\nname='joint{i + 1}'\nxyz=[{0.0 if i == 0 else 0.2},0,0]\naxis=[0,0,1]\n"
            "lower_deg=-170\nupper_deg=170\nmax_speed_deg_s=120\n"
            for i in range(5)
        )
        + "[tool]\nxyz=[0.2,0,0]\n"
    )
    flat = arm_from_toml(text, "flat")
    rng = np.random.default_rng(0)
    q = rng.uniform(-2, 2, (20, 5))
    np.testing.assert_allclose(flat.fk(q)[:, :2], ARM.fk(q), atol=1e-12)
    np.testing.assert_allclose(flat.fk(q)[:, 2], 0, atol=1e-12)
    np.testing.assert_allclose(jacobian(flat, q)[:, :2], jacobian(ARM, q), atol=1e-12)


def test_unknown_arm_and_joint_list_the_valid_names():
    with pytest.raises(ArmError, match="valid: .*planar5"):
        load_arm("nope")
    with pytest.raises(ArmError, match="valid: joint1, joint2"):
        ARM.index("joint9")


def _chains():
    """planar5, a planar chain off the origin with 12 joints, manus, and a spatial chain of 7 joints with
    tilted frames and axes drawn at random."""
    from arph.sim.kinematics import PlanarChain, SpatialChain
    from arph.sim.model_files import _transform

    rng = np.random.default_rng(7)
    offsets = np.stack([_transform(rng.uniform(-0.3, 0.3, 3), rng.uniform(-180, 180, 3)) for _ in range(7)])
    axes = rng.normal(size=(7, 3))
    tilted = SpatialChain(
        offsets, axes / np.linalg.norm(axes, axis=1, keepdims=True), _transform([0.1, 0, 0.05], [10, 20, 30])
    )
    planar = PlanarChain(rng.uniform(0.05, 0.4, 12), origin=(0.3, -0.1))
    return [ARM.chain, planar, load_arm("manus").chain, tilted]


CHAINS = ["planar5", "planar12", "manus", "tilted7"]


@pytest.mark.parametrize("chain", _chains(), ids=CHAINS)
def test_a_swing_is_the_forward_kinematics_of_the_turned_configuration(chain):
    """A model agent's trial: one joint turned from a configuration, the others held, by rotating the end
    effector about that joint (``Hinges``) instead of a forward kinematics of the trial configuration."""
    from arph.sim.kinematics import distance, distance_of

    rng = np.random.default_rng(chain.n)
    q = rng.uniform(-3.0, 3.0, (300, chain.n))
    hinges = chain.hinges(q)
    assert np.moveaxis(hinges.ee, 0, -1).tobytes() == chain.fk(q).tobytes()  # the distance now: fk's bits
    delta = rng.uniform(-3.0, 3.0, (3, 300, chain.n))  # three trials of every joint at once (a group)
    trial = q + delta * np.eye(chain.n)[:, None, None, :]  # (n, 3, 300, n): joint j turned by delta[..., j]
    want = np.stack([chain.fk(trial[j]) for j in range(chain.n)])
    got = np.moveaxis(np.stack(chain.swing(hinges, slice(None), delta)), 0, -1)  # (3, 300, n, d)
    np.testing.assert_allclose(got, np.moveaxis(want, 0, -2), rtol=0, atol=1e-12)
    group = chain.swing(hinges, slice(None), delta)
    for j in (0, chain.n - 1):  # one joint alone: the same bits as its column of the group
        alone = chain.swing(hinges, j, delta[..., j])
        assert all(a.tobytes() == g[..., j].tobytes() for a, g in zip(alone, group, strict=True))
    goal = rng.uniform(-1.0, 1.0, (300, chain.dim))
    assert distance_of(hinges.ee, goal.T).tobytes() == distance(chain.fk(q), goal).tobytes()


@pytest.mark.parametrize("chain", _chains(), ids=CHAINS)
def test_the_hinge_model_of_one_configuration_is_the_batch_bit_for_bit(chain):
    """The scalar twin's hinges and swings (planar: Python floats) against the batch's row."""
    from arph.sim.arm import Arm

    arm = Arm("x", tuple(f"j{i}" for i in range(chain.n)), chain, -np.ones(chain.n), np.ones(chain.n), np.ones(chain.n))
    hinge = arm.hinge_model()
    rng = np.random.default_rng(20 + chain.n)
    rows = rng.uniform(-3.0, 3.0, (200, chain.n))
    batch = chain.hinges(rows)
    delta = rng.uniform(-0.5, 0.5, rows.shape)
    swung = chain.swing(batch, slice(None), delta)
    for b, row in enumerate(rows.tolist()):
        for j in range(chain.n):
            ee, turned = hinge(row, j)
            assert list(ee) == batch.ee[:, b].tolist()
            got = turned(float(delta[b, j]))
            assert all(type(v) is float for v in got)
            assert list(got) == [float(c[b, j]) for c in swung]
