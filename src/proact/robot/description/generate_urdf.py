r"""Generate ``mmo700_ur10e.urdf`` (Neobotix MMO-700: MPO-700 base + UR10e + OnRobot VG10).

The URDF is written from the parameters below so every number has one place and one source.
Regenerate after a change, and check that the packaged file is current::

    python -m proact.robot.description.generate_urdf          # rewrite the file
    python -m proact.robot.description.generate_urdf --check  # exit 1 if it is stale

Kinematic tree (names are stable: the simulator and the controller address them)::

    world
     └ base_x_joint (prismatic, world x)  → base_x_link
        └ base_y_joint (prismatic, world y)  → base_y_link
           └ base_yaw_joint (revolute, z)    → mobile_base_link   (PROACT frame `base`)
              ├ cabinet_joint (fixed)        → cabinet_link
              └ arm_mount_joint (fixed)      → base_link          (UR10e base_link)
                 └ base_link-base_link_inertia (fixed, Rz(pi)) → base_link_inertia
                    └ shoulder_pan_joint → shoulder_link → shoulder_lift_joint → upper_arm_link
                      → elbow_joint → forearm_link → wrist_1_joint → wrist_1_link
                      → wrist_2_joint → wrist_2_link → wrist_3_joint → wrist_3_link
                       ├ wrist_3_link-ft_frame (fixed) → ft_frame
                       └ wrist_3-flange (fixed) → flange → flange-tool0 (fixed) → tool0
                          └ tool0-vg10_joint (fixed) → vg10_link → ee_joint (fixed) → ee_link

UR10e arm. The joint origins follow the official ROS ``ur_description`` construction from the
standard DH table :math:`(a_i, d_i, \alpha_i)`: joint *i* sits at
:math:`T_x(a_{i-1})\,R_x(\alpha_{i-1})\,T_z(d_i)` in link *i-1* and rotates about its z axis, so
``base_link_inertia`` is DH frame 0 (UR's controller "base") and ``wrist_3_link`` = ``tool0`` is
DH frame 6:
:math:`T_{\text{base\_link}}^{\text{tool0}}(q) =
R_z(\pi)\prod_i R_z(q_i)T_z(d_i)T_x(a_i)R_x(\alpha_i)`.
Masses and centres of mass are UR's published dynamics values (given in DH frames; converted to
the link frames here, :math:`p_\text{link} = T_x(a_i)R_x(\alpha_i)\,p_\text{DH}`). UR publishes
no inertia tensors for the e-Series links, so each link's inertia is that of a solid cylinder
(``ur_description`` link radii/lengths) about its centre of mass, along the link's long axis.

Base. Three joints world → prismatic x → prismatic y → revolute yaw (wide limits, not
``continuous``: a continuous joint is nq = 2 in Pinocchio, and the yaw is then one number in
both Pinocchio and MuJoCo). Every moving link has non-zero mass and inertia so MuJoCo loads it.
"""

from __future__ import annotations

import argparse
import math
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

URDF_PATH = Path(__file__).with_name("mmo700_ur10e.urdf")

PI = math.pi

# --- UR10e -----------------------------------------------------------------------------------
# Standard DH parameters (a [m], d [m], alpha [rad]) per joint, from Universal Robots, "DH
# parameters for calculations of kinematics and dynamics" (UR10e column); identical to
# ur_description config/ur10e/default_kinematics.yaml.
UR10E_DH_A = (0.0, -0.6127, -0.57155, 0.0, 0.0, 0.0)
UR10E_DH_D = (0.1807, 0.0, 0.0, 0.17415, 0.11985, 0.11655)
UR10E_DH_ALPHA = (PI / 2, 0.0, 0.0, PI / 2, -PI / 2, 0.0)

