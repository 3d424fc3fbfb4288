"""Tests of screwerr.maths.lie: conventions, exactness at tiny angles and near pi, batching, shapes."""

from __future__ import annotations

import re
import zlib

import numpy as np
import pytest
import scipy.linalg
import scipy.spatial.transform as sst
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from screwerr.maths import lie

EPS = np.finfo(float).eps
PI = np.pi
MAX_ANGLE = PI - 1e-6

HYP = settings(max_examples=150, deadline=None)

# ---------------------------------------------------------------------------------------
# strategies
# ---------------------------------------------------------------------------------------

unit_vectors = (
    st.tuples(*[st.floats(-1.0, 1.0, allow_subnormal=False)] * 3)
    .map(np.array)
    .filter(lambda v: np.linalg.norm(v) > 0.1)
    .map(lambda v: v / np.linalg.norm(v))
)

angles = st.one_of(
    st.floats(1e-12, MAX_ANGLE),                                         # uniform
    st.floats(-12.0, np.log10(MAX_ANGLE)).map(lambda e: min(10.0 ** e, MAX_ANGLE)),  # log-uniform
    st.floats(-6.0, 0.0).map(lambda e: PI - 10.0 ** e),                  # towards pi
    st.sampled_from([1e-12, 1e-9, 1e-6, 1e-3, 1e-2, 0.5, PI / 2, 2.0, MAX_ANGLE]),
)

rotvecs = st.builds(lambda n, a: n * a, unit_vectors, angles)

lengths = st.one_of(st.just(0.0), st.floats(-6.0, 3.0).map(lambda e: 10.0 ** e))  # mm
translations = st.builds(lambda n, d: n * d, unit_vectors, lengths)

twists = st.builds(lambda w, v: np.concatenate([w, v]), rotvecs, translations)
transforms = twists.map(lie.exp_se3)


def _scale(*arrays) -> float:
    return max(1.0, *(float(np.abs(a).max()) for a in arrays))


def _close(a, b, rel=64 * EPS, scale=None):
    """``|a - b| <= rel * scale`` elementwise, scale = largest entry magnitude (>= 1)."""
    s = _scale(a, b) if scale is None else scale
    np.testing.assert_allclose(a, b, rtol=0, atol=rel * s)


def _rand_rotvecs(rng, shape, max_angle=MAX_ANGLE):
    n = rng.normal(size=shape + (3,))
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    return n * rng.uniform(0.0, max_angle, size=shape + (1,))


def _rand_twists(rng, shape):
    return np.concatenate([_rand_rotvecs(rng, shape), 100.0 * rng.normal(size=shape + (3,))], -1)


# ---------------------------------------------------------------------------------------
# conventions and hand-computed cases
# ---------------------------------------------------------------------------------------

def test_skew_is_cross_product_and_unskew_inverts():
    w, u = np.array([1.0, -2.0, 3.0]), np.array([0.5, 4.0, -1.0])
    W = lie.skew(w)
    np.testing.assert_array_equal(W, [[0, -3, -2], [3, 0, -1], [2, 1, 0]])
    np.testing.assert_allclose(W @ u, np.cross(w, u), rtol=0, atol=1e-15)
    np.testing.assert_array_equal(lie.unskew(W), w)
    # unskew takes the skew part
    np.testing.assert_array_equal(lie.unskew(W + np.diag([1.0, 2.0, 3.0]) + np.ones((3, 3))), w)


def test_hat6_layout_and_expm():
    xi = np.array([0.3, -0.2, 0.5, 1.0, 2.0, 3.0])   # (w, v): angular first
    X = lie.hat6(xi)
    np.testing.assert_array_equal(X[:3, :3], lie.skew(xi[:3]))
    np.testing.assert_array_equal(X[:3, 3], xi[3:])
    np.testing.assert_array_equal(X[3], 0.0)
    np.testing.assert_array_equal(lie.unhat6(X), xi)
    _close(lie.exp_se3(xi), scipy.linalg.expm(X), rel=8 * EPS)


