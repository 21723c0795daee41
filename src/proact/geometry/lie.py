r"""SO(3) and SE(3) maps on numpy arrays, batched over leading dimensions.

Conventions (``docs/conventions.md``):

- A twist is :math:`\xi = (v, \omega)`, linear then angular (m/s, rad/s); a wrench is
  :math:`w = (f, \tau)`, force then torque (N, N·m). The power is :math:`w \cdot \xi`.
- ``T_a_b`` (4x4) takes b-frame coordinates to a-frame coordinates: ``p_a = T_a_b @ p_b``.
- ``pose7 = [x, y, z, qx, qy, qz, qw]``, quaternion scalar last.

Rotation parts are library algorithms: SciPy's (:class:`scipy.spatial.transform.Rotation`,
robust at rotation angles near :math:`\pi`) for batches, its matrix/quaternion/rotation-vector
conversions written out here bit for bit without the per-call object, Pinocchio's
``exp3``/``log3`` for a single rotation (a few µs, where scipy's per-call overhead is tens of
µs: it matters at 500 Hz).
The translational parts of exp6/log6, the matrices :math:`V(\omega)` and :math:`V(\omega)^{-1}`,
are closed forms evaluated for whole batches, with Taylor series below :data:`SERIES_THETA`.
They are checked sample by sample against Pinocchio's ``exp6``/``log6`` and against
``scipy.linalg.expm``/``logm`` in ``tests/test_lie.py``. The batch path exists because
:func:`body_twists_from_poses` runs over whole datasets, where a per-sample Pinocchio loop costs
a Python round trip per pose (measured: 0.67 s for 10⁵ poses against 0.17 s batched).

Every function accepts any leading batch shape (``(..., 4, 4)``, ``(..., 6)``), validates shape,
finiteness and (for transforms) that the rotation block is a rotation, and raises
:class:`ValueError` naming the argument otherwise (``validate=False`` of
:func:`body_twists_from_poses`, :func:`body_twists_and_pose7` and :func:`matrix_to_pose7`, and
:func:`quat_multiply` excepted).
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray
from scipy.spatial.transform import Rotation

__all__ = [
    "SERIES_THETA",
    "adjoint",
    "angle_near",
    "body_twists_and_pose7",
    "body_twists_from_poses",
    "inverse",
    "matrix_to_pose7",
    "planar_pose_matrix",
    "pose7_to_matrix",
    "quat_make_continuous",
    "quat_multiply",
    "quat_to_rotation_matrix",
    "quat_xyzw_from_yaw",
    "se3_exp",
    "se3_log",
    "so3_exp",
    "so3_log",
    "transform_twist",
    "transform_wrench",
    "validate_transforms",
    "wrap_angle",
    "yaw_from_matrix",
    "yaw_from_quat_xyzw",
]

Array = NDArray[np.float64]

#: Rotation angle (rad) below which V(ω) and V(ω)^{-1} use their Taylor series: the closed forms
#: are 0/0 at θ = 0 and lose digits to cancellation nearby. The series are truncated after the
#: θ^6 term, whose successor is < 3e-15 (relative) at θ = 0.1.
SERIES_THETA = 0.1

#: Tolerance on max |RᵀR − I| and on the bottom row [0, 0, 0, 1] of a homogeneous transform.
ROTATION_TOL = 1e-6

_EYE3 = np.eye(3)
_BOTTOM_ROW = np.array([0.0, 0.0, 0.0, 1.0])


# --------------------------------------------------------------------------- validation


def _array(name: str, x: ArrayLike, tail: tuple[int, ...]) -> Array:
    """``x`` as a float array of shape ``(..., *tail)`` with finite entries."""
    a = np.asarray(x, dtype=float)
    if a.ndim < len(tail) or a.shape[a.ndim - len(tail) :] != tail:
        tail_txt = ", ".join(str(n) for n in tail)
        raise ValueError(f"{name}: expected shape (..., {tail_txt}), got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name}: contains non-finite values (NaN or inf)")
    return a


def _check_rotation(name: str, R: Array) -> None:
    """Raise unless every (3, 3) block of ``R`` is orthonormal with determinant +1."""
    if R.size == 0:
        return
    gram_err = np.abs(np.matmul(np.swapaxes(R, -1, -2), R) - _EYE3).max()
    det = np.sum(R[..., 0] * _cross(R[..., 1], R[..., 2]), axis=-1)
    if gram_err > ROTATION_TOL or np.any(det <= 0.0):
        raise ValueError(
            f"{name}: rotation block is not a rotation matrix "
            f"(max |RᵀR − I| = {gram_err:.3g}, min det = {det.min():.3g})"
        )


def _transform(name: str, T: ArrayLike) -> Array:
    """``T`` validated as homogeneous transform(s) of shape ``(..., 4, 4)``."""
    a = _array(name, T, (4, 4))
    bottom_err = np.abs(a[..., 3, :] - _BOTTOM_ROW).max(initial=0.0)
    if bottom_err > ROTATION_TOL:
        raise ValueError(f"{name}: bottom row is not [0, 0, 0, 1] (max deviation {bottom_err:.3g})")
    _check_rotation(name, a[..., :3, :3])
    return a


# --------------------------------------------------------------------------- building blocks


def _homogeneous(R: Array, p: Array) -> Array:
    T = np.zeros((*R.shape[:-2], 4, 4))
    T[..., :3, :3] = R
    T[..., :3, 3] = p
    T[..., 3, 3] = 1.0
    return T


def _cross(a: Array, b: Array) -> Array:
    """Broadcasting cross product over the last axis (np.cross costs ~25 µs per call)."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)