ARM_JOINTS = (
    "shoulder_pan_joint",
    "shoulder_lift_joint",
    "elbow_joint",
    "wrist_1_joint",
    "wrist_2_joint",
    "wrist_3_joint",
)
ARM_LINKS = (
    "shoulder_link",
    "upper_arm_link",
    "forearm_link",
    "wrist_1_link",
    "wrist_2_link",
    "wrist_3_link",
)
# Position limits [rad]: +-2 pi, the elbow +-pi (ur_description config/ur10e/joint_limits.yaml:
# the elbow cannot physically pass +-pi because the upper arm is in the way).
UR10E_Q_LIMIT = (2 * PI, 2 * PI, PI, 2 * PI, 2 * PI, 2 * PI)
# Velocity limits [rad/s]: base and shoulder 120 deg/s, elbow and wrists 180 deg/s (UR10e
# user manual, technical specifications; ur_description joint_limits.yaml).
UR10E_QDOT_LIMIT = tuple(math.radians(v) for v in (120.0, 120.0, 180.0, 180.0, 180.0, 180.0))
# Torque limits [N m] (UR10e user manual / "Max. joint torques" article, as in joint_limits.yaml).
UR10E_EFFORT_LIMIT = (330.0, 330.0, 150.0, 56.0, 56.0, 56.0)
# Link masses [kg] and centres of mass [m] in the DH frames (UR's published dynamics values).
UR10E_MASS = (7.369, 13.051, 3.989, 2.1, 1.98, 0.615)
UR10E_COM_DH = (
    (0.021, 0.0, 0.027),
    (0.38, 0.0, 0.158),
    (0.24, 0.0, 0.068),
    (0.0, 0.007, 0.018),
    (0.0, 0.007, 0.018),
    (0.0, 0.0, -0.026),
)
# Cylinder approximations (radius, length) [m] of each link (ur_description
# physical_parameters.yaml `links`), and the long axis of each cylinder in the URDF link frame.
UR10E_LINK_CYLINDER = (
    (0.075, 0.178),
    (0.075, 0.6127),
    (0.075, 0.57155),
    (0.075, 0.12),
    (0.075, 0.12),
    (0.045, 0.05),
)
UR10E_LINK_AXIS = ("z", "x", "x", "z", "z", "z")
# The upper arm and forearm tubes run parallel to the DH x axis but offset along the joint axis
# (ur_description: shoulder_offset 0.176 m, elbow_offset 0.0393 m, measured from UR's model).
UR10E_TUBE_OFFSET = (0.0, 0.176, 0.0393, 0.0, 0.0, 0.0)
UR10E_BASE_MASS = 4.0  # ur_description base_mass (base_link_inertia), cylinder r 0.075, l 0.038
UR10E_BASE_CYLINDER = (0.075, 0.038)

# --- Neobotix MPO-700 base + MMO-700 cabinet ---------------------------------------------------
# Footprint: 0.99 m x 0.65 m (Neobotix MPO-700 product data as quoted in the project brief; not
# re-verified here). Neobotix's own nav2 configuration uses a padded 0.90 m x 0.80 m rectangle
# that covers the swivelling drive modules. The body is modelled as one box on the floor.
BASE_LENGTH = 0.99
BASE_WIDTH = 0.65
BASE_CLEARANCE = 0.05  # underside of the body box [m]
BASE_TOP = 0.38  # top of the body [m]: Neobotix ROS description, collision box 0.02..0.38 m
BASE_MASS = 140.0  # [kg], Neobotix neo_mpo_700-2 description (base_footprint inertial)
# The MMO-700 carries the UR arm on an electronics cabinet. Neobotix neo_mpo_700-2
# (mpo_700.urdf.xacro): cabinet_link at (0.025, 0, 0.35) in base_link, UR base at
# (0.133, 0, 0.416) rpy (0, 0, -pi/2) in cabinet_link, i.e. (0.158, 0, 0.766) in the base frame.
ARM_MOUNT_XYZ = (0.158, 0.0, 0.766)
ARM_MOUNT_YAW = -PI / 2
CABINET_X = 0.025
CABINET_SIZE = (0.50, 0.45, ARM_MOUNT_XYZ[2] - BASE_TOP)  # length, width assumed; height fits
CABINET_MASS = 20.0  # [kg] assumption (not published)
# Tiny bodies between the planar base joints: MuJoCo rejects massless moving bodies.
PLANAR_LINK_MASS = 0.1
PLANAR_LINK_INERTIA = 1e-4
# Position limits of the planar base joints: "unbounded" in practice, finite for the parsers.
BASE_XY_LIMIT = 1.0e3  # [m]
BASE_YAW_LIMIT = 1.0e3  # [rad], about 160 turns
# Velocity limits: the paper's base limits (0.8 m/s translation, 1.5 rad/s rotation, §V).
BASE_XY_VELOCITY = 0.8
BASE_YAW_VELOCITY = 1.5
BASE_EFFORT = 1000.0

