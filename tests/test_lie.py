"""Tests for proact.geometry.lie against Pinocchio, scipy.linalg.expm/logm and scipy Rotation."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest
import scipy.linalg
from scipy.spatial.transform import Rotation

from proact.geometry import lie

# Rotation angles that exercise every branch: zero, the Taylor-series region, the switch at
# SERIES_THETA, generic angles and the neighbourhood of π.
ANGLES = [
    0.0,
    1e-12,
    1e-8,
    1e-4,
    0.05,
    lie.SERIES_THETA * (1 - 1e-9),
    lie.SERIES_THETA,
    lie.SERIES_THETA * (1 + 1e-9),
    0.5,
    1.0,
    2.0,
    3.0,
    np.pi - 1e-3,
    np.pi - 1e-6,
]


def hat6(xi: np.ndarray) -> np.ndarray:
    """4x4 matrix of a (linear, angular) twist, written out independently of lie.py."""
    v, w = xi[:3], xi[3:]
    W = np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])
    X = np.zeros((4, 4))
    X[:3, :3], X[:3, 3] = W, v
    return X


def twists_with_angles(rng: np.random.Generator, angles: list[float]) -> np.ndarray:
    """One twist per angle: random linear part, random rotation axis scaled to the angle."""
    axes = rng.normal(size=(len(angles), 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    return np.hstack([rng.normal(size=(len(angles), 3)), axes * np.asarray(angles)[:, None]])


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(20240613)


# --------------------------------------------------------------------------- SO(3)


def test_so3_exp_log_against_pinocchio_and_round_trip(rng):
    for omega in twists_with_angles(rng, ANGLES)[:, 3:]:
        R = lie.so3_exp(omega)
        np.testing.assert_allclose(R, pin.exp3(omega), atol=1e-14)
        np.testing.assert_allclose(
            lie.so3_log(R), omega, atol=1e-9 if np.linalg.norm(omega) > 3.1 else 1e-14
        )
        np.testing.assert_allclose(lie.so3_log(R), pin.log3(R), atol=1e-9)


def test_so3_log_at_pi_is_a_valid_log():
    R = Rotation.from_rotvec([0.0, np.pi, 0.0]).as_matrix()
    omega = lie.so3_log(R)
    assert np.linalg.norm(omega) == pytest.approx(np.pi)
    np.testing.assert_allclose(lie.so3_exp(omega), R, atol=1e-14)


# --------------------------------------------------------------------------- SE(3) exp / log


def test_se3_exp_matches_expm_and_pinocchio(rng):
    for xi in twists_with_angles(rng, ANGLES):
        T = lie.se3_exp(xi)
        np.testing.assert_allclose(T, scipy.linalg.expm(hat6(xi)), atol=1e-12)
        np.testing.assert_allclose(T, pin.exp6(xi).homogeneous, atol=1e-14)


def test_se3_log_matches_logm(rng):
    # logm's principal branch is the SE(3) log for angles away from π.
    for xi in twists_with_angles(rng, [1e-6, 0.05, 0.3, 1.0, 2.5]):
        T = lie.se3_exp(xi)
        X = np.real(scipy.linalg.logm(T))
        np.testing.assert_allclose(
            lie.se3_log(T), np.r_[X[:3, 3], X[2, 1], X[0, 2], X[1, 0]], atol=1e-9
        )


def test_se3_log_matches_pinocchio_per_sample(rng):
    xis = twists_with_angles(rng, ANGLES * 5)
    for xi in xis:
        T = pin.exp6(xi)
        np.testing.assert_allclose(lie.se3_log(T.homogeneous), pin.log6(T).vector, atol=1e-8)


def test_se3_round_trips(rng):
    xis = twists_with_angles(rng, ANGLES * 3)
    logs = lie.se3_log(lie.se3_exp(xis))
    np.testing.assert_allclose(logs[:, 3:], xis[:, 3:], atol=1e-9)
    # The linear part's conditioning degrades like 1/(π − θ) near π: check it where it is not.
    away = np.linalg.norm(xis[:, 3:], axis=1) < 3.0
    np.testing.assert_allclose(logs[away], xis[away], atol=1e-12)
    # exp(log(T)) = T everywhere, π included.
    T = pin.SE3.Random().homogeneous
    Ts = np.stack([T, lie.se3_exp(np.r_[1.0, 2.0, 3.0, 0.0, 0.0, np.pi])])
    np.testing.assert_allclose(lie.se3_exp(lie.se3_log(Ts)), Ts, atol=1e-12)


def test_batched_equals_single(rng):
    """Batches use scipy Rotation, single samples Pinocchio's exp3/log3: they must agree."""
    xis = rng.normal(size=(2, 3, 6))
    T = lie.se3_exp(xis)
    assert T.shape == (2, 3, 4, 4)
    omegas = twists_with_angles(rng, ANGLES)[:, 3:]
    np.testing.assert_allclose(
        lie.so3_log(lie.so3_exp(omegas)), [lie.so3_log(lie.so3_exp(w)) for w in omegas], atol=1e-9
    )
    for i in np.ndindex(2, 3):
        np.testing.assert_allclose(T[i], lie.se3_exp(xis[i]), atol=1e-15)
    logs = lie.se3_log(T)
    inv = lie.inverse(T)
    ad = lie.adjoint(T)
    pose7 = lie.matrix_to_pose7(T)
    for i in np.ndindex(2, 3):
        np.testing.assert_allclose(logs[i], lie.se3_log(T[i]), atol=1e-15)
        np.testing.assert_allclose(inv[i], lie.inverse(T[i]), atol=1e-15)
        np.testing.assert_allclose(ad[i], lie.adjoint(T[i]), atol=1e-15)
        np.testing.assert_allclose(pose7[i], lie.matrix_to_pose7(T[i]), atol=1e-15)
    np.testing.assert_allclose(lie.pose7_to_matrix(pose7), T, atol=1e-14)


