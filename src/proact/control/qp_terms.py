r"""The whole-body QP's named cost terms and constraints (paper §IV-B), one small class each.

Decision vector :math:`z = [u\ (9),\ \varepsilon\ (6),\ \alpha\ (1)]` (slices `U`, `EPS`, index
`ALPHA`), with :math:`u = [\dot q_1..\dot q_6, v_x, v_y, \omega_z]` (rad/s, m/s in the base frame,
rad/s), :math:`\varepsilon` the twist slack (m/s ×3, rad/s ×3) and :math:`\alpha` the twist scale.
The paper's program

.. math::
    \min_{u, \varepsilon, \alpha}\ & \lVert W_u u\rVert^2 + \lVert W_s (u - u_{t-1})\rVert^2
        + \lVert W_p (\dot q - \dot q^{posture})\rVert^2 + \lVert W_\varepsilon \varepsilon\rVert^2
        - w_\alpha \alpha \\
    \text{s.t.}\ & J u - \alpha \dot x^{ee,target} - \varepsilon = 0,\quad
        u_{\min} \le u \le u_{\max},\quad \lVert [v_x, v_y]\rVert_2 \le v_{\max},\\
        & |\varepsilon_i| \le \varepsilon_{\max,i},\quad 0 \le \alpha \le 1,\quad
        n_i \cdot [v_x, v_y] \ge -\kappa h_i

where the last row is the paper's. By default (`QPParams.obstacle_rotation_aware`) it is
:math:`n_i \cdot (v + \omega_z \hat z \times p_{c,i}) \ge -\kappa h_i`, the velocity of the
footprint's closest point turn included, and (`QPParams.obstacle_parts`) the rows
:math:`n_{ij} \cdot J_{P_{ij}} u \ge -\kappa h_{ij}` keep the arm's links and the grasped half of
the object off the walls too (`CapsuleObstacleConstraint`, `proact.control.obstacles`). With
``--paper-walls`` both are off and the program is the paper's.

is written in the qpsolvers form :math:`\min \tfrac12 z^\top H z + c^\top z` s.t.
:math:`G z \le h,\ A z = b,\ lb \le z \le ub`. Each term writes its own piece, in the style of
pink's ``Task.compute_qp_objective`` / ``Limit.compute_qp_inequalities`` but into arrays the caller
preallocated (`proact.control.qp_workspace.QPWorkspace`), so the 500 Hz tick allocates no matrix:

- a cost term has a constant `hessian` (16x16, read-only; constants of the expanded norms are
  dropped) and `add_qp_objective(inputs, c)`, which adds its linear piece into c, a list of 16
  plain floats (the same IEEE double arithmetic as numpy's; on 16 numbers a numpy call costs more
  than the arithmetic, and the tick's c is built from 15 products);
- an inequality (equality) term says how many rows it has, `qp_rows(inputs)`, writes its
  input-independent entries once into a zeroed block, `init_qp_inequalities(G, h)`, and its
  per-tick entries every tick, `write_qp_inequalities(inputs, G, h)` (likewise
  `init_qp_equalities(A, b)`, `write_qp_equalities(inputs, A, b)`, and ``rhs_varies = False``
  where b is written at init only); an entry a term writes
  on one tick it writes on every tick, so no stale entry survives;
- a term whose per-tick method writes nothing that depends on the inputs says so with
  ``varies = False``: the workspace then calls it once, when it is made (a cost term's
  `add_qp_objective` with ``inputs=None``, into the constant part of c that every tick starts
  from), and skips it in the tick;
- a bound term returns `compute_qp_bounds() -> (lb, ub)` (constant; ±inf where it does not bound).

`compute_qp_objective(inputs) -> (H, c)`, `compute_qp_inequalities(inputs) -> (G, h)` and
`compute_qp_equalities(inputs) -> (A, b)` return a term's piece alone, in fresh arrays, through the
same methods (for tests and inspection). `proact.control.qp.WholeBodyQP` only loops over the terms.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple, Protocol

import numpy as np
from numpy.typing import NDArray

from proact.control.obstacles import CapsuleHalfPlanes

__all__ = [
    "ALPHA",
    "ARM",
    "BASE_OMEGA",
    "BASE_XY",
    "EPS",
    "N_Z",
    "ArmPostureCost",
    "BaseSpeedPolygon",
    "BoundsTerm",
    "CapsuleObstacleConstraint",
    "CommandLimits",
    "CommandMagnitudeCost",
    "CommandSmoothingCost",
    "EqualityTerm",
    "InequalityTerm",
    "ObjectiveTerm",
    "ObstacleConstraint",
    "QPInputs",
    "ScaleLimits",
    "SlackLimits",
    "TwistScaleReward",
    "TwistSlackCost",
    "TwistTrackingConstraint",
    "U",
    "braking_speed_bound",
    "obstacle_omega_coefficients",
]

Array = NDArray[np.float64]

N_U, N_ARM, N_EPS = 9, 6, 6
N_Z = N_U + N_EPS + 1
U = slice(0, N_U)
ARM = slice(0, N_ARM)
BASE_XY = slice(6, 8)
BASE_OMEGA = 8
EPS = slice(N_U, N_U + N_EPS)
ALPHA = N_Z - 1


class QPInputs(NamedTuple):
    """The per-tick quantities of one QP (shapes checked by `WholeBodyQP.solve`).

    Attributes:
        jacobian: J (6, 9), u ↦ EE body twist in the EE frame.
        twist_ee_target: target EE body twist (6,), (m/s, rad/s).
        u_prev: the previous command :math:`u_{t-1}` (9,) (the one actually sent: zero after a
            stop).
        q_arm: arm joint positions (6,), rad.
        q_arm_nominal: nominal arm posture (6,), rad.
        halfplanes: the footprint's obstacle rows for this tick. `WholeBodyQP.solve` also takes the
            walls they come from, a `proact.control.obstacles.WallObstacles` or world walls (N, 2,
            2) in m (with `base_pose`, and `footprint_base` for raw walls), and computes the rows;
            the terms always see `ObstacleHalfPlanes`. With `QPParams.obstacle_rotation_aware` given
            half-planes must carry `points_base`.
        capsules: the rows of the robot's parts beyond the footprint (none by default;
            `proact.control.obstacles.CapsuleObstacles`, computed by the caller, who has the
            kinematics).
        base_pose: (x, y, yaw) of the base in the world (m, m, rad); needed with walls only.
        footprint_base: convex base outline (M, 2) in the base frame, m; needed with raw walls only.
    """

    jacobian: Array
    twist_ee_target: Array
    u_prev: Array
    q_arm: Array
    q_arm_nominal: Array
    halfplanes: Any  # ObstacleHalfPlanes for the terms; see above for what `solve` accepts
    capsules: CapsuleHalfPlanes = CapsuleHalfPlanes.empty()
    base_pose: Any = None
    footprint_base: Any = None


class ObjectiveTerm(Protocol):
    hessian: Array
    varies: bool

    def add_qp_objective(self, inputs: QPInputs, c: list[float]) -> None: ...


class InequalityTerm(Protocol):
    varies: bool

    def qp_rows(self, inputs: QPInputs) -> int: ...

    def init_qp_inequalities(self, G: Array, h: Array) -> None: ...

    def write_qp_inequalities(self, inputs: QPInputs, G: Array, h: Array) -> None: ...


class EqualityTerm(Protocol):
    varies: bool
    rhs_varies: bool  # False if b is written by `init_qp_equalities` only

    def qp_rows(self, inputs: QPInputs) -> int: ...

    def init_qp_equalities(self, A: Array, b: Array) -> None: ...

    def write_qp_equalities(self, inputs: QPInputs, A: Array, b: Array) -> None: ...


class BoundsTerm(Protocol):
    def compute_qp_bounds(self) -> tuple[Array, Array]: ...


def _readonly(a: Array) -> Array:
    a.setflags(write=False)
    return a


def _diag_hessian(block: slice | int, weights: Array) -> Array:
    r"""H of :math:`\lVert W z_{block}\rVert^2` in the ½ z^T H z form: 2 W² on the block's
    diagonal."""
    H = np.zeros((N_Z, N_Z))
    idx = np.atleast_1d(np.arange(N_Z)[block])
    H[idx, idx] = 2.0 * np.square(weights)
    return _readonly(H)


class _Objective:
    """`compute_qp_objective` from a term's `hessian` and `add_qp_objective`."""

    hessian: Array
    varies = False  # True where the linear piece depends on the inputs

    def add_qp_objective(self, inputs: QPInputs, c: list[float]) -> None:
        """Add the term's linear piece into c (N_Z plain floats); the default: none."""

    def compute_qp_objective(self, inputs: QPInputs) -> tuple[Array, Array]:
        """The term's (H, c) alone (H shared and read-only, c fresh)."""
        c = [0.0] * N_Z
        self.add_qp_objective(inputs, c)
        return self.hessian, np.array(c)