# --- OnRobot VG10 suction gripper ----------------------------------------------------------------
# Body 0.146 m x 0.146 m (arms folded) x 0.105 m along tool0 z, 1.62 kg (OnRobot VG10 datasheet
# values as recalled; not re-verified here), plus a suction cup with fitting of 0.020 m
# (assumption). The ee frame is the cup's contact face: tool0 translated along z, no rotation.
VG10_SIZE = (0.146, 0.146, 0.105)
VG10_MASS = 1.62
SUCTION_CUP_LENGTH = 0.020
SUCTION_CUP_RADIUS = 0.020
TOOL0_TO_EE = VG10_SIZE[2] + SUCTION_CUP_LENGTH  # 0.125 m


@dataclass(frozen=True)
class Inertial:
    """Mass [kg], centre of mass [m] and principal inertia [kg m^2] in a frame rotated by rpy."""

    mass: float
    xyz: tuple[float, float, float]
    rpy: tuple[float, float, float]
    diag: tuple[float, float, float]


def _num(x: float) -> str:
    """Format a number exactly (shortest round-trip repr, so pi/2 stays pi/2 to the last bit);
    rounding noise such as cos(pi/2) * d prints as 0."""
    if abs(x) < 1e-12:
        return "0"
    if x == int(x) and abs(x) < 1e15:
        return str(int(x))
    return repr(float(x))


def _vec(v: tuple[float, ...] | list[float] | np.ndarray) -> str:
    return " ".join(_num(float(x)) for x in v)


def _rx(alpha: float) -> np.ndarray:
    c, s = math.cos(alpha), math.sin(alpha)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def cylinder_inertia(mass: float, radius: float, length: float) -> tuple[float, float, float]:
    """Principal inertia (transverse, transverse, axial) [kg m^2] of a solid cylinder along z."""
    transverse = mass * (3.0 * radius**2 + length**2) / 12.0
    return (transverse, transverse, 0.5 * mass * radius**2)


def box_inertia(mass: float, size: tuple[float, float, float]) -> tuple[float, float, float]:
    """Principal inertia [kg m^2] of a solid box with edge lengths ``size`` (x, y, z) [m]."""
    x, y, z = size
    return (mass * (y**2 + z**2) / 12.0, mass * (x**2 + z**2) / 12.0, mass * (x**2 + y**2) / 12.0)


_AXIS_RPY = {"z": (0.0, 0.0, 0.0), "x": (0.0, PI / 2, 0.0)}  # rotates a cylinder's z onto x


def ur10e_joint_origins() -> list[tuple[tuple[float, float, float], tuple[float, float, float]]]:
    r"""(xyz, rpy) of each arm joint in its parent link:
    :math:`T_x(a_{i-1})R_x(\alpha_{i-1})T_z(d_i)`."""
    origins = []
    for i in range(6):
        a_prev = UR10E_DH_A[i - 1] if i > 0 else 0.0
        alpha_prev = UR10E_DH_ALPHA[i - 1] if i > 0 else 0.0
        d = UR10E_DH_D[i]
        xyz = (a_prev, -math.sin(alpha_prev) * d, math.cos(alpha_prev) * d)
        origins.append((xyz, (alpha_prev, 0.0, 0.0)))
    return origins