def _rot_exp(omega: Array) -> Array:
    batch = omega.shape[:-1]
    if omega.ndim == 1:
        return np.asarray(pin.exp3(omega))
    if omega.size == 0:
        return np.zeros((*batch, 3, 3))
    return Rotation.from_rotvec(omega.reshape(-1, 3)).as_matrix().reshape((*batch, 3, 3))


def _rot_log(R: Array) -> Array:
    """Rotation vector with angle in [0, π] (scipy goes through the quaternion: robust at π)."""
    batch = R.shape[:-2]
    if R.ndim == 2:
        return np.asarray(pin.log3(R))
    if R.size == 0:
        return np.zeros((*batch, 3))
    return _rotvec_from_quat(*_quat_from_matrix(R.reshape(-1, 3, 3))).reshape((*batch, 3))


# SciPy's conversions, written out: `Rotation` builds an object and checks its input on every
# call, about 0.1 ms for 60 matrices, which the 20 Hz predictor pays twice per update. These are
# the same floating-point operations in the same order as SciPy's Cython loops (scipy 1.11-1.17:
# Markley's matrix -> quaternion with the largest-of-four-cases choice, quaternion -> matrix,
# quaternion -> rotation vector), so the results are bit for bit SciPy's; tests/test_lie.py checks
# that against the installed SciPy. The transcendental functions are the C library's (`math`), as
# in SciPy, never numpy's SIMD loops, whose last bit may differ.

#: SciPy orthogonalises (SVD) any matrix whose R Rᵀ fails ``np.isclose(R Rᵀ, I, atol=1e-12)``
#: (|off-diagonal| <= 1e-12, |diagonal − 1| <= 1e-12 + 1e-5): a batch that is not inside these
#: bounds with a margin is handed to SciPy itself.
_ORTHO_BOUND = np.where(np.eye(3, dtype=bool), 0.9e-5, 0.9e-12)


