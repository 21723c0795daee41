r"""Whole-body QP parameters (paper §IV-B "Whole-body Robot Control", values from §V
"Implementation").

The weights are the diagonals of the paper's :math:`W_u, W_s, W_p, W_\varepsilon`; each enters the
objective squared, :math:`\lVert W x\rVert_2^2 = \sum_i w_i^2 x_i^2`. Per-component lists follow
``u = [q̇_1..q̇_6, v_x, v_y, ω_z]`` (rad/s ×6, m/s, m/s, rad/s; base velocity in the base frame)
and twists (linear m/s ×3, angular rad/s ×3). The admittance parameters live in
`proact.control.admittance`.

Choices the paper leaves open, made here (see ``docs/qp.md``):

- posture command :math:`\dot q^{posture} = \mathrm{clip}(K_p (q^{nominal} - q), \pm\dot
  q^{posture}_{\max})` with :math:`K_p` = 1 1/s (a 1 s time constant, slow against the 20 Hz twist
  source) and a 0.3 rad/s clip (a third of the arm's QP limit, so the posture pull never dominates
  tracking);
- walls count as "nearby" within :math:`v_{\max}/\kappa` of the footprint (1.6 m with the paper's
  values): the planar speed never exceeds :math:`v_{\max}`, so a wall farther away than that can
  never make :math:`n_i \cdot v \ge -\kappa h_i` bind, and dropping it changes nothing;
- the base-speed disc is a regular 16-gon **inscribed** in the circle of radius :math:`v_{\max}`
  (the true limit is never exceeded; the largest loss, mid-edge, is 1 - cos(π/16) = 1.9 %);
- :math:`\rho\,\alpha^2` with ρ = 1e-6 makes the Hessian positive definite (DAQP needs it); it
  moves the optimal α by at most ρ/w_α relative to the paper's program;
- the solver is DAQP called through its own API (measured fastest, see ``docs/qp.md``).

Two departures from the paper, **on by default** because the paper's wall rows bound only the
base centre's translation and a turning base swings a footprint corner into a wall (the previous
study: 11 of 18 PROACT robot-behind trials ended with the base swinging into a partition):

- ``obstacle_rotation_aware`` constrains the velocity of each wall's closest footprint point
  :math:`p_c` including the base's turn, :math:`n_i \cdot (v + \omega_z \hat z \times p_c) \ge
  -\kappa_b h_i`;
- ``obstacle_parts`` adds the same half-plane rows for the arm's links and the grasped half of
  the carried object (capsules; `proact.control.obstacles.CapsuleObstacles`):
  :math:`n_{ij} \cdot J_{P_{ij}} u \ge -\kappa_b h_{ij}`.

These rows of the robot's body have their own gain :math:`\kappa_b` (``kappa_body``, 2 1/s), not
the paper's κ = 0.5 1/s, which was chosen for a point (the base centre) that only translates. A
footprint corner r = 0.59 m from the centre moves at ω r when the base turns, so with κ the rows
allow a turn of only ω ≤ κ h / r next to a wall (0.17 rad/s at h = 0.2 m), slower than the team
turns at a corner (a = 0.3–0.4 m/s² at 0.45 m/s: ω ≈ 0.8 rad/s), and the trailing robot is left
behind (the previous study: 14 grasp losses at partition A, none with the paper's rows). The
bounds on :math:`\kappa_b`: from below, turning at 0.8 rad/s with a corner 0.25 m from a wall
needs :math:`\kappa_b \ge \omega r / h` = 1.9 1/s; from above, the drives follow their command
with a lag τ (80 ms for the base, `proact.sim.robot_sim`), and a clearance obeying
:math:`\dot h(t) = -\kappa_b h(t - \tau)` decays without overshoot only for
:math:`\kappa_b \tau < 1/e`, i.e. :math:`\kappa_b` < 4.6 1/s.

**Braking** (``obstacle_brake_decel``, ``obstacle_brake_delay``): a row :math:`\dot h \ge -\kappa_b
h` lets a point approach at :math:`\kappa_b h` (0.8 m/s at h = 0.4 m) and then asks it to
slow at :math:`\kappa_b |\dot h|` (1.6 m/s² there), more than the base's drives deliver: 1 m/s²
for the planar acceleration (`proact.sim.robot_spec`), shared with the turn and the lateral motion a
corner needs at the same time. In the study of 2026-12-18 the QP kept every row while the base,
still moving at 0.74 m/s, closed the last 0.37 m to a wall at about 0.6 m/s² and touched it. So
these rows bound the approach by :math:`b(h) = \min(\kappa_b h,\ v_{stop}(h))`, with
:math:`v_{stop}(h) = a(\sqrt{\tau^2 + 2h/a} - \tau)` the largest speed from which the point stops
within h when it keeps moving for the drives' lag τ (80 ms) and then brakes at a. Riding the bound
asks for a deceleration :math:`b\,b'(h)`: a on the braking branch, :math:`\kappa_b^2 h` on the
linear one, largest where they meet. a = 0.3 m/s² makes that largest demand 0.50 m/s² (at h =
0.126 m, 0.25 m/s), half the drives' planar limit, the other half left to the turn.

`QPParams.paper` (``proact study --paper-walls``) turns both off: the paper's program.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from proact.errors import ConfigError, InputError

__all__ = ["SOLVER_INTERFACES", "QPParams"]

#: "direct": call the solver's own Python API (DAQP only); "qpsolvers": `qpsolvers.solve_problem`
#: (any installed backend); "auto": direct where implemented, else qpsolvers.
SOLVER_INTERFACES = ("auto", "direct", "qpsolvers")
_DIRECT_SOLVERS = ("daqp",)

_LENGTHS = {"W_u_diag": 9, "W_s_diag": 9, "W_p_diag": 6, "W_eps_diag": 6, "u_max": 9, "eps_max": 6}


def _non_negative(value: Any) -> bool:
    return (
        isinstance(value, (int, float))
        and not isinstance(value, bool)
        and math.isfinite(value)
        and value >= 0.0
    )


def _positive(value: Any) -> bool:
    return _non_negative(value) and value > 0.0


@dataclass(frozen=True)
class QPParams:
    r"""Parameters of the whole-body QP; defaults are the paper's (§V) plus the documented choices
    above.

    Attributes:
        W_u_diag: command magnitude weights :math:`W_u` (9,).
        W_s_diag: command smoothing weights :math:`W_s` (9,), on :math:`u_t - u_{t-1}`.
        W_p_diag: arm posture weights :math:`W_p` (6,), on :math:`\dot q - \dot q^{posture}`.
        W_eps_diag: twist slack weights :math:`W_\varepsilon` (6,).
        w_alpha: reward :math:`w_\alpha` on the twist scale α (linear, subtracted).
        u_max: command limits :math:`u_{\max}` (9,), rad/s ×6, m/s ×2, rad/s; :math:`u_{\min} =
            -u_{\max}`.
        v_max: planar base speed limit :math:`\lVert [v_x, v_y]\rVert_2 \le v_{\max}`, m/s.
        eps_max: slack limits :math:`|\varepsilon_i| \le \varepsilon_{\max,i}` (6,), m/s ×3, rad/s
            ×3.
        kappa: obstacle gain κ, 1/s: approach speed toward a wall at most κ × clearance (the paper's
            rows on the base centre's translation).
        kappa_body: obstacle gain :math:`\kappa_b`, 1/s, of the rows that are not the paper's: the
            turning footprint (`obstacle_rotation_aware`) and the robot's parts (`obstacle_parts`);
            see the module docstring for its bounds (1.9 to 4.6 1/s).
        posture_gain: :math:`K_p`, 1/s.
        posture_velocity_max: :math:`\dot q^{posture}_{\max}`, rad/s.
        obstacle_near_distance: walls within this clearance of the footprint get a constraint, m;
            None (default): :math:`v_{\max}/\kappa`, beyond which the constraint cannot bind.
            A smaller value drops walls the constraint would have slowed the base for.
        speed_polygon_sides: sides n of the inscribed polygon for the base-speed disc (>= 4).
        alpha_regularization: ρ of the ρα² term (> 0, keeps the Hessian positive definite).
        solver: qpsolvers name of the QP solver ("daqp", "proxqp", "osqp", ...).
        solver_interface: "auto", "direct" (DAQP's own API) or "qpsolvers"; see `SOLVER_INTERFACES`
            and `interface` for the resolved choice.
        feasibility_tolerance: a returned solution may violate a constraint by at most this
            much (in the constraint's units) or it is rejected as a solver failure.
        obstacle_rotation_aware: True (default): :math:`n_i \cdot (v + \omega_z \hat z \times
            p_{c,i}) \ge -\kappa h_i` with :math:`p_{c,i}` the footprint's closest point to wall i
            (base frame): the velocity of that point, turn included, may approach the wall at most
            at :math:`\kappa h_i`. False: the paper's :math:`n_i \cdot [v_x, v_y] \ge -\kappa h_i`,
            which ignores :math:`\omega_z`, so a turning base can swing a corner into a wall.
        obstacle_margin: safety margin (m) taken off every footprint clearance in its rows,
            :math:`h_i \leftarrow \max(h_i - \delta, 0)`: the rows bound the *estimated* base pose
            (mocap + odometry, within ~1 cm of the truth) and the drives track the command with a
            lag, so the footprint stops approaching at δ = 3 cm (default) instead of at contact. 0
            in the paper's program (`paper`).
        obstacle_object_margin: extra margin, m, of the grasped half of the carried object (its
            capsule grows by it on top of `obstacle_margin`): the rows assume a rigid grasp, but
            the suction cup yields under the partner's load, and the box's far corner of the
            robot's half moved up to 2.7 cm against the cup in the study's PROACT trials of
            2026-12-18 (`docs/qp.md`, "Braking"). Default 3 cm.
        obstacle_brake_decel: braking deceleration a, m/s², of the rows of the robot's body:
            their approach speed is at most :math:`\min(\kappa_b h, v_{stop}(h))` (module
            docstring, "Braking"); None: :math:`\kappa_b h` alone (the rows before 2026-12-18 and
            the paper's program).
        obstacle_brake_delay: the lag τ, s, before braking in :math:`v_{stop}` (the base drives'
            time constant).
        obstacle_parts: True (default): the arm's links and the grasped half of the carried object
            (capsules, `proact.robot.capsules.Capsules`) get rows
            :math:`n \cdot J_P u \ge -\kappa h` too, for every wall within `near_distance` of
            them. False: only the footprint (the paper).
    """

    W_u_diag: tuple[float, ...] = (0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.3, 0.3, 0.3)
    W_s_diag: tuple[float, ...] = (8.0, 8.0, 8.0, 8.0, 8.0, 8.0, 30.0, 30.0, 10.0)
    W_p_diag: tuple[float, ...] = (0.75, 0.75, 0.75, 0.75, 0.75, 0.67)
    W_eps_diag: tuple[float, ...] = (30.0, 30.0, 30.0, 15.0, 15.0, 15.0)
    w_alpha: float = 2.0
    u_max: tuple[float, ...] = (0.75, 1.0, 1.0, 1.0, 1.0, 1.0, 0.8, 0.8, 1.5)
    v_max: float = 0.8
    eps_max: tuple[float, ...] = (0.015, 0.015, 0.015, 0.05, 0.05, 0.05)
    kappa: float = 0.5
    kappa_body: float = 2.0
    posture_gain: float = 1.0
    posture_velocity_max: float = 0.3
    obstacle_near_distance: float | None = None
    speed_polygon_sides: int = 16
    alpha_regularization: float = 1e-6
    solver: str = "daqp"
    solver_interface: str = "auto"
    feasibility_tolerance: float = 1e-6
    obstacle_rotation_aware: bool = True
    obstacle_parts: bool = True
    obstacle_margin: float = 0.03
    obstacle_object_margin: float = 0.03
    obstacle_brake_decel: float | None = 0.3
    obstacle_brake_delay: float = 0.08

    def __post_init__(self) -> None:
        for name, n in _LENGTHS.items():
            raw = np.asarray(getattr(self, name), dtype=float).ravel()
            values = tuple(float(v) for v in raw)
            if len(values) != n or not all(math.isfinite(v) and v >= 0.0 for v in values):
                raise InputError(
                    f"QPParams.{name}: expected {n} finite non-negative values, got {values}"
                )
            object.__setattr__(self, name, values)
        for name in ("u_max", "eps_max", "W_eps_diag"):
            if min(getattr(self, name)) <= 0.0:
                raise InputError(
                    f"QPParams.{name}: every entry must be > 0, got {getattr(self, name)}"
                )
        # each command component needs some quadratic weight, else the Hessian is singular in it
        hess_u = np.square(self.W_u_diag) + np.square(self.W_s_diag)
        hess_u[:6] += np.square(self.W_p_diag)
        if np.any(hess_u <= 0.0):
            raise InputError(
                "QPParams: command components "
                f"{np.flatnonzero(hess_u <= 0.0).tolist()} have zero weight in W_u, W_s and W_p"
            )
        for name in ("w_alpha", "posture_gain", "posture_velocity_max"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0.0):
                raise InputError(
                    f"QPParams.{name}: expected a finite non-negative number, got {value!r}"
                )
        for name in (
            "v_max",
            "kappa",
            "kappa_body",
            "alpha_regularization",
            "feasibility_tolerance",
        ):
            value = getattr(self, name)
            if not _positive(value):
                raise InputError(
                    f"QPParams.{name}: expected a positive finite number, got {value!r}"
                )
        if self.obstacle_near_distance is not None and not _positive(self.obstacle_near_distance):
            raise InputError(
                "QPParams.obstacle_near_distance: expected None or a positive finite distance in "
                f"m, got {self.obstacle_near_distance!r}"
            )
        margin = self.obstacle_margin
        if not (_non_negative(margin) and margin < self.near_distance):
            raise InputError(
                "QPParams.obstacle_margin: expected a distance in m in [0, near distance), got "
                f"{margin!r}"
            )
        if self.obstacle_brake_decel is not None and not _positive(self.obstacle_brake_decel):
            raise InputError(
                "QPParams.obstacle_brake_decel: expected None or a positive deceleration in "
                f"m/s², got {self.obstacle_brake_decel!r}"
            )
        for name, what in (
            ("obstacle_object_margin", "a distance in m"),
            ("obstacle_brake_delay", "a lag in s"),
        ):
            if not _non_negative(getattr(self, name)):
                raise InputError(
                    f"QPParams.{name}: expected {what} >= 0, got {getattr(self, name)!r}"
                )
        for name in ("obstacle_margin", "obstacle_object_margin", "obstacle_brake_delay"):
            object.__setattr__(self, name, float(getattr(self, name)))
        sides = self.speed_polygon_sides
        if isinstance(sides, bool) or not isinstance(sides, (int, np.integer)) or sides < 4:
            raise InputError(
                f"QPParams.speed_polygon_sides: expected an integer >= 4, got {sides!r}"
            )
        object.__setattr__(self, "speed_polygon_sides", int(sides))
        for name in ("obstacle_rotation_aware", "obstacle_parts"):
            value = getattr(self, name)
            if not isinstance(value, (bool, np.bool_)):
                raise InputError(f"QPParams.{name}: expected True or False, got {value!r}")
            object.__setattr__(self, name, bool(value))
        if self.solver_interface not in SOLVER_INTERFACES:
            raise InputError(
                f"QPParams.solver_interface: expected one of {SOLVER_INTERFACES}, got "
                f"{self.solver_interface!r}"
            )
        if self.solver_interface == "direct" and self.solver not in _DIRECT_SOLVERS:
            raise InputError(
                f"QPParams.solver_interface: 'direct' is implemented for {_DIRECT_SOLVERS} only, "
                f"got solver {self.solver!r} (use 'auto' or 'qpsolvers')"
            )
        if self.interface == "qpsolvers":
            import qpsolvers

            if self.solver not in qpsolvers.available_solvers:
                raise InputError(
                    f"QPParams.solver: {self.solver!r} is not an installed qpsolvers backend "
                    f"(installed: {qpsolvers.available_solvers})"
                )

    @property
    def near_distance(self) -> float:
        """The resolved `obstacle_near_distance`, m (:math:`v_{\\max}/\\kappa` when None)."""
        if self.obstacle_near_distance is None:
            return float(self.v_max) / float(self.kappa)
        return float(self.obstacle_near_distance)

    def near_distance_for(self, footprint_radius: float) -> float:
        r"""Near distance for a footprint whose vertices lie within `footprint_radius` of the base
        centre, m. With `obstacle_rotation_aware` a footprint point moves at up to
        :math:`v_{\max} + \omega_{\max} r`, so walls up to that speed over :math:`\kappa_b` can
        bind."""
        if self.obstacle_near_distance is not None or not self.obstacle_rotation_aware:
            return self.near_distance
        linear = (float(self.v_max) + float(self.u_max[8]) * float(footprint_radius)) / float(
            self.kappa_body
        )
        return max(linear, self.stopping_distance(float(self.v_max)))

    def stopping_distance(self, speed: float) -> float:
        r"""The distance, m, a point moving at `speed` covers before it stops under the braking
        rows, :math:`v\tau + v^2/2a` (0 without braking). A wall beyond
        :math:`\max(v_{\max} + \omega_{\max} r) / \kappa_b` and the stopping distance from
        :math:`v_{\max}` needs a footprint point faster than the base's planar limit to bind."""
        if self.obstacle_brake_decel is None:
            return 0.0
        return speed * self.obstacle_brake_delay + speed * speed / (2.0 * self.obstacle_brake_decel)

    @property
    def brake_decel_footprint(self) -> float | None:
        """The braking deceleration of the footprint's rows: `obstacle_brake_decel` when they are
        rotation-aware (the rows of the robot's body), None for the paper's rows."""
        return self.obstacle_brake_decel if self.obstacle_rotation_aware else None

    @property
    def kappa_footprint(self) -> float:
        """The gain of the footprint's rows: `kappa_body` when they are rotation-aware, else the
        paper's κ."""
        return float(self.kappa_body if self.obstacle_rotation_aware else self.kappa)

    @property
    def is_paper_walls(self) -> bool:
        """True if the wall rows are the paper's: the base centre's translation only."""
        return not (self.obstacle_rotation_aware or self.obstacle_parts or self.obstacle_margin)

    @classmethod
    def paper(cls, **overrides: Any) -> QPParams:
        """The paper's wall rows (`obstacle_rotation_aware` and `obstacle_parts` off), other fields
        as given or default (``proact study --paper-walls``)."""
        return cls(
            **{
                "obstacle_rotation_aware": False,
                "obstacle_parts": False,
                "obstacle_margin": 0.0,
                "obstacle_brake_decel": None,
                **overrides,
            }
        )

    @property
    def interface(self) -> str:
        """The resolved solver interface: "direct" or "qpsolvers"."""
        if self.solver_interface == "auto":
            return "direct" if self.solver in _DIRECT_SOLVERS else "qpsolvers"
        return self.solver_interface

    @property
    def u_min(self) -> tuple[float, ...]:
        """:math:`u_{\\min} = -u_{\\max}` (paper §V)."""
        return tuple(-v for v in self.u_max)

    @classmethod
    def from_mapping(cls, values: Mapping[str, Any], source: str = "QP parameters") -> QPParams:
        """Parameters from a mapping (e.g. a YAML section); unknown keys raise ConfigError naming
        `source`."""
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(values) - known)
        if unknown:
            raise ConfigError(
                f"{source}: unknown QP parameter(s) {unknown}; known: {sorted(known)}"
            )
        return cls(**dict(values))
