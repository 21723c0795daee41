"""The robot never causes a wall collision: the QP's rows for the turning footprint, the arm's links
and the grasped half of the carried object (issue 10, QP side).

Checked here: the capsules cover the robot's collision geometry (Pinocchio's own geometry model,
independent of `proact.robot.model`'s URDF reading); their Jacobians against finite differences
and against the EE formula; the capsule-wall rows against shapely; on random states near walls,
the command never moves any constrained point toward a wall faster than b(h) = min(κ_b h,
v_stop(h)) (the rows, and an independent finite-difference check of the true clearances); the
braking bound itself and a drive model that brakes at half its limit; the defaults and
``--paper-walls``; and a closed loop in which a scripted push drives the team at a wall and the
robot stops short.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from shapely.geometry import LineString, Point, Polygon

from proact.control.low_level import LowLevelController, grasped_half_capsule
from proact.control.obstacles import (
    CapsuleHalfPlanes,
    CapsuleObstacles,
    WallObstacles,
    footprint_world,
)
from proact.control.params import QPParams
from proact.control.qp import WholeBodyQP
from proact.control.qp_terms import (
    EPS,
    N_Z,
    CapsuleObstacleConstraint,
    QPInputs,
    U,
    braking_speed_bound,
)
from proact.geometry.lie import inverse, pose7_to_matrix
from proact.geometry.segments import polygon_segments_distance
from proact.robot.capsules import CapsuleKinematics, Capsules
from proact.robot.model import RobotModel, RobotState
from proact.robot.urdf import ARM_WALL_COLLISIONS, URDF_PATH

ROBOT = RobotModel()
KAPPA = QPParams().kappa_body  # the default rows of the robot's body (footprint turning, parts)
BRAKE = (QPParams().obstacle_brake_decel, QPParams().obstacle_brake_delay)


def approach_bound(clearances: np.ndarray) -> np.ndarray:
    """The default rows' approach-speed bound b(h) = min(κ_b h, v_stop(h)), m/s."""
    clearances = np.asarray(clearances, dtype=float)
    return braking_speed_bound(clearances, KAPPA, *BRAKE, np.empty_like(clearances))


TOL = 1e-6
#: The study's container (m) held at its -x end face (cup z into the object, y up, 0.16 m above the
#: centre): `proact.sim.episode`'s grasp for the robot at end B.
CONTAINER_SIZE = (0.678, 0.388, 0.464)


