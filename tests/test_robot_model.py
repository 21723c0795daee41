"""Tests for proact.robot: the generated URDF, FK vs DH and MuJoCo, the Jacobian vs finite
differences, limits, footprint, nominal posture, state integration."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from pathlib import Path

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from proact.robot.description import generate_urdf
from proact.robot.model import RobotModel, RobotState
from proact.robot.urdf import ARM_JOINTS, BASE_JOINTS, URDF_PATH

RNG_SEED = 20240607


@pytest.fixture(scope="module")
def robot() -> RobotModel:
    return RobotModel()


def random_configs(n: int, seed: int = RNG_SEED) -> list[tuple[np.ndarray, np.ndarray]]:
    """Random arm configurations inside the limits and base poses with yaw far from zero."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        q_arm = rng.uniform(-np.pi, np.pi, 6)
        base_pose = np.array([rng.uniform(-5, 5), rng.uniform(-5, 5), rng.uniform(-4, 4)])
        out.append((q_arm, base_pose))
    return out


# --- description ---------------------------------------------------------------------------------


def test_packaged_urdf_is_the_generated_one(tmp_path: Path) -> None:
    assert URDF_PATH.read_text(encoding="utf-8") == generate_urdf.urdf_text()
    assert generate_urdf.main(["--check"]) == 0
    stale = tmp_path / "stale.urdf"
    stale.write_text(generate_urdf.urdf_text().replace("0.1807", "0.18"), encoding="utf-8")
    assert generate_urdf.main(["--check", "--output", str(stale)]) == 1
    fresh = tmp_path / "fresh.urdf"
    assert generate_urdf.main(["--output", str(fresh)]) == 0
    assert fresh.read_text(encoding="utf-8") == generate_urdf.urdf_text()


def _urdf_joints() -> dict[str, ET.Element]:
    root = ET.parse(URDF_PATH).getroot()
    return {j.get("name", ""): j for j in root.iter("joint")}


def test_limits_parsed_from_the_urdf(robot: RobotModel) -> None:
    joints = _urdf_joints()
    lower = [float(joints[n].find("limit").get("lower")) for n in ARM_JOINTS]  # type: ignore[union-attr]
    upper = [float(joints[n].find("limit").get("upper")) for n in ARM_JOINTS]  # type: ignore[union-attr]
    velocity = [float(joints[n].find("limit").get("velocity")) for n in ARM_JOINTS]  # type: ignore[union-attr]
    np.testing.assert_array_equal(robot.q_arm_lower, lower)
    np.testing.assert_array_equal(robot.q_arm_upper, upper)
    np.testing.assert_array_equal(robot.qdot_arm_max, velocity)
    # UR10e: +-2 pi everywhere except the elbow (+-pi); 120 deg/s base & shoulder, 180 deg/s others.
    np.testing.assert_allclose(
        robot.q_arm_upper, [2 * np.pi, 2 * np.pi, np.pi, 2 * np.pi, 2 * np.pi, 2 * np.pi]
    )
    np.testing.assert_allclose(robot.q_arm_lower, -robot.q_arm_upper)
    np.testing.assert_allclose(np.degrees(robot.qdot_arm_max), [120, 120, 180, 180, 180, 180])
    with pytest.raises(ValueError):
        robot.q_arm_upper[0] = 0.0  # shared constants are read-only


def test_joint_names_order_and_constants(robot: RobotModel) -> None:
    assert robot.ARM_JOINTS == ARM_JOINTS == generate_urdf.ARM_JOINTS
    assert (robot.n_arm, robot.n_u) == (6, 9)
    joints = _urdf_joints()
    assert [joints[n].get("type") for n in BASE_JOINTS] == ["prismatic", "prismatic", "revolute"]
    assert all(joints[n].get("type") == "revolute" for n in ARM_JOINTS)
    assert robot.urdf_path == URDF_PATH and URDF_PATH.is_file()


# --- forward kinematics ---------------------------------------------------------------------------