def test_exp_se3_quarter_turn_about_z_known_matrix():
    # w = (0, 0, pi/2), v = (1, 2, 3): rotation about the z line through q = (-4/pi, 2/pi)
    # with pitch 6/pi, i.e. t = (I - R) q + 3 z = (-2/pi, 6/pi, 3)
    T = lie.exp_se3([0.0, 0.0, PI / 2, 1.0, 2.0, 3.0])
    expected = np.array([
        [0.0, -1.0, 0.0, -2.0 / PI],
        [1.0, 0.0, 0.0, 6.0 / PI],
        [0.0, 0.0, 1.0, 3.0],
        [0.0, 0.0, 0.0, 1.0],
    ])
    np.testing.assert_allclose(T, expected, rtol=0, atol=4 * EPS)


def test_adjoint_of_pure_translation():
    t = np.array([1.0, 2.0, 3.0])
    Ad = lie.adjoint(lie.trans(t))
    expected = np.zeros((6, 6))
    expected[:3, :3] = expected[3:, 3:] = np.eye(3)
    expected[3:, :3] = [[0, -3, 2], [3, 0, -1], [-2, 1, 0]]
    np.testing.assert_array_equal(Ad, expected)


def test_adjoint_layout_on_rotation():
    T = lie.xyz_rpy_transform([0.1, -0.4, 2.0], [0.3, 0.2, -0.7])
    R, t = T[:3, :3], T[:3, 3]
    Ad = lie.adjoint(T)
    np.testing.assert_array_equal(Ad[:3, :3], R)
    np.testing.assert_array_equal(Ad[3:, 3:], R)
    np.testing.assert_array_equal(Ad[:3, 3:], 0.0)
    _close(Ad[3:, :3], lie.skew(t) @ R, rel=4 * EPS)


def test_adjoint_is_conjugation_of_twist_matrices():
    rng = np.random.default_rng(3)
    T = lie.exp_se3(_rand_twists(rng, (20,)))
    xi = rng.normal(size=(20, 6))
    lhs = lie.hat6(np.einsum("...ij,...j->...i", lie.adjoint(T), xi))
    rhs = T @ lie.hat6(xi) @ lie.inverse(T)
    _close(lhs, rhs, rel=1e-14)


def test_screw_from_axis_hand_case_and_semantics():
    np.testing.assert_array_equal(lie.screw_from_axis((0, 0, 1), (1, 0, 0)), [0, 0, 1, 0, -1, 0])
    # direction is normalised; a point on the axis stays put; a pitch advances h * theta
    s = lie.screw_from_axis((0, 0, 2.0), (1.0, 0.0, 0.0))
    np.testing.assert_array_equal(s, [0, 0, 1, 0, -1, 0])
    T = lie.exp_se3(0.7 * s)
    _close(T @ [1.0, 0.0, 5.0, 1.0], [1.0, 0.0, 5.0, 1.0], rel=4 * EPS)
    _close(T @ [2.0, 0.0, 0.0, 1.0], [1 + np.cos(0.7), np.sin(0.7), 0.0, 1.0], rel=4 * EPS)
    h = 3.0
    Th = lie.exp_se3(0.7 * lie.screw_from_axis((0, 0, 1), (1, 0, 0), pitch=h))
    _close(Th @ [1.0, 0.0, 5.0, 1.0], [1.0, 0.0, 5.0 + 0.7 * h, 1.0], rel=4 * EPS)
    # prismatic: pure translation by d s
    p = lie.prismatic_screw((0.0, 3.0, 4.0))
    np.testing.assert_allclose(p, [0, 0, 0, 0, 0.6, 0.8], rtol=0, atol=EPS)
    _close(lie.exp_se3(2.5 * p), lie.trans(0.0, 1.5, 2.0), rel=4 * EPS)
    with pytest.raises(ValueError, match="non-zero"):
        lie.screw_from_axis((0, 0, 0), (1, 0, 0))
    with pytest.raises(ValueError, match="non-zero"):
        lie.prismatic_screw(np.zeros((4, 3)))