# --------------------------------------------------------------------------- inverse / adjoint


def test_inverse_and_adjoint_match_pinocchio():
    for _ in range(10):
        M = pin.SE3.Random()
        np.testing.assert_allclose(lie.inverse(M.homogeneous), M.inverse().homogeneous, atol=1e-14)
        np.testing.assert_allclose(
            lie.inverse(M.homogeneous) @ M.homogeneous, np.eye(4), atol=1e-14
        )
        np.testing.assert_allclose(lie.adjoint(M.homogeneous), M.action, atol=1e-14)


def test_transform_twist_and_wrench_match_pinocchio(rng):
    for _ in range(10):
        M = pin.SE3.Random()
        twist, wrench = rng.normal(size=6), rng.normal(size=6)
        np.testing.assert_allclose(
            lie.transform_twist(M.homogeneous, twist), M.act(pin.Motion(twist)).vector, atol=1e-14
        )
        np.testing.assert_allclose(
            lie.transform_twist(M.homogeneous, twist),
            lie.adjoint(M.homogeneous) @ twist,
            atol=1e-14,
        )
        np.testing.assert_allclose(
            lie.transform_wrench(M.homogeneous, wrench), M.act(pin.Force(wrench)).vector, atol=1e-14
        )
        # documented identity: wrench_a = Ad(T_b_a)^T wrench_b
        np.testing.assert_allclose(
            lie.transform_wrench(M.homogeneous, wrench),
            lie.adjoint(lie.inverse(M.homogeneous)).T @ wrench,
            atol=1e-13,
        )


def test_power_is_invariant_through_the_grasp(rng):
    T_ee_obj = lie.se3_exp(rng.normal(size=(50, 6)))
    twist_obj, wrench_ee = rng.normal(size=(50, 6)), rng.normal(size=(50, 6))
    twist_ee = lie.transform_twist(T_ee_obj, twist_obj)
    wrench_obj = lie.transform_wrench(lie.inverse(T_ee_obj), wrench_ee)
    np.testing.assert_allclose(
        np.sum(wrench_ee * twist_ee, axis=1), np.sum(wrench_obj * twist_obj, axis=1), atol=1e-12
    )
    # ... and the transformed twist is not trivially equal to the original
    assert np.abs(twist_ee - twist_obj).max() > 0.1