def dh_transform(theta: float, d: float, a: float, alpha: float) -> np.ndarray:
    """Standard DH link transform Rz(theta) Tz(d) Tx(a) Rx(alpha)."""
    ct, st, ca, sa = math.cos(theta), math.sin(theta), math.cos(alpha), math.sin(alpha)
    return np.array(
        [
            [ct, -st * ca, st * sa, a * ct],
            [st, ct * ca, -ct * sa, a * st],
            [0.0, sa, ca, d],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )


# UR10e DH table, typed in here independently of the generator.
DH_A = (0.0, -0.6127, -0.57155, 0.0, 0.0, 0.0)
DH_D = (0.1807, 0.0, 0.0, 0.17415, 0.11985, 0.11655)
DH_ALPHA = (np.pi / 2, 0.0, 0.0, np.pi / 2, -np.pi / 2, 0.0)


def ur_dh_fk(q: np.ndarray) -> np.ndarray:
    """UR's FK: tool0 in the controller's base frame (DH frame 0)."""
    T = np.eye(4)
    for i in range(6):
        T = T @ dh_transform(q[i], DH_D[i], DH_A[i], DH_ALPHA[i])
    return T


def frame_in_world(
    robot: RobotModel, name: str, q_arm: np.ndarray, base_pose: np.ndarray
) -> np.ndarray:
    model = robot._model
    data = model.createData()
    pin.framesForwardKinematics(model, data, np.concatenate([base_pose, q_arm]))
    return data.oMf[model.getFrameId(name)].homogeneous


def test_tool0_matches_ur_dh_forward_kinematics(robot: RobotModel) -> None:
    Rz_pi = np.diag([-1.0, -1.0, 1.0, 1.0])  # base_link -> UR controller base (ur_description)
    for q_arm, base_pose in random_configs(10):
        T_world_base_link = frame_in_world(robot, "base_link", q_arm, base_pose)
        T_world_tool0 = frame_in_world(robot, "tool0", q_arm, base_pose)
        T_base_link_tool0 = np.linalg.inv(T_world_base_link) @ T_world_tool0
        np.testing.assert_allclose(T_base_link_tool0, Rz_pi @ ur_dh_fk(q_arm), atol=1e-12)
    # The zero pose in UR's base frame: x = a2 + a3, y = -(d4 + d6), z = d1 - d5, tool z along -y.
    T0 = ur_dh_fk(np.zeros(6))
    np.testing.assert_allclose(
        T0[:3, 3], [-0.6127 - 0.57155, -(0.17415 + 0.11655), 0.1807 - 0.11985], atol=1e-12
    )
    np.testing.assert_allclose(T0[:3, 2], [0.0, -1.0, 0.0], atol=1e-12)


def test_mounting_and_tool_offset(robot: RobotModel) -> None:
    q_arm, base_pose = np.zeros(6), np.array([1.0, -2.0, 0.4])
    T_world_base = robot.base_matrix(base_pose)
    T_base_mount = np.linalg.inv(T_world_base) @ frame_in_world(
        robot, "base_link", q_arm, base_pose
    )
    c, s = math.cos(-np.pi / 2), math.sin(-np.pi / 2)
    expected = np.array([[c, -s, 0, 0.158], [s, c, 0, 0.0], [0, 0, 1, 0.766], [0, 0, 0, 1]])
    np.testing.assert_allclose(T_base_mount, expected, atol=1e-12)
    expected_ee = np.eye(4)
    expected_ee[2, 3] = 0.125  # VG10 body 0.105 m + cup 0.020 m along tool0 z
    np.testing.assert_allclose(robot.T_tool0_ee, expected_ee, atol=1e-12)
    for q_arm, base_pose in random_configs(3):
        T_world_tool0 = frame_in_world(robot, "tool0", q_arm, base_pose)
        np.testing.assert_allclose(
            robot.ee_pose(q_arm, base_pose), T_world_tool0 @ robot.T_tool0_ee, atol=1e-12
        )


def test_base_matrix_is_planar_pose() -> None:
    T = RobotModel.base_matrix([1.5, -0.5, np.pi / 2])
    np.testing.assert_allclose(
        T, [[0, -1, 0, 1.5], [1, 0, 0, -0.5], [0, 0, 1, 0], [0, 0, 0, 1]], atol=1e-15
    )
    with pytest.raises(ValueError):
        RobotModel.base_matrix([1.0, 2.0])


def test_fk_agrees_with_mujoco(robot: RobotModel) -> None:
    mj_model = mujoco.MjModel.from_xml_path(str(robot.urdf_path))
    mj_data = mujoco.MjData(mj_model)
    # Every link stays its own body (fusestatic="false"), so frames are addressable by name.
    for name in ("mobile_base_link", "base_link", "tool0", "ee_link", "flange", "ft_frame"):
        assert mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_BODY, name) >= 0, name
    qpos_adr = [int(mj_model.joint(name).qposadr[0]) for name in BASE_JOINTS + ARM_JOINTS]
    moving = [mj_model.body(i).name for i in range(mj_model.nbody) if mj_model.body_dofnum[i] > 0]
    assert all(mj_model.body(name).mass[0] > 0 for name in moving)
    for q_arm, base_pose in random_configs(8):
        mj_data.qpos[:] = 0.0
        mj_data.qpos[qpos_adr] = np.concatenate([base_pose, q_arm])
        mujoco.mj_kinematics(mj_model, mj_data)
        for body, T_pin in (
            ("ee_link", robot.ee_pose(q_arm, base_pose)),
            ("tool0", frame_in_world(robot, "tool0", q_arm, base_pose)),
            ("mobile_base_link", robot.base_matrix(base_pose)),
        ):
            np.testing.assert_allclose(
                mj_data.body(body).xpos, T_pin[:3, 3], atol=1e-6, err_msg=body
            )
            np.testing.assert_allclose(
                mj_data.body(body).xmat.reshape(3, 3), T_pin[:3, :3], atol=1e-6, err_msg=body
            )