def container_grasp(end: str = "B") -> np.ndarray:
    T_obj_cup = np.eye(4)
    if end == "B":
        T_obj_cup[:3, :3] = [[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]
        T_obj_cup[:3, 3] = (-0.5 * CONTAINER_SIZE[0], 0.0, 0.16)
    else:
        T_obj_cup[:3, :3] = [[0.0, 0.0, -1.0], [-1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]
        T_obj_cup[:3, 3] = (0.5 * CONTAINER_SIZE[0], 0.0, 0.16)
    return np.linalg.inv(T_obj_cup)


def carrying_capsules(robot: RobotModel = ROBOT) -> Capsules:
    names, start, end, radius = grasped_half_capsule(container_grasp(), CONTAINER_SIZE)
    return Capsules.join(robot.arm_capsules, robot.ee_capsules(names, start, end, radius))


def random_configuration(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    q = ROBOT.q_arm_nominal + rng.normal(0.0, 0.4, 6)
    pose = np.array([rng.uniform(-2, 2), rng.uniform(-2, 2), rng.uniform(-np.pi, np.pi)])
    return q, pose


def segment_distance(a: np.ndarray, b: np.ndarray, wall: np.ndarray) -> float:
    axis = Point(a) if np.allclose(a, b) else LineString([a, b])
    other = Point(wall[0]) if np.array_equal(wall[0], wall[1]) else LineString(wall)
    return axis.distance(other)


# --------------------------------------------------------------------------- the capsules


def _surface_samples(geometry) -> np.ndarray:
    """Points on the surface of a Pinocchio (coal) Box or Cylinder, in its own frame."""
    name = type(geometry).__name__
    if name == "Box":
        hx, hy, hz = geometry.halfSide
        grid = np.linspace(-1.0, 1.0, 5)
        pts = np.array([[x, y, z] for x in grid for y in grid for z in grid])
        pts = pts[np.abs(pts).max(axis=1) == 1.0]  # the surface of the cube
        return pts * [hx, hy, hz]
    if name == "Cylinder":
        r, h = geometry.radius, geometry.halfLength
        angles = np.linspace(0, 2 * np.pi, 24, endpoint=False)
        rim = np.stack((r * np.cos(angles), r * np.sin(angles)), axis=1)
        return np.array(
            [[x, y, z] for z in np.linspace(-h, h, 7) for x, y in rim] + [[0, 0, -h], [0, 0, h]]
        )
    raise AssertionError(f"unexpected collision geometry {name}")


def test_arm_capsules_cover_the_collision_geometry():
    """Every arm collision primitive beyond the shoulder lies inside a capsule on its joint; the
    rest (base body, cabinet, UR base, shoulder) lies inside the footprint in plan view at any pan
    angle, so the footprint rows cover it. Pinocchio's geometry model is the reference."""
    model = ROBOT._model
    geom = pin.buildGeomFromUrdf(model, str(URDF_PATH), pin.COLLISION)
    caps = ROBOT.arm_capsules
    assert caps.names == ARM_WALL_COLLISIONS
    cap_joints = np.array([model.getJointId(j) for j in caps.joints])
    shoulder_lift = model.getJointId("shoulder_lift_joint")
    footprint = Polygon(ROBOT.footprint_base)
    rng = np.random.default_rng(0)
    checked = 0
    for obj in geom.geometryObjects:
        pts = _surface_samples(obj.geometry) @ obj.placement.rotation.T + obj.placement.translation
        if obj.parentJoint >= shoulder_lift:
            mine = np.flatnonzero(cap_joints == obj.parentJoint)
            assert mine.size, obj.name
            for p in pts:
                inside = [
                    np.linalg.norm(p - closest_on_segment(p, caps.start[c], caps.end[c]))
                    <= caps.radius[c] + 1e-9
                    for c in mine
                ]
                assert any(inside), (obj.name, p)
            checked += 1
        else:
            # on the base or the pan joint: plan view inside the footprint, whatever the pan angle
            for pan in rng.uniform(-np.pi, np.pi, 12):
                q = np.zeros(9)
                q[3] = pan
                data = model.createData()
                pin.forwardKinematics(model, data, q)
                M = data.oMi[obj.parentJoint]
                world = pts @ M.rotation.T + M.translation
                assert all(footprint.buffer(1e-9).contains(Point(w[:2])) for w in world), obj.name
    assert checked == 7  # upper arm, forearm, wrists 1-3, VG10 body and cup


def closest_on_segment(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    d = b - a
    t = 0.0 if not d @ d else float(np.clip((p - a) @ d / (d @ d), 0.0, 1.0))
    return a + t * d


def test_capsule_jacobians_match_finite_differences():
    """J_start, J_end against central differences of the end points' world xy: each arm joint, the
    base moved along its own x and y, and turned (u = [q̇, v_x, v_y, ω_z])."""
    rng = np.random.default_rng(1)
    caps = carrying_capsules()
    h = 1e-6
    for _ in range(10):
        q, pose = random_configuration(rng)
        kin = ROBOT.capsule_kinematics(caps, q, pose)
        c, s = np.cos(pose[2]), np.sin(pose[2])
        for j in range(9):
            dq, dpose = np.zeros(6), np.zeros(3)
            if j < 6:
                dq[j] = h
            elif j == 6:
                dpose[:2] = (c * h, s * h)
            elif j == 7:
                dpose[:2] = (-s * h, c * h)
            else:
                dpose[2] = h
            plus = ROBOT.capsule_kinematics(caps, q + dq, pose + dpose)
            minus = ROBOT.capsule_kinematics(caps, q - dq, pose - dpose)
            for name, J, p_plus, p_minus in (
                ("start", kin.J_start, plus.start_world, minus.start_world),
                ("end", kin.J_end, plus.end_world, minus.end_world),
            ):
                fd = (p_plus[:, :2] - p_minus[:, :2]) / (2 * h)
                np.testing.assert_allclose(J[:, :, j], fd, atol=2e-8, err_msg=f"{name}, column {j}")


def test_ee_capsules_follow_the_ee_formula():
    """For a point p_ee fixed to the EE: J_P = (R_world_ee (J_v − [p_ee]× J_ω))[:2] with the EE body
    Jacobian J of `kinematics`, and its position T_world_ee p_ee."""
    rng = np.random.default_rng(2)
    names, start, end, radius = grasped_half_capsule(container_grasp(), CONTAINER_SIZE)
    caps = ROBOT.ee_capsules(names, start, end, radius)
    assert set(caps.joints) == {ROBOT.ee_joint} and caps.radius.tolist() == [CONTAINER_SIZE[1] / 2]
    for _ in range(10):
        q, pose = random_configuration(rng)
        T, J = ROBOT.kinematics(q, pose)
        kin = ROBOT.capsule_kinematics(caps, q, pose)
        for points, J_caps, world in (
            (start, kin.J_start, kin.start_world),
            (end, kin.J_end, kin.end_world),
        ):
            for p, J_p, w in zip(points, J_caps, world, strict=True):
                skew = np.array([[0, -p[2], p[1]], [p[2], 0, -p[0]], [-p[1], p[0], 0]])
                expected = (T[:3, :3] @ (J[:3] - skew @ J[3:]))[:2]
                np.testing.assert_allclose(J_p, expected, atol=1e-12)
                np.testing.assert_allclose(w, (T @ np.append(p, 1.0))[:3], atol=1e-12)


def test_grasped_half_capsule_covers_the_robot_side_of_the_box():
    """The capsule runs from the box's centre to the grasped end face along the box's x at the
    grasp's height, radius b/2: it contains the robot's half in plan view, touching its long sides
    and the face's corners, and nothing of the person's half lies beyond the box."""
    a, b, _c = CONTAINER_SIZE
    for end, side in (("A", 1.0), ("B", -1.0)):
        T_ee_obj = container_grasp(end)
        names, start, stop, radius = grasped_half_capsule(T_ee_obj, CONTAINER_SIZE)
        to_obj = inverse(T_ee_obj)
        s_obj = start @ to_obj[:3, :3].T + to_obj[:3, 3]
        e_obj = stop @ to_obj[:3, :3].T + to_obj[:3, 3]
        np.testing.assert_allclose(s_obj, [[0.0, 0.0, 0.16]], atol=1e-12)  # at the grasp's height
        np.testing.assert_allclose(e_obj, [[side * a / 2, 0.0, 0.16]], atol=1e-12)
        assert names == ("object_robot_half",) and radius.tolist() == [b / 2]
        half = Polygon([(0, -b / 2), (side * a / 2, -b / 2), (side * a / 2, b / 2), (0, b / 2)])
        stadium = LineString([s_obj[0, :2], e_obj[0, :2]]).buffer(b / 2, quad_segs=64)
        assert stadium.buffer(1e-9).contains(half)
        box = Polygon([(-a / 2, -b / 2), (a / 2, -b / 2), (a / 2, b / 2), (-a / 2, b / 2)])
        beyond_face = Polygon(
            [(side * a / 2, -b), (side * a, -b), (side * a, b), (side * a / 2, b)]
        )
        assert (
            stadium.difference(box).difference(beyond_face).area < 1e-9
        )  # outside the box: only in front of the face
    with pytest.raises(ValueError, match="T_ee_obj"):
        grasped_half_capsule(np.full((4, 4), np.nan), CONTAINER_SIZE)
    with pytest.raises(ValueError, match="object_size"):
        grasped_half_capsule(container_grasp(), (0.5, 0.0, 0.3))
    with pytest.raises(ValueError, match="object_size"):
        LowLevelController().set_carried_object(container_grasp(), (np.inf, 0.3, 0.3))


# --------------------------------------------------------------------------- the rows


def random_walls_near(rng: np.random.Generator, points: np.ndarray, n: int) -> np.ndarray:
    """Segments around random points of the robot (world xy): near, touching or crossing its
    parts."""
    centres = points[rng.integers(0, len(points), n)] + rng.normal(0.0, 0.35, (n, 2))
    angles = rng.uniform(0, np.pi, n)
    half = (
        0.5 * rng.uniform(0.0, 2.0, n)[:, None] * np.stack((np.cos(angles), np.sin(angles)), axis=1)
    )
    return np.stack((centres - half, centres + half), axis=1)


def test_capsule_rows_match_shapely():
    """Clearance = shapely distance of the projected axis to the wall less the radius (0 when
    inside), one row per wall within the near distance, normal unit and pointing from the wall to
    the axis point, the rate the Jacobian interpolated at that point."""
    rng = np.random.default_rng(3)
    near = 1.0
    for _ in range(60):
        m, n = int(rng.integers(1, 6)), int(rng.integers(0, 10))
        start = np.column_stack((rng.uniform(-1, 1, (m, 2)), rng.uniform(0, 2, m)))
        end = start + np.column_stack(
            (rng.normal(0, 0.4, (m, 2)) * (rng.uniform(size=(m, 1)) < 0.8), np.zeros(m))
        )
        radius = rng.uniform(0.0, 0.15, m)
        J_start, J_end = rng.normal(size=(m, 2, 9)), rng.normal(size=(m, 2, 9))
        walls = random_walls_near(rng, start[:, :2], n)
        degenerate = rng.uniform(size=n) < 0.1  # zero-length walls act as points
        walls[degenerate, 1] = walls[degenerate, 0]
        rows = CapsuleObstacles(walls, near).halfplanes(
            CapsuleKinematics(start, end, J_start, J_end), radius, (0.0, 0.0)
        )
        expected = {
            (i, j): max(segment_distance(start[i, :2], end[i, :2], walls[j]) - radius[i], 0.0)
            for i in range(m)
            for j in range(n)
        }
        expected = {k: h for k, h in expected.items() if h <= near}
        got = {
            (int(i), int(j)): float(h)
            for i, j, h in zip(rows.capsule, rows.wall, rows.clearances, strict=True)
        }
        assert got.keys() == expected.keys()
        for k, h in expected.items():
            assert got[k] == pytest.approx(h, abs=1e-9)
        assert np.all(np.isfinite(rows.rates))
        # the rate is n · J_P: with J_P = [I 0] everywhere on the axis the rate's first two entries
        # are n
        ones = CapsuleObstacles(walls, near).halfplanes(
            CapsuleKinematics(
                start, end, np.tile(np.eye(2, 9), (m, 1, 1)), np.tile(np.eye(2, 9), (m, 1, 1))
            ),
            radius,
            (0.0, 0.0),
        )
        normals = ones.rates[:, :2]
        np.testing.assert_allclose(np.linalg.norm(normals, axis=1), 1.0, atol=1e-12)
        for (i, j), nrm, _h in zip(
            zip(ones.capsule, ones.wall, strict=True), normals, ones.clearances, strict=True
        ):
            d = segment_distance(start[i, :2], end[i, :2], walls[j])
            if d > 1e-6:  # moving the whole capsule along n opens the distance at rate 1
                moved = segment_distance(
                    start[i, :2] + 1e-7 * nrm, end[i, :2] + 1e-7 * nrm, walls[j]
                )
                assert (moved - d) / 1e-7 == pytest.approx(1.0, abs=1e-4)


def test_touching_and_crossing_capsules_get_the_walls_normal_on_the_base_side():
    walls = np.array(
        [[[1.0, -1.0], [1.0, 1.0]]]
    )  # along y at x = 1; the base at the origin is on -x
    J = np.tile(np.eye(2, 9), (2, 1, 1))
    start = np.array([[0.5, 0.0, 1.0], [0.8, 0.5, 1.0]])
    end = np.array([[1.5, 0.0, 1.0], [1.0, 0.5, 1.0]])  # crossing; touching with its end point
    rows = CapsuleObstacles(walls).halfplanes(
        CapsuleKinematics(start, end, J, J), np.zeros(2), (0.0, 0.0)
    )
    np.testing.assert_array_equal(rows.clearances, [0.0, 0.0])
    np.testing.assert_allclose(rows.rates[:, :2], [[-1.0, 0.0], [-1.0, 0.0]], atol=1e-15)
    # the crossing point is the axis point constrained: J interpolated at t = 0.5
    J_end = np.tile(2.0 * np.eye(2, 9), (2, 1, 1))
    rows = CapsuleObstacles(walls).halfplanes(
        CapsuleKinematics(start, end, J, J_end), np.zeros(2), (0.0, 0.0)
    )
    np.testing.assert_allclose(rows.rates[0, :2], [-1.5, 0.0], atol=1e-12)
    # non-finite geometry: non-finite rows, never an exception (the QP turns them into a stop)
    bad = CapsuleObstacles(walls).halfplanes(
        CapsuleKinematics(start * np.nan, end, J, J), np.zeros(2), (0.0, 0.0)
    )
    assert not np.all(np.isfinite(bad.clearances))
    with pytest.raises(ValueError, match="walls_world"):
        CapsuleObstacles(np.full((1, 2, 2), np.nan))


def test_capsule_constraint_piece():
    rng = np.random.default_rng(4)
    rows = CapsuleHalfPlanes(
        rng.normal(size=(5, 9)), rng.uniform(0, 1, 5), np.arange(5), np.zeros(5)
    )
    inputs = QPInputs(
        np.zeros((6, 9)),
        np.zeros(6),
        np.zeros(9),
        np.zeros(6),
        np.zeros(6),
        WallObstacles(np.zeros((0, 2, 2)), ROBOT.footprint_base).halfplanes(np.zeros(3), True),
        rows,
    )
    G, h = CapsuleObstacleConstraint(KAPPA).compute_qp_inequalities(inputs)
    np.testing.assert_array_equal(G[:, U], -rows.rates)
    assert np.all(G[:, EPS] == 0.0) and np.all(G[:, N_Z - 1] == 0.0)
    np.testing.assert_array_equal(h, KAPPA * rows.clearances)
    _, h_brake = CapsuleObstacleConstraint(KAPPA, *BRAKE).compute_qp_inequalities(inputs)
    np.testing.assert_array_equal(h_brake, approach_bound(rows.clearances))
    assert np.all(G @ np.zeros(N_Z) <= h)  # zero is feasible for h >= 0
    with pytest.raises(ValueError, match="CapsuleHalfPlanes"):
        CapsuleHalfPlanes(np.zeros((2, 8)), np.zeros(2), [0, 1], [0, 0])
    # negative clearance asking for more than the limits: infeasible, zero command
    qp = WholeBodyQP()
    q_arm = ROBOT.q_arm_nominal

    def solve_with(parts: CapsuleHalfPlanes):
        """The QP with a zero target twist and previous command, the arm at its nominal
        posture, no wall rows, and `parts` as the capsules' rows."""
        inp = QPInputs(
            np.eye(6, 9), np.zeros(6), np.zeros(9), q_arm, q_arm, inputs.halfplanes, parts
        )
        return qp.solve(inp)

    unreachable = CapsuleHalfPlanes(np.eye(1, 9, 6), [-10.0], [0], [0])
    res = solve_with(unreachable)
    assert res.status == "infeasible" and not np.any(res.u)
    nan_rows = CapsuleHalfPlanes(np.eye(1, 9, 6), [np.nan], [0], [0])
    res = solve_with(nan_rows)
    assert res.status == "non_finite_input" and "capsule" in res.reason and not np.any(res.u)


# --------------------------------------------------------------------------- safety property


def random_state_near_walls(rng: np.random.Generator):
    q, pose = random_configuration(rng)
    caps = carrying_capsules()
    kin = ROBOT.capsule_kinematics(caps, q, pose)
    anchors = np.vstack(
        (kin.start_world[:, :2], kin.end_world[:, :2], footprint_world(ROBOT.footprint_base, pose))
    )
    walls = random_walls_near(rng, anchors, int(rng.integers(1, 8)))
    return q, pose, walls


def capsule_clearances(
    caps: Capsules, q: np.ndarray, pose: np.ndarray, walls: np.ndarray
) -> np.ndarray:
    """(m, N) true clearances of the capsules (shapely), not clipped at 0."""
    kin = ROBOT.capsule_kinematics(caps, q, pose)
    return np.array(
        [
            [
                segment_distance(kin.start_world[i, :2], kin.end_world[i, :2], w) - caps.radius[i]
                for w in walls
            ]
            for i in range(len(caps))
        ]
    )


def footprint_clearances(pose: np.ndarray, walls: np.ndarray) -> np.ndarray:
    poly = Polygon(footprint_world(ROBOT.footprint_base, pose))
    return np.array(
        [poly.distance(Point(w[0]) if np.array_equal(w[0], w[1]) else LineString(w)) for w in walls]
    )


@pytest.mark.parametrize("seed", range(4))
def test_property_no_constrained_point_approaches_a_wall_faster_than_the_bound(seed):
    """Random states near walls (walls touching and crossing parts included), random pushes and
    nominal twists, random previous commands: the tick's command is ok and, for every footprint row
    (closest point, turn included) and every capsule row (arm links, the object's grasped half),
    n·J_P u >= -b(h), b(h) = min(κ_b h, v_stop(h)). Independently (shapely, the configuration moved
    by u dt), the true clearance of every part to every wall at least 5 cm away shrinks at most at
    b(h)."""
    rng = np.random.default_rng(100 + seed)
    caps = carrying_capsules()
    dt = 1e-6
    checked_rows = 0
    for _ in range(40):
        q, pose, walls = random_state_near_walls(rng)
        ctrl = LowLevelController(robot=ROBOT, walls=walls)
        ctrl.set_carried_object(container_grasp(), CONTAINER_SIZE)
        for _ in range(
            int(rng.integers(1, 4))
        ):  # a few ticks: u_prev and the admittance state vary
            ctrl.u_prev = rng.uniform(-1, 1, 9) * np.array(QPParams().u_max) * rng.integers(0, 2)
            wrench = np.concatenate((rng.normal(0, 30, 3), rng.normal(0, 5, 3)))
            nominal = np.concatenate((rng.normal(0, 0.4, 3), rng.normal(0, 0.5, 3)))
            cmd = ctrl.tick(q, pose, wrench, nominal)
            assert cmd.ok, cmd.reason  # zero is always feasible: a command must come back
            u = cmd.u
            rows = ctrl.capsule_halfplanes(q, pose)
            assert np.all(rows.rates @ u >= -approach_bound(rows.clearances) - TOL)
            near = QPParams().near_distance_for(
                float(np.linalg.norm(ROBOT.footprint_base, axis=1).max())
            )
            hp = WallObstacles(walls, ROBOT.footprint_base, near).halfplanes(pose, with_points=True)
            point_velocity = u[6:8] + u[8] * np.stack(
                (-hp.points_base[:, 1], hp.points_base[:, 0]), axis=1
            )
            assert np.all(
                np.einsum("ij,ij->i", hp.normals_base, point_velocity)
                >= -approach_bound(hp.clearances) - TOL
            )
            checked_rows += len(rows) + len(hp)
            # independent: move the robot by u dt and measure the clearances with shapely
            moved = RobotModel.integrate(RobotState(q_arm=q, base_pose=pose), u, dt)
            for before, after in (
                (
                    capsule_clearances(caps, q, pose, walls),
                    capsule_clearances(caps, moved.q_arm, moved.base_pose, walls),
                ),
                (
                    footprint_clearances(pose, walls)[None],
                    footprint_clearances(moved.base_pose, walls)[None],
                ),
            ):
                far = before >= 0.05
                rate = (after - before) / dt
                # the margin only tightens the rows
                bound = approach_bound(before[far])
                assert np.all(rate[far] >= -bound - 1e-5), (rate[far] + bound).min()
    assert checked_rows > 500


def test_non_finite_geometry_stops_the_tick():
    """NaN walls, and NaN capsule geometry inside the tick: a zero command with a reason, no
    exception."""
    q, pose = ROBOT.q_arm_nominal.copy(), np.zeros(3)
    ctrl = LowLevelController(robot=ROBOT, walls=np.array([[[1.0, -1.0], [1.0, np.nan]]]))
    cmd = ctrl.tick(q, pose, np.zeros(6), np.zeros(6))
    assert not cmd.ok and cmd.status == "non_finite_input" and not np.any(cmd.u)

    class BrokenRobot(RobotModel):
        def _capsule_points(self, resolved):
            position, J = super()._capsule_points(resolved)
            return position, J * np.nan

    ctrl = LowLevelController(robot=BrokenRobot(), walls=np.array([[[1.2, -1.0], [1.2, 1.0]]]))
    cmd = ctrl.tick(q, pose, np.zeros(6), np.zeros(6))
    assert (
        (cmd.ok, cmd.status) == (False, "non_finite_input")
        and "capsule" in cmd.reason
        and not np.any(cmd.u)
    )


# --------------------------------------------------------------------------- the tick's fast path
# against a reference


def reference_capsule_points(
    q: np.ndarray, pose: np.ndarray, caps: Capsules
) -> tuple[np.ndarray, np.ndarray]:
    """End points (m, 2, 3) and their planar Jacobians (m, 2, 2, 9) in u, the straightforward way:
    each point from its joint's placement, its velocity v_j + ω × r from Pinocchio's own
    LOCAL_WORLD_ALIGNED joint Jacobian, mapped to u by the base's rotation."""
    model = ROBOT._model
    data = model.createData()
    pin.computeJointJacobians(model, data, np.concatenate((pose, q)))
    c, s = np.cos(pose[2]), np.sin(pose[2])
    to_u = np.zeros((9, 9))  # (ẋ, ẏ, ψ̇, q̇) = to_u u
    to_u[3:, :6] = np.eye(6)
    to_u[0, 6], to_u[1, 6], to_u[0, 7], to_u[1, 7], to_u[2, 8] = c, s, -s, c, 1.0
    points, jacobians = np.zeros((len(caps), 2, 3)), np.zeros((len(caps), 2, 2, 9))
    for i, joint in enumerate(caps.joints):
        j = model.getJointId(joint)
        placement = data.oMi[j]
        J = pin.getJointJacobian(model, data, j, pin.LOCAL_WORLD_ALIGNED) @ to_u
        for k, offset in enumerate((caps.start[i], caps.end[i])):
            r = placement.rotation @ offset
            points[i, k] = placement.translation + r
            jacobians[i, k] = (J[:3] - np.cross(r[:, None], J[3:], axis=0))[:2]  # v + ω × r
    return points, jacobians


def _on_segment(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    d = b - a
    return 0.0 if not d @ d else float(np.clip((p - a) @ d / (d @ d), 0.0, 1.0))


def reference_capsule_rows(points, jacobians, radius, walls, near, base_xy) -> dict:
    """{(capsule, wall): (h, rate, distance)} for every pair within `near`, one pair at a time: the
    crossing point if the axis crosses the wall, else the best of the four end-point-to-segment
    candidates (the first on a tie); the normal from the wall's point to the axis's, or where they
    touch the wall's normal on the base's side."""
    cross = lambda u, v: u[0] * v[1] - u[1] * v[0]  # noqa: E731
    rows = {}
    for i in range(len(radius)):
        a, b = points[i, 0, :2], points[i, 1, :2]
        for w, (w0, w1) in enumerate(walls):
            o1, o2 = cross(b - a, w0 - a), cross(b - a, w1 - a)
            o3, o4 = cross(w1 - w0, a - w0), cross(w1 - w0, b - w0)
            if o1 * o2 < 0 and o3 * o4 < 0:
                t, dist, g = o3 / (o3 - o4), 0.0, np.zeros(2)
            else:
                candidates = []
                for t, p in ((0.0, a), (1.0, b)):
                    c = w0 + _on_segment(p, w0, w1) * (w1 - w0)
                    candidates.append((np.linalg.norm(p - c), t, p - c))
                for c in (w0, w1):
                    t = _on_segment(c, a, b)
                    p = a + t * (b - a)
                    candidates.append((np.linalg.norm(p - c), t, p - c))
                dist, t, g = min(candidates, key=lambda x: x[0])
            if dist - radius[i] > near:
                continue
            if dist > 1e-9:
                n = g / dist
            else:
                wall = w1 - w0
                n = (
                    np.array([-wall[1], wall[0]]) / np.linalg.norm(wall)
                    if wall @ wall
                    else np.zeros(2)
                )
                if not n.any():
                    to_base = np.asarray(base_xy) - w0
                    n = to_base / np.linalg.norm(to_base)
                elif n @ (np.asarray(base_xy) - w0) < 0:
                    n = -n
            J_P = jacobians[i, 0] + t * (jacobians[i, 1] - jacobians[i, 0])
            rows[(i, w)] = (max(dist - radius[i], 0.0), n @ J_P, dist)
    return rows


@pytest.mark.parametrize("seed", range(3))
def test_tick_rows_and_commands_equal_a_straightforward_reference(seed):
    """Random walks of the carrying robot among walls near, touching and crossing its parts and
    walls it drifts toward from beyond the near distance, with jumps: the robot-part rows the tick
    computes (prefiltered pairs, their closest pairs kept and checked from tick to tick, the
    placements read through one view) are the reference's for every pair within the near distance,
    clearances within 1e-12 and rates within 1e-12 + 1e-14 m / distance (closer than a centimetre
    the normal g/|g| scales the points' rounding, ~1e-15 m in any implementation, by 1/distance;
    touching, it is the wall's), and the tick's command is the QP's command with the reference's
    rows within 1e-12."""
    rng = np.random.default_rng(200 + seed)
    caps = carrying_capsules()
    checked = touching = entered = 0
    for _ in range(6):
        q, pose, walls = random_state_near_walls(rng)
        # and walls beyond the near distance, which the robot drifts toward (the prefilter's pairs)
        far = pose[:2] + rng.uniform(2.6, 3.8, (4, 1)) * np.exp(
            1j * rng.uniform(0, 2 * np.pi, (4, 1))
        ).view(float)
        walls = np.concatenate((walls, random_walls_near(rng, far, 4)))
        ctrl = LowLevelController(robot=RobotModel(), walls=walls)
        ctrl.set_carried_object(container_grasp(), CONTAINER_SIZE)
        radius = ctrl.capsules.radius + QPParams().obstacle_margin
        geometry = ctrl._capsule_geometry()
        step = np.concatenate((rng.uniform(0.002, 0.02, 6), rng.uniform(0.001, 0.01, 3)))
        drift = np.append(rng.normal(0.0, 0.02, 2), 0.0)
        pairs_before: set = set()
        for k in range(60):
            if k % 20 == 19:  # a jump: the pairs looked up again
                q, pose = (
                    q + rng.normal(0.0, 0.3, 6),
                    pose + np.array([*rng.normal(0.0, 0.3, 2), rng.normal(0.0, 0.3)]),
                )
            else:
                q, pose = (
                    q + step[:6] * rng.normal(size=6),
                    pose + drift + step[6:] * rng.normal(size=3),
                )
            u_prev = ctrl.u_prev.copy()
            wrench = np.concatenate((rng.normal(0, 20, 3), rng.normal(0, 3, 3)))
            cmd = ctrl.tick(q, pose, wrench, np.zeros(6))
            assert cmd.ok, cmd.reason
            rows = ctrl.capsule_halfplanes(q, pose)  # the tick's geometry, its state included
            points, jacobians = reference_capsule_points(q, pose, caps)
            expected = reference_capsule_rows(
                points, jacobians, radius, walls, geometry.near_distance, pose[:2]
            )
            got = list(zip(rows.capsule.tolist(), rows.wall.tolist(), strict=True))
            assert got == sorted(expected)
            entered += len(set(got) - pairs_before)
            pairs_before = set(got)
            for key, h, rate in zip(got, rows.clearances, rows.rates, strict=True):
                h_ref, rate_ref, distance = expected[key]
                assert abs(h - h_ref) <= 1e-12
                tolerance = 1e-12 + (1e-14 / distance if distance > 1e-9 else 0.0)
                np.testing.assert_allclose(rate, rate_ref, rtol=0.0, atol=tolerance)
                touching += h_ref == 0.0
            reference = CapsuleHalfPlanes(
                np.array([expected[key][1] for key in got]).reshape(-1, 9),
                np.array([expected[key][0] for key in got]),
                rows.capsule,
                rows.wall,
            )
            _, J = ROBOT.kinematics(q, pose)
            res = ctrl.qp.solve(
                QPInputs(
                    J,
                    cmd.twist_ee_target,
                    u_prev,
                    q,
                    ROBOT.q_arm_nominal,
                    walls,
                    reference,
                    pose,
                    ROBOT.footprint_base,
                )
            )
            assert res.ok
            np.testing.assert_allclose(cmd.u, res.u, rtol=0.0, atol=1e-12)
            checked += len(got)
    assert checked > 1000 and touching > 20 and entered > 100


# --------------------------------------------------------------------------- defaults and
# --paper-walls


def test_defaults_are_rotation_aware_with_parts_and_paper_walls_turn_both_off(tmp_path):
    from proact.control.factory import make_controller
    from proact.study.config import StudyConfig, load_study_config
    from proact.study.study_cli import add_study_parser, config_from_args
    from proact.workspace import builtin_workspace

    assert QPParams().obstacle_rotation_aware and QPParams().obstacle_parts
    assert BRAKE == (0.3, 0.08) and QPParams.paper().obstacle_brake_decel is None
    assert StudyConfig().qp_params() == QPParams()
    assert StudyConfig(paper_walls=True).qp_params() == QPParams.paper()
    import argparse

    parser = argparse.ArgumentParser()
    add_study_parser(parser.add_subparsers())
    assert config_from_args(parser.parse_args(["study"])).paper_walls is False
    assert (
        config_from_args(parser.parse_args(["study", "--paper-walls"])).qp_params().is_paper_walls
    )
    with pytest.raises(SystemExit):  # the old option is gone: the default is what it turned on
        parser.parse_args(["study", "--rotation-aware-walls"])
    path = tmp_path / "study.yaml"
    path.write_text("paper_walls: true\n")
    assert load_study_config(path).qp_params().is_paper_walls

    ws = builtin_workspace("evaluation")
    default = make_controller("Compliance-only", ws, robot=ROBOT)
    assert default.object_size == CONTAINER_SIZE  # the study's container unless told otherwise
    assert (
        len(default.low_level.capsules) == 5
    )  # the arm until a trial starts (reset sets the grasp)
    paper = make_controller("Compliance-only", ws, robot=ROBOT, qp_params=QPParams.paper())
    assert len(paper.low_level.capsules) == 0
    lone = LowLevelController(robot=ROBOT, qp=QPParams.paper())
    lone.set_carried_object(container_grasp(), CONTAINER_SIZE)  # ignored: the paper's rows only
    assert len(lone.capsules) == 0


def test_the_braking_bound_is_linear_near_a_wall_and_a_stopping_speed_farther():
    """b(h) = min(κ_b h, v_stop(h)): 0 at contact, κ_b h up to the crossover (0.126 m, 0.25 m/s
    with the defaults), beyond it the speed v with v τ + v²/2a = h; increasing in h; a point riding
    it is never asked to slow at more than half the drives' planar limit (1 m/s²)."""
    a, tau = BRAKE
    h = np.linspace(0.0, 3.0, 300001)
    b = approach_bound(h)
    assert b[0] == 0.0 and np.all(np.diff(b) > 0.0) and np.all(b <= KAPPA * h + 1e-15)
    linear = b == KAPPA * h
    assert linear[h <= 0.1255].all() and not linear[h >= 0.1265].any()
    far = ~linear
    np.testing.assert_allclose(b[far] * tau + b[far] ** 2 / (2 * a), h[far], rtol=1e-12)
    demanded = b[1:] * np.diff(b) / np.diff(h)  # d|ḣ|/dt = b b'(h) along the bound
    assert demanded.max() <= 0.505 and demanded[h[1:] > 0.5].max() <= a + 1e-9
    np.testing.assert_array_equal(  # None: the linear rows of before
        braking_speed_bound(h, KAPPA, None, tau, np.empty_like(h)), KAPPA * h
    )
    near = QPParams().near_distance_for(float(np.linalg.norm(ROBOT.footprint_base, axis=1).max()))
    assert QPParams().stopping_distance(QPParams().v_max) <= near  # v_max brakes within the rows


def closest_approach(h0: float, decel: float | None, drive_decel: float) -> float:
    """A point h0 from a wall moving toward it at the fastest speed the rows allow there (at most
    v_max), whose command is always that (a partner pulling it at the wall), driven by a drive that
    follows its command after the lag τ and changes speed at most at `drive_decel`: the least
    clearance reached, m (negative: it hit the wall)."""
    kappa, (_, tau), dt = KAPPA, BRAKE, 1e-3
    v_max = QPParams().v_max

    def bound(h: float) -> float:
        rows = braking_speed_bound(np.array([max(h, 0.0)]), kappa, decel, tau, np.empty(1))
        return min(float(rows[0]), v_max)

    lag = round(tau / dt)
    commands = [bound(h0)] * lag
    h, v, least = h0, bound(h0), h0
    for _ in range(int(10.0 / dt)):
        commands.append(bound(h))
        target = commands.pop(0)
        v += float(np.clip(target - v, -drive_decel * dt, drive_decel * dt))
        h -= v * dt
        least = min(least, h)
    return least


@pytest.mark.parametrize("h0", [0.3, 0.5, 1.0, 2.0])
def test_a_drive_that_brakes_at_half_its_limit_stops_short_of_the_wall(h0):
    """The braking rows' promise: a drive that slows at 0.5 m/s² (half the base's planar limit)
    after the lag τ stops before the wall from anywhere and any speed the rows allow (the 3 cm
    margin not counted). The linear rows alone, κ_b h, ask for κ_b v (1.6 m/s² at 0.8 m/s) and
    the same drive hits the wall from 0.3 m and beyond, as the study of 2026-12-18 saw
    (docs/qp.md, "Braking")."""
    assert closest_approach(h0, BRAKE[0], drive_decel=0.5) > 0.0
    assert closest_approach(h0, None, drive_decel=0.5) < 0.0


# --------------------------------------------------------------------------- closed loop


def push_at_the_wall(
    configuration: str, torque_z: float, qp: QPParams | None, max_time_s: float = 4.0
):
    """A Compliance-only episode in the evaluation layout whose person is a scripted push: 15 N
    toward the wall at y = 0 (0.875 m from the start line) and a yaw torque, both as felt at the
    robot's cup (the grip's torque compensates the lever, so the suction grasp holds). Returns the
    ticks with robot-wall contacts and with object-wall contacts at the robot's half, the least
    footprint clearance, the least clearance of the robot's parts (capsules, every 50 ms), the
    controller and the episode."""
    from proact.control.factory import make_controller
    from proact.sim.episode import Episode
    from proact.sim.fixed_grip import FixedGripWrench
    from proact.sim.interface import SimRobotInterface
    from proact.sim.person_params import PersonParams
    from proact.workspace import builtin_workspace

    class PushAtTheCup(FixedGripWrench):
        def __init__(self, obj, end, robot_end, force, torque_z):
            super().__init__(obj, end)
            self.lever_obj = np.subtract(obj.grip_offset(end), obj.grip_offset(robot_end))
            self.force, self.torque = np.asarray(force, dtype=float), np.array([0.0, 0.0, torque_z])

        def update(self, t, obj):
            R = np.asarray(obj[3:12]).reshape(3, 3)
            self.set_extra(
                np.concatenate((self.force, self.torque - np.cross(R @ self.lever_obj, self.force)))
            )
            return super().update(t, obj)

    ws = builtin_workspace("evaluation")
    ep = Episode(
        ws,
        PersonParams(),
        configuration,
        "container",
        seed=0,
        max_time_s=max_time_s,
        terminate_on_collision=False,
        controller_name="Compliance-only",
    )
    ctrl = make_controller(
        "Compliance-only", ws, robot=ep.robot_model, qp_params=qp, object_size=ep.obj.size
    )
    ep.reset()
    ep.set_person_agent(
        PushAtTheCup(ep.obj, ep.person_end, ep.robot_end, (0.0, -15.0, 0.0), torque_z)
    )
    robot = SimRobotInterface(ep)
    ctrl.reset(robot.read())
    caps = ctrl.low_level.capsules
    robot_side = 1.0 if ep.robot_end == "A" else -1.0
    robot_hits = object_hits = 0
    least_footprint = least_part = np.inf
    tick = 0
    while not robot.done:
        robot.send(ctrl.step(robot.read()))
        robot_hits += bool(ep.sim_robot.wall_contacts(ep.scene.wall_geoms))
        to_obj = inverse(pose7_to_matrix(ep.scene.object_pose7()))
        object_hits += any(
            robot_side * (to_obj @ np.append(p, 1.0))[0] > 0.0
            for _, p in ep.scene.object_wall_contacts()
        )
        truth = ep.sim_robot.joint_positions()
        base = truth[6:9]
        least_footprint = min(
            least_footprint,
            float(
                polygon_segments_distance(
                    footprint_world(ep.robot_model.footprint_base, base), ep.walls
                ).min()
            ),
        )
        tick += 1
        if len(caps) and tick % 25 == 0:
            kin = ep.robot_model.capsule_kinematics(caps, truth[:6], base)
            least_part = min(
                least_part,
                min(
                    segment_distance(s[:2], e[:2], w) - r
                    for s, e, r in zip(kin.start_world, kin.end_world, caps.radius, strict=True)
                    for w in ep.walls
                ),
            )
    return robot_hits, object_hits, least_footprint, least_part, ctrl, ep


@pytest.mark.parametrize("configuration, torque_z", [("robot_behind", -3.0), ("robot_ahead", -3.0)])
def test_pushed_at_a_wall_the_robot_stops_short_of_it(configuration, torque_z):
    """The push drives the team at the wall, turning it: the robot's base, arm and half of the
    object never touch the wall, the footprint keeps a positive clearance, and no safety stop
    occurs."""
    robot_hits, object_hits, least_footprint, least_part, ctrl, ep = push_at_the_wall(
        configuration, torque_z, None
    )
    assert ep.termination == "timeout", ep.events  # the grasp held for the 4 s
    assert robot_hits == 0 and object_hits == 0
    assert least_footprint > 0.0 and least_part > 0.0
    assert (
        min(least_footprint, least_part) < 0.15
    )  # pushed close (the 3 cm margin included): the rows kept it off
    assert not any(e.kind == "safety_stop" for e in ctrl.events)


def test_the_same_push_with_the_papers_rows_hits_the_wall():
    """The contrast that makes the test above meaningful: with --paper-walls the base centre's
    translation alone is bounded, and the turning robot behind the person swings into the wall."""
    robot_hits, _object_hits, least_footprint, _, _, _ = push_at_the_wall(
        "robot_behind", -3.0, QPParams.paper(), max_time_s=2.0
    )
    assert robot_hits > 0 and least_footprint <= 0.0


def the_study_trial_that_collided(qp: QPParams, tmp_path) -> dict:
    """`u04_robot_ahead_r2_proact` of the default study (seed 0, the frozen cohort, the shipped
    model), cut at 16 s: with the linear rows its base touched the west outer wall at 13.9 s
    (`runs/study_v3_linear`, docs/qp.md "Braking")."""
    import dataclasses

    from proact.study.config import StudyConfig
    from proact.study.plan import plan_study
    from proact.study.trial import run_trial

    plan = plan_study(StudyConfig(max_time_s=16.0))
    job = next(j for j in plan.jobs if j.trial_id == "u04_robot_ahead_r2_proact")
    return run_trial(dataclasses.replace(job, qp=qp, path=str(tmp_path / "trial.parquet")))


def test_the_study_trial_whose_base_hit_a_wall_keeps_clear_with_the_braking_rows(tmp_path):
    """The closed-loop regression of the study's robot collision: with the default rows the robot
    causes no collision in that trial's first 16 s (the linear rows, `obstacle_brake_decel=None`
    and no extra object margin, collided at 13.9 s when this was written; not asserted, as it
    depends on the shipped model)."""
    result = the_study_trial_that_collided(QPParams(), tmp_path)
    assert not result["robot_caused"], result["failure"]
    assert result["outcome"] in ("timeout", "goal"), result["failure"]