def _quat_from_matrix(m: Array) -> tuple[Array, Array, Array, Array]:
    """Unit quaternions, scalar last, of rotation matrices (N, 3, 3) as four (N,) arrays x, y, z,
    w: SciPy's ``Rotation.from_matrix(m).as_quat()`` bit for bit. The caller has checked that the
    determinants are positive (`_check_rotation`, or products of checked rotations): SciPy's
    check for det <= 0 is not repeated."""
    n = m.shape[0]
    gram = np.matmul(m, np.swapaxes(m, -1, -2))
    if not np.all(np.abs(gram - _EYE3) <= _ORTHO_BOUND):
        q = np.asarray(Rotation.from_matrix(m).as_quat())
        return q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    m00, m01, m02, m10, m11, m12, m20, m21, m22 = m.reshape(n, 9).T.copy()  # contiguous rows
    trace = m00 + m11 + m22
    # Markley's four cases; the first of equal maxima of (m00, m11, m22, trace) wins, as in SciPy.
    choice = np.argmax(np.stack([m00, m11, m22, trace]), axis=0)
    one_minus = 1.0 - trace
    s01, s02, s12 = m10 + m01, m20 + m02, m21 + m12
    d21, d02, d10 = m21 - m12, m02 - m20, m10 - m01
    x = np.choose(choice, (one_minus + 2.0 * m00, s01, s02, d21))
    y = np.choose(choice, (s01, one_minus + 2.0 * m11, s12, d02))
    z = np.choose(choice, (s02, s12, one_minus + 2.0 * m22, d10))
    w = np.choose(choice, (d21, d02, d10, 1.0 + trace))
    norm = np.sqrt(x * x + y * y + z * z + w * w)
    return x / norm, y / norm, z / norm, w / norm


def _quat_canonical(x: Array, y: Array, z: Array, w: Array) -> tuple[Array, Array, Array, Array]:
    """The sign of quaternions (x, y, z, w) that makes w > 0 (ties: the first non-zero of x, y, z
    positive): SciPy's ``as_quat(canonical=True)``."""
    flip = (w < 0) | ((w == 0) & ((x < 0) | ((x == 0) & ((y < 0) | ((y == 0) & (z < 0))))))
    if not flip.any():
        return x, y, z, w
    return (
        np.where(flip, x * -1.0, x),
        np.where(flip, y * -1.0, y),
        np.where(flip, z * -1.0, z),
        np.where(flip, w * -1.0, w),
    )


def _rotvec_from_quat(x: Array, y: Array, z: Array, w: Array) -> Array:
    """Rotation vectors (N, 3), angle in [0, π], of unit quaternions (x, y, z, w): SciPy's
    ``as_rotvec``."""
    x, y, z, w = _quat_canonical(x, y, z, w)
    n3 = np.sqrt(x * x + y * y + z * z)
    atan2, sin = math.atan2, math.sin
    angle = 2.0 * np.array([atan2(a, b) for a, b in zip(n3.tolist(), w.tolist(), strict=True)])
    half_sin = np.array([sin(a) for a in (angle / 2.0).tolist()])
    small = angle <= 1e-3  # SciPy's Taylor series below 1e-3 rad
    a2 = angle * angle
    scale = np.where(
        small, 2.0 + a2 / 12.0 + 7.0 * a2 * a2 / 2880.0, angle / np.where(small, 1.0, half_sin)
    )
    return np.stack([scale * x, scale * y, scale * z], axis=1)


def _matrix_from_quat(q: Array) -> Array:
    """Rotation matrices (N, 3, 3) of quaternions (N, 4) of non-zero norm, normalised first:
    SciPy's ``Rotation.from_quat(q).as_matrix()``."""
    x, y, z, w = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    norm = np.sqrt(x * x + y * y + z * z + w * w)
    x, y, z, w = x / norm, y / norm, z / norm, w / norm
    x2, y2, z2, w2 = x * x, y * y, z * z, w * w
    xy, zw, xz, yw, yz, xw = x * y, z * w, x * z, y * w, y * z, x * w
    R = np.empty((q.shape[0], 3, 3))
    R[:, 0, 0] = x2 - y2 - z2 + w2
    R[:, 1, 0] = 2.0 * (xy + zw)
    R[:, 2, 0] = 2.0 * (xz - yw)
    R[:, 0, 1] = 2.0 * (xy - zw)
    R[:, 1, 1] = -x2 + y2 - z2 + w2
    R[:, 2, 1] = 2.0 * (yz + xw)
    R[:, 0, 2] = 2.0 * (xz + yw)
    R[:, 1, 2] = 2.0 * (yz - xw)
    R[:, 2, 2] = -x2 - y2 + z2 + w2
    return R


def _matvec(R: Array, x: Array) -> Array:
    return np.matmul(R, x[..., None])[..., 0]