def ur10e_link_inertials() -> list[Inertial]:
    """UR's masses and DH-frame centres of mass in the URDF link frames, cylinder inertias."""
    inertials = []
    for i in range(6):
        com_link = np.array([UR10E_DH_A[i], 0.0, 0.0]) + _rx(UR10E_DH_ALPHA[i]) @ np.array(
            UR10E_COM_DH[i]
        )
        radius, length = UR10E_LINK_CYLINDER[i]
        inertials.append(
            Inertial(
                mass=UR10E_MASS[i],
                xyz=tuple(float(c) for c in com_link),  # type: ignore[arg-type]
                rpy=_AXIS_RPY[UR10E_LINK_AXIS[i]],
                diag=cylinder_inertia(UR10E_MASS[i], radius, length),
            )
        )
    return inertials


def _inertial_xml(inertial: Inertial) -> str:
    ixx, iyy, izz = inertial.diag
    return (
        "    <inertial>\n"
        f'      <origin xyz="{_vec(inertial.xyz)}" rpy="{_vec(inertial.rpy)}"/>\n'
        f'      <mass value="{_num(inertial.mass)}"/>\n'
        f'      <inertia ixx="{_num(ixx)}" ixy="0" ixz="0" iyy="{_num(iyy)}" iyz="0" '
        f'izz="{_num(izz)}"/>\n'
        "    </inertial>\n"
    )


def _shape_xml(
    name: str, geometry: str, xyz: tuple[float, ...], rpy: tuple[float, ...], rgba: str
) -> str:
    """The same primitive as visual (for viewers) and collision (for contact)."""
    origin = f'<origin xyz="{_vec(xyz)}" rpy="{_vec(rpy)}"/>'
    return (
        f'    <visual name="{name}">\n      {origin}\n      <geometry>{geometry}</geometry>\n'
        f'      <material name="{name}_material"><color rgba="{rgba}"/></material>\n    </visual>\n'
        f'    <collision name="{name}">\n      {origin}\n      <geometry>{geometry}</geometry>\n'
        "    </collision>\n"
    )


def _box(size: tuple[float, float, float]) -> str:
    return f'<box size="{_vec(size)}"/>'


def _cylinder(radius: float, length: float) -> str:
    return f'<cylinder radius="{_num(radius)}" length="{_num(length)}"/>'


def _link(name: str, inertial: Inertial | None = None, shapes: str = "") -> str:
    if inertial is None and not shapes:
        return f'  <link name="{name}"/>\n'
    body = (_inertial_xml(inertial) if inertial is not None else "") + shapes
    return f'  <link name="{name}">\n{body}  </link>\n'


def _joint(
    name: str,
    kind: str,
    parent: str,
    child: str,
    xyz: tuple[float, ...] = (0.0, 0.0, 0.0),
    rpy: tuple[float, ...] = (0.0, 0.0, 0.0),
    axis: tuple[float, float, float] | None = None,
    limit: tuple[float, float, float, float] | None = None,
) -> str:
    """A URDF joint; ``limit`` = (lower, upper, effort, velocity)."""
    lines = [
        f'  <joint name="{name}" type="{kind}">',
        f'    <parent link="{parent}"/>',
        f'    <child link="{child}"/>',
        f'    <origin xyz="{_vec(xyz)}" rpy="{_vec(rpy)}"/>',
    ]
    if axis is not None:
        lines.append(f'    <axis xyz="{_vec(axis)}"/>')
    if limit is not None:
        lo, hi, effort, velocity = limit
        lines.append(
            f'    <limit lower="{_num(lo)}" upper="{_num(hi)}" effort="{_num(effort)}" '
            f'velocity="{_num(velocity)}"/>'
        )
    lines.append("  </joint>\n")
    return "\n".join(lines)


_GREY = "0.6 0.6 0.6 1"
_DARK = "0.25 0.25 0.28 1"
_BLUE = "0.35 0.55 0.8 1"
_BLACK = "0.1 0.1 0.1 1"