def test_elementary_rotations_and_translations():
    a = 0.37
    for f, axis in ((lie.rot_x, 0), (lie.rot_y, 1), (lie.rot_z, 2)):
        T = f(a)
        _close(T[:3, :3], lie.exp_so3(a * np.eye(3)[axis]), rel=2 * EPS)
        np.testing.assert_array_equal(T[:3, 3], 0.0)
        np.testing.assert_array_equal(T[3], [0, 0, 0, 1])
    np.testing.assert_array_equal(lie.rot_z(PI / 2)[:2, :2].round(15), [[0, -1], [1, 0]])
    for f, axis in ((lie.trans_x, 0), (lie.trans_y, 1), (lie.trans_z, 2)):
        T = f(4.5)
        np.testing.assert_array_equal(T[:3, :3], np.eye(3))
        np.testing.assert_array_equal(T[:3, 3], 4.5 * np.eye(3)[axis])
    np.testing.assert_array_equal(lie.trans(1.0, 2.0, 3.0), lie.trans([1.0, 2.0, 3.0]))
    np.testing.assert_array_equal(
        lie.trans(1.0, 2.0, 3.0), lie.compose(lie.trans_x(1.0), lie.trans_y(2.0), lie.trans_z(3.0))
    )
    with pytest.raises(ValueError):
        lie.trans(1.0, 2.0)


def test_transform_and_compose_defaults():
    np.testing.assert_array_equal(lie.transform(), np.eye(4))
    np.testing.assert_array_equal(lie.compose(), np.eye(4))
    R = lie.rpy_matrix([0.1, 0.2, 0.3])
    T = lie.transform(R, [1.0, 2.0, 3.0])
    np.testing.assert_array_equal(T[:3, :3], R)
    np.testing.assert_array_equal(T[:3, 3], [1, 2, 3])
    np.testing.assert_array_equal(T[3], [0, 0, 0, 1])
    np.testing.assert_array_equal(lie.transform(t=[1.0, 2.0, 3.0]), lie.trans(1.0, 2.0, 3.0))
    np.testing.assert_array_equal(lie.transform(R)[:3, :3], R)
    np.testing.assert_array_equal(lie.compose(T), T)


def test_exp_identity_and_log_identity_are_exact():
    np.testing.assert_array_equal(lie.exp_so3(np.zeros(3)), np.eye(3))
    np.testing.assert_array_equal(lie.exp_se3(np.zeros(6)), np.eye(4))
    np.testing.assert_array_equal(lie.log_so3(np.eye(3)), np.zeros(3))
    np.testing.assert_array_equal(lie.log_se3(np.eye(4)), np.zeros(6))
    np.testing.assert_array_equal(lie.left_jacobian_so3(np.zeros(3)), np.eye(3))
    np.testing.assert_array_equal(lie.inv_left_jacobian_so3(np.zeros(3)), np.eye(3))
    np.testing.assert_array_equal(lie.rotation_angle(np.eye(3), np.eye(3)), 0.0)


def test_log_so3_at_exactly_pi():
    for axis in ([1.0, 0, 0], [0, 1.0, 0], [0, 0, 1.0], [1.0, 1.0, 0], [1.0, -2.0, 2.0]):
        n = np.asarray(axis) / np.linalg.norm(axis)
        R = 2.0 * np.outer(n, n) - np.eye(3)          # rotation by pi about n
        w = lie.log_so3(R)
        assert abs(np.linalg.norm(w) - PI) < 8 * EPS
        assert min(np.abs(w - PI * n).max(), np.abs(w + PI * n).max()) < 8 * EPS
        _close(lie.exp_so3(w), R, rel=8 * EPS)


# ---------------------------------------------------------------------------------------
# round trips and group identities (hypothesis)
# ---------------------------------------------------------------------------------------

@HYP
@given(rotvecs)
def test_so3_exp_log_round_trip(w):
    theta = np.linalg.norm(w)
    R = lie.exp_so3(w)
    _close(R @ R.T, np.eye(3), rel=16 * EPS)
    assert abs(np.linalg.det(R) - 1.0) < 16 * EPS
    assert np.linalg.norm(lie.log_so3(R) - w) <= 1e-14 * theta
    _close(lie.exp_so3(lie.log_so3(R)), R, rel=8 * EPS)


@HYP
@given(twists)
def test_se3_exp_log_round_trip(xi):
    w, v = xi[:3], xi[3:]
    out = lie.log_se3(lie.exp_se3(xi))
    assert np.linalg.norm(out[:3] - w) <= 1e-14 * np.linalg.norm(w)
    assert np.linalg.norm(out[3:] - v) <= 1e-13 * np.linalg.norm(v) + 1e-300


