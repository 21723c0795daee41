r"""The suction grasp: a compliant 6-D attachment between the robot's cup and the object, which
breaks when its load exceeds what the vacuum holds ("grasp loss").

**Attachment.** At `SuctionGrasp.attach` the cup frame ``C`` (= the ``ee`` frame: origin on the
cup face, z out of the cup into the object) is fixed to the object: the anchor
:math:`T_{obj,A} = T_{obj,C}` at that instant. Every physics step (between ``mj_step1`` and
``mj_step2``, so poses and velocities are current) the spring-damper wrench on the object, in
``C`` coordinates at the cup origin, is

.. math:: f = -K_t\,\delta p - D_t\,\delta\dot p, \qquad
          \tau = -K_r\,\delta\theta - D_r\,\delta\omega,

with :math:`\delta p = R_C^\top (p_A - p_C)`, :math:`\delta\theta = \log(R_C^\top R_A)^\vee`, and
their rates :math:`\delta\dot p`, :math:`\delta\omega` (the anchor's velocity relative to the cup,
in ``C``). :math:`K_t = \mathrm{diag}(k_s, k_s, k_n)`, :math:`K_r = \mathrm{diag}(k_b, k_b, k_t)`
(shear, normal, bending, twist) and likewise the damping. The wrench acts on the object at the cup
origin and, equal and opposite, on the robot's ``ee_link`` body at the same point
(``xfrc_applied`` on both, world frame, moved to each body's centre of mass), so the F/T sensor
reads exactly what the object transmits (`proact.sim.ft_sensor`).

**Holding limit.** A suction array holds by the vacuum force :math:`F_v = \Delta p\,A`. For a
square array of four cups at :math:`(\pm a, \pm a)` in the cup plane, with tension
:math:`t = \max(0, -f_z)` (the object pulled away from the cup), shear :math:`s = \lVert(f_x,
f_y)\rVert`, bending moment :math:`m_b = \lVert(\tau_x, \tau_y)\rVert` and twist :math:`m_t =
|\tau_z|`, the most loaded cup of the row in tension carries :math:`(t + m_b/a)/4` of pull and
each cup :math:`(s + m_t/(\sqrt2 a))/4` of shear, which friction holds up to :math:`\mu` times its
contact force :math:`(F_v + f_z)/4`. The utilisation

.. math:: \rho = \max\Big(\frac{t + m_b/a}{F_v},\;
          \frac{s + m_t/(\sqrt 2 a)}{\mu\,\max(F_v + f_z, 0)}\Big)

is logged as the grasp load; the grasp breaks when :math:`\rho > 1` for ``break_time`` (a seal does
not let go within a millisecond). After a break no wrench is transmitted.

**Parameters** (``GraspParams``; OnRobot VG10, four Ø40 mm cups at arms spread to a 0.2 m square):

- :math:`F_v` = 294 N: twice the weight of the VG10's rated 15 kg payload (vacuum gripper ratings
  carry a safety factor of about 2 against pull-off); the theoretical holding force of four Ø40 mm
  cups at the VG10's 80 % vacuum is 80 kPa x 5.0e-3 m² = 402 N, from which leakage and cup
  deformation take the rest. Assumption, not a measurement.
- :math:`\mu` = 0.5 (silicone on polypropylene), :math:`a` = 0.10 m: assumptions.
- Stiffness of a bellows silicone cup ~5 N/mm axially and half that in shear (assumption), four in
  parallel: :math:`k_n` = 2e4 N/m, :math:`k_s` = 1e4 N/m; :math:`k_b = \sum k_{n,i} y_i^2` =
  200 N·m/rad, :math:`k_t = \sum k_{s,i} r_i^2` = 200 N·m/rad. Damping ratios ~0.15 against the
  container (silicone is lightly damped): 80 / 50 N·s/m, 2 / 2 N·m·s/rad.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import mujoco
import numpy as np

from proact.errors import InputError

__all__ = ["GraspParams", "SuctionGrasp", "grasp_utilisation"]

_SQRT2 = math.sqrt(2.0)


@dataclass(frozen=True)
class GraspParams:
    """Suction-grasp compliance and holding limit (SI; see the module docstring for the sources)."""

    stiffness_normal: float = 2.0e4  # N/m, along the cup axis
    stiffness_shear: float = 1.0e4  # N/m, in the cup plane
    stiffness_bend: float = 200.0  # N m/rad, about axes in the cup plane
    stiffness_twist: float = 200.0  # N m/rad, about the cup axis
    damping_normal: float = 80.0  # N s/m
    damping_shear: float = 50.0  # N s/m
    damping_bend: float = 2.0  # N m s/rad
    damping_twist: float = 2.0  # N m s/rad
    vacuum_force: float = 294.3  # N, F_v
    friction: float = 0.5  # mu
    cup_half_spacing: float = 0.10  # m, a
    break_time: float = 0.01  # s the load must exceed the limit

    def __post_init__(self) -> None:
        for name, value in asdict(self).items():
            if (
                isinstance(value, bool)
                or not isinstance(value, (int, float))
                or not math.isfinite(value)
            ):
                raise InputError(f"GraspParams.{name}: expected a finite number, got {value!r}")
            if name.startswith("damping") or name == "break_time":
                if value < 0:
                    raise InputError(f"GraspParams.{name}: must be >= 0, got {value!r}")
            elif value <= 0:
                raise InputError(f"GraspParams.{name}: must be > 0, got {value!r}")

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def grasp_utilisation(wrench_obj_cup: tuple[float, ...] | np.ndarray, params: GraspParams) -> float:
    r"""The holding utilisation :math:`\rho` of the wrench the cup applies to the object,
    ``(f, tau)`` in cup coordinates at the cup origin (N, N m); :math:`\rho > 1` does not hold."""
    fx, fy, fz, tx, ty, tz = (float(v) for v in wrench_obj_cup)
    p = params
    a = p.cup_half_spacing
    tension = -fz if fz < 0.0 else 0.0
    pull = (tension + math.hypot(tx, ty) / a) / p.vacuum_force
    contact = p.vacuum_force + fz
    shear_load = math.hypot(fx, fy) + abs(tz) / (math.sqrt(2.0) * a)
    if contact <= 0.0:
        slip = math.inf if shear_load > 0.0 else 0.0
    else:
        slip = shear_load / (p.friction * contact)
    return pull if pull > slip else slip


class SuctionGrasp:
    """The grasp between the robot body ``ee_body`` and the free body ``obj_body`` of `model`.

    Call `attach` once the bodies are placed, then `apply` every physics step between
    ``mj_step1`` and ``mj_step2``. ``wrench_ee`` after `apply` is the wrench the object exerts on
    the cup, ``(f, tau)`` in ``ee`` coordinates at the ``ee`` origin (N, N m): what an ideal F/T
    sensor at the cup reads.

    `apply` adds to ``xfrc_applied`` of both bodies on top of ``base_xfrc_obj`` (the object's
    other applied wrench, e.g. the persons', world frame at the COM), which the caller sets.
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        data: mujoco.MjData,
        ee_body: int,
        obj_body: int,
        params: GraspParams | None = None,
    ) -> None:
        self.model, self.data = model, data
        self.ee_body, self.obj_body = int(ee_body), int(obj_body)
        jnt = int(model.body_jntadr[self.obj_body])
        if jnt < 0 or model.jnt_type[jnt] != mujoco.mjtJoint.mjJNT_FREE:
            raise ValueError(f"grasp: body {obj_body} must be a free body (the carried object)")
        self._obj_dof = int(model.jnt_dofadr[jnt])
        self.params = params or GraspParams()
        p = self.params
        self._k = (
            p.stiffness_shear,
            p.stiffness_shear,
            p.stiffness_normal,
            p.stiffness_bend,
            p.stiffness_bend,
            p.stiffness_twist,
        )
        self._c = (
            p.damping_shear,
            p.damping_shear,
            p.damping_normal,
            p.damping_bend,
            p.damping_bend,
            p.damping_twist,
        )
        self._a, self._fv, self._mu = p.cup_half_spacing, p.vacuum_force, p.friction
        # views into data, made once (indexing MjData arrays per step costs more than the math)
        self._xpos_o, self._xmat_o = data.xpos[self.obj_body], data.xmat[self.obj_body]
        self._xpos_e, self._xmat_e = data.xpos[self.ee_body], data.xmat[self.ee_body]
        self._xquat_o, self._xquat_e = data.xquat[self.obj_body], data.xquat[self.ee_body]
        self._xipos_e = data.xipos[self.ee_body]
        self._qvel_o = data.qvel[self._obj_dof : self._obj_dof + 6]
        self._cvel_e = data.cvel[
            self.ee_body
        ]  # (ω, v) world-oriented at the subtree COM of the root
        self._root_com = data.subtree_com[int(model.body_rootid[self.ee_body])]
        self._xfrc_o, self._xfrc_e = (
            data.xfrc_applied[self.obj_body],
            data.xfrc_applied[self.ee_body],
        )
        self.attached = False
        self.broken_at: float | None = None
        self.break_mode = ""
        self._over_since: float | None = None
        self.base_xfrc_obj = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        self.wrench_ee = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        self.wrench_obj_cup = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        self.utilisation = 0.0
        self._anchor_p: tuple[float, ...] = (0.0, 0.0, 0.0)
        self._anchor_q: tuple[float, ...] = (1.0, 0.0, 0.0, 0.0)

    def attach(self) -> None:
        """Fix the anchor on the object where the cup is now (needs current ``xpos``/``xmat``)."""
        d = self.data
        Ro = d.xmat[self.obj_body].reshape(3, 3)
        p_anchor = Ro.T @ (d.xpos[self.ee_body] - d.xpos[self.obj_body])
        self._anchor_p = tuple(p_anchor.tolist())
        q_inv = np.zeros(4)
        mujoco.mju_negQuat(q_inv, d.xquat[self.obj_body])
        q_anchor = np.zeros(4)
        mujoco.mju_mulQuat(q_anchor, q_inv, d.xquat[self.ee_body])
        self._anchor_q = tuple(q_anchor.tolist())
        self.attached = True
        self.broken_at = None
        self.break_mode = ""
        self._over_since = None
        self.wrench_ee = self.wrench_obj_cup = (0.0,) * 6
        self.utilisation = 0.0

    def release(self, t: float, mode: str) -> None:
        """Let go (grasp loss): nothing is transmitted from now on."""
        self.attached = False
        self.broken_at = float(t)
        self.break_mode = mode
        self.wrench_ee = self.wrench_obj_cup = (0.0,) * 6
        self._xfrc_e[:] = 0.0
        self._xfrc_o[:] = self.base_xfrc_obj

    def apply(self, t: float) -> bool:
        """Compute the grasp wrench from the current state and apply it; return True if the
        grasp broke at this step (see the module docstring)."""
        if not self.attached:
            self._xfrc_o[:] = self.base_xfrc_obj
            return False
        po0, po1, po2 = self._xpos_o.tolist()
        o00, o01, o02, o10, o11, o12, o20, o21, o22 = self._xmat_o.tolist()
        pe0, pe1, pe2 = self._xpos_e.tolist()
        e00, e01, e02, e10, e11, e12, e20, e21, e22 = self._xmat_e.tolist()
        ax, ay, az = self._anchor_p
        # anchor position (world) and the lever from the object COM
        rx = o00 * ax + o01 * ay + o02 * az
        ry = o10 * ax + o11 * ay + o12 * az
        rz = o20 * ax + o21 * ay + o22 * az
        dx, dy, dz = po0 + rx - pe0, po1 + ry - pe1, po2 + rz - pe2
        # δp = R_C^T (p_A - p_C)
        dpx = e00 * dx + e10 * dy + e20 * dz
        dpy = e01 * dx + e11 * dy + e21 * dz
        dpz = e02 * dx + e12 * dy + e22 * dz
        # relative rotation q_rel = conj(q_C) q_O q_OA (MuJoCo quaternions, w first): 32 products
        # against 54 for the matrices
        ow, ox, oy, oz = self._xquat_o.tolist()
        bw, bx, by, bz = self._anchor_q
        aw = ow * bw - ox * bx - oy * by - oz * bz
        ax_ = ow * bx + ox * bw + oy * bz - oz * by
        ay_ = ow * by - ox * bz + oy * bw + oz * bx
        az_ = ow * bz + ox * by - oy * bx + oz * bw
        cw, cx, cy, cz = self._xquat_e.tolist()
        qw = cw * aw + cx * ax_ + cy * ay_ + cz * az_
        qx = cw * ax_ - cx * aw - cy * az_ + cz * ay_
        qy = cw * ay_ + cx * az_ - cy * aw - cz * ax_
        qz = cw * az_ - cx * ay_ + cy * ax_ - cz * aw
        if qw < 0.0:
            qw, qx, qy, qz = -qw, -qx, -qy, -qz
        # log map: rotation vector (exact, not only small-angle)
        sn = math.sqrt(qx * qx + qy * qy + qz * qz)
        if sn > 1e-12:
            scale = 2.0 * math.atan2(sn, qw) / sn
            thx, thy, thz = qx * scale, qy * scale, qz * scale
        else:
            thx, thy, thz = 2.0 * qx, 2.0 * qy, 2.0 * qz
        # velocities: object (free joint: COM linear world, angular body), cup (world at its origin)
        vo0, vo1, vo2, wb0, wb1, wb2 = self._qvel_o.tolist()
        wo0 = o00 * wb0 + o01 * wb1 + o02 * wb2
        wo1 = o10 * wb0 + o11 * wb1 + o12 * wb2
        wo2 = o20 * wb0 + o21 * wb1 + o22 * wb2
        # cup velocity at its origin from the com-based cvel: v_p = v_c + ω x (p - c)
        we0, we1, we2, vc0, vc1, vc2 = self._cvel_e.tolist()
        c0, c1, c2 = self._root_com.tolist()
        q0, q1, q2 = pe0 - c0, pe1 - c1, pe2 - c2
        ve0 = vc0 + we1 * q2 - we2 * q1
        ve1 = vc1 + we2 * q0 - we0 * q2
        ve2 = vc2 + we0 * q1 - we1 * q0
        # anchor velocity minus the velocity of the cup-fixed point at the anchor's position
        va0 = vo0 + wo1 * rz - wo2 * ry - (ve0 + we1 * dz - we2 * dy)
        va1 = vo1 + wo2 * rx - wo0 * rz - (ve1 + we2 * dx - we0 * dz)
        va2 = vo2 + wo0 * ry - wo1 * rx - (ve2 + we0 * dy - we1 * dx)
        dvx = e00 * va0 + e10 * va1 + e20 * va2
        dvy = e01 * va0 + e11 * va1 + e21 * va2
        dvz = e02 * va0 + e12 * va1 + e22 * va2
        dw0, dw1, dw2 = wo0 - we0, wo1 - we1, wo2 - we2
        dwx = e00 * dw0 + e10 * dw1 + e20 * dw2
        dwy = e01 * dw0 + e11 * dw1 + e21 * dw2
        dwz = e02 * dw0 + e12 * dw1 + e22 * dw2
        k, c = self._k, self._c
        fx = -k[0] * dpx - c[0] * dvx
        fy = -k[1] * dpy - c[1] * dvy
        fz = -k[2] * dpz - c[2] * dvz
        tx = -k[3] * thx - c[3] * dwx
        ty = -k[4] * thy - c[4] * dwy
        tz = -k[5] * thz - c[5] * dwz
        self.wrench_obj_cup = (fx, fy, fz, tx, ty, tz)
        self.wrench_ee = (-fx, -fy, -fz, -tx, -ty, -tz)
        # utilisation (grasp_utilisation, inlined: it runs at 1 kHz)
        a, fv = self._a, self._fv
        pull = ((-fz if fz < 0.0 else 0.0) + math.sqrt(tx * tx + ty * ty) / a) / fv
        contact = fv + fz
        shear = math.sqrt(fx * fx + fy * fy) + abs(tz) / (_SQRT2 * a)
        slip = shear / (self._mu * contact) if contact > 0.0 else (math.inf if shear > 0.0 else 0.0)
        rho = pull if pull > slip else slip
        self.utilisation = rho
        if rho > 1.0:
            if self._over_since is None:
                self._over_since = t
            if t - self._over_since >= self.params.break_time - 1e-12:
                self.release(t, self._mode())
                return True
        else:
            self._over_since = None
        # to the world frame
        Fx = e00 * fx + e01 * fy + e02 * fz
        Fy = e10 * fx + e11 * fy + e12 * fz
        Fz = e20 * fx + e21 * fy + e22 * fz
        Tx = e00 * tx + e01 * ty + e02 * tz
        Ty = e10 * tx + e11 * ty + e12 * tz
        Tz = e20 * tx + e21 * ty + e22 * tz
        # object: force at the cup origin -> torque about the object COM (lever p_C - p_O)
        lx, ly, lz = pe0 - po0, pe1 - po1, pe2 - po2
        b = self.base_xfrc_obj
        self._xfrc_o[:] = (
            b[0] + Fx,
            b[1] + Fy,
            b[2] + Fz,
            b[3] + Tx + ly * Fz - lz * Fy,
            b[4] + Ty + lz * Fx - lx * Fz,
            b[5] + Tz + lx * Fy - ly * Fx,
        )
        # robot: the reaction at the cup origin, moved to the ee body's COM (xipos)
        ci0, ci1, ci2 = self._xipos_e.tolist()
        mx, my, mz = pe0 - ci0, pe1 - ci1, pe2 - ci2
        self._xfrc_e[:] = (
            -Fx,
            -Fy,
            -Fz,
            -Tx - (my * Fz - mz * Fy),
            -Ty - (mz * Fx - mx * Fz),
            -Tz - (mx * Fy - my * Fx),
        )
        return False

    def _mode(self) -> str:
        fx, fy, fz, tx, ty, tz = self.wrench_obj_cup
        p = self.params
        a = p.cup_half_spacing
        pull = ((-fz if fz < 0 else 0.0) + math.hypot(tx, ty) / a) / p.vacuum_force
        what = "pull-off/peel" if pull > 1.0 else "slip"
        return (
            f"{what}: utilisation {self.utilisation:.2f}, tension {max(0.0, -fz):.1f} N, shear "
            f"{math.hypot(fx, fy):.1f} N, bending {math.hypot(tx, ty):.2f} N m, "
            f"twist {abs(tz):.2f} N m"
        )