def _dot(a: Array, b: Array) -> Array:
    return np.sum(a * b, axis=-1, keepdims=True)


def _exp_coeffs(theta: Array) -> tuple[Array, Array]:
    r"""B = (1 − cos θ)/θ², C = (θ − sin θ)/θ³ of :math:`V = I + B[\omega]_\times +
    C[\omega]_\times^2`."""
    small = theta < SERIES_THETA
    t = np.where(small, 1.0, theta)  # harmless denominator where the series is used instead
    t2 = theta * theta
    B = np.where(
        small, 1 / 2 - t2 / 24 + t2**2 / 720 - t2**3 / 40320, 2 * np.sin(t / 2) ** 2 / t**2
    )
    C = np.where(small, 1 / 6 - t2 / 120 + t2**2 / 5040 - t2**3 / 362880, (t - np.sin(t)) / t**3)
    return B, C


def _log_coeff(theta: Array) -> Array:
    r"""c = (1 − (θ/2)·cot(θ/2))/θ² of :math:`V^{-1} = I - \tfrac12[\omega]_\times +
    c[\omega]_\times^2`.

    Finite on [0, π] (cot(π/2) = 0), so the rotation-angle range of a log is fully covered.
    """
    small = theta < SERIES_THETA
    t = np.where(small, 1.0, theta)
    t2 = theta * theta
    series = 1 / 12 + t2 / 720 + t2**2 / 30240 + t2**3 / 1209600
    return np.where(small, series, (1.0 - t / (2.0 * np.tan(t / 2))) / t**2)


def _se3_log_Rp(R: Array, p: Array) -> Array:
    return _se3_log_omega_p(_rot_log(R), p)


def _se3_log_omega_p(omega: Array, p: Array) -> Array:
    """se3 log from the rotation's log ``omega`` and the translation ``p``."""
    theta = np.linalg.norm(omega, axis=-1, keepdims=True)
    c = _log_coeff(theta)
    # [ω]×² p = ω(ω·p) − θ² p
    v = p - 0.5 * _cross(omega, p) + c * (omega * _dot(omega, p) - theta**2 * p)
    return np.concatenate([v, omega], axis=-1)


# --------------------------------------------------------------------------- SO(3)


def so3_exp(omega: ArrayLike) -> Array:
    r"""Rotation matrix :math:`\exp([\omega]_\times)` of rotation vector(s) ``omega`` (..., 3),
    rad."""
    return _rot_exp(_array("omega", omega, (3,)))


def so3_log(R: ArrayLike) -> Array:
    r"""Rotation vector(s) :math:`\omega` (..., 3) with :math:`\exp([\omega]_\times) = R`, |ω| ∈ [0,
    π].

    At exactly |ω| = π the sign of the axis is not unique; either is returned.
    """
    a = _array("R", R, (3, 3))
    _check_rotation("R", a)
    return _rot_log(a)


# --------------------------------------------------------------------------- SE(3)


def se3_exp(twist: ArrayLike) -> Array:
    r"""Homogeneous transform(s) (..., 4, 4) :math:`\exp(\hat\xi)` of twist(s) ξ = (v, ω) (..., 6).

    :math:`\exp(\hat\xi) = \begin{bmatrix} \exp([\omega]_\times) & V(\omega) v \\ 0 &
    1\end{bmatrix}`, :math:`V = I + \frac{1-\cos\theta}{\theta^2}[\omega]_\times +
    \frac{\theta-\sin\theta}{\theta^3}[\omega]_\times^2`, θ = |ω|. For a body twist ξ held for time
    t: ``T(t) = T(0) @ se3_exp(t * ξ)``.
    """
    xi = _array("twist", twist, (6,))
    v, omega = xi[..., :3], xi[..., 3:]
    theta = np.linalg.norm(omega, axis=-1, keepdims=True)
    B, C = _exp_coeffs(theta)
    p = v + B * _cross(omega, v) + C * (omega * _dot(omega, v) - theta**2 * v)
    return _homogeneous(_rot_exp(omega), p)