def test_adjoint_maps_body_twist_to_rigidly_attached_frame(rng):
    """T_world_ee(t) = T_world_obj(t) T_obj_ee: the ee body twist is Ad(T_ee_obj) twist_obj."""
    twist_obj = np.array([0.4, -0.1, 0.05, 0.2, -0.3, 0.8])
    T_obj_ee = lie.se3_exp(rng.normal(size=6))
    dt = 0.05
    T_world_obj = lie.se3_exp(rng.normal(size=6)) @ lie.se3_exp(
        np.arange(30)[:, None] * dt * twist_obj
    )
    twists_ee = lie.body_twists_from_poses(T_world_obj @ T_obj_ee, dt)
    expected = lie.transform_twist(lie.inverse(T_obj_ee), twist_obj)
    np.testing.assert_allclose(twists_ee, np.broadcast_to(expected, twists_ee.shape), atol=1e-10)


# --------------------------------------------------------------------------- body twists


@pytest.mark.parametrize(
    "twist",
    [
        [0.5, -0.2, 0.1, 0.3, -0.4, 1.2],  # generic screw motion
        [0.8, 0.0, 0.0, 0.0, 0.0, 0.0],  # pure translation (ω = 0 exactly)
        [0.3, 0.1, 0.0, 0.0, 0.0, 1e-7],  # almost pure translation: series branch
        [0.0, 0.0, 0.0, 0.0, 0.0, 55.0],  # 2.75 rad per step: near-π branch
    ],
)
def test_body_twists_of_constant_twist_motion_are_exact(rng, twist):
    twist = np.asarray(twist)
    dt = 0.05
    T0 = lie.se3_exp(rng.normal(size=6))
    T_seq = T0 @ lie.se3_exp(np.arange(40)[:, None] * dt * twist)
    twists = lie.body_twists_from_poses(T_seq, dt)
    assert twists.shape == (39, 6)
    np.testing.assert_allclose(twists, np.broadcast_to(twist, twists.shape), atol=1e-9, rtol=1e-9)


def test_body_twists_match_pinocchio_per_sample(rng):
    steps = twists_with_angles(rng, ANGLES * 4)
    T_seq = np.empty((len(steps) + 1, 4, 4))
    T_seq[0] = lie.se3_exp(rng.normal(size=6))
    for k, xi in enumerate(steps):
        T_seq[k + 1] = T_seq[k] @ pin.exp6(xi).homogeneous
    dt = 0.002
    twists = lie.body_twists_from_poses(T_seq, dt)
    for k in range(len(steps)):
        rel = pin.SE3(T_seq[k]).inverse() * pin.SE3(T_seq[k + 1])
        np.testing.assert_allclose(twists[k] * dt, pin.log6(rel).vector, atol=1e-8)


def test_body_twists_on_a_dataset_sized_batch(rng):
    # A dataset-sized batch in one vectorised call (its speed is not asserted here: timings
    # belong to benchmarks), spot-checked against the one-pair formula.
    T_seq = lie.se3_exp(rng.normal(size=(100_000, 6)))
    twists = lie.body_twists_from_poses(T_seq, 0.05)
    assert twists.shape == (99_999, 6) and np.all(np.isfinite(twists))
    for k in (0, 50_000, 99_998):
        rel = pin.SE3(T_seq[k]).inverse() * pin.SE3(T_seq[k + 1])
        np.testing.assert_allclose(twists[k] * 0.05, pin.log6(rel).vector, atol=1e-8)


# --------------------------------------------------------------------------- pose vectors


def test_pose7_matches_pinocchio_xyzquat(rng):
    for _ in range(10):
        M = pin.SE3.Random()
        pose7 = pin.SE3ToXYZQUAT(M)
        np.testing.assert_allclose(lie.pose7_to_matrix(pose7), M.homogeneous, atol=1e-14)
        back = lie.matrix_to_pose7(M.homogeneous)
        assert back[6] >= 0.0
        # same rotation, possibly opposite quaternion sign
        assert abs(np.dot(back[3:], pose7[3:])) == pytest.approx(1.0)
        np.testing.assert_allclose(back[:3], pose7[:3], atol=1e-15)


