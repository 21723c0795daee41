r"""The simulated person: route intent, arm impedance, follower admittance, reaction delay, gait
sway.

One person holds one end (grip) of the carried object. It never sees its partner; the partner
enters only through the object's motion and the force the person feels in its own arm, so the
same model carries the object with another simulated person (dyad demonstrations) or with a robot.
The equations, their parameters and the published sources of the parameter ranges are in
``docs/person_model.md``; the short form:

**Route intent** (both roles). A route :math:`p(s)` (the workspace reference path, arc length
:math:`s`) gives an intended object pose: centre :math:`p(s)`, heading :math:`\psi(s)` = the
direction of the chord :math:`p(s+h) - p(s-h)` (:math:`h` = half the grip separation, so both
grips stay near the route), and the intended grip point :math:`g(s) = p(s) + R(\psi(s))\, o`
(:math:`o` the grip offset). The intent speed :math:`v` tracks

.. math:: v^\star = \min\big(v_{pref}(1+n_v),\; v_{cap}(s),\; \sqrt{2\, a_{goal}\,(S - s)},\;
          v_{leash}\big), \qquad
          v_{cap}(s) = \min_{s \le s' \le s + L} \sqrt{v_{turn}(s')^2 + 2 a_{dec} (s' - s)},

with :math:`v_{turn} = \min(v_{max}, \sqrt{a_{lat} / |d\psi/ds|})` (lateral-acceleration limit at
the lookahead points), a stop at the route end :math:`S` with bounded deceleration, and the leash
:math:`v_{leash} = v_{obj} + (\ell - (s - \hat s_{obj}))/\tau_\ell` that keeps the intent within
:math:`\ell` of the object's observed progress :math:`\hat s_{obj}` (a person does not walk away
from the object it holds). :math:`v` follows :math:`v^\star` with bounded acceleration
:math:`[-a_{dec}, a_{max}]` and jerk :math:`j_{max}`.

**Hand target.** Leader: :math:`x_h = g(s)`, :math:`\dot x_h = v\, dg/ds`, with :math:`s`
integrated from :math:`v`. Follower: an admittance on the felt force, blended with its own route
intent (weight :math:`w` = ``route_knowledge``) and, for the rest, with the observed motion of its
grip (a follower walks with what it sees and feels moving)::

    M_f dv_a/dt = F_felt(t - tau) - D_f v_a,           D_f = K T_y
    dx_h/dt     = v_a + (1 - w) v_grip(t - tau) + w (v dg/ds + k_r (g(s_obj) - x_h))

with :math:`s_{obj}` the observed (delay-compensated) progress of the object. ``D_f = K T_y``
(``T_y`` = ``follower_yield_time``) keeps the delayed force loop stable: it oscillates for
:math:`T_y \lesssim 0.6\,\tau` (measured), and `PersonParams` requires :math:`T_y \ge \tau`.
Both roles add gait sway (lateral at stride frequency, vertical at step frequency, amplitude
proportional to speed) and Ornstein-Uhlenbeck noise on the hand target.

**Arm impedance.** The wrench on the object at the grip, world frame:

.. math:: F_{xy} = \mathrm{sat}_{F_{max}}\big(K (x_h - x_g) + D (\dot x_h - \dot x_g)\big), \quad
          F_z = w_{share}\, m g + \mathrm{sat}_{F_{max}}\big(K (z_h - z_g) - D \dot z_g\big),

.. math:: \tau = \mathrm{sat}_{\tau_{max}}\big(K_r (z_{obj} \times e_z)
          + K_r\, \mathrm{wrap}(\psi_h - \psi)\, e_z + D_r (\omega_h e_z - \omega)\big),

i.e. the hands keep the object level (roll, pitch) and turn it toward the intended heading.

**Delay.** The voluntary part (intent, admittance, hand target) reacts to observations of the
object and of the felt force that are ``reaction_delay`` old (a ring buffer); the arm's
viscoelastic response to the current grip displacement is intrinsic muscle mechanics and acts
without neural delay (Burdet et al. 2001; Franklin & Wolpert 2011).

Performance: `Person.update` runs at the control rate (200 Hz) on plain Python floats (numpy on
3-vectors costs more than the arithmetic); route and speed tables are precomputed per trial.

The parameters and the instructed behaviours live in `proact.sim.person_params`, the route tables
in `proact.sim.route`; this module re-exports their public names.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from proact.geometry.lie import wrap_angle
from proact.sim.objects import ObjectPreset
from proact.sim.person_params import PersonParams
from proact.sim.route import Route, speed_profile

__all__ = [
    "FRONT_REACH_FRACTION",
    "GRAVITY",
    "ObjectState",
    "Person",
    "object_state",
]

GRAVITY = 9.81  # m/s^2

# Fixed model constants (not person parameters; see docs/person_model.md, "Fixed constants").
SPEED_GAIN = 1.5  # 1/s, intent speed -> target speed gain (before the acceleration/jerk limits)
LEASH_TIME = 0.5  # s, time constant of the leash (intent ahead of the object)
GOAL_DECEL_FRACTION = (
    0.7  # braking for the goal starts at this fraction of max_decel (margin for the jerk limit)
)
NOISE_TIME = 0.5  # s, correlation time of the hand-target noise (Ornstein-Uhlenbeck)
SPEED_NOISE_TIME = 2.0  # s, correlation time of the preferred-speed fluctuation
WALKING_SPEED = 0.05  # m/s, below this the person stands (no stride phase advance, no sway)
NOISE_CHUNK = 1024  # control ticks of white noise drawn at once
# The front carrier faces the direction of travel with the grip behind its back, held close to the
# hips: its body centre is this fraction of `arm_reach` ahead of the grip.
FRONT_REACH_FRACTION = 0.6
#: m: a clear point's wall search is skipped while it stays this much beyond its clearance band
#: (far above the rounding of the distances, so the skip never changes a push)
CLEAR_SKIP_MARGIN = 1e-6
# A leader whose object makes no progress for STALL_TIME backs its intent off by BACKOFF_DISTANCE
# at BACKOFF_SPEED and then re-steers from where the team is (docs/person_model.md, "Stalls"):
# the paper's users "maneuver it out" of corners where the robot got stuck (§V-B). A rear leader
# steering a robot ahead sidesteps instead while its own end is clear: for the back-off's duration
# it pushes only across the object, along the wall that stopped the robot. Free constants.
STALL_TIME = 1.5  # s
STALL_PROGRESS = 0.05  # m of observed progress that counts as moving
BACKOFF_DISTANCE = 0.3  # m
BACKOFF_SPEED = 0.3  # m/s


# --------------------------------------------------------------------------- the person


#: Object state passed to persons each control tick (plain floats, world frame):
#: ``(px, py, pz, r00, r01, r02, r10, r11, r12, r20, r21, r22, vx, vy, vz, wx, wy, wz)`` with
#: p the COM position (m), R the rotation matrix row-major, v the COM velocity (m/s), w the angular
#: velocity (rad/s).
ObjectState = tuple[float, ...]


def object_state(
    pose7: Sequence[float] | NDArray[np.float64], twist_world: Sequence[float] | NDArray[np.float64]
) -> ObjectState:
    """An `ObjectState` from ``[x, y, z, qx, qy, qz, qw]`` and the world-frame twist ``(v, w)``."""
    x, y, z, qx, qy, qz, qw = (float(v) for v in pose7)
    n = math.sqrt(qx * qx + qy * qy + qz * qz + qw * qw)
    qx, qy, qz, qw = qx / n, qy / n, qz / n, qw / n
    R = (
        1 - 2 * (qy * qy + qz * qz),
        2 * (qx * qy - qz * qw),
        2 * (qx * qz + qy * qw),
        2 * (qx * qy + qz * qw),
        1 - 2 * (qx * qx + qz * qz),
        2 * (qy * qz - qx * qw),
        2 * (qx * qz - qy * qw),
        2 * (qy * qz + qx * qw),
        1 - 2 * (qx * qx + qy * qy),
    )
    return (x, y, z, *R, *(float(v) for v in twist_world))


class Person:
    """One simulated person holding end `end` of `obj`, walking `route` (see the module docstring).

    Args:
        params: the person (role included).
        route: the route it intends to follow (`Route`, built with the object's half grip
            separation).
        obj: the carried object (mass and grip geometry: the person knows what it carries).
        end: ``'A'`` (+x end) or ``'B'`` (-x end).
        dt: control period (s); `update` is called once per period.
        rng: the person's own random generator (noise, gait phase); drawn in chunks as needed.
        steers_partner: a leader holding the rear end of a partner that does not steer itself (a
            compliant robot): it steers the partner's end from behind (``steer_lead``). Dyad
            partners steer themselves (route knowledge), so dyads leave this off.
        walls: ``(N, 2, 2)`` wall segments (m) the person sees and keeps its body clear of
            (``wall_clearance``); None: no walls.
    """

    def __init__(
        self,
        params: PersonParams,
        route: Route,
        obj: ObjectPreset,
        end: str,
        dt: float,
        rng: np.random.Generator,
        steers_partner: bool = False,
        walls: ArrayLike | None = None,
    ) -> None:
        if not dt > 0:
            raise ValueError(f"dt: must be > 0 s, got {dt!r}")
        self.params = params
        self.route = route
        self.obj = obj
        self.end = end
        self.dt = float(dt)
        self.offset = obj.grip_offset(end)
        partner = obj.grip_offset("A" if end == "B" else "B")
        # steering from behind: the grip separation along the object's axis (the partner ahead)
        self._steer_sep = partner[0] - self.offset[0] if steers_partner else 0.0
        self._steer_lead = params.steer_lead
        if steers_partner and not (params.role == "leader" and self._steer_sep > 0):
            raise ValueError(
                "steers_partner: only a leader holding the rear end (partner ahead, +x) "
                "steers its partner from behind"
            )
        segments = (
            np.zeros((0, 2, 2))
            if walls is None
            else np.asarray(walls, dtype=float).reshape(-1, 2, 2)
        )
        if not np.all(np.isfinite(segments)):
            raise ValueError("walls: non-finite wall coordinates")
        # (ax, ay, dx, dy, 1/|d|^2) per wall: the distance query runs every update on plain floats
        self._walls = [
            (
                float(a[0]),
                float(a[1]),
                float(b[0] - a[0]),
                float(b[1] - a[1]),
                1.0 / max(float((b[0] - a[0]) ** 2 + (b[1] - a[1]) ** 2), 1e-18),
            )
            for a, b in segments
        ]
        # points kept off the walls, in the hand target's frame (grip at the origin, x along the
        # object's axis) with the radius they need: the body centre (grip + k * object axis, as
        # `proact.sim.placement.carrier_body_centre`) and the two corners of the own end face
        body_k = FRONT_REACH_FRACTION * params.arm_reach if end == "A" else -params.arm_reach
        face_x = (0.5 if end == "A" else -0.5) * obj.size[0] - self.offset[0]
        half_w = 0.5 * obj.size[1]
        self._clear_points = (
            (body_k, 0.0, params.body_radius),
            (face_x, half_w - self.offset[1], 0.0),
            (face_x, -half_w - self.offset[1], 0.0),
        )
        # the long sides of the own half of the object (own end face to the centre), same frame:
        # kept clear of the walls' corners (a partition's end pokes into the side, not a corner)
        centre_x = -self.offset[0]
        side_ys = (half_w - self.offset[1], -half_w - self.offset[1])
        side_x = centre_x - face_x  # the side vector along the axis (own end face -> centre)
        # per side: (x, y) of its end-face point, its length along the axis, 1/length^2 and the
        # box half-width beyond which a corner cannot be within the clearance band
        self._clear_sides = tuple(
            (face_x, y, side_x, 1.0 / (side_x * side_x), abs(side_x) + params.wall_clearance)
            for y in side_ys
        )
        self._wall_corners = sorted({(float(x), float(y)) for seg in segments for x, y in seg})
        self.weight = obj.weight_share(end) * obj.mass * GRAVITY
        self.v_cap = speed_profile(route, params).tolist()
        self.delay_ticks = round(params.reaction_delay / dt)
        self.leash = 0.5 * params.max_force / params.arm_stiffness  # m, see docs (leash)
        self.is_leader = params.role == "leader"
        self._rng = rng
        # Ornstein-Uhlenbeck noise: n <- a n + b sigma xi, stationary standard deviation sigma
        self._ou_a = math.exp(-dt / NOISE_TIME)
        self._ou_b = math.sqrt(1.0 - self._ou_a**2)
        self._ouv_a = math.exp(-dt / SPEED_NOISE_TIME)
        self._ouv_b = math.sqrt(1.0 - self._ouv_a**2)
        self.phase = float(rng.uniform(0.0, 2.0 * math.pi))
        z = rng.standard_normal(4)
        self._n = [
            params.noise_std * z[0],
            params.noise_std * z[1],
            params.noise_std * z[2],
            params.speed_noise * z[3],
        ]
        self._z: list[list[float]] = []
        self._zi = 0
        # the parameters as one tuple: unpacked once per update (attribute lookups cost more)
        self._p = (
            params.preferred_speed,
            params.max_accel,
            params.max_decel,
            params.max_jerk,
            params.reaction_delay,
            params.start_delay,
            params.arm_stiffness,
            params.arm_damping,
            params.rot_stiffness,
            params.rot_damping,
            params.max_force,
            params.max_torque,
            params.sway_amplitude,
            params.bob_amplitude,
            2.0 * math.pi * params.stride_frequency,
            params.route_knowledge,
            math.exp(
                -dt * params.arm_stiffness * params.follower_yield_time / params.follower_mass
            ),
            params.arm_stiffness * params.follower_yield_time,
            params.route_gain,
        )
        self._p2 = (
            params.max_speed,
            params.wall_clearance,
            params.adapt_gain,
            params.agree_tolerance,
        )
        self._initialised = False

    # ----------------------------------------------------------------------------- state

    def reset(self, obj: ObjectState) -> None:
        """Start standing still holding the object in state `obj` (hand target at the grip)."""
        px, py, _pz, r00, r01, r02, r10, r11, r12, r20, r21, r22 = obj[:12]
        ox, oy, oz = self.offset
        gx = px + r00 * ox + r01 * oy + r02 * oz
        gy = py + r10 * ox + r11 * oy + r12 * oz
        yaw = math.atan2(r10, r00)
        s_obs, self.s_hint = self.route.project(px, py, 0)
        self.s = s_obs
        self.v = 0.0
        self.a = 0.0
        self.hx, self.hy = gx, gy  # follower hand-target state (m)
        self.vax = self.vay = 0.0  # follower admittance velocity (m/s)
        self.felt = (0.0, 0.0)
        self.v_adapt = 0.0  # leader: tempo taken over from an agreeing partner (m/s)
        self.started = False  # latched once the person walks (start delay over, or a partner's go)
        self._mark = (math.inf, s_obs)  # (t, s) of the last observed progress (stall detection)
        self._backoff_until = -math.inf  # s: end of a back-off
        self._backoff_to = s_obs
        self._wall_push = 0.0  # m: the last update's push off the walls (0: own end clear)
        obs = (px, py, 0.0, 0.0, yaw, 0.0, 0.0, 0.0, 0.0, 0.0)
        self._buf = [obs] * (self.delay_ticks + 1)
        self._buf_i = 0
        self.wrench = (0.0, 0.0, self.weight, 0.0, 0.0, 0.0)
        self.lever = (
            r00 * ox + r01 * oy + r02 * oz,
            r10 * ox + r11 * oy + r12 * oz,
            r20 * ox + r21 * oy + r22 * oz,
        )
        # per clear point: (x, y, reach) of its last wall search (`update`); reach 0: search
        self._clear_far = [(0.0, 0.0, 0.0)] * len(self._clear_points)
        self._initialised = True

    def _crossing(
        self, ax: float, ay: float, bx: float, by: float
    ) -> tuple[float, float, float] | None:
        """The first wall that the segment from `a` (a point of the person's end now) to `b`
        (where its hand target puts that point) crosses: ``(depth of b beyond the wall's line,
        the wall's unit normal toward a)``, or None."""
        mx, my = bx - ax, by - ay
        if mx == 0.0 and my == 0.0:
            return None
        lo_x, hi_x = (ax, bx) if ax < bx else (bx, ax)
        lo_y, hi_y = (ay, by) if ay < by else (by, ay)
        best, best_t = None, 2.0
        for wx, wy, dx, dy, _inv in self._walls:
            ex, ey = wx + dx, wy + dy
            if (wx < lo_x and ex < lo_x) or (wx > hi_x and ex > hi_x):
                continue
            if (wy < lo_y and ey < lo_y) or (wy > hi_y and ey > hi_y):
                continue
            da = dx * (ay - wy) - dy * (ax - wx)  # a's and b's sides of the wall's line
            db = dx * (by - wy) - dy * (bx - wx)
            if da == 0.0 or (da > 0.0) == (db > 0.0):
                continue
            e0 = mx * (wy - ay) - my * (wx - ax)  # the wall's ends' sides of the line a -> b
            e1 = mx * (ey - ay) - my * (ex - ax)
            if e0 != 0.0 and e1 != 0.0 and (e0 > 0.0) == (e1 > 0.0):
                continue
            t = da / (da - db)
            if t < best_t:
                n = math.sqrt(dx * dx + dy * dy)
                side = 1.0 if da > 0.0 else -1.0
                best_t, best = t, (abs(db) / n, -side * dy / n, side * dx / n)
        return best

    @staticmethod
    def _swept_over(
        sx: float,
        sy: float,
        ux: float,
        uy: float,
        inv: float,
        qx: float,
        qy: float,
        target_side: float,
    ) -> bool:
        """Whether the wall corner `q` lies, across the side now (start `s`, vector `u`,
        1/|u|^2 `inv`), on the other side of it than of the side the hand target implies
        (`target_side`: the cross product of that side's vector with its start minus `q`)."""
        wx, wy = sx - qx, sy - qy
        u = -(wx * ux + wy * uy) * inv
        if not 0.0 < u < 1.0:
            return False
        now = ux * wy - uy * wx
        return (now > 0.0) != (target_side > 0.0) and now != 0.0 and target_side != 0.0

    def _noise_step(self) -> list[float]:
        """Advance the four OU noises (hand x, y, z in m; relative speed) by one period."""
        if self._zi >= len(self._z):
            self._z = self._rng.standard_normal((NOISE_CHUNK, 4)).tolist()
            self._zi = 0
        z0, z1, z2, z3 = self._z[self._zi]
        self._zi += 1
        n = self._n
        a, b = self._ou_a, self._ou_b * self.params.noise_std
        n[0] = a * n[0] + b * z0
        n[1] = a * n[1] + b * z1
        n[2] = a * n[2] + b * z2
        n[3] = self._ouv_a * n[3] + self._ouv_b * self.params.speed_noise * z3
        return n

    # ----------------------------------------------------------------------------- one tick

    def update(self, t: float, obj: ObjectState) -> tuple[float, float, float, float, float, float]:
        """Advance one control period at time `t` (s) given the current object state.

        Returns the wrench ``(fx, fy, fz, tx, ty, tz)`` the hands apply to the object, world frame,
        force at the grip point (N) and torque (N m) about the grip point.
        """
        if not self._initialised:
            self.reset(obj)
        (
            v_pref,
            a_max,
            a_dec,
            j_max,
            delay,
            start_delay,
            K,
            D,
            Kr,
            Dr,
            f_max,
            t_max,
            sway_amp,
            bob_amp,
            omega_g,
            w,
            adm_decay,
            d_f,
            k_r,
        ) = self._p
        v_top, clearance, k_a, agree_tol = self._p2
        dt = self.dt
        route = self.route
        (px, py, pz, r00, r01, r02, r10, r11, r12, r20, r21, r22, vx, vy, vz, wx, wy, wz) = obj
        ox, oy, oz = self.offset
        rx = r00 * ox + r01 * oy + r02 * oz
        ry = r10 * ox + r11 * oy + r12 * oz
        rz = r20 * ox + r21 * oy + r22 * oz
        gx, gy, gz = px + rx, py + ry, pz + rz
        gvx = vx + wy * rz - wz * ry
        gvy = vy + wz * rx - wx * rz
        gvz = vz + wx * ry - wy * rx
        yaw = math.atan2(r10, r00)

        # delayed observation (ring buffer): object centre, its velocity, yaw, yaw rate, grip
        # velocity, felt force
        buf = self._buf
        buf[self._buf_i] = (px, py, vx, vy, yaw, wz, gvx, gvy, self.felt[0], self.felt[1])
        self._buf_i = (self._buf_i + 1) % len(buf)
        cx, cy, cvx, cvy, yaw_o, wz_o, gvx_o, gvy_o, ffx, ffy = buf[self._buf_i]

        # observed progress, compensated for the delay (an internal forward model)
        sep = self._steer_sep
        if sep > 0.0:
            # a person steering from behind judges progress by the end it steers: the partner's
            # grip's place on the route, less the grip separation (the centre cuts the turns)
            front_x, front_y = cx + math.cos(yaw_o) * (ox + sep), cy + math.sin(yaw_o) * (ox + sep)
            s_front, self.s_hint = route.project(front_x, front_y, self.s_hint)
            # the partner's grip passes the goal before the centre reaches it: measure it on past
            # the route's end (the projection stops there, and the team then stopped short of the
            # goal)
            if s_front >= route.length - route.ds:
                s_front += route.beyond_end(front_x, front_y)
            s_obs = s_front - 0.5 * sep if s_front > 0.5 * sep else 0.0
        else:
            s_obs, self.s_hint = route.project(cx, cy, self.s_hint)
        tx_o, ty_o = route.tangent_at(s_obs)
        v_obj = cvx * tx_o + cvy * ty_o
        s_pred = s_obs + v_obj * delay
        length = route.length
        if s_pred > length:
            s_pred = length
        s_ref = self.s if self.is_leader else s_pred
        noise = self._noise_step()
        length_left = length - s_obs

        # the partner's motion agrees with the leader's path: the object moves forward and stays
        # within agree_tolerance of it (lateral offset e of the observed centre from the route)
        rx_o, ry_o = route.point_at(s_obs)
        e_lat = (cy - ry_o) * tx_o - (cx - rx_o) * ty_o
        leader = self.is_leader
        agree = leader and v_obj > WALKING_SPEED and -agree_tol < e_lat < agree_tol
        if leader:
            # tempo: take over the partner's faster pace while it agrees, drift back otherwise
            tempo = v_obj - v_pref if agree and v_obj > v_pref else 0.0
            self.v_adapt += k_a * dt * (tempo - self.v_adapt)
        # nobody starts before the go (t = 0): before it the persons stand holding the object (the
        # simulator's settle, a recording's rest padding), and the hold's settling is no partner's
        # go
        if not self.started and t >= 0.0 and (t >= start_delay or (agree and k_a > 0.0)):
            self.started = (
                True  # the start delay is over, or the partner's agreeing motion is the go
            )

        # stalls (leader): no observed progress for STALL_TIME -> back the intent off, re-steer
        backing = False
        if leader and self.started:
            if t < self._backoff_until:
                backing = True
            elif (
                s_obs > self._mark[1] + STALL_PROGRESS
                or self._mark[0] == math.inf
                or s_obs < self._mark[1] - STALL_PROGRESS
            ):
                self._mark = (t, s_obs)
            elif t - self._mark[0] > STALL_TIME and length_left > BACKOFF_DISTANCE:
                backing = True
                self._backoff_to = s_obs - BACKOFF_DISTANCE
                self._backoff_until = t + BACKOFF_DISTANCE / BACKOFF_SPEED + 0.5
                self._mark = (math.inf, s_obs)  # restart the stall clock after the back-off

        # intent speed: preferred, turn cap, leash; goal stop; acceleration and jerk limits
        v = self.v
        if not self.started or backing:
            v_target = 0.0
        else:
            v_target = v_pref * (1.0 + noise[3]) + self.v_adapt
            if v_target > v_top:
                v_target = v_top
            u = s_ref / route.ds
            cap = self.v_cap[0 if u <= 0 else route.n - 1 if u >= route.n - 1 else int(u)]
            if cap < v_target:
                v_target = cap
            leash = (v_obj if v_obj > 0 else 0.0) + (self.leash - (s_ref - s_pred)) / LEASH_TIME
            if leash < v_target:
                v_target = leash if leash > 0 else 0.0
        a_cmd = SPEED_GAIN * (v_target - v)
        # stop at the goal: once the deceleration needed to stop at the route end, v^2 / (2 r),
        # reaches GOAL_DECEL_FRACTION * max_decel, brake with exactly that deceleration
        remaining = length - s_ref
        a_stop = v * v / (2.0 * remaining) if remaining > 1e-6 else math.inf
        if a_stop >= GOAL_DECEL_FRACTION * a_dec and -a_stop < a_cmd:
            a_cmd = -a_stop
        a_cmd = a_max if a_cmd > a_max else -a_dec if a_cmd < -a_dec else a_cmd
        da = a_cmd - self.a
        dj = j_max * dt
        a = self.a + (dj if da > dj else -dj if da < -dj else da)
        v += a * dt
        if v <= 0.0:
            v = 0.0
            if a < 0.0:
                a = 0.0
        sidestep = backing and sep > 0.0 and self._wall_push == 0.0
        if sidestep:
            v, a = 0.0, 0.0  # sidestep (below): the intent holds where it is
        elif backing:
            v, a = 0.0, 0.0
            s_new = self.s - BACKOFF_SPEED * dt
            self.s = s_new if s_new > self._backoff_to else self._backoff_to
        elif self.is_leader:
            s_new = self.s + v * dt
            if agree and s_pred > s_new:
                s_new += (
                    k_a * dt * (s_pred - s_new)
                )  # keep up with a partner that leads along the path
            s_max = s_pred + 2.0 * self.leash
            if s_max < self.s:
                s_max = self.s
            if s_new > s_max:
                s_new = s_max
            if s_new >= length:
                s_new, v, a = length, 0.0, 0.0
            self.s = s_new
        else:
            self.s = s_pred
        self.v, self.a = v, a

        # intended grip point on the route and its velocity
        qx, qy, qtx, qty, psi_r, kpsi = route.lookup(self.s)
        c, s_ = math.cos(psi_r), math.sin(psi_r)
        grx = qx + c * ox - s_ * oy
        gry = qy + s_ * ox + c * oy
        vrx = v * (qtx + kpsi * (-s_ * ox - c * oy))
        vry = v * (qty + kpsi * (c * ox - s_ * oy))

        # gait: stride phase, lateral sway (stride frequency) and vertical bob (step frequency)
        walk = v / v_pref
        if walk > 1.0:
            walk = 1.0
        if v > WALKING_SPEED:
            self.phase += omega_g * dt
        sin_p, cos_p = math.sin(self.phase), math.cos(self.phase)
        sway = sway_amp * walk * sin_p
        dsway = sway_amp * walk * omega_g * cos_p
        bob = bob_amp * walk * 2.0 * sin_p * cos_p
        dbob = bob_amp * walk * 2.0 * omega_g * (cos_p * cos_p - sin_p * sin_p)

        if self.is_leader:
            hx, hy = grx, gry
            hvx, hvy = vrx, vry
            psi_h = psi_r
            omega_h = v * kpsi
            if sep > 0.0:
                # pure pursuit from behind: the object's axis aims at the route point
                # steer_lead beyond where the partner's grip should be, the own grip on that
                # line one grip separation + lead behind it
                lead_steer = self._steer_lead
                reach_ahead = 0.5 * sep + lead_steer
                ax, ay = route.point_at(self.s + reach_ahead)
                dx, dy = ax - gx, ay - gy
                dn = math.hypot(dx, dy) or 1.0
                ux, uy = dx / dn, dy / dn
                hx, hy = ax - ux * (sep + lead_steer), ay - uy * (sep + lead_steer)
                psi_h = math.atan2(uy, ux)
                # placing: once the aim point is past the route's end no turn is left to steer
                # the partner round, and the person carries its own end onto its place at the
                # goal like a plain leader, fully so when its intent reaches the goal (pure
                # pursuit only turns the object about the person's grip: a front that reached the
                # end wall off the mark stayed off it)
                place = (self.s + reach_ahead - length) / reach_ahead
                if place > 0.0:
                    if place > 1.0:
                        place = 1.0
                    hx += place * (grx - hx)
                    hy += place * (gry - hy)
                    psi_h += place * wrap_angle(psi_r - psi_h)
                if sidestep:
                    # sidestep: drop the forward part of the push along the object's axis
                    ex, ey = math.cos(yaw), math.sin(yaw)
                    axial = (hx - gx) * ex + (hy - gy) * ey
                    if axial > 0.0:
                        hx -= axial * ex
                        hy -= axial * ey
        else:
            # exact step of M_f dv/dt = F - D_f v for constant F over dt (stable for any M_f/D_f)
            self.vax = ffx / d_f + (self.vax - ffx / d_f) * adm_decay
            self.vay = ffy / d_f + (self.vay - ffy / d_f) * adm_decay
            hvx = self.vax + (1.0 - w) * gvx_o + w * (vrx + k_r * (grx - self.hx))
            hvy = self.vay + (1.0 - w) * gvy_o + w * (vry + k_r * (gry - self.hy))
            self.hx += hvx * dt
            self.hy += hvy * dt
            hx, hy = self.hx, self.hy
            psi_pred = yaw_o + wz_o * delay
            psi_h = psi_pred + w * wrap_angle(psi_r - psi_pred)
            omega_h = (1.0 - w) * wz_o + w * v * kpsi
        if self._walls:
            # keep the body clear of walls: the body centre the hand target implies, pushed out
            # of the nearest wall's clearance band along that wall's normal
            ch, sh = math.cos(psi_h), math.sin(psi_h)
            cg, sg = math.cos(yaw), math.sin(yaw)  # the object's pose now, at the own grip
            push, px_w, py_w = 0.0, 0.0, 0.0
            far = self._clear_far
            for i, (kx, ky, radius) in enumerate(self._clear_points):
                bx, by = hx + kx * ch - ky * sh, hy + kx * sh + ky * ch
                # the distance to the walls is 1-Lipschitz: a point that stays within `reach` of
                # where it last was more than CLEAR_SKIP_MARGIN beyond its clearance band is still
                # outside it (no push, as the search below would find), so the search is skipped
                fx0, fy0, reach = far[i]
                mx, my = bx - fx0, by - fy0
                skip = mx * mx + my * my < reach * reach
                # a hand target that puts the point across a wall from where it is now pulls it
                # back to the free side (a distance search alone pushes it on through the wall).
                # A skipped point is more than the band from every wall: it can be across one
                # only if it lies farther than the band from where it is now.
                ax_p, ay_p = gx + kx * cg - ky * sg, gy + kx * sg + ky * cg
                band = clearance + radius
                if not skip or (bx - ax_p) ** 2 + (by - ay_p) ** 2 > band * band:
                    crossed = self._crossing(ax_p, ay_p, bx, by)
                    if crossed is not None:
                        deficit = band + crossed[0]
                        if deficit > push:
                            push, px_w, py_w = deficit, crossed[1], crossed[2]
                        continue
                if skip:
                    continue
                best, nx_w, ny_w = math.inf, 0.0, 0.0
                for ax, ay, dx, dy, inv in self._walls:
                    u = ((bx - ax) * dx + (by - ay) * dy) * inv
                    u = 0.0 if u < 0.0 else 1.0 if u > 1.0 else u
                    ex, ey = bx - ax - u * dx, by - ay - u * dy
                    d2 = ex * ex + ey * ey
                    if d2 < best:
                        best, nx_w, ny_w = d2, ex, ey
                d = math.sqrt(best)
                reach = d - radius - clearance - CLEAR_SKIP_MARGIN
                far[i] = (bx, by, reach if reach > 0.0 else 0.0)
                deficit = clearance - (d - radius)
                if deficit > push and d > 1e-9:
                    push, px_w, py_w = deficit, nx_w / d, ny_w / d
            # the own half's long sides, pushed off the nearest wall corner within the band
            for kx, ky, length_k, inv_s, reach_s in self._clear_sides:
                sx, sy = hx + kx * ch - ky * sh, hy + kx * sh + ky * ch
                ux_s, uy_s = length_k * ch, length_k * sh  # side vector, own end face -> centre
                for qx_c, qy_c in self._wall_corners:
                    wx_c, wy_c = sx - qx_c, sy - qy_c
                    if abs(wx_c) > reach_s or abs(wy_c) > reach_s:
                        continue
                    u = -(wx_c * ux_s + wy_c * uy_s) * inv_s
                    u = 0.0 if u < 0.0 else 1.0 if u > 1.0 else u
                    ex, ey = wx_c + u * ux_s, wy_c + u * uy_s  # corner -> closest side point
                    d = math.sqrt(ex * ex + ey * ey)
                    if 0.0 < u < 1.0 and self._swept_over(
                        gx + kx * cg - ky * sg,
                        gy + kx * sg + ky * cg,
                        length_k * cg,
                        length_k * sg,
                        inv_s,
                        qx_c,
                        qy_c,
                        ux_s * wy_c - uy_s * wx_c,
                    ):
                        # the hand target swings the side across the corner: back over it
                        if clearance + d > push and d > 1e-9:
                            push, px_w, py_w = clearance + d, -ex / d, -ey / d
                        continue
                    deficit = clearance - d
                    if deficit > push and d > 1e-9:
                        push, px_w, py_w = deficit, ex / d, ey / d
            self._wall_push = push
            hx += push * px_w
            hy += push * py_w
        hx += -s_ * sway + noise[0]  # sway along the route's lateral direction (-sin psi, cos psi)
        hy += c * sway + noise[1]
        hvx += -s_ * dsway
        hvy += c * dsway
        hz = self.obj.grip_height + bob + noise[2]

        # arm impedance on the current grip state (intrinsic, no delay), saturated
        fx = K * (hx - gx) + D * (hvx - gvx)
        fy = K * (hy - gy) + D * (hvy - gvy)
        fh = math.hypot(fx, fy)
        if fh > f_max:
            scale = f_max / fh
            fx *= scale
            fy *= scale
        fz = K * (hz - gz) + D * (dbob - gvz)
        fz = (f_max if fz > f_max else -f_max if fz < -f_max else fz) + self.weight
        # z_obj x e_z = (r12, -r02, 0): the tilt that levels the object
        tx = Kr * r12 - Dr * wx
        ty = -Kr * r02 - Dr * wy
        tz = Kr * wrap_angle(psi_h - yaw) + Dr * (omega_h - wz)
        tn = math.sqrt(tx * tx + ty * ty + tz * tz)
        if tn > t_max:
            scale = t_max / tn
            tx *= scale
            ty *= scale
            tz *= scale
        self.felt = (-fx, -fy)
        self.lever = (rx, ry, rz)
        self.wrench = (fx, fy, fz, tx, ty, tz)
        return self.wrench