class _Inequality:
    """`compute_qp_inequalities` from a term's `qp_rows`, `init_qp_inequalities` and
    `write_qp_inequalities`."""

    varies = True  # False for a constant term (nothing written per tick)

    def init_qp_inequalities(self, G: Array, h: Array) -> None:
        """Write the input-independent entries into a zeroed block; the default: none."""

    def write_qp_inequalities(self, inputs: QPInputs, G: Array, h: Array) -> None:
        """Write the per-tick entries; the default: none (a constant term)."""

    def compute_qp_inequalities(self, inputs: QPInputs) -> tuple[Array, Array]:
        """The term's (G, h) alone, in fresh arrays."""
        n = self.qp_rows(inputs)  # type: ignore[attr-defined]
        G, h = np.zeros((n, N_Z)), np.zeros(n)
        self.init_qp_inequalities(G, h)
        self.write_qp_inequalities(inputs, G, h)
        return G, h


class CommandMagnitudeCost(_Objective):
    r""":math:`\lVert W_u u\rVert_2^2`: discourages large commands (paper eq. qp-cmd-mag)."""

    def __init__(self, W_u_diag: tuple[float, ...]) -> None:
        self.weights = _readonly(np.array(W_u_diag, dtype=float))
        self.hessian = _diag_hessian(U, self.weights)