# --- Jacobian ----------------------------------------------------------------------------------


def body_twist_fd(T_minus: np.ndarray, T_plus: np.ndarray, T0: np.ndarray, h: float) -> np.ndarray:
    """Central difference of the body twist: (log(T0^-1 T+) - log(T0^-1 T-)) / 2h."""
    log = lambda T: pin.log6(pin.SE3(np.linalg.inv(T0) @ T)).vector  # noqa: E731
    return (log(T_plus) - log(T_minus)) / (2 * h)


def test_jacobian_matches_finite_differences(robot: RobotModel) -> None:
    h = 1e-6
    configs = [*random_configs(6), (np.array(robot.q_arm_nominal), np.array([0.3, -1.2, 2.4]))]
    for q_arm, base_pose in configs:
        T0, J = robot.kinematics(q_arm, base_pose)
        assert J.shape == (6, 9)
        for i in range(6):
            e = np.zeros(6)
            e[i] = h
            fd = body_twist_fd(
                robot.ee_pose(q_arm - e, base_pose), robot.ee_pose(q_arm + e, base_pose), T0, h
            )
            np.testing.assert_allclose(J[:, i], fd, atol=1e-6, err_msg=f"arm column {i}")
        # Base columns: motion along the base's own x and y axes (base frame), then yaw.
        yaw = base_pose[2]
        directions = {
            6: np.array([math.cos(yaw), math.sin(yaw), 0.0]),
            7: np.array([-math.sin(yaw), math.cos(yaw), 0.0]),
            8: np.array([0.0, 0.0, 1.0]),
        }
        for col, d in directions.items():
            fd = body_twist_fd(
                robot.ee_pose(q_arm, base_pose - h * d),
                robot.ee_pose(q_arm, base_pose + h * d),
                T0,
                h,
            )
            np.testing.assert_allclose(J[:, col], fd, atol=1e-6, err_msg=f"base column {col}")


def test_jacobian_does_not_depend_on_base_pose(robot: RobotModel) -> None:
    q_arm = np.array(robot.q_arm_nominal)
    _, J0 = robot.kinematics(q_arm, [0.0, 0.0, 0.0])
    _, J1 = robot.kinematics(q_arm, [4.0, -3.0, 2.5])
    np.testing.assert_allclose(J0, J1, atol=1e-12)
    np.testing.assert_allclose(robot.arm_jacobian(q_arm), J0[:, :6], atol=1e-15)
    # A forward base motion at the nominal posture is pure ee motion along ee z (cup forward).
    np.testing.assert_allclose(J0[:, 6], [0, 0, 1, 0, 0, 0], atol=1e-3)