@HYP
@given(transforms, transforms)
def test_adjoint_is_a_homomorphism(T1, T2):
    lhs = lie.adjoint(lie.compose(T1, T2))
    A1, A2 = lie.adjoint(T1), lie.adjoint(T2)
    rhs = A1 @ A2
    # the rounding scale of a product is |A1| |A2|: the composed translation p1 + R1 p2
    # may cancel far below the size of its terms (two half turns about one axis)
    _close(lhs, rhs, rel=1e-14, scale=max(1.0, float((np.abs(A1) @ np.abs(A2)).max())))


@HYP
@given(transforms, twists)
def test_conjugated_exponential_is_exponential_of_adjoint(T, S):
    lhs = lie.compose(T, lie.exp_se3(S), lie.inverse(T))
    rhs = lie.exp_se3(lie.adjoint(T) @ S)
    # intermediate translations are of size |t|, so errors are relative to it
    _close(lhs, rhs, rel=1e-14, scale=_scale(lhs, rhs, T, S))


@HYP
@given(transforms)
def test_adjoint_of_inverse_is_inverse_of_adjoint(T):
    Ad_inv = lie.adjoint(lie.inverse(T))
    _close(Ad_inv, np.linalg.inv(lie.adjoint(T)), rel=1e-13, scale=_scale(T) ** 2)
    _close(Ad_inv @ lie.adjoint(T), np.eye(6), rel=1e-14, scale=_scale(T) ** 2)


@HYP
@given(transforms)
def test_inverse(T):
    Ti = lie.inverse(T)
    np.testing.assert_array_equal(Ti[:3, :3], T[:3, :3].T)
    np.testing.assert_array_equal(Ti[3], [0, 0, 0, 1])
    _close(Ti @ T, np.eye(4), rel=32 * EPS, scale=_scale(T))
    _close(T @ Ti, np.eye(4), rel=32 * EPS, scale=_scale(T))
    _close(Ti, np.linalg.inv(T), rel=32 * EPS, scale=_scale(T))


@HYP
@given(rotvecs, rotvecs)
def test_rotation_angle_is_norm_of_relative_log(w, w0):
    R0 = lie.exp_so3(w0)
    R1 = lie.exp_so3(w) @ R0
    angle = lie.rotation_angle(R1, R0)
    # R1 carries rounding of order eps, so agreement is absolute, not relative
    assert abs(angle - np.linalg.norm(lie.log_so3(R1 @ R0.T))) <= 32 * EPS
    assert abs(angle - np.linalg.norm(w)) <= 32 * EPS
    assert 0.0 <= angle <= PI
    # against the identity the matrices are exact to relative precision
    R = lie.exp_so3(w)
    assert abs(lie.rotation_angle(R) - np.linalg.norm(w)) <= 1e-14 * np.linalg.norm(w)


@HYP
@given(rotvecs, rotvecs)
def test_rotation_error_vector(w, w0):
    R0 = lie.exp_so3(w0)
    R1 = lie.exp_so3(w) @ R0
    e = lie.rotation_error_vector(R1, R0)
    assert np.linalg.norm(e - w) <= 32 * EPS
    np.testing.assert_array_equal(lie.rotation_error_vector(lie.exp_so3(w)), lie.log_so3(lie.exp_so3(w)))


@HYP
@given(rotvecs, translations)
def test_left_jacobians(w, v):
    J, Ji = lie.left_jacobian_so3(w), lie.inv_left_jacobian_so3(w)
    _close(J @ Ji, np.eye(3), rel=16 * EPS)
    _close(lie.exp_se3(np.concatenate([w, v]))[:3, 3], J @ v, rel=16 * EPS, scale=_scale(v))
    # series definition J_l = sum [w]^k / (k+1)!, checked numerically via the block expm
    M = np.zeros((6, 6))
    M[:3, :3] = lie.skew(w)
    M[:3, 3:] = np.eye(3)
    _close(scipy.linalg.expm(M)[:3, 3:], J, rel=1e-14)


# ---------------------------------------------------------------------------------------
# scipy.spatial.transform
# ---------------------------------------------------------------------------------------