class CommandSmoothingCost(_Objective):
    r""":math:`\lVert W_s (u - u_{t-1})\rVert_2^2 = u^\top W_s^2 u - 2 u_{t-1}^\top W_s^2 u +
    \text{const}` (eq. qp-cmd-smooth)."""

    def __init__(self, W_s_diag: tuple[float, ...]) -> None:
        self.weights = _readonly(np.array(W_s_diag, dtype=float))
        self.hessian = _diag_hessian(U, self.weights)
        self._minus_2w2 = (-2.0 * np.square(self.weights)).tolist()
        self.varies = True

    def add_qp_objective(self, inputs: QPInputs, c: list[float]) -> None:
        """c_u += -2 W_s² u_{t-1}."""
        u = inputs.u_prev.tolist()
        for j, w in enumerate(self._minus_2w2):  # (cheaper than zip at the tick's rate)
            c[j] += w * u[j]


class ArmPostureCost(_Objective):
    r""":math:`\lVert W_p (\dot q - \dot q^{posture})\rVert_2^2` on the arm joint velocities (eq.
    qp-cmd-posture).

    :math:`\dot q^{posture} = \mathrm{clip}(K_p (q^{nominal} - q), -\dot q^{posture}_{\max}, \dot
    q^{posture}_{\max})`, a clipped proportional command toward the nominal posture (rad/s). Joint
    errors are not wrapped: the UR10e joints turn ±2π, so the nominal posture is a joint vector,
    not an angle mod 2π.
    """

    def __init__(self, W_p_diag: tuple[float, ...], gain: float, velocity_max: float) -> None:
        self.weights = _readonly(np.array(W_p_diag, dtype=float))
        self.gain = float(gain)
        self.velocity_max = float(velocity_max)
        self.hessian = _diag_hessian(ARM, self.weights)
        self._minus_2w2 = (-2.0 * np.square(self.weights)).tolist()
        self.varies = True

    def posture_velocity(self, q_arm: Array, q_arm_nominal: Array) -> Array:
        r""":math:`\dot q^{posture}` (6,), rad/s."""
        return np.minimum(
            np.maximum(self.gain * (q_arm_nominal - q_arm), -self.velocity_max), self.velocity_max
        )

    def add_qp_objective(self, inputs: QPInputs, c: list[float]) -> None:
        """c_arm += -2 W_p² q̇_posture (`posture_velocity` joint by joint: the same operations)."""
        gain, limit = self.gain, self.velocity_max
        qn, q = inputs.q_arm_nominal.tolist(), inputs.q_arm.tolist()
        for j, w in enumerate(self._minus_2w2):  # (cheaper than zip at the tick's rate)
            c[j] += w * min(max(gain * (qn[j] - q[j]), -limit), limit)