def test_integrate_is_consistent_with_the_jacobian(robot: RobotModel) -> None:
    rng = np.random.default_rng(RNG_SEED + 1)
    dt = 1e-4
    for q_arm, base_pose in random_configs(4):
        u = rng.uniform(-1, 1, 9)
        state = RobotState(q_arm=q_arm, base_pose=base_pose)
        T0, J = robot.kinematics(q_arm, base_pose)
        nxt = robot.integrate(state, u, dt)
        twist = (
            pin.log6(pin.SE3(np.linalg.inv(T0) @ robot.ee_pose(nxt.q_arm, nxt.base_pose))).vector
            / dt
        )
        np.testing.assert_allclose(twist, J @ u, atol=2e-4 * np.abs(J @ u).max() + 1e-9)


def test_integrate_base_motion() -> None:
    start = RobotState(q_arm=np.zeros(6), base_pose=[1.0, 2.0, np.pi / 2])
    # Forward at 0.5 m/s with the base facing +y: moves along world +y.
    nxt = RobotModel.integrate(start, [0, 0, 0, 0, 0, 0, 0.5, 0.0, 0.0], 2.0)
    np.testing.assert_allclose(nxt.base_pose, [1.0, 3.0, np.pi / 2], atol=1e-12)
    # Constant (v, omega): a circle of radius v/omega; half a turn ends 2 r to the left.
    v, omega = 0.4, 0.8
    T = np.pi / omega
    one = RobotModel.integrate(RobotState(np.zeros(6), [0, 0, 0]), [0] * 6 + [v, 0, omega], T)
    np.testing.assert_allclose(one.base_pose, [0.0, 2 * v / omega, np.pi], atol=1e-12)
    many = RobotState(np.zeros(6), [0, 0, 0])
    for _ in range(100):  # exact exponential: steps compose to the single step
        many = RobotModel.integrate(many, [0.1] * 6 + [v, 0, omega], T / 100)
    np.testing.assert_allclose(many.base_pose, one.base_pose, atol=1e-12)
    np.testing.assert_allclose(many.q_arm, np.full(6, 0.1 * T), atol=1e-12)
    with pytest.raises(ValueError):
        RobotModel.integrate(start, np.zeros(8), 0.01)
    with pytest.raises(ValueError):
        RobotModel.integrate(start, np.zeros(9), -0.01)


# --- footprint, nominal posture -----------------------------------------------------------------


def test_footprint_is_ccw_and_sized(robot: RobotModel) -> None:
    fp = robot.footprint_base
    assert fp.ndim == 2 and fp.shape[1] == 2
    x, y = fp[:, 0], fp[:, 1]
    signed_area = 0.5 * np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y)
    assert signed_area == pytest.approx(0.99 * 0.65)  # positive: counter-clockwise
    np.testing.assert_allclose(fp.max(axis=0) - fp.min(axis=0), [0.99, 0.65])
    np.testing.assert_allclose(fp.mean(axis=0), [0.0, 0.0], atol=1e-12)


def test_nominal_posture(robot: RobotModel) -> None:
    q = robot.q_arm_nominal
    assert q.shape == (6,)
    assert np.all(q > robot.q_arm_lower + 0.5) and np.all(q < robot.q_arm_upper - 0.5)
    base_pose = np.array([2.0, 1.0, -0.7])
    T_base_ee = np.linalg.inv(robot.base_matrix(base_pose)) @ robot.ee_pose(q, base_pose)
    assert 0.9 <= T_base_ee[2, 3] <= 1.0  # comfortable carrying height [m]
    assert T_base_ee[0, 3] > robot.footprint_base[:, 0].max() + 0.3  # ahead of the front edge
    assert abs(T_base_ee[1, 3]) < 0.02  # centred
    assert T_base_ee[:3, 2] @ np.array([1.0, 0.0, 0.0]) > math.cos(math.radians(1.0))  # cup forward
    sigma = np.linalg.svd(robot.arm_jacobian(q), compute_uv=False)
    assert sigma.min() > 0.3  # well away from singularities


# --- inputs ---------------------------------------------------------------------------------------