def test_exp_log_so3_against_scipy_rotation():
    rng = np.random.default_rng(0)
    theta = np.concatenate([np.logspace(-12, 0, 200), np.linspace(1.0, MAX_ANGLE, 200),
                            PI - np.logspace(-6, -1, 50)])
    n = rng.normal(size=(theta.size, 3))
    w = n / np.linalg.norm(n, axis=1, keepdims=True) * theta[:, None]
    R = lie.exp_so3(w)
    np.testing.assert_allclose(R, Rotation.from_rotvec(w).as_matrix(), rtol=0, atol=8 * EPS)
    got = lie.log_so3(R)
    ref = Rotation.from_matrix(R).as_rotvec()
    assert np.all(np.linalg.norm(got - ref, axis=1) <= 1e-14 * theta)
    # and scipy's random rotations (all angles)
    Rr = Rotation.random(500, random_state=1)
    np.testing.assert_allclose(lie.log_so3(Rr.as_matrix()), Rr.as_rotvec(), rtol=0, atol=1e-13)


def test_rpy_matrix_against_scipy_from_euler_extrinsic_xyz():
    rng = np.random.default_rng(2)
    rpy = rng.uniform(-PI, PI, size=(300, 3))
    R = lie.rpy_matrix(rpy)
    np.testing.assert_allclose(R, Rotation.from_euler("xyz", rpy).as_matrix(), rtol=0, atol=8 * EPS)
    # = Rz(yaw) Ry(pitch) Rx(roll)
    Rc = lie.compose(lie.rot_z(rpy[:, 2]), lie.rot_y(rpy[:, 1]), lie.rot_x(rpy[:, 0]))[..., :3, :3]
    np.testing.assert_allclose(R, Rc, rtol=0, atol=8 * EPS)
    xyz = rng.normal(size=(300, 3))
    T = lie.xyz_rpy_transform(xyz, rpy)
    np.testing.assert_array_equal(T[..., :3, :3], R)
    np.testing.assert_array_equal(T[..., :3, 3], xyz)


@pytest.mark.skipif(not hasattr(sst, "RigidTransform"), reason="scipy < 1.16 has no RigidTransform")
def test_exp_log_se3_against_scipy_rigid_transform():
    RigidTransform = sst.RigidTransform
    # convention check: scipy's exp coords are (rotvec, v), the same order as ours
    probe = np.array([0.0, 0.0, 0.0, 1.0, 2.0, 3.0])
    np.testing.assert_allclose(RigidTransform.from_exp_coords(probe).as_matrix()[:3, 3], [1, 2, 3])
    rng = np.random.default_rng(4)
    xi = np.concatenate([_rand_rotvecs(rng, (400,)), 100.0 * rng.normal(size=(400, 3))], -1)
    xi[:100, :3] *= np.logspace(-12, -1, 100)[:, None]
    T = lie.exp_se3(xi)
    ref = RigidTransform.from_exp_coords(xi).as_matrix()
    # scipy 1.17 loses ~3 digits of (t - sin t)/t^3 around 1e-3 rad (errors ~1e-12 on
    # translations of ~100; ours are exact there, see the high-precision test), hence atol
    np.testing.assert_allclose(T[..., :3, :3], ref[..., :3, :3], rtol=0, atol=8 * EPS)
    np.testing.assert_allclose(T[..., :3, 3], ref[..., :3, 3], rtol=0, atol=1e-11)
    got = lie.log_se3(T)
    ref_log = RigidTransform.from_matrix(T).as_exp_coords()
    np.testing.assert_allclose(got[:, :3], ref_log[:, :3], rtol=0, atol=1e-14)
    np.testing.assert_allclose(got[:, 3:], ref_log[:, 3:], rtol=0, atol=1e-11)


# ---------------------------------------------------------------------------------------
# tiny angles
# ---------------------------------------------------------------------------------------

@pytest.mark.parametrize("theta", [1e-12, 1e-9, 1e-6, 1e-3])
@pytest.mark.parametrize("axis", [(1.0, 0.0, 0.0), (0.0, 0.0, 1.0), (1.0, -2.0, 0.5)])
def test_tiny_angle_round_trip_is_exact(theta, axis):
    n = np.asarray(axis) / np.linalg.norm(axis)
    w = theta * n
    np.testing.assert_allclose(lie.log_so3(lie.exp_so3(w)), w, rtol=4 * EPS, atol=0)
    xi = np.concatenate([w, [3.0, -1.0, 2.0]])
    np.testing.assert_allclose(lie.log_se3(lie.exp_se3(xi)), xi, rtol=8 * EPS, atol=0)
    # the skew part sin(theta) n keeps full relative precision at these angles
    R = lie.exp_so3(w)
    np.testing.assert_allclose(lie.unskew(R), np.sin(theta) * n, rtol=4 * EPS, atol=0)