def _base_part() -> str:
    planar = Inertial(
        PLANAR_LINK_MASS, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (PLANAR_LINK_INERTIA,) * 3
    )
    body_height = BASE_TOP - BASE_CLEARANCE
    body_size = (BASE_LENGTH, BASE_WIDTH, body_height)
    body_centre = (0.0, 0.0, BASE_CLEARANCE + body_height / 2)
    base_inertial = Inertial(
        BASE_MASS, body_centre, (0.0, 0.0, 0.0), box_inertia(BASE_MASS, body_size)
    )
    cabinet_centre = (0.0, 0.0, CABINET_SIZE[2] / 2)
    cabinet_inertial = Inertial(
        CABINET_MASS, cabinet_centre, (0.0, 0.0, 0.0), box_inertia(CABINET_MASS, CABINET_SIZE)
    )
    xy_limit = (-BASE_XY_LIMIT, BASE_XY_LIMIT, BASE_EFFORT, BASE_XY_VELOCITY)
    yaw_limit = (-BASE_YAW_LIMIT, BASE_YAW_LIMIT, BASE_EFFORT, BASE_YAW_VELOCITY)
    return "".join(
        [
            "  <!-- Omnidirectional base: planar joints in the world, then the MPO-700 body. -->\n",
            _link("world"),
            _joint(
                "base_x_joint",
                "prismatic",
                "world",
                "base_x_link",
                axis=(1.0, 0.0, 0.0),
                limit=xy_limit,
            ),
            _link("base_x_link", planar),
            _joint(
                "base_y_joint",
                "prismatic",
                "base_x_link",
                "base_y_link",
                axis=(0.0, 1.0, 0.0),
                limit=xy_limit,
            ),
            _link("base_y_link", planar),
            _joint(
                "base_yaw_joint",
                "revolute",
                "base_y_link",
                "mobile_base_link",
                axis=(0.0, 0.0, 1.0),
                limit=yaw_limit,
            ),
            _link(
                "mobile_base_link",
                base_inertial,
                _shape_xml("base_body", _box(body_size), body_centre, (0.0, 0.0, 0.0), _GREY),
            ),
            _joint(
                "cabinet_joint",
                "fixed",
                "mobile_base_link",
                "cabinet_link",
                xyz=(CABINET_X, 0.0, BASE_TOP),
            ),
            _link(
                "cabinet_link",
                cabinet_inertial,
                _shape_xml("cabinet", _box(CABINET_SIZE), cabinet_centre, (0.0, 0.0, 0.0), _DARK),
            ),
            _joint(
                "arm_mount_joint",
                "fixed",
                "mobile_base_link",
                "base_link",
                xyz=ARM_MOUNT_XYZ,
                rpy=(0.0, 0.0, ARM_MOUNT_YAW),
            ),
        ]
    )


def _arm_part() -> str:
    r_base, l_base = UR10E_BASE_CYLINDER
    base_inertial = Inertial(
        UR10E_BASE_MASS,
        (0.0, 0.0, l_base / 2),
        (0.0, 0.0, 0.0),
        cylinder_inertia(UR10E_BASE_MASS, r_base, l_base),
    )
    parts = [
        "  <!-- UR10e: the ur_description chain base_link -> tool0 from the DH table. -->\n",
        _link("base_link"),
        _joint(
            "base_link-base_link_inertia",
            "fixed",
            "base_link",
            "base_link_inertia",
            rpy=(0.0, 0.0, PI),
        ),
        _link(
            "base_link_inertia",
            base_inertial,
            _shape_xml(
                "ur_base", _cylinder(r_base, l_base), (0.0, 0.0, l_base / 2), (0.0, 0.0, 0.0), _GREY
            ),
        ),
    ]
    parent = "base_link_inertia"
    for i, ((xyz, rpy), inertial) in enumerate(
        zip(ur10e_joint_origins(), ur10e_link_inertials(), strict=True)
    ):
        link = ARM_LINKS[i]
        limit = (-UR10E_Q_LIMIT[i], UR10E_Q_LIMIT[i], UR10E_EFFORT_LIMIT[i], UR10E_QDOT_LIMIT[i])
        parts.append(
            _joint(
                ARM_JOINTS[i], "revolute", parent, link, xyz, rpy, axis=(0.0, 0.0, 1.0), limit=limit
            )
        )
        radius, length = UR10E_LINK_CYLINDER[i]
        if UR10E_LINK_AXIS[i] == "x":  # a tube from the joint to the next joint along DH x
            shape_xyz: tuple[float, ...] = (UR10E_DH_A[i] / 2, 0.0, UR10E_TUBE_OFFSET[i])
        else:  # a housing centred on the joint axis
            shape_xyz = (0.0, 0.0, 0.0)
        shape = _shape_xml(
            link.removesuffix("_link"),
            _cylinder(radius, length),
            shape_xyz,
            _AXIS_RPY[UR10E_LINK_AXIS[i]],
            _BLUE if i % 2 else _GREY,
        )
        parts.append(_link(link, inertial, shape))
        parent = link
    return "".join(parts)