def se3_log(T: ArrayLike) -> Array:
    r"""Twist(s) ξ = (v, ω) (..., 6) with ``se3_exp(ξ) = T``, rotation angle |ω| ∈ [0, π].

    :math:`\omega = \log(R)`, :math:`v = V(\omega)^{-1} p`,
    :math:`V^{-1} = I - \tfrac12[\omega]_\times + \frac{1 - (\theta/2)\cot(\theta/2)}{\theta^2}
    [\omega]_\times^2`. Agrees with ``pin.log6(T).vector``.
    """
    a = _transform("T", T)
    return _se3_log_Rp(a[..., :3, :3], a[..., :3, 3])


def inverse(T: ArrayLike) -> Array:
    """Inverse transform(s): ``inverse(T_a_b) = T_b_a = [[Rᵀ, −Rᵀp], [0, 1]]``."""
    a = _transform("T", T)
    Rt = np.swapaxes(a[..., :3, :3], -1, -2)
    return _homogeneous(Rt, -_matvec(Rt, a[..., :3, 3]))


def adjoint(T: ArrayLike) -> Array:
    r"""Adjoint matrix (..., 6, 6) of ``T_a_b`` for (linear, angular) twists.

    :math:`\mathrm{Ad}(T_{ab}) = \begin{bmatrix} R & [p]_\times R \\ 0 & R \end{bmatrix}`, so that
    ``twist_a = adjoint(T_a_b) @ twist_b`` (same as Pinocchio's ``SE3.action``). Wrenches map
    with the transpose the other way: ``wrench_b = adjoint(T_a_b).T @ wrench_a``.
    """
    a = _transform("T", T)
    R, p = a[..., :3, :3], a[..., :3, 3]
    p_hat = np.zeros((*p.shape[:-1], 3, 3))
    p_hat[..., 0, 1], p_hat[..., 0, 2] = -p[..., 2], p[..., 1]
    p_hat[..., 1, 0], p_hat[..., 1, 2] = p[..., 2], -p[..., 0]
    p_hat[..., 2, 0], p_hat[..., 2, 1] = -p[..., 1], p[..., 0]
    Ad = np.zeros((*a.shape[:-2], 6, 6))
    Ad[..., :3, :3] = R
    Ad[..., 3:, 3:] = R
    Ad[..., :3, 3:] = np.matmul(p_hat, R)
    return Ad


def transform_twist(T_a_b: ArrayLike, twist_b: ArrayLike) -> Array:
    r"""Twist in frame a from the same rigid motion's twist in frame b: ``Ad(T_a_b) @ twist_b``.

    :math:`\omega_a = R\,\omega_b`, :math:`v_a = R\,v_b + p \times (R\,\omega_b)`. With a body
    twist of b, the result is the body twist of a frame a rigidly attached to b; e.g. through the
    fixed grasp, ``twist_ee = transform_twist(T_ee_obj, twist_obj)``. Batch shapes broadcast.
    """
    a = _transform("T_a_b", T_a_b)
    xi = _array("twist_b", twist_b, (6,))
    R, p = a[..., :3, :3], a[..., :3, 3]
    omega_a = _matvec(R, xi[..., 3:])
    v_a = _matvec(R, xi[..., :3]) + _cross(p, omega_a)
    return np.concatenate([v_a, omega_a], axis=-1)


def transform_wrench(T_a_b: ArrayLike, wrench_b: ArrayLike) -> Array:
    r"""Wrench in frame a from the same wrench expressed in frame b.

    ``wrench_a = Ad(T_b_a)ᵀ @ wrench_b = Ad(T_a_b)⁻ᵀ @ wrench_b``, i.e.
    :math:`f_a = R f_b`, :math:`\tau_a = R\,\tau_b + p \times (R f_b)` with (R, p) of ``T_a_b``
    (Pinocchio's ``SE3.act(Force)``). It is the dual of :func:`transform_twist`: power is
    invariant, ``wrench_a · transform_twist(T_a_b, twist_b) = wrench_b · twist_b``. Through the
    fixed grasp: ``wrench_obj = transform_wrench(T_obj_ee, wrench_ee) = Ad(T_ee_obj)ᵀ wrench_ee``.
    """
    a = _transform("T_a_b", T_a_b)
    w = _array("wrench_b", wrench_b, (6,))
    R, p = a[..., :3, :3], a[..., :3, 3]
    f_a = _matvec(R, w[..., :3])
    tau_a = _matvec(R, w[..., 3:]) + _cross(p, f_a)
    return np.concatenate([f_a, tau_a], axis=-1)