def test_rotation_angle_exact_at_nanoradians_where_arccos_fails():
    theta = 1e-9
    w = theta * np.array([0.6, 0.0, 0.8])
    R = lie.exp_so3(w)
    assert abs(lie.rotation_angle(R, np.eye(3)) - theta) <= 1e-12 * theta
    assert abs(np.linalg.norm(lie.log_so3(R)) - theta) <= 1e-12 * theta
    # the textbook form arccos((tr R - 1) / 2) loses every digit here (tr R == 3.0)
    naive = np.arccos(np.clip((np.trace(R) - 1.0) / 2.0, -1.0, 1.0))
    assert abs(naive - theta) > 1e-3 * theta


@pytest.mark.parametrize("theta", [1e-9, 1e-6, 1e-3])
def test_micro_radian_errors_between_arbitrary_orientations(theta):
    # the data R1 = exp(w) R0 is only known to eps absolute, so errors are absolute
    rng = np.random.default_rng(5)
    R0 = Rotation.random(200, random_state=6).as_matrix()
    w = _rand_rotvecs(rng, (200,))
    w *= theta / np.linalg.norm(w, axis=-1, keepdims=True)
    R1 = lie.exp_so3(w) @ R0
    assert np.abs(lie.rotation_angle(R1, R0) - theta).max() <= 16 * EPS
    assert np.abs(lie.rotation_error_vector(R1, R0) - w).max() <= 16 * EPS


def test_exactness_against_high_precision_reference():
    mp = pytest.importorskip("mpmath")
    mp.mp.dps = 40
    thetas = [1e-12, 1e-7, 9.99e-3, 1e-2, 1.001e-2, 0.3, 1.999, 2.0, 2.001, 3.0, MAX_ANGLE]
    n = np.array([2.0, -1.0, 2.0]) / 3.0
    for theta in thetas:
        w = theta * n
        W = mp.matrix(lie.skew(w).tolist())
        W2 = W * W
        t = mp.sqrt(sum(mp.mpf(float(x)) ** 2 for x in w))
        A, B, C = mp.sin(t) / t, (1 - mp.cos(t)) / t**2, (t - mp.sin(t)) / t**3
        I3 = mp.eye(3)
        R_ref = I3 + A * W + B * W2
        J_ref = I3 + B * W + C * W2
        Ji_ref = mp.inverse(J_ref)
        for got, ref in ((lie.exp_so3(w), R_ref), (lie.left_jacobian_so3(w), J_ref),
                         (lie.inv_left_jacobian_so3(w), Ji_ref)):
            ref = np.array(ref.tolist(), dtype=float)
            np.testing.assert_allclose(got, ref, rtol=0, atol=4 * EPS, err_msg=f"theta={theta}")
        # relative exactness of the small off-diagonal entries
        np.testing.assert_allclose(lie.exp_so3(w)[[2, 0, 1], [1, 2, 0]],
                                   np.array([float(R_ref[2, 1]), float(R_ref[0, 2]),
                                             float(R_ref[1, 0])]), rtol=4 * EPS, atol=0)


# ---------------------------------------------------------------------------------------
# batching
# ---------------------------------------------------------------------------------------

def _rot(rng, shape):
    return lie.exp_so3(_rand_rotvecs(rng, shape))


def _tf(rng, shape):
    return lie.exp_se3(_rand_twists(rng, shape))