class TwistSlackCost(_Objective):
    r""":math:`\lVert W_\varepsilon \varepsilon\rVert_2^2`: the price of deviating from the scaled
    target twist."""

    def __init__(self, W_eps_diag: tuple[float, ...]) -> None:
        self.weights = _readonly(np.array(W_eps_diag, dtype=float))
        self.hessian = _diag_hessian(EPS, self.weights)


class TwistScaleReward(_Objective):
    r""":math:`-w_\alpha \alpha + \rho \alpha^2`: reward for tracking more of the target twist.

    The paper's term is linear; the tiny :math:`\rho\alpha^2` (ρ = `QPParams.alpha_regularization`)
    makes H positive definite, which DAQP requires. Its effect on the optimal α is a relative
    :math:`O(\rho / w_\alpha)`.
    """

    def __init__(self, w_alpha: float, rho: float) -> None:
        self.w_alpha = float(w_alpha)
        self.rho = float(rho)
        self.hessian = _diag_hessian(ALPHA, np.array([math.sqrt(self.rho)]))
        self._minus_w_alpha = -self.w_alpha

    def add_qp_objective(self, inputs: QPInputs, c: list[float]) -> None:
        """c_α += -w_α."""
        c[ALPHA] += self._minus_w_alpha


class TwistTrackingConstraint:
    r""":math:`J u - \alpha\, \dot x^{ee,target} - \varepsilon = 0` (eq. qp-twist_track): A = [J,
    -I, -ẋ], b = 0."""

    varies = True
    rhs_varies = False  # b = 0

    def qp_rows(self, inputs: QPInputs) -> int:
        return 6

    def init_qp_equalities(self, A: Array, b: Array) -> None:
        """The constant -I on ε (b = 0: the zeroed block)."""
        A[:, EPS] = -np.eye(N_EPS)

    def write_qp_equalities(self, inputs: QPInputs, A: Array, b: Array) -> None:
        """J on u and -ẋ on α."""
        A[:, U] = inputs.jacobian
        np.negative(inputs.twist_ee_target, out=A[:, ALPHA])

    def compute_qp_equalities(self, inputs: QPInputs) -> tuple[Array, Array]:
        """The term's (A, b) alone, in fresh arrays."""
        A, b = np.zeros((6, N_Z)), np.zeros(6)
        self.init_qp_equalities(A, b)
        self.write_qp_equalities(inputs, A, b)
        return A, b


def _bounds(block: slice | int, lower: Array, upper: Array) -> tuple[Array, Array]:
    lb, ub = np.full(N_Z, -np.inf), np.full(N_Z, np.inf)
    lb[block], ub[block] = lower, upper
    return _readonly(lb), _readonly(ub)


