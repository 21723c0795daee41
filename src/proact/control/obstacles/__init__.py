r"""Obstacle half-planes for the whole-body QP (paper §IV-B, eq. qp-obstacles).

Walls are world-frame segments ``(N, 2, 2)`` (m); the base footprint is a convex polygon
``(M, 2)`` in the base frame. For every wall :math:`i` within `near_distance` of the footprint at
the base pose :math:`(x, y, \psi)`:

- :math:`h_i` = the clearance, the distance from the footprint to the segment (0 if they overlap);
- :math:`n_i` = the unit vector from the closest point on the segment to the closest point on the
  footprint, i.e. pointing from the wall toward the base, **in the base frame** (the QP's base
  velocity is in the base frame, so the world normal is turned by :math:`R(\psi)^\top`);

and the QP keeps :math:`n_i \cdot [v_x, v_y]^\top \ge -\kappa h_i`: the base may approach a wall at
most at :math:`\kappa h_i`. Under a pure translation every footprint point moves with
:math:`[v_x, v_y]`, so :math:`\dot h_i \ge -\kappa h_i` and the clearance decays at most
exponentially, never reaching zero (per 2 ms tick it keeps at least a factor 1 - κΔt). The paper's
constraint does not involve :math:`\omega_z`: a turning base can swing a corner into a wall (the
scripted demo does, while turning next to a wall; see ``docs/qp.md``). With
``with_points=True`` the half-planes also carry :math:`p_{c,i}`, the closest point of the footprint
(base frame), for the rotation-aware variant :math:`n_i \cdot (v + \omega_z \hat z \times p_{c,i})
\ge -\kappa h_i` (`QPParams.obstacle_rotation_aware`).

Where the clearance is below `DIRECTION_EPS` (touching or overlapping) the closest points give no
direction; :math:`n_i` is then the polygon's minimum-translation direction away from the segment
(`ConvexPolygon.escape_directions`), and with :math:`h_i = 0` the constraint forbids any motion
deeper into the wall; :math:`p_{c,i}` is then the first point of the segment inside the footprint.

**Robot parts beyond the footprint** (`CapsuleObstacles`, `QPParams.obstacle_parts`): the arm's
links and the grasped half of the carried object are capsules (segment + radius,
`proact.robot.capsules.Capsules`). For capsule :math:`j` and every wall :math:`i` within
`near_distance`: :math:`P_{ij}` the capsule axis's closest point to the wall (world xy, the
planar closest pair of the projected axis and the wall segment), :math:`C_{ij}` the wall's,
:math:`h_{ij} = \max(\lVert P_{ij} - C_{ij}\rVert - r_j, 0)`, :math:`n_{ij}` the unit vector from
:math:`C_{ij}` toward :math:`P_{ij}` (world frame), and the row
:math:`n_{ij} \cdot J_{P_{ij}} u \ge -\kappa h_{ij}` with :math:`J_P` (2x9) the planar world
velocity of the material point :math:`P` per unit :math:`u`, interpolated along the axis from the
end points' Jacobians (the lever, hence :math:`J_P`, is affine in the point). `CapsuleHalfPlanes`
holds the rows as :math:`a_{ij} = n_{ij}^\top J_{P_{ij}}` (9,). Where the axis touches or crosses
the wall (distance below `DIRECTION_EPS`) the closest points give no direction; :math:`n` is then
the wall's normal on the side of the base centre (the robot's side: the base is kept out of the
wall by its own rows), and with :math:`h = 0` the row forbids motion deeper.

Per tick only the walls that can be near are computed: a wall farther than `near_distance` +
`PREFILTER_MARGIN` + the footprint's radius from the base origin cannot come within
`near_distance` of the footprint while the base stays within `PREFILTER_MARGIN` of where that
was checked, at any yaw (every footprint point is within the radius of the origin), so the
candidate set is refreshed only when the base has moved that far.

The rows are built in three modules, re-exported here: `proact.control.obstacles.common` (the
distances and margins both kinds of rows share), `proact.control.obstacles.footprint` (the base
footprint's rows, `WallObstacles`) and `proact.control.obstacles.parts` (the robot parts' rows,
`CapsuleObstacles`).
"""

from __future__ import annotations

from proact.control.obstacles.common import DEFAULT_NEAR_DISTANCE, DIRECTION_EPS, PREFILTER_MARGIN
from proact.control.obstacles.footprint import (
    ObstacleHalfPlanes,
    WallObstacles,
    footprint_world,
    obstacle_halfplanes,
)
from proact.control.obstacles.parts import CapsuleHalfPlanes, CapsuleObstacles

__all__ = [
    "DEFAULT_NEAR_DISTANCE",
    "DIRECTION_EPS",
    "PREFILTER_MARGIN",
    "CapsuleHalfPlanes",
    "CapsuleObstacles",
    "ObstacleHalfPlanes",
    "WallObstacles",
    "footprint_world",
    "obstacle_halfplanes",
]