# name -> (function, input makers(rng, batch shape), trailing output shape)
CASES = {
    "skew": (lie.skew, [lambda r, s: r.normal(size=s + (3,))], (3, 3)),
    "unskew": (lie.unskew, [lambda r, s: r.normal(size=s + (3, 3))], (3,)),
    "hat6": (lie.hat6, [lambda r, s: r.normal(size=s + (6,))], (4, 4)),
    "unhat6": (lie.unhat6, [lambda r, s: r.normal(size=s + (4, 4))], (6,)),
    "exp_so3": (lie.exp_so3, [_rand_rotvecs], (3, 3)),
    "log_so3": (lie.log_so3, [_rot], (3,)),
    "exp_se3": (lie.exp_se3, [_rand_twists], (4, 4)),
    "log_se3": (lie.log_se3, [_tf], (6,)),
    "left_jacobian_so3": (lie.left_jacobian_so3, [_rand_rotvecs], (3, 3)),
    "inv_left_jacobian_so3": (lie.inv_left_jacobian_so3, [_rand_rotvecs], (3, 3)),
    "adjoint": (lie.adjoint, [_tf], (6, 6)),
    "inverse": (lie.inverse, [_tf], (4, 4)),
    "compose": (lie.compose, [_tf, _tf, _tf], (4, 4)),
    "transform": (lie.transform, [_rot, lambda r, s: r.normal(size=s + (3,))], (4, 4)),
    "rot_x": (lie.rot_x, [lambda r, s: r.normal(size=s)], (4, 4)),
    "rot_y": (lie.rot_y, [lambda r, s: r.normal(size=s)], (4, 4)),
    "rot_z": (lie.rot_z, [lambda r, s: r.normal(size=s)], (4, 4)),
    "trans_vec": (lie.trans, [lambda r, s: r.normal(size=s + (3,))], (4, 4)),
    "trans_xyz": (lie.trans, [lambda r, s: r.normal(size=s)] * 3, (4, 4)),
    "trans_x": (lie.trans_x, [lambda r, s: r.normal(size=s)], (4, 4)),
    "trans_y": (lie.trans_y, [lambda r, s: r.normal(size=s)], (4, 4)),
    "trans_z": (lie.trans_z, [lambda r, s: r.normal(size=s)], (4, 4)),
    "rpy_matrix": (lie.rpy_matrix, [lambda r, s: r.normal(size=s + (3,))], (3, 3)),
    "xyz_rpy_transform": (lie.xyz_rpy_transform, [lambda r, s: r.normal(size=s + (3,))] * 2,
                          (4, 4)),
    "rotation_angle": (lie.rotation_angle, [_rot, _rot], ()),
    "rotation_error_vector": (lie.rotation_error_vector, [_rot, _rot], (3,)),
    "screw_from_axis": (lie.screw_from_axis, [lambda r, s: r.normal(size=s + (3,)),
                                              lambda r, s: r.normal(size=s + (3,)),
                                              lambda r, s: r.normal(size=s)], (6,)),
    "prismatic_screw": (lie.prismatic_screw, [lambda r, s: r.normal(size=s + (3,))], (6,)),
}


@pytest.mark.parametrize("batch", [(), (5,), (2, 3)], ids=str)
@pytest.mark.parametrize("name", sorted(CASES))
def test_batch_ranks_match_elementwise(name, batch):
    fn, makers, trailing = CASES[name]
    rng = np.random.default_rng(zlib.crc32(f"{name}{batch}".encode()))
    args = [mk(rng, batch) for mk in makers]
    out = fn(*args)
    # arrays; a numpy scalar for the one function with scalar output at batch ()
    assert isinstance(out, (np.ndarray, np.float64)) and out.dtype == np.float64
    assert out.shape == batch + trailing
    for idx in np.ndindex(*batch):
        single = fn(*[a[idx] for a in args])
        assert single.shape == trailing
        np.testing.assert_allclose(out[idx], single, rtol=0, atol=1e-13 * _scale(single))


def test_batch_axes_broadcast():
    rng = np.random.default_rng(7)
    T5, T1 = _tf(rng, (5,)), _tf(rng, ())
    assert lie.compose(T5, T1).shape == (5, 4, 4)
    assert lie.compose(_tf(rng, (2, 1)), _tf(rng, (3,))).shape == (2, 3, 4, 4)
    assert lie.transform(_rot(rng, (2, 1)), rng.normal(size=(3, 3))).shape == (2, 3, 4, 4)
    assert lie.xyz_rpy_transform(np.zeros(3), rng.normal(size=(4, 3))).shape == (4, 4, 4)
    assert lie.rotation_angle(_rot(rng, (4, 1)), _rot(rng, (3,))).shape == (4, 3)
    assert lie.rotation_error_vector(_rot(rng, (4, 1)), _rot(rng, (3,))).shape == (4, 3, 3)
    assert lie.screw_from_axis((0, 0, 1), rng.normal(size=(6, 3))).shape == (6, 6)
    assert lie.trans(rng.normal(size=(2, 1)), 0.0, rng.normal(size=(3,))).shape == (2, 3, 4, 4)
    # mixed angles in one batch: small, moderate and near-pi branches of log_so3 together
    th = np.array([0.0, 1e-12, 1e-5, 0.5, 1.6, 2.5, PI - 1e-9])
    w = th[:, None] * np.array([0.0, 0.6, 0.8])
    np.testing.assert_allclose(lie.log_so3(lie.exp_so3(w)), w, rtol=0, atol=1e-15)