class CommandLimits:
    r""":math:`u_{\min} \le u \le u_{\max}` (eq. qp-ulimits), per component."""

    def __init__(self, u_min: tuple[float, ...], u_max: tuple[float, ...]) -> None:
        self._lb, self._ub = _bounds(U, np.array(u_min, dtype=float), np.array(u_max, dtype=float))

    def compute_qp_bounds(self) -> tuple[Array, Array]:
        return self._lb, self._ub


class SlackLimits:
    r""":math:`|\varepsilon_i| \le \varepsilon_{\max,i}`."""

    def __init__(self, eps_max: tuple[float, ...]) -> None:
        e = np.array(eps_max, dtype=float)
        self._lb, self._ub = _bounds(EPS, -e, e)

    def compute_qp_bounds(self) -> tuple[Array, Array]:
        return self._lb, self._ub


class ScaleLimits:
    r""":math:`0 \le \alpha \le 1`."""

    def __init__(self) -> None:
        self._lb, self._ub = _bounds(ALPHA, np.array(0.0), np.array(1.0))

    def compute_qp_bounds(self) -> tuple[Array, Array]:
        return self._lb, self._ub


class BaseSpeedPolygon(_Inequality):
    r""":math:`\lVert [v_x, v_y]\rVert_2 \le v_{\max}` (eq. qp-base_speed) as a regular n-gon
    **inscribed** in the disc.

    Vertices :math:`v_{\max}(\cos\theta_k, \sin\theta_k)`, :math:`\theta_k = 2\pi k/n` (on the axes
    when 4 divides n), so every feasible velocity satisfies the true limit. Edge k has outward
    normal at :math:`\phi_k = \theta_k + \pi/n` and distance :math:`v_{\max}\cos(\pi/n)` from the
    origin: :math:`[\cos\phi_k, \sin\phi_k] \cdot [v_x, v_y] \le v_{\max}\cos(\pi/n)`. The
    circumscribed alternative (right-hand side :math:`v_{\max}`) would allow up to
    :math:`v_{\max}/\cos(\pi/n)`. Constant: written once per workspace.
    """

    def __init__(self, v_max: float, sides: int) -> None:
        self.v_max, self.sides = float(v_max), int(sides)
        phi = 2.0 * np.pi * (np.arange(self.sides) + 0.5) / self.sides
        G = np.zeros((self.sides, N_Z))
        G[:, 6], G[:, 7] = np.cos(phi), np.sin(phi)
        self._G = _readonly(G)
        self._h = _readonly(np.full(self.sides, self.v_max * math.cos(math.pi / self.sides)))
        self.varies = False

    def qp_rows(self, inputs: QPInputs | None) -> int:
        return self.sides

    def init_qp_inequalities(self, G: Array, h: Array) -> None:
        G[:] = self._G
        h[:] = self._h

    def compute_qp_inequalities(self, inputs: QPInputs | None) -> tuple[Array, Array]:
        """The constant (G, h), shared and read-only (`inputs` is not read)."""
        return self._G, self._h


def obstacle_omega_coefficients(normals_base: Array, points_base: Array) -> Array:
    r""":math:`n_i \cdot (\hat z \times p_i) = p_{i,x} n_{i,y} - p_{i,y} n_{i,x}` (k,), m: the rate
    at which turning the base at :math:`\omega_z` = 1 rad/s moves the base-frame point :math:`p_i`
    along :math:`n_i`."""
    return points_base[:, 0] * normals_base[:, 1] - points_base[:, 1] * normals_base[:, 0]


def braking_speed_bound(
    clearances: Array, kappa: float, decel: float | None, delay: float, out: Array
) -> Array:
    r"""The approach-speed bound of the rows of the robot's body, m/s, into `out`:
    :math:`b(h) = \min(\kappa h,\ v_{stop}(h))` with :math:`v_{stop}(h) = a(\sqrt{\tau^2 +
    2h/a} - \tau)`, the largest speed from which a point stops within h when it keeps moving for
    the drives' lag τ and then brakes at a (:math:`v\tau + v^2/2a = h`). `decel` None: κh alone
    (the linear rows)."""
    np.multiply(kappa, clearances, out=out)
    if decel is not None and out.shape[0]:
        # a negative clearance (a caller's unreachable row) keeps κh < 0, as without braking
        reach = np.maximum(clearances, 0.0)
        v_stop = decel * (np.sqrt(delay * delay + (2.0 / decel) * reach) - delay)
        np.minimum(out, v_stop, out=out)
    return out


