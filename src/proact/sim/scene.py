r"""The MuJoCo world for collaborative carrying: floor, walls, the carried object and its grip
sites.

Built with the `mujoco.MjSpec` API (`build_scene_spec`) so that a later module can attach a robot
to the same spec (``spec.attach``) before compiling; `Scene` wraps the compiled model and data and
finds everything by name, so it works on a spec with more in it.

- **Floor**: a plane at z = 0 (``floor``).
- **Walls**: every workspace segment ``[[x0, y0], [x1, y1]]`` becomes a thin static box
  (``wall_<i>``), ``WALL_THICKNESS`` thick and ``WALL_HEIGHT`` high, centred on the segment, so the
  box faces are ``WALL_THICKNESS/2`` in front of the geometric segment the controllers see.
- **Object**: a free body ``object`` with its frame at the COM (x along the long axis), the
  preset's mass and principal inertia, one box geom ``object_geom`` of the preset's size, and sites
  ``grip_A`` / ``grip_B`` at the grip offsets. Contacts: the object collides with walls and floor
  (contype/conaffinity bits below); static geoms never collide with each other.
- **Persons** are not bodies: each applies its wrench at its grip point. `Scene.apply_wrenches`
  sums them into ``xfrc_applied`` of the object body (a force and torque at the COM, world frame),
  held constant over the control period (zero-order hold over the physics steps). The persons'
  bodies are circles checked against the wall segments by geometry (`circle_wall_clearance`).

Physics: timestep 1 ms (the requirement is <= 1 ms), Euler integrator, default gravity.

Coordinates: MuJoCo quaternions are (w, x, y, z); everything leaving this module is (x, y, z, w)
(conventions.md). A free joint's ``qvel`` holds the COM linear velocity in world coordinates and
the angular velocity in body coordinates; `Scene.object_state` returns both in world coordinates.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING

import mujoco
import numpy as np
from numpy.typing import ArrayLike, NDArray
from shapely.geometry import Point
from shapely.geometry.base import BaseGeometry

from proact.geometry.polyline import closest_points_on_segments
from proact.sim.objects import ObjectPreset
from proact.sim.person import ObjectState

if TYPE_CHECKING:
    from proact.workspace import Workspace

__all__ = [
    "CONTACT_OBJECT",
    "CONTACT_STATIC",
    "FLOOR_NAME",
    "GRIP_SITE",
    "OBJECT_BODY",
    "OBJECT_GEOM",
    "PHYSICS_TIMESTEP",
    "WALL_HEIGHT",
    "WALL_PREFIX",
    "WALL_THICKNESS",
    "Scene",
    "build_scene_spec",
    "build_walls_spec",
    "circle_wall_clearance",
    "free_floor",
]

PHYSICS_TIMESTEP = 1e-3  # s
WALL_HEIGHT = 1.0  # m
WALL_THICKNESS = 0.02  # m
OBJECT_BODY = "object"
OBJECT_GEOM = "object_geom"
FLOOR_NAME = "floor"
WALL_PREFIX = "wall_"
GRIP_SITE = {"A": "grip_A", "B": "grip_B"}
# Collision bits: static geoms (floor, walls) are type CONTACT_STATIC and accept CONTACT_OBJECT;
# the object is the reverse, so object-static pairs collide (MuJoCo: type1 & affinity2 or
# type2 & affinity1) and a robot added later picks its own bits.
CONTACT_STATIC = 2
CONTACT_OBJECT = 1


def build_scene_spec(
    workspace: Workspace,
    obj: ObjectPreset,
    *,
    timestep: float = PHYSICS_TIMESTEP,
    wall_height: float = WALL_HEIGHT,
    wall_thickness: float = WALL_THICKNESS,
) -> mujoco.MjSpec:
    """The scene of `workspace` (its walls; object at its start pose; start/goal floor markers)."""
    start, goal = workspace.start, workspace.goal
    return build_walls_spec(
        workspace.walls,
        obj,
        start_xy_yaw=(start.x, start.y, start.yaw),
        timestep=timestep,
        wall_height=wall_height,
        wall_thickness=wall_thickness,
        markers=(("start_marker", start.x, start.y), ("goal_marker", goal.x, goal.y)),
        free_region=free_floor(workspace),
    )


def _wall_box_centre(
    x0: float, y0: float, x1: float, y1: float, thickness: float, free_region: BaseGeometry | None
) -> tuple[float, float]:
    """Centre of a wall box whose face lies on the segment, on the side that is not free floor."""
    mx, my = 0.5 * (x0 + x1), 0.5 * (y0 + y1)
    if free_region is None:
        return mx, my
    length = math.hypot(x1 - x0, y1 - y0)
    nx, ny = -(y1 - y0) / length, (x1 - x0) / length  # left normal
    probe = 0.5 * thickness
    left_free = free_region.covers(Point(mx + probe * nx, my + probe * ny))
    right_free = free_region.covers(Point(mx - probe * nx, my - probe * ny))
    if left_free == right_free:  # a free-standing wall (or outside the room): keep it centred
        return mx, my
    side = -1.0 if left_free else 1.0
    return mx + side * 0.5 * thickness * nx, my + side * 0.5 * thickness * ny


def free_floor(workspace: Workspace) -> BaseGeometry:
    """The free floor of a workspace: the room minus its obstacles (shapely)."""
    region = workspace.region()
    for obstacle in workspace.obstacle_polygons():
        region = region.difference(obstacle)
    return region


def build_walls_spec(
    walls: ArrayLike,
    obj: ObjectPreset,
    *,
    start_xy_yaw: Sequence[float] = (0.0, 0.0, 0.0),
    timestep: float = PHYSICS_TIMESTEP,
    wall_height: float = WALL_HEIGHT,
    wall_thickness: float = WALL_THICKNESS,
    markers: Sequence[tuple[str, float, float]] = (),
    free_region: BaseGeometry | None = None,
) -> mujoco.MjSpec:
    """The scene as an (uncompiled) `mujoco.MjSpec`.

    Args:
        walls: ``(N, 2, 2)`` wall segments (m), e.g. ``Workspace.walls``.
        obj: the carried object.
        start_xy_yaw: initial object pose on the floor plan (x, y in m, yaw in rad); the COM is at
            ``obj.com_height``.
        timestep: physics step (s), at most 1 ms.
        wall_height, wall_thickness: wall box dimensions (m).
        markers: ``(name, x, y)`` floor markers (visual sites only, e.g. start and goal).
        free_region: the free floor (shapely). When given, each wall box is set behind its segment,
            on the occupied side, so the segment is the wall's face: the controller's clearance to
            a segment is then the physical clearance. Without it the boxes are centred on the
            segments.
    """
    seg = np.asarray(walls, dtype=float).reshape(-1, 2, 2)
    if not np.all(np.isfinite(seg)):
        raise ValueError("walls: contains non-finite values")
    if not (0 < timestep <= 1e-3):
        raise ValueError(f"timestep: must be in (0, 1e-3] s, got {timestep!r}")
    if not (wall_height > 0 and wall_thickness > 0):
        raise ValueError(
            f"wall_height and wall_thickness must be > 0 m, got {wall_height!r}, {wall_thickness!r}"
        )
    spec = mujoco.MjSpec()
    spec.modelname = "proact_carry"
    spec.option.timestep = timestep
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_EULER
    world = spec.worldbody

    ext = np.abs(seg.reshape(-1, 2)).max() + 5.0 if seg.size else 10.0
    floor = world.add_geom()
    floor.name = FLOOR_NAME
    floor.type = mujoco.mjtGeom.mjGEOM_PLANE
    floor.size = [ext, ext, 0.1]
    floor.contype, floor.conaffinity = CONTACT_STATIC, CONTACT_OBJECT
    floor.rgba = [0.85, 0.85, 0.82, 1.0]

    for i, ((x0, y0), (x1, y1)) in enumerate(seg):
        length = math.hypot(x1 - x0, y1 - y0)
        yaw = math.atan2(y1 - y0, x1 - x0)
        cx, cy = _wall_box_centre(x0, y0, x1, y1, wall_thickness, free_region)
        g = world.add_geom()
        g.name = f"{WALL_PREFIX}{i}"
        g.type = mujoco.mjtGeom.mjGEOM_BOX
        g.size = [0.5 * length, 0.5 * wall_thickness, 0.5 * wall_height]
        g.pos = [cx, cy, 0.5 * wall_height]
        g.quat = [math.cos(0.5 * yaw), 0.0, 0.0, math.sin(0.5 * yaw)]
        g.contype, g.conaffinity = CONTACT_STATIC, CONTACT_OBJECT
        g.rgba = [0.55, 0.55, 0.6, 1.0]

    for name, x, y in markers:
        site = world.add_site()
        site.name = name
        site.pos = [float(x), float(y), 0.001]
        site.size = [0.1, 0.1, 0.001]
        site.type = mujoco.mjtGeom.mjGEOM_BOX
        site.rgba = [0.9, 0.2, 0.2, 0.6]

    x, y, yaw = (float(v) for v in start_xy_yaw)
    body = world.add_body()
    body.name = OBJECT_BODY
    body.pos = [x, y, obj.com_height]
    body.quat = [math.cos(0.5 * yaw), 0.0, 0.0, math.sin(0.5 * yaw)]
    body.explicitinertial = True
    body.mass = obj.mass
    body.ipos = [0.0, 0.0, 0.0]
    body.inertia = list(obj.inertia)
    body.add_freejoint().name = "object_free"
    geom = body.add_geom()
    geom.name = OBJECT_GEOM
    geom.type = mujoco.mjtGeom.mjGEOM_BOX
    geom.size = [0.5 * s for s in obj.size]
    geom.contype, geom.conaffinity = CONTACT_OBJECT, CONTACT_STATIC
    geom.mass = 0.0  # the body's explicit inertial holds the mass
    geom.rgba = [0.2, 0.45, 0.8, 1.0]
    for end, site_name in GRIP_SITE.items():
        site = body.add_site()
        site.name = site_name
        site.pos = list(obj.grip_offset(end))
        site.size = [0.02, 0.02, 0.02]
        site.rgba = [0.9, 0.7, 0.1, 1.0]
    return spec


class Scene:
    """A compiled carrying scene: model, data and fast accessors for the object.

    Build one with `Scene.from_spec(build_scene_spec(workspace, obj))` (or pass a spec with a
    robot attached).
    """

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData | None = None) -> None:
        self.model = model
        self.data = data if data is not None else mujoco.MjData(model)
        self.body_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, OBJECT_BODY)
        if self.body_id < 0:
            raise ValueError(f"model has no body named {OBJECT_BODY!r}")
        jnt = int(model.body_jntadr[self.body_id])
        if jnt < 0 or model.jnt_type[jnt] != mujoco.mjtJoint.mjJNT_FREE:
            raise ValueError(f"body {OBJECT_BODY!r} must have a free joint")
        self.qpos_adr = int(model.jnt_qposadr[jnt])
        self.dof_adr = int(model.jnt_dofadr[jnt])
        self.object_geom = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, OBJECT_GEOM)
        # wall geom id -> index of its segment in the walls the spec was built from (``wall_<i>``)
        self.wall_segment: dict[int, int] = {}
        for g in range(model.ngeom):
            name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g) or ""
            if name.startswith(WALL_PREFIX):
                suffix = name[len(WALL_PREFIX) :]
                if not suffix.isdigit():
                    raise ValueError(f"wall geom {name!r}: expected {WALL_PREFIX}<segment index>")
                self.wall_segment[g] = int(suffix)
        self.wall_geoms = frozenset(self.wall_segment)
        self.timestep = float(model.opt.timestep)
        self._xfrc = self.data.xfrc_applied[self.body_id]  # view into data

    @classmethod
    def from_spec(cls, spec: mujoco.MjSpec) -> Scene:
        return cls(spec.compile())

    # ----------------------------------------------------------------------------- object state

    def set_object_pose(self, pose7: ArrayLike, twist_world: ArrayLike | None = None) -> None:
        """Place the object: ``pose7 = [x, y, z, qx, qy, qz, qw]``; `twist_world` = (v, w) world
        frame."""
        p = np.asarray(pose7, dtype=float)
        d, a = self.data, self.qpos_adr
        d.qpos[a : a + 3] = p[:3]
        d.qpos[a + 3 : a + 7] = [p[6], p[3], p[4], p[5]]
        if twist_world is None:
            d.qvel[self.dof_adr : self.dof_adr + 6] = 0.0
        else:
            tw = np.asarray(twist_world, dtype=float)
            q = d.qpos[a + 3 : a + 7]
            R = np.zeros(9)
            mujoco.mju_quat2Mat(R, q)
            d.qvel[self.dof_adr : self.dof_adr + 3] = tw[:3]
            d.qvel[self.dof_adr + 3 : self.dof_adr + 6] = R.reshape(3, 3).T @ tw[3:]
        mujoco.mj_forward(self.model, d)

    def object_pose7(self) -> NDArray[np.float64]:
        """``[x, y, z, qx, qy, qz, qw]`` of the object now."""
        q = self.data.qpos[self.qpos_adr : self.qpos_adr + 7]
        return np.array([q[0], q[1], q[2], q[4], q[5], q[6], q[3]])

    def object_state(self) -> ObjectState:
        """The object state as plain floats (`proact.sim.person.ObjectState`), world frame.

        Also keeps the raw free-joint ``qpos`` (x, y, z, qw, qx, qy, qz) as ``last_qpos``.
        """
        a, b = self.qpos_adr, self.dof_adr
        self.last_qpos = q = self.data.qpos[a : a + 7].tolist()  # MuJoCo order, for recorders
        x, y, z, qw, qx, qy, qz = q
        vx, vy, vz, bx, by, bz = self.data.qvel[b : b + 6].tolist()
        r00 = 1 - 2 * (qy * qy + qz * qz)
        r01 = 2 * (qx * qy - qz * qw)
        r02 = 2 * (qx * qz + qy * qw)
        r10 = 2 * (qx * qy + qz * qw)
        r11 = 1 - 2 * (qx * qx + qz * qz)
        r12 = 2 * (qy * qz - qx * qw)
        r20 = 2 * (qx * qz - qy * qw)
        r21 = 2 * (qy * qz + qx * qw)
        r22 = 1 - 2 * (qx * qx + qy * qy)
        return (
            x,
            y,
            z,
            r00,
            r01,
            r02,
            r10,
            r11,
            r12,
            r20,
            r21,
            r22,
            vx,
            vy,
            vz,
            r00 * bx + r01 * by + r02 * bz,
            r10 * bx + r11 * by + r12 * bz,
            r20 * bx + r21 * by + r22 * bz,
        )

    # ----------------------------------------------------------------------------- forces

    def apply_wrenches(
        self,
        wrenches: Sequence[tuple[float, ...]],
        levers: Sequence[tuple[float, float, float]],
    ) -> tuple[float, float, float, float, float, float]:
        r"""Set ``xfrc_applied`` of the object to the sum of grip wrenches.

        Each wrench ``(f, tau)`` (world frame) acts at the point COM + lever (lever in world
        coordinates, m): the COM wrench is :math:`\sum f_i`, :math:`\sum \tau_i + r_i \times f_i`.
        It stays applied for every physics step until the next call (zero-order hold).
        Returns the applied COM wrench.
        """
        Fx = Fy = Fz = Tx = Ty = Tz = 0.0
        for (fx, fy, fz, tx, ty, tz), (rx, ry, rz) in zip(wrenches, levers, strict=True):
            Fx += fx
            Fy += fy
            Fz += fz
            Tx += tx + ry * fz - rz * fy
            Ty += ty + rz * fx - rx * fz
            Tz += tz + rx * fy - ry * fx
        self._xfrc[:] = (Fx, Fy, Fz, Tx, Ty, Tz)
        return (Fx, Fy, Fz, Tx, Ty, Tz)

    def step(self, nstep: int = 1) -> None:
        mujoco.mj_step(self.model, self.data, nstep=nstep)

    # ----------------------------------------------------------------------------- contacts

    def object_wall_contact(self) -> bool:
        """True if the object touches a wall now (MuJoCo contacts of the last step)."""
        d = self.data
        n = d.ncon
        if n == 0:
            return False
        geoms = d.contact.geom[:n]
        og, walls = self.object_geom, self.wall_geoms
        for g1, g2 in geoms.tolist():
            if (g1 == og and g2 in walls) or (g2 == og and g1 in walls):
                return True
        return False

    def object_wall_contacts(self) -> list[tuple[int, tuple[float, float, float]]]:
        """The object's wall contacts of the last step: ``(segment index, contact point)`` per
        MuJoCo contact, the point in world coordinates (m), midway between the two surfaces."""
        d = self.data
        n = d.ncon
        if n == 0:
            return []
        og, seg = self.object_geom, self.wall_segment
        out = []
        for k, (g1, g2) in enumerate(d.contact.geom[:n].tolist()):
            wall = g2 if g1 == og else g1 if g2 == og else -1
            if wall in seg:
                x, y, z = d.contact.pos[k].tolist()
                out.append((seg[wall], (x, y, z)))
        return out


def circle_wall_clearance(
    centres: ArrayLike, walls: ArrayLike, radius: float
) -> NDArray[np.float64]:
    """Signed clearance (m) of circles of `radius` at `centres` ``(N, 2)`` from wall segments
    ``(W, 2, 2)``.

    ``distance to the nearest segment - radius``: negative where the circle overlaps a wall.
    """
    pts = np.asarray(centres, dtype=float).reshape(-1, 2)
    seg = np.asarray(walls, dtype=float).reshape(-1, 2, 2)
    if seg.shape[0] == 0:
        return np.full(pts.shape[0], np.inf)
    out = np.empty(pts.shape[0])
    block = max(1, 200_000 // seg.shape[0])
    for i in range(0, pts.shape[0], block):
        _, dist, _ = closest_points_on_segments(pts[i : i + block], seg)
        out[i : i + block] = dist.min(axis=1)
    return out - float(radius)