def test_large_batch_runs_vectorised():
    rng = np.random.default_rng(8)
    xi = _rand_twists(rng, (100_000,))
    T = lie.exp_se3(xi)
    back = lie.log_se3(T)
    assert back.shape == (100_000, 6)
    _close(back, xi, rel=1e-13)


# ---------------------------------------------------------------------------------------
# shape errors
# ---------------------------------------------------------------------------------------

BAD = [
    (lie.skew, (np.zeros(4),), "w", "(..., 3)", "(4,)"),
    (lie.unskew, (np.zeros((3, 4)),), "W", "(..., 3, 3)", "(3, 4)"),
    (lie.hat6, (np.zeros((2, 3)),), "xi", "(..., 6)", "(2, 3)"),
    (lie.unhat6, (np.zeros((3, 3)),), "X", "(..., 4, 4)", "(3, 3)"),
    (lie.exp_so3, (np.zeros(6),), "w", "(..., 3)", "(6,)"),
    (lie.log_so3, (np.zeros((4, 4)),), "R", "(..., 3, 3)", "(4, 4)"),
    (lie.log_so3, (np.zeros(3),), "R", "(..., 3, 3)", "(3,)"),
    (lie.exp_se3, (np.zeros(3),), "xi", "(..., 6)", "(3,)"),
    (lie.log_se3, (np.zeros((5, 3, 3)),), "T", "(..., 4, 4)", "(5, 3, 3)"),
    (lie.left_jacobian_so3, (np.zeros((2, 4)),), "w", "(..., 3)", "(2, 4)"),
    (lie.inv_left_jacobian_so3, (np.float64(1.0),), "w", "(..., 3)", "()"),
    (lie.adjoint, (np.zeros((6, 6)),), "T", "(..., 4, 4)", "(6, 6)"),
    (lie.inverse, (np.zeros((4, 3)),), "T", "(..., 4, 4)", "(4, 3)"),
    (lie.compose, (np.eye(4), np.eye(3)), "Ts[1]", "(..., 4, 4)", "(3, 3)"),
    (lie.transform, (np.eye(4),), "R", "(..., 3, 3)", "(4, 4)"),
    (lie.transform, (np.eye(3), np.zeros(4)), "t", "(..., 3)", "(4,)"),
    (lie.trans, (np.zeros(2),), "v", "(..., 3)", "(2,)"),
    (lie.rpy_matrix, (np.zeros(4),), "rpy", "(..., 3)", "(4,)"),
    (lie.xyz_rpy_transform, (np.zeros(2), np.zeros(3)), "xyz", "(..., 3)", "(2,)"),
    (lie.xyz_rpy_transform, (np.zeros(3), np.zeros((3, 2))), "rpy", "(..., 3)", "(3, 2)"),
    (lie.rotation_angle, (np.eye(3), np.eye(4)), "R0", "(..., 3, 3)", "(4, 4)"),
    (lie.rotation_angle, (np.zeros(9),), "R1", "(..., 3, 3)", "(9,)"),
    (lie.rotation_error_vector, (np.eye(4), np.eye(3)), "R1", "(..., 3, 3)", "(4, 4)"),
    (lie.screw_from_axis, (np.zeros(2), np.zeros(3)), "direction", "(..., 3)", "(2,)"),
    (lie.screw_from_axis, ([0, 0, 1.0], np.zeros(6)), "point", "(..., 3)", "(6,)"),
    (lie.prismatic_screw, (np.zeros((3, 2)),), "direction", "(..., 3)", "(3, 2)"),
]


@pytest.mark.parametrize("fn, args, name, expected, got", BAD,
                         ids=[f"{b[0].__name__}-{b[2]}-{b[4]}" for b in BAD])
def test_wrong_trailing_shape_raises_value_error(fn, args, name, expected, got):
    pattern = re.escape(f"`{name}` to have shape {expected}, got {got}")
    with pytest.raises(ValueError, match=pattern):
        fn(*args)