def test_bad_inputs_raise(robot: RobotModel, tmp_path: Path) -> None:
    with pytest.raises(ValueError):
        robot.kinematics(np.zeros(5), np.zeros(3))
    with pytest.raises(ValueError):
        robot.kinematics(np.zeros(6), np.zeros(4))
    with pytest.raises(ValueError):
        robot.kinematics(np.zeros(6), np.zeros(1))  # would broadcast without the shape check
    with pytest.raises(ValueError):
        robot.kinematics(0.0, np.zeros(3))
    with pytest.raises(ValueError):
        robot.ee_pose([0, 0, np.nan, 0, 0, 0], np.zeros(3))
    with pytest.raises(ValueError):
        RobotState(q_arm=np.zeros(7), base_pose=np.zeros(3))
    with pytest.raises(ValueError):
        RobotState(q_arm=np.zeros(6), base_pose=[0.0, np.inf, 0.0])
    with pytest.raises(FileNotFoundError):
        RobotModel(tmp_path / "missing.urdf")
    broken = tmp_path / "no_ee.urdf"
    broken.write_text(
        generate_urdf.urdf_text().replace('"ee_link"', '"cup_link"'), encoding="utf-8"
    )
    with pytest.raises(ValueError, match="ee_link"):
        RobotModel(broken)
    not_xml = tmp_path / "not_xml.urdf"
    not_xml.write_text("<robot", encoding="utf-8")
    with pytest.raises(ValueError, match="not valid XML"):
        RobotModel(not_xml)


def test_state_is_frozen_and_read_only() -> None:
    q = np.zeros(6)
    state = RobotState(q_arm=q, base_pose=[0.0, 0.0, 0.0])
    q[0] = 1.0  # the state keeps its own copy
    assert state.q_arm[0] == 0.0
    with pytest.raises(ValueError):
        state.q_arm[0] = 1.0
    with pytest.raises(AttributeError):
        state.q_arm = np.ones(6)  # type: ignore[misc]


def test_private_jacobian_equals_kinematics(robot: RobotModel) -> None:
    """The 500 Hz tick's unchecked `_jacobian` is `kinematics`' J, bit for bit."""
    for q_arm, base_pose in random_configs(40, seed=RNG_SEED + 1):
        _, J = robot.kinematics(q_arm, base_pose)
        np.testing.assert_array_equal(robot._jacobian(q_arm, base_pose), J)
        # and it leaves the model usable by the checked entry points
        _T, J_again = robot.kinematics(q_arm, base_pose)
        np.testing.assert_array_equal(J_again, J)


def test_capsule_points_read_the_last_forward_pass(robot: RobotModel) -> None:
    """The capsules' kinematics read the joint placements through one live view of Pinocchio's data
    and the world Jacobian in place (both found on this Pinocchio): after each forward pass their
    end points are the placements' (read joint by joint) applied to the offsets, and the same, bit
    for bit, as with both read anew each call (the fallback where a view is not found)."""
    from proact.robot.model import _placement_copy

    assert robot._placements is not None and not robot._placements.flags.writeable
    assert robot._J_world is not None
    capsules = robot.arm_capsules
    resolved = robot._resolve_capsules(capsules)
    fallback = RobotModel()
    fallback._placements = fallback._J_world = None
    for q_arm, base_pose in random_configs(20, seed=RNG_SEED + 2):
        robot._jacobian(q_arm, base_pose)
        np.testing.assert_array_equal(
            robot._placements, _placement_copy(robot._data, robot._model.njoints)
        )
        np.testing.assert_array_equal(robot._J_world, robot._data.J)
        position, J = robot._capsule_points(resolved)
        for c, joint in enumerate(capsules.joints):
            placement = robot._data.oMi[robot._model.getJointId(joint)]
            for k, offset in enumerate((capsules.start[c], capsules.end[c])):
                np.testing.assert_allclose(position[2 * c + k], placement.act(offset), atol=1e-12)
        fallback._jacobian(q_arm, base_pose)
        position_f, J_f = fallback._capsule_points(fallback._resolve_capsules(capsules))
        np.testing.assert_array_equal(position_f, position)
        np.testing.assert_array_equal(J_f, J)


def test_vector_checks_entries_not_only_their_sum() -> None:
    # finite entries whose sum overflows are fine; a NaN or inf anywhere is not
    state = RobotState(q_arm=[1e308, 1e308, 0, 0, 0, 0], base_pose=[0.0, 0.0, 0.0])
    assert state.q_arm[0] == 1e308
    for bad in (np.nan, np.inf, -np.inf):
        with pytest.raises(ValueError, match="non-finite"):
            RobotState(q_arm=[0, 0, 0, bad, 0, 0], base_pose=[0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="non-finite"):
        RobotModel.integrate(state, [0, 0, 0, 0, 0, 0, np.inf, -np.inf, 0], 0.002)