def _tool_part() -> str:
    vg10_centre = (0.0, 0.0, VG10_SIZE[2] / 2)
    vg10_inertial = Inertial(
        VG10_MASS, vg10_centre, (0.0, 0.0, 0.0), box_inertia(VG10_MASS, VG10_SIZE)
    )
    cup_centre = (0.0, 0.0, VG10_SIZE[2] + SUCTION_CUP_LENGTH / 2)
    vg10_shapes = _shape_xml(
        "vg10_body", _box(VG10_SIZE), vg10_centre, (0.0, 0.0, 0.0), _DARK
    ) + _shape_xml(
        "suction_cup",
        _cylinder(SUCTION_CUP_RADIUS, SUCTION_CUP_LENGTH),
        cup_centre,
        (0.0, 0.0, 0.0),
        _BLACK,
    )
    return "".join(
        [
            "  <!-- ur_description tool frames; tool0 coincides with wrist_3_link "
            "(DH frame 6). -->\n",
            _joint(
                "wrist_3_link-ft_frame", "fixed", "wrist_3_link", "ft_frame", rpy=(PI, 0.0, 0.0)
            ),
            _link("ft_frame"),
            _joint(
                "wrist_3-flange", "fixed", "wrist_3_link", "flange", rpy=(0.0, -PI / 2, -PI / 2)
            ),
            _link("flange"),
            _joint("flange-tool0", "fixed", "flange", "tool0", rpy=(PI / 2, 0.0, PI / 2)),
            _link("tool0"),
            "  <!-- OnRobot VG10 on tool0; ee_link is the suction cup's contact face "
            "(z out of the cup). -->\n",
            _joint("tool0-vg10_joint", "fixed", "tool0", "vg10_link"),
            _link("vg10_link", vg10_inertial, vg10_shapes),
            _joint("ee_joint", "fixed", "vg10_link", "ee_link", xyz=(0.0, 0.0, TOOL0_TO_EE)),
            _link("ee_link"),
        ]
    )


def urdf_text() -> str:
    """The complete URDF document as text (deterministic)."""
    header = (
        '<?xml version="1.0"?>\n'
        "<!-- Generated by proact.robot.description.generate_urdf: "
        "edit the generator, not this file. -->\n"
        '<robot name="mmo700_ur10e">\n'
        "  <!-- MuJoCo import: keep every link as its own body "
        "(frames stay addressable by name); the\n"
        "       visual shapes equal the collision shapes, "
        "so MuJoCo drops them instead of doubling. -->\n"
        "  <mujoco>\n"
        '    <compiler discardvisual="true" fusestatic="false" strippath="false"/>\n'
        "  </mujoco>\n"
    )
    return header + _base_part() + _arm_part() + _tool_part() + "</robot>\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    parser.add_argument("--check", action="store_true", help="exit 1 if the packaged URDF is stale")
    parser.add_argument(
        "--output", type=Path, default=URDF_PATH, help=f"where to write (default {URDF_PATH})"
    )
    args = parser.parse_args(argv)
    text = urdf_text()
    if args.check:
        current = args.output.read_text(encoding="utf-8") if args.output.exists() else None
        if current != text:
            print(
                f"{args.output} is stale: run python -m proact.robot.description.generate_urdf",
                file=sys.stderr,
            )
            return 1
        return 0
    args.output.write_text(text, encoding="utf-8")
    print(f"wrote {args.output}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
