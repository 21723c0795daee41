"""Where a human-robot team stands for an object pose, and how far each of its bodies is from the
walls.

The plan-view geometry of `proact.sim.episode` (its initial placement) and of the layout checks
(`proact.workspace.team_check`), in one place so both agree to the bit:

- the **object**: its footprint rectangle, centre ``(x, y)``, long axis along ``yaw``;
- the **robot**: it holds end A (``robot_ahead``) or end B (``robot_behind``) with the cup on the
  end face, the arm in the nominal posture; the base pose follows from the nominal ee pose in the
  base frame, :math:`T_{world,base} = T_{world,ee}\\,T_{base,ee}^{-1}` on the floor; its
  footprint is the base's collision box (`RobotModel.footprint_base`, 0.99 m x 0.65 m, reaching
  0.5-1.5 m beyond the cup);
- the **person**: a circle of ``body_radius`` around the body centre of the carrier holding the
  other end (`carrier_body_centre`: the grip pushed outward by the arm reach, the front carrier
  by `FRONT_REACH_FRACTION` of it). During an episode a person whose body would come within its
  wall clearance of a wall steps aside: it turns its body about its grip by up to
  ``BODY_TURN_MAX`` off the object's axis (`stepped_body_centre`; docs/person_model.md, "Keeping
  off walls").

A body's *clearance* (`Clearance`) is signed: its distance to the nearest wall, or, where it pokes
out of the free floor (the room minus its obstacles), minus the depth by which it does (a
polygon: its deepest vertex; the person: its centre's distance plus the radius).

`start_placement` is the episode's start search: the object at the layout's start pose, else moved
forward along the route in ``START_SHIFT_STEP`` steps (at most ``START_SHIFT_MAX``) until the
robot's footprint and the person's body keep ``START_CLEARANCE`` from every wall, inside the room,
and the object does not touch one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import shapely
from numpy.typing import ArrayLike, NDArray
from shapely.geometry import LineString, Point, Polygon

from proact.robot.model import RobotModel
from proact.sim.objects import ObjectPreset
from proact.sim.person import FRONT_REACH_FRACTION
from proact.sim.route import Route
from proact.sim.wall_proximity import WallProximity

__all__ = [
    "BODIES",
    "BODY_TURN_MAX",
    "START_CLEARANCE",
    "START_SHIFT_MAX",
    "START_SHIFT_STEP",
    "Clearance",
    "PlacementWalls",
    "TeamGeometry",
    "carrier_body_centre",
    "start_placement",
    "stepped_body_centre",
    "team_clearances",
]

START_CLEARANCE = 0.05  # m, robot footprint and person's body to the nearest wall at the start
START_SHIFT_STEP = 0.05  # m along the route
START_SHIFT_MAX = 3.0  # m
BODIES = ("robot", "object", "person")
#: rad: how far a carrier holding its end of the object with both hands turns its body about its
#: grip, off the object's axis, to step away from a wall (a stated free constant, not measured:
#: docs/person_model.md, "Keeping off walls")
BODY_TURN_MAX = math.radians(30.0)
_BODY_TURNS = np.linspace(-BODY_TURN_MAX, BODY_TURN_MAX, 25)  # the candidate turns, 2.5 deg apart
# the candidates by |turn|, 0 first; on a tie the positive side first (True) or the negative one
_BODY_TURN_ORDER = {
    side: np.argsort(np.abs(_BODY_TURNS) - 1e-9 * ((_BODY_TURNS > 0) == side), kind="stable")
    for side in (False, True)
}


def carrier_body_centre(
    gx: float, gy: float, ux: float, uy: float, end: str, reach: float
) -> tuple[float, float]:
    """Plan-view body centre (m) of the carrier holding `end` at the grip ``(gx, gy)``, the
    object's x axis ``(ux, uy)`` (unit): the grip pushed outward along it by the arm `reach`, the
    front carrier (end A, grip behind the back) by ``FRONT_REACH_FRACTION`` of it — the body
    track of `proact.sim.dyad`."""
    if end == "A":
        k = FRONT_REACH_FRACTION * reach
    elif end == "B":
        k = -reach
    else:
        raise ValueError(f"end: must be 'A' or 'B', got {end!r}")
    return gx + k * ux, gy + k * uy


def stepped_body_centre(
    gx: float,
    gy: float,
    ux: float,
    uy: float,
    end: str,
    reach: float,
    radius: float,
    clearance: float,
    proximity: WallProximity,
    previous_turn: float = 0.0,
) -> tuple[float, float, float]:
    """The carrier's body centre when it steps away from walls: ``(x, y, turn)``.

    The body centre of `carrier_body_centre` where its circle (`radius`) keeps `clearance` (m)
    from every wall (`proximity`); else the body turned about the grip by the smallest of the
    candidate turns within ±`BODY_TURN_MAX` (2.5° apart) that keeps the clearance, the side of
    `previous_turn` first on a tie (a person does not swap sides for nothing); where none does,
    the turn that keeps the body farthest from the walls (it may then touch one: a collision).
    """
    bx, by = carrier_body_centre(gx, gy, ux, uy, end, reach)
    if proximity.distance(bx, by) - radius >= clearance:
        return bx, by, 0.0
    ox, oy = bx - gx, by - gy
    c, s = np.cos(_BODY_TURNS), np.sin(_BODY_TURNS)
    points = np.column_stack((gx + c * ox - s * oy, gy + s * ox + c * oy))
    free = proximity.distances(points) - radius
    order = _BODY_TURN_ORDER[previous_turn > 0.0]
    ok = order[free[order] >= clearance]
    k = int(ok[0]) if len(ok) else int(np.argmax(free))
    return float(points[k, 0]), float(points[k, 1]), float(_BODY_TURNS[k])


def person_centre(
    obj: ObjectPreset,
    end: str,
    reach: float,
    px: float,
    py: float,
    r00: float,
    r01: float,
    r02: float,
    r10: float,
    r11: float,
    r12: float,
) -> tuple[float, float]:
    """The body centre of the carrier at `end` from the object pose (position, first two rows of
    R)."""
    ox, oy, oz = obj.grip_offset(end)
    n = math.hypot(r00, r10) or 1.0
    return carrier_body_centre(
        px + r00 * ox + r01 * oy + r02 * oz,
        py + r10 * ox + r11 * oy + r12 * oz,
        r00 / n,
        r10 / n,
        end,
        reach,
    )


def grasp_frame(end: str) -> NDArray[np.float64]:
    """``R_obj_cup`` for the robot's cup on the end face of `end`: z into the object, y up."""
    if end == "A":  # +x face: z = -x_obj, y = z_obj, x = y x z = -y_obj
        return np.array([[0.0, 0.0, -1.0], [-1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    return np.array(
        [[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]
    )  # -x face: z = x_obj, x = y_obj


@dataclass(frozen=True, eq=False)
class TeamGeometry:
    """The plan-view geometry of one team (see the module docstring).

    ``obj`` is the carried object with its carry height (``grip_height``) set; ``T_base_ee`` the
    nominal ee pose in the base frame; ``footprint_base`` the base's footprint polygon (K, 2) in
    the base frame; ``arm_reach`` and ``body_radius`` the person's (`PersonParams`).
    """

    configuration: str
    obj: ObjectPreset
    T_base_ee: NDArray[np.float64]
    footprint_base: NDArray[np.float64]
    arm_reach: float
    body_radius: float

    def __post_init__(self) -> None:
        if self.configuration not in ("robot_ahead", "robot_behind"):
            raise ValueError(
                "configuration: must be 'robot_ahead' or 'robot_behind', "
                f"got {self.configuration!r}"
            )

    @classmethod
    def of(
        cls,
        configuration: str,
        obj: ObjectPreset | str = "container",
        robot: RobotModel | None = None,
        *,
        arm_reach: float,
        body_radius: float,
        carry_height: float | None = None,
    ) -> TeamGeometry:
        """The team of the episode (`proact.sim.episode.Episode`) with these settings: the object
        carried at the robot's nominal ee height unless `carry_height` is given."""
        import dataclasses

        from proact.sim import objects as _objects

        rm = robot or RobotModel()
        T_base_ee = rm.ee_pose(rm.q_arm_nominal, np.zeros(3))
        base_obj = _objects.object_preset(obj) if isinstance(obj, str) else obj
        height = float(T_base_ee[2, 3]) if carry_height is None else float(carry_height)
        return cls(
            configuration,
            dataclasses.replace(base_obj, grip_height=height),
            T_base_ee,
            np.asarray(rm.footprint_base, dtype=float),
            float(arm_reach),
            float(body_radius),
        )

    @property
    def robot_end(self) -> str:
        return "A" if self.configuration == "robot_ahead" else "B"

    @property
    def person_end(self) -> str:
        return "B" if self.configuration == "robot_ahead" else "A"

    def placement(
        self, x: float, y: float, yaw: float
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """``(T_world_obj, base_pose)`` for the object centre at ``(x, y)`` heading ``yaw``."""
        obj = self.obj
        com_z = obj.com_height
        c, s = math.cos(yaw), math.sin(yaw)
        T_world_obj = np.array(
            [[c, -s, 0.0, x], [s, c, 0.0, y], [0.0, 0.0, 1.0, com_z], [0.0, 0.0, 0.0, 1.0]]
        )
        _, gy, gz = obj.grip_offset(self.robot_end)
        face_x = 0.5 * obj.size[0] * (1.0 if self.robot_end == "A" else -1.0)
        T_obj_cup = np.eye(4)
        T_obj_cup[:3, :3] = grasp_frame(self.robot_end)
        T_obj_cup[:3, 3] = (face_x, gy, gz)
        T_world_base = T_world_obj @ T_obj_cup @ np.linalg.inv(self.T_base_ee)
        base_pose = np.array(
            [
                T_world_base[0, 3],
                T_world_base[1, 3],
                math.atan2(T_world_base[1, 0], T_world_base[0, 0]),
            ]
        )
        return T_world_obj, base_pose

    def robot_polygon(self, base_pose: NDArray[np.float64]) -> Polygon:
        foot = RobotModel.base_matrix(base_pose)[:2, :2] @ self.footprint_base.T
        return Polygon((foot + base_pose[:2, None]).T)

    def object_polygon(self, T_world_obj: NDArray[np.float64]) -> Polygon:
        hx, hy = 0.5 * self.obj.size[0], 0.5 * self.obj.size[1]
        corners = np.array([[hx, hy], [-hx, hy], [-hx, -hy], [hx, -hy]])
        return Polygon(corners @ T_world_obj[:2, :2].T + T_world_obj[:2, 3])

    def person_centre(self, T_world_obj: NDArray[np.float64]) -> tuple[float, float]:
        R = T_world_obj
        return person_centre(
            self.obj,
            self.person_end,
            self.arm_reach,
            R[0, 3],
            R[1, 3],
            R[0, 0],
            R[0, 1],
            R[0, 2],
            R[1, 0],
            R[1, 1],
            R[1, 2],
        )

    def lateral_extent(self) -> dict[str, float]:
        """Width (m) of each body across the direction of travel (the object's y axis)."""
        return {
            "robot": float(np.ptp(self.footprint_base[:, 1])),
            "object": float(self.obj.size[1]),
            "person": 2.0 * self.body_radius,
        }


@dataclass(frozen=True)
class Clearance:
    """The signed clearance of one body (`BODIES`): ``distance`` (m) to the nearest wall, negative
    where the body pokes out of the free floor (by that depth); ``wall`` the nearest wall's index
    (None without walls); ``outside`` whether the body leaves the free floor."""

    body: str
    distance: float
    wall: int | None
    outside: bool = False

    def to_dict(self) -> dict[str, Any]:
        return {
            "body": self.body,
            "clearance_m": round(self.distance, 4),
            "wall": self.wall,
            "outside": self.outside,
        }


class PlacementWalls:
    """The walls (N, 2, 2) and the free floor (shapely; None: unbounded) for clearance queries."""

    def __init__(self, walls: ArrayLike, free_floor: Any | None = None) -> None:
        self.walls = np.asarray(walls, dtype=float).reshape(-1, 2, 2)
        self.lines = np.array([LineString(w) for w in self.walls], dtype=object)
        self.free = free_floor
        if free_floor is not None:
            shapely.prepare(free_floor)

    def _nearest(self, geom: Any) -> tuple[float, int | None]:
        if len(self.lines) == 0:
            return math.inf, None
        d = shapely.distance(geom, self.lines)
        k = int(np.argmin(d))
        return float(d[k]), k

    def polygon(self, body: str, poly: Polygon) -> Clearance:
        d, k = self._nearest(poly)
        if self.free is not None and not self.free.covers(poly):
            depth = max(Point(v).distance(self.free) for v in poly.exterior.coords)
            return Clearance(body, -float(depth), k, True)
        return Clearance(body, d, k)

    def circle(self, body: str, centre: tuple[float, float], radius: float) -> Clearance:
        p = Point(centre)
        d, k = self._nearest(p)
        if self.free is not None and not self.free.covers(p):
            return Clearance(body, -(float(p.distance(self.free)) + radius), k, True)
        return Clearance(body, d - radius, k)


def team_clearances(
    team: TeamGeometry,
    walls: PlacementWalls,
    T_world_obj: NDArray[np.float64],
    base_pose: NDArray[np.float64],
) -> dict[str, Clearance]:
    """The signed clearances of the robot's footprint, the object and the person's body."""
    return {
        "robot": walls.polygon("robot", team.robot_polygon(base_pose)),
        "object": walls.polygon("object", team.object_polygon(T_world_obj)),
        "person": walls.circle("person", team.person_centre(T_world_obj), team.body_radius),
    }


def placement_ok(clear: dict[str, Clearance], margin: float = START_CLEARANCE) -> bool:
    """The start rule: robot and person at least `margin` from every wall, the object clear."""
    return (
        clear["robot"].distance >= margin
        and clear["object"].distance > 0.0
        and clear["person"].distance >= margin
    )


def start_placement(
    team: TeamGeometry,
    walls: PlacementWalls,
    start: Any,
    route: Route,
    margin: float = START_CLEARANCE,
) -> tuple[float, tuple[float, float, float], NDArray[np.float64]] | None:
    """``(shift_m, (x, y, yaw), base_pose)`` of the first placement from the start pose on (then
    along `route` in ``START_SHIFT_STEP`` steps up to ``START_SHIFT_MAX``) that `placement_ok`
    accepts; None where there is none."""
    s = 0.0
    while s <= START_SHIFT_MAX + 1e-9:
        if s == 0.0:
            x, y, yaw = start.x, start.y, start.yaw
        else:
            rx, ry, _, _, psi, _ = route.lookup(route.project(start.x, start.y, 0)[0] + s)
            x, y, yaw = rx, ry, psi
        T, base = team.placement(x, y, yaw)
        if placement_ok(team_clearances(team, walls, T, base), margin):
            return s, (float(x), float(y), float(yaw)), base
        s = round(s + START_SHIFT_STEP, 6)
    return None