class ObstacleConstraint(_Inequality):
    r""":math:`n_i \cdot [v_x, v_y] \ge -\kappa h_i` (eq. qp-obstacles) for every half-plane in the
    inputs.

    As rows of :math:`G z \le h`: :math:`-n_i \cdot [v_x, v_y] \le \kappa h_i`. κ in 1/s,
    :math:`n_i` in the base frame (`proact.control.obstacles`).

    With `rotation_aware` (not in the paper) the row constrains the velocity of the footprint's
    closest point :math:`p_{c,i}` (``halfplanes.points_base``, base frame) including the turn:
    :math:`n_i \cdot (v + \omega_z \hat z \times p_{c,i}) \ge -\kappa h_i`, i.e. an extra
    :math:`-(p_{c,i} \times n_i)` on :math:`\omega_z` (`obstacle_omega_coefficients`).
    """

    def __init__(
        self,
        kappa: float,
        rotation_aware: bool = False,
        brake_decel: float | None = None,
        brake_delay: float = 0.0,
    ) -> None:
        self.kappa = float(kappa)
        self.rotation_aware = bool(rotation_aware)
        self.brake_decel = None if brake_decel is None else float(brake_decel)
        self.brake_delay = float(brake_delay)

    def qp_rows(self, inputs: QPInputs) -> int:
        return inputs.halfplanes.clearances.shape[0]

    def write_qp_inequalities(self, inputs: QPInputs, G: Array, h: Array) -> None:
        """-n_i on v_xy (and -(p_c,i × n_i) on ω_z when rotation-aware), h = κ h_i."""
        hp = inputs.halfplanes
        if not h.shape[0]:
            return
        np.negative(hp.normals_base, out=G[:, BASE_XY])
        if self.rotation_aware:
            if hp.points_base is None:
                raise ValueError(
                    "ObstacleConstraint: rotation_aware needs half-planes with points_base"
                )
            np.negative(
                obstacle_omega_coefficients(hp.normals_base, hp.points_base), out=G[:, BASE_OMEGA]
            )
        braking_speed_bound(hp.clearances, self.kappa, self.brake_decel, self.brake_delay, h)


class CapsuleObstacleConstraint(_Inequality):
    r""":math:`a_k \cdot u \ge -\kappa h_k` for every capsule row in the inputs (not in the paper).

    :math:`a_k = n_k^\top J_{P_k}` (``inputs.capsules.rates``) is the rate at which u moves the
    closest point :math:`P_k` of a robot part (arm link, the grasped half of the object) away from
    wall k (`proact.control.obstacles.CapsuleObstacles`); as rows of :math:`G z \le h`:
    :math:`-a_k \cdot u \le \kappa h_k`, zero on ε and α.
    """

    def __init__(
        self, kappa: float, brake_decel: float | None = None, brake_delay: float = 0.0
    ) -> None:
        self.kappa = float(kappa)
        self.brake_decel = None if brake_decel is None else float(brake_decel)
        self.brake_delay = float(brake_delay)

    def qp_rows(self, inputs: QPInputs) -> int:
        return inputs.capsules.clearances.shape[0]

    def write_qp_inequalities(self, inputs: QPInputs, G: Array, h: Array) -> None:
        """-a_k on u, h = b(h_k) (`braking_speed_bound`)."""
        if not h.shape[0]:
            return
        rows = inputs.capsules
        np.negative(rows.rates, out=G[:, U])
        braking_speed_bound(rows.clearances, self.kappa, self.brake_decel, self.brake_delay, h)