def test_pose7_normalises_quaternion_and_rejects_zero():
    T = lie.pose7_to_matrix([1.0, 2.0, 3.0, 0.0, 0.0, 2.0, 0.0])  # 180° about z, norm 2
    np.testing.assert_allclose(T[:3, :3], np.diag([-1.0, -1.0, 1.0]), atol=1e-15)
    with pytest.raises(ValueError, match="pose7"):
        lie.pose7_to_matrix([1.0, 2.0, 3.0, 0.0, 0.0, 0.0, 0.0])


def test_quat_make_continuous_undoes_injected_flips(rng):
    rotvecs = np.linspace(0.0, 1.0, 200)[:, None] * np.array([0.0, 0.0, 12.0])  # ~2 turns
    q_true = Rotation.from_rotvec(rotvecs).as_quat()
    q_true = lie.quat_make_continuous(q_true)  # scipy itself may already flip sign
    flips = np.where(rng.random(200) < 0.3, -1.0, 1.0)
    flips[0] = 1.0
    q_flipped = q_true * flips[:, None]
    assert np.any(np.sum(q_flipped[1:] * q_flipped[:-1], axis=1) < 0)
    q = lie.quat_make_continuous(q_flipped)
    np.testing.assert_array_equal(q, q_true)
    assert np.all(np.sum(q[1:] * q[:-1], axis=1) >= 0)
    # batched over leading dimensions, each sequence on its own
    both = lie.quat_make_continuous(np.stack([q_flipped, -q_flipped]))
    np.testing.assert_array_equal(both, np.stack([q_true, -q_true]))


def test_quat_sequence_from_matrices_through_pi(rng):
    """matrix_to_pose7 is canonical (qw >= 0), which jumps sign past π; continuity repairs it."""
    T_seq = lie.se3_exp(np.linspace(0.0, 1.0, 100)[:, None] * np.array([0, 0, 0, 0, 0, 6.0]))
    q = lie.matrix_to_pose7(T_seq)[:, 3:]
    assert np.any(np.sum(q[1:] * q[:-1], axis=1) < 0)
    qc = lie.quat_make_continuous(q)
    assert np.all(np.sum(qc[1:] * qc[:-1], axis=1) > 0)
    np.testing.assert_allclose(Rotation.from_quat(qc).as_matrix(), T_seq[:, :3, :3], atol=1e-14)


# --------------------------------------------------------------------------- planar helpers


def test_planar_pose_and_yaw():
    yaws = np.array([-3.0, -1.0, 0.0, 0.5, 3.1])
    T = lie.planar_pose_matrix(np.arange(5.0), 2.0, yaws, z=0.3)
    assert T.shape == (5, 4, 4)
    np.testing.assert_allclose(lie.yaw_from_matrix(T), yaws, atol=1e-15)
    np.testing.assert_allclose(T[:, :3, 3], np.c_[np.arange(5.0), np.full(5, 2.0), np.full(5, 0.3)])
    np.testing.assert_allclose(T[2], np.r_[np.c_[np.eye(3), [2.0, 2.0, 0.3]], [[0, 0, 0, 1]]])
    np.testing.assert_allclose(
        T[:, :3, :3], Rotation.from_euler("z", yaws[:, None]).as_matrix(), atol=1e-15
    )
    # wraps into (-π, π], works on 3x3 blocks, and ignores roll/pitch of a z-y-x decomposition
    assert lie.yaw_from_matrix(lie.planar_pose_matrix(0, 0, 2 * np.pi + 0.25)) == pytest.approx(
        0.25
    )
    R = Rotation.from_euler("ZYX", [1.2, 0.3, -0.4]).as_matrix()
    assert lie.yaw_from_matrix(R) == pytest.approx(1.2)


# --------------------------------------------------------------------------- bad input