def body_twists_from_poses(T_seq: ArrayLike, dt: float, *, validate: bool = True) -> Array:
    r"""Body twists (N−1, 6) between consecutive poses ``T_seq`` (N, 4, 4) sampled every ``dt`` s.

    The paper's definition: :math:`\xi_k = \log_6(T_k^{-1} T_{k+1}) / \Delta t`, expressed in the
    body frame of :math:`T_k`. Exact for a constant body twist, ``T_k = T_0 exp(k Δt ξ)``, as long
    as the rotation per step is below π. Vectorised: 10⁵ poses take about 0.1 s.
    ``validate=False``: ``T_seq`` holds checked transforms (from :func:`pose7_to_matrix` or
    through :func:`validate_transforms`); the checks are skipped, the arithmetic is the same.
    """
    if not (isinstance(dt, (int, float, np.floating, np.integer)) and np.isfinite(dt) and dt > 0):
        raise ValueError(f"dt: expected a positive finite time step in s, got {dt!r}")
    a = _transform("T_seq", T_seq) if validate else np.asarray(T_seq, dtype=float)
    if a.ndim != 3 or a.shape[0] < 2:
        raise ValueError(f"T_seq: expected shape (N, 4, 4) with N >= 2, got {a.shape}")
    R, p = a[:, :3, :3], a[:, :3, 3]
    Rt_k = np.swapaxes(R[:-1], -1, -2)
    R_rel = np.matmul(Rt_k, R[1:])
    p_rel = _matvec(Rt_k, p[1:] - p[:-1])
    return _se3_log_Rp(R_rel, p_rel) / float(dt)


def validate_transforms(T: ArrayLike, name: str = "T") -> Array:
    """``T`` as a float array of homogeneous transforms (..., 4, 4), checked as every function here
    checks its transforms (shape, finite, bottom row, rotation block); ValueError naming ``name``
    otherwise."""
    return _transform(name, T)


def body_twists_and_pose7(
    T_seq: ArrayLike, dt: float, *, validate: bool = True
) -> tuple[Array, Array]:
    """``(body_twists_from_poses(T_seq, dt), matrix_to_pose7(T_seq[1:]))``, bit for bit, with one
    validation and one matrix-to-quaternion pass over both sets of rotations (the relative ones of
    the twists and the poses'): the 20 Hz predictor's history twists and pose tokens.
    ``validate=False``: the caller has passed ``T_seq`` through :func:`validate_transforms`."""
    if not (isinstance(dt, (int, float, np.floating, np.integer)) and np.isfinite(dt) and dt > 0):
        raise ValueError(f"dt: expected a positive finite time step in s, got {dt!r}")
    a = _transform("T_seq", T_seq) if validate else np.asarray(T_seq, dtype=float)
    if a.ndim != 3 or a.shape[0] < 2:
        raise ValueError(f"T_seq: expected shape (N, 4, 4) with N >= 2, got {a.shape}")
    R, p = a[:, :3, :3], a[:, :3, 3]
    Rt_k = np.swapaxes(R[:-1], -1, -2)
    R_rel = np.matmul(Rt_k, R[1:])
    p_rel = _matvec(Rt_k, p[1:] - p[:-1])
    n = R_rel.shape[0]
    # Element by element arithmetic only (no transcendental function): the batch does not change a
    # bit of either half.
    x, y, z, w = _quat_from_matrix(np.concatenate([R_rel, R[1:]]))
    omega = _rotvec_from_quat(x[:n], y[:n], z[:n], w[:n])
    twists = _se3_log_omega_p(omega, p_rel) / float(dt)
    q = np.stack(_quat_canonical(x[n:], y[n:], z[n:], w[n:]), axis=1)
    return twists, np.concatenate([p[1:], q], axis=-1)


# --------------------------------------------------------------------------- pose vectors


def pose7_to_matrix(pose7: ArrayLike) -> Array:
    """Homogeneous transform(s) (..., 4, 4) from ``[x, y, z, qx, qy, qz, qw]`` (..., 7).

    Quaternions are normalised (mocap and float32 files are only nearly unit); a quaternion of
    norm below 1e-9 carries no rotation and raises ValueError.
    """
    a = _array("pose7", pose7, (7,))
    q = a[..., 3:]
    norms = np.linalg.norm(q, axis=-1)
    if np.any(norms < 1e-9):
        raise ValueError(f"pose7: quaternion of (near) zero norm, min norm {norms.min():.3g}")
    if a.shape == (7,):  # one pose (the controller's 20 Hz mocap sample): Python floats, the
        # same operations (`quat_to_rotation_matrix`)
        return _homogeneous(_matrix_from_one_quat(*q.tolist()), a[:3])
    batch = a.shape[:-1]
    R = _matrix_from_quat(q.reshape(-1, 4)).reshape((*batch, 3, 3))
    return _homogeneous(R, a[..., :3])


def matrix_to_pose7(T: ArrayLike, *, validate: bool = True) -> Array:
    """``[x, y, z, qx, qy, qz, qw]`` (..., 7) of transform(s) (..., 4, 4), with qw >= 0.

    The sign is canonical per sample, so a sequence can jump q → −q; pass sequences through
    :func:`quat_make_continuous`. ``validate=False`` skips the checks of shape, finiteness and
    rotation block, for float64 transforms the caller has already validated (the 20 Hz
    predictor's history, checked once by :func:`body_twists_from_poses`).
    """
    a = _transform("T", T) if validate else np.asarray(T, dtype=float)
    batch = a.shape[:-2]
    q = np.stack(_quat_canonical(*_quat_from_matrix(a[..., :3, :3].reshape(-1, 3, 3))), axis=1)
    return np.concatenate([a[..., :3, 3], q.reshape((*batch, 4))], axis=-1)


def quat_make_continuous(q: ArrayLike) -> Array:
    """Copy of quaternion sequence(s) ``q`` (..., N, 4) with signs flipped so that consecutive
    samples have a non-negative dot product (q and −q are the same rotation). The first sample
    keeps its sign. Order (x, y, z, w) or (w, x, y, z) alike: only the sign is touched.
    """
    a = _array("q", q, (4,))
    if a.ndim < 2:
        raise ValueError(f"q: expected shape (..., N, 4), got {a.shape}")
    dots = np.sum(a[..., 1:, :] * a[..., :-1, :], axis=-1)
    step_sign = np.where(dots < 0.0, -1.0, 1.0)
    first = np.ones((*a.shape[:-2], 1))
    flips = np.cumprod(np.concatenate([first, step_sign], axis=-1), axis=-1)
    return a * flips[..., None]


# --------------------------------------------------------------------------- planar helpers


def quat_multiply(a: ArrayLike, b: ArrayLike) -> Array:
    """Hamilton product a ⊗ b of scalar-last quaternions (..., 4), broadcast: the rotation "b, then
    a" in the fixed frame. Plain numpy, no validation: for whole datasets of tokens, where SciPy's
    `Rotation` composition costs ~10x more per element."""
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    av, aw = a[..., :3], a[..., 3:]
    bv, bw = b[..., :3], b[..., 3:]
    v = aw * bv + bw * av + _cross(av, bv)  # np.cross's operations, at a fraction of its cost
    w = aw * bw - np.sum(av * bv, axis=-1, keepdims=True)
    return np.concatenate([v, w], axis=-1)


def quat_to_rotation_matrix(q: ArrayLike) -> Array:
    """Rotation matrices (..., 3, 3) of scalar-last quaternions (..., 4), normalised first: SciPy's
    ``Rotation.from_quat(q).as_matrix()`` bit for bit. No validation (for token building, like
    :func:`quat_multiply`): the caller guarantees finite quaternions of non-zero norm."""
    a = np.asarray(q, dtype=float)
    if a.size == 4:  # one quaternion (the predictor's current pose): the same IEEE operations on
        # Python floats cost a tenth of numpy's per-call overhead
        return _matrix_from_one_quat(*a.ravel().tolist()).reshape((*a.shape[:-1], 3, 3))
    return _matrix_from_quat(a.reshape(-1, 4)).reshape((*a.shape[:-1], 3, 3))