def test_bad_input_raises_value_error():
    T_ok = np.eye(4)
    with pytest.raises(ValueError, match="twist"):
        lie.se3_exp(np.zeros(5))
    with pytest.raises(ValueError, match="non-finite"):
        lie.se3_exp([0, 0, np.nan, 0, 0, 0])
    with pytest.raises(ValueError, match="bottom row"):
        lie.se3_log(np.ones((4, 4)))
    bad_R = T_ok.copy()
    bad_R[:3, :3] *= 1.1
    with pytest.raises(ValueError, match="rotation"):
        lie.inverse(bad_R)
    reflection = np.diag([1.0, 1.0, -1.0, 1.0])
    with pytest.raises(ValueError, match="det"):
        lie.adjoint(reflection)
    with pytest.raises(ValueError, match="T_seq"):
        lie.body_twists_from_poses(np.eye(4)[None], 0.05)
    with pytest.raises(ValueError, match="dt"):
        lie.body_twists_from_poses(np.stack([T_ok, T_ok]), 0.0)
    with pytest.raises(ValueError, match="dt"):
        lie.body_twists_from_poses(np.stack([T_ok, T_ok]), float("nan"))
    with pytest.raises(ValueError, match="q"):
        lie.quat_make_continuous(np.zeros(4))
    with pytest.raises(ValueError, match="T"):
        lie.yaw_from_matrix(np.zeros((2, 2)))
    with pytest.raises(ValueError, match="yaw"):
        lie.planar_pose_matrix(0.0, 0.0, np.inf)


def test_quat_multiply_matches_scipy_composition():
    rng = np.random.default_rng(7)
    a = Rotation.random(50, random_state=1).as_quat()
    b = Rotation.random(50, random_state=2).as_quat()
    expected = (Rotation.from_quat(a) * Rotation.from_quat(b)).as_quat()
    got = lie.quat_multiply(a, b)
    # q and -q are the same rotation: compare up to sign
    sign = np.sign(np.sum(got * expected, axis=1, keepdims=True))
    np.testing.assert_allclose(got * sign, expected, atol=1e-12)
    # broadcasting a single quaternion against a batch
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    np.testing.assert_allclose(lie.quat_multiply(q, b)[3], lie.quat_multiply(q, b[3]), atol=1e-15)


def test_scalar_angle_helpers():
    rng = np.random.default_rng(3)
    for a, ref in rng.uniform(-20.0, 20.0, (200, 2)).tolist():
        w = lie.wrap_angle(a)
        assert -math.pi <= w < math.pi and math.isclose(math.cos(w), math.cos(a), abs_tol=1e-12)
        near = lie.angle_near(a, ref)
        assert abs(near - ref) <= math.pi + 1e-12
        assert math.isclose(math.sin(near), math.sin(a), abs_tol=1e-12)
        assert math.isclose(math.cos(near), math.cos(a), abs_tol=1e-12)
        # the transport controller's continuation of the mocap yaw, bit for bit
        assert near == ref + (a - ref + math.pi) % (2.0 * math.pi) - math.pi
        yaw = lie.wrap_angle(a)
        q = lie.quat_xyzw_from_yaw(yaw)
        assert math.isclose(lie.yaw_from_quat_xyzw(*q), yaw, abs_tol=1e-12) or math.isclose(
            abs(yaw), math.pi, abs_tol=1e-12
        )
        R = Rotation.from_quat(q).as_matrix()
        assert math.isclose(lie.yaw_from_matrix(R), lie.yaw_from_quat_xyzw(*q), abs_tol=1e-12)


# ------------------------------------------------------------ SciPy's conversions, bit for bit


def _same_bits(a: np.ndarray, b: np.ndarray) -> bool:
    a, b = np.ascontiguousarray(a), np.ascontiguousarray(b)
    return a.shape == b.shape and a.dtype == b.dtype and a.tobytes() == b.tobytes()


def _rotations_of_every_kind(rng: np.random.Generator, n: int) -> np.ndarray:
    """Random, tiny (relative rotations between 20 Hz samples), planar (exact zeros), near π and
    identity rotation matrices, (n, 3, 3) each kind."""
    rv_small = rng.normal(size=(n, 3)) * 10.0 ** rng.uniform(-10, -0.5, size=(n, 1))
    A = Rotation.random(n, random_state=rng).as_matrix()
    tiny = np.matmul(np.swapaxes(A, -1, -2), A @ Rotation.from_rotvec(rv_small).as_matrix())
    yaw = rng.uniform(-np.pi, np.pi, n)
    yaw[::3] = 0.0
    axes = rng.normal(size=(n, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    near_pi = axes * (np.pi - 10.0 ** rng.uniform(-12, -1, size=(n, 1)))
    near_pi[::4] = 0.0
    return np.concatenate(
        [
            Rotation.random(n, random_state=rng).as_matrix(),
            tiny,
            Rotation.from_euler("z", yaw[:, None]).as_matrix(),
            Rotation.from_rotvec(near_pi).as_matrix(),
            Rotation.from_rotvec(ANGLES[0:1] * np.ones((1, 3))).as_matrix(),
        ]
    )


def test_rotation_conversions_are_scipys_bit_for_bit(rng):
    """The written-out conversions give the installed SciPy's floats exactly (tokens and twists
    must not change a bit when they replace `Rotation`)."""
    for _ in range(20):
        R = _rotations_of_every_kind(rng, 200)
        T = np.tile(np.eye(4), (R.shape[0], 1, 1))
        T[:, :3, :3], T[:, :3, 3] = R, rng.normal(size=(R.shape[0], 3))
        scipy_rot = Rotation.from_matrix(R)
        assert _same_bits(lie.so3_log(R), scipy_rot.as_rotvec())
        assert _same_bits(
            lie.so3_log(R[:800].reshape(4, -1, 3, 3)).reshape(-1, 3), scipy_rot.as_rotvec()[:800]
        )
        pose7 = lie.matrix_to_pose7(T)
        assert _same_bits(pose7[:, 3:], scipy_rot.as_quat(canonical=True))
        assert _same_bits(lie.matrix_to_pose7(T, validate=False), pose7)
        q = rng.normal(size=(R.shape[0], 4))
        assert _same_bits(lie.quat_to_rotation_matrix(q), Rotation.from_quat(q).as_matrix())
        pose = np.hstack([T[:, :3, 3], q])
        assert _same_bits(lie.pose7_to_matrix(pose)[:, :3, :3], Rotation.from_quat(q).as_matrix())
        for one in pose[:20]:  # a single pose takes the Python-float path
            assert _same_bits(lie.pose7_to_matrix(one), lie.pose7_to_matrix(one[None])[0])
        for one in q[:20]:  # a single quaternion takes the Python-float path
            assert _same_bits(lie.quat_to_rotation_matrix(one), Rotation.from_quat(one).as_matrix())
            assert _same_bits(
                lie.quat_to_rotation_matrix(one[None]), Rotation.from_quat(one[None]).as_matrix()
            )


def test_not_quite_orthogonal_matrices_take_scipys_path(rng):
    """A matrix SciPy would orthogonalise (R Rᵀ off I by more than 1e-12) goes to SciPy itself."""
    R = Rotation.random(50, random_state=rng).as_matrix()
    R[::5] += rng.normal(scale=1e-9, size=(10, 3, 3))
    assert _same_bits(lie.so3_log(R), Rotation.from_matrix(R).as_rotvec())
    T = np.tile(np.eye(4), (50, 1, 1))
    T[:, :3, :3] = R
    assert _same_bits(
        lie.matrix_to_pose7(T)[:, 3:], Rotation.from_matrix(R).as_quat(canonical=True)
    )


def test_body_twists_and_pose7_is_the_two_functions(rng):
    for _ in range(20):
        R = _rotations_of_every_kind(rng, 15)
        T = np.tile(np.eye(4), (R.shape[0], 1, 1))
        T[:, :3, :3], T[:, :3, 3] = R, rng.normal(size=(R.shape[0], 3))
        twists, pose7 = lie.body_twists_and_pose7(T, 0.05)
        assert _same_bits(twists, lie.body_twists_from_poses(T, 0.05))
        assert _same_bits(twists, lie.body_twists_from_poses(T, 0.05, validate=False))
        assert _same_bits(pose7, lie.matrix_to_pose7(T[1:]))
    scaled = np.tile(np.eye(4), (3, 1, 1))
    scaled[1, :3, :3] *= 2.0
    with pytest.raises(ValueError, match="rotation block"):
        lie.body_twists_and_pose7(scaled, 0.05)
    with pytest.raises(ValueError, match="dt"):
        lie.body_twists_and_pose7(np.tile(np.eye(4), (3, 1, 1)), 0.0)