def _matrix_from_one_quat(x: float, y: float, z: float, w: float) -> Array:
    """`_matrix_from_quat` of one quaternion, operation for operation."""
    norm = math.sqrt(x * x + y * y + z * z + w * w)
    x, y, z, w = x / norm, y / norm, z / norm, w / norm
    x2, y2, z2, w2 = x * x, y * y, z * z, w * w
    xy, zw, xz, yw, yz, xw = x * y, z * w, x * z, y * w, y * z, x * w
    return np.array(
        [
            [x2 - y2 - z2 + w2, 2.0 * (xy - zw), 2.0 * (xz + yw)],
            [2.0 * (xy + zw), -x2 + y2 - z2 + w2, 2.0 * (yz - xw)],
            [2.0 * (xz - yw), 2.0 * (yz + xw), -x2 - y2 + z2 + w2],
        ]
    )


def yaw_from_matrix(T: ArrayLike) -> Array:
    """Yaw (rad, in (−π, π]) of rotation(s)/transform(s) (..., 3, 3) or (..., 4, 4).

    ``atan2(R[1, 0], R[0, 0])``: the heading of the body x axis projected on the world xy plane
    (the z angle of a z-y-x Euler decomposition).
    """
    a = np.asarray(T, dtype=float)
    if a.ndim < 2 or a.shape[-2:] not in ((3, 3), (4, 4)):
        raise ValueError(f"T: expected shape (..., 3, 3) or (..., 4, 4), got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError("T: contains non-finite values (NaN or inf)")
    return np.arctan2(a[..., 1, 0], a[..., 0, 0])


def planar_pose_matrix(x: ArrayLike, y: ArrayLike, yaw: ArrayLike, z: ArrayLike = 0.0) -> Array:
    """Transform(s) (..., 4, 4) at position (x, y, z) m rotated by ``yaw`` rad about world z.

    Arguments broadcast against each other (scalars give one (4, 4) matrix).
    """
    x_, y_, yaw_, z_ = np.broadcast_arrays(*(np.asarray(v, dtype=float) for v in (x, y, yaw, z)))
    for name, v in (("x", x_), ("y", y_), ("yaw", yaw_), ("z", z_)):
        if not np.all(np.isfinite(v)):
            raise ValueError(f"{name}: contains non-finite values (NaN or inf)")
    c, s = np.cos(yaw_), np.sin(yaw_)
    T = np.zeros((*x_.shape, 4, 4))
    T[..., 0, 0], T[..., 0, 1] = c, -s
    T[..., 1, 0], T[..., 1, 1] = s, c
    T[..., 2, 2] = T[..., 3, 3] = 1.0
    T[..., 0, 3], T[..., 1, 3], T[..., 2, 3] = x_, y_, z_
    return T


def wrap_angle(angle: float) -> float:
    """``angle`` (rad) wrapped into [−π, π): the package's one angle wrap (scalar, no numpy)."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


def angle_near(angle: float, reference: float) -> float:
    """``angle`` (rad) moved by a whole number of turns to within π of ``reference``: the
    continuation of a wrapped angle next to a continuous one (scalar, no numpy). Written as
    ``reference + (angle - reference + π) % 2π - π``, left to right, not as ``reference +
    wrap_angle(angle - reference)``, whose last bit may differ."""
    return reference + (angle - reference + math.pi) % (2.0 * math.pi) - math.pi


def yaw_from_quat_xyzw(qx: float, qy: float, qz: float, qw: float) -> float:
    """Rotation about z (rad, in (−π, π]) of a scalar-last unit quaternion (scalar, no numpy)."""
    return math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))


def quat_xyzw_from_yaw(yaw: float) -> tuple[float, float, float, float]:
    """Scalar-last unit quaternion ``(qx, qy, qz, qw)`` of a rotation by ``yaw`` (rad) about z."""
    return (0.0, 0.0, math.sin(0.5 * yaw), math.cos(0.5 * yaw))
