"""`DdsRobotInterface` converts as `RobotObservation` defines: joints by name in the file's order,
odometry (x, y, yaw) with a continuous yaw, the wrench carried from the F/T frame to ``ee``,
mocap poses and their time; commands as Float64MultiArray + Twist, zeroed or scaled when bad.
A fake robot (plain DDS writers and readers) on a loopback domain of its own."""

from __future__ import annotations

import math
import os
import time

import numpy as np
import pytest

pytest.importorskip("cyclonedds")

from proact.geometry.lie import adjoint
from proact.ros2 import msgs as m
from proact.ros2.dds import make_reader, make_writer, participant
from proact.ros2.interface import DdsRobotInterface
from proact.ros2.robot_file import SENSOR_TOPICS, resolve_robot_file

NS = 1_000_000_000
T0 = 1_765_000_000 * NS + 123  # an epoch-sized stamp: t must come out exact


@pytest.fixture(scope="module")
def rig():
    import dataclasses

    robot = resolve_robot_file("mmo700_ur10e")
    worker = int(os.environ.get("PYTEST_XDIST_WORKER", "gw0")[2:] or 0) % 4
    robot = dataclasses.replace(
        robot, domain_id=220 + worker
    )  # apart from test_ros2_loopback's 100..219
    bridge = DdsRobotInterface(robot, loopback=True)
    dp = participant(robot.domain_id, loopback=True)
    writers = {r: make_writer(dp, robot.topics[r]) for r in SENSOR_TOPICS}
    readers = {r: make_reader(dp, robot.topics[r]) for r in ("arm_command", "base_command")}
    _repeat_until_seen(
        robot, bridge, writers, T0
    )  # discovery done, t = 0 at T0 (each test may run alone)
    bridge.start()
    return robot, bridge, writers, readers


def _header(t_ns, frame):
    return m.Header(stamp=m.stamp_from_ns(t_ns), frame_id=frame)


def _publish(
    robot,
    w,
    t_ns,
    *,
    yaw=0.3,
    wrench_ft=(1.0, 2.0, 3.0, 0.1, 0.2, 0.3),
    joint_order=None,
    odom_frame=None,
    nan_joint=False,
):
    f = robot.frames
    names = [*robot.joints, "finger_joint"]
    q = [0.1 * (i + 1) for i in range(6)] + [9.0]
    qd = [-0.01 * (i + 1) for i in range(6)] + [9.0]
    if nan_joint:
        q[2] = float("nan")
    order = joint_order or list(range(7))
    w["joint_states"].write(
        m.JointState(
            header=_header(t_ns, ""),
            name=[names[i] for i in order],
            position=[q[i] for i in order],
            velocity=[qd[i] for i in order],
        )
    )
    w["odometry"].write(
        m.Odometry(
            header=_header(t_ns, odom_frame or f.odom),
            child_frame_id=f.base,
            pose=m.PoseWithCovariance(
                pose=m.Pose(position=m.Point(1.0, 2.0, 0.0), orientation=m.quaternion_from_yaw(yaw))
            ),
            twist=m.TwistWithCovariance(
                twist=m.Twist(m.Vector3(0.2, -0.1, 0.0), m.Vector3(0.0, 0.0, 0.05))
            ),
        )
    )
    fx, fy, fz, tx, ty, tz = wrench_ft
    w["wrench"].write(
        m.WrenchStamped(
            header=_header(t_ns, f.ft_sensor),
            wrench=m.Wrench(m.Vector3(fx, fy, fz), m.Vector3(tx, ty, tz)),
        )
    )
    for role, x in (("mocap_object", 3.0), ("mocap_robot_base", 1.0)):
        w[role].write(
            m.PoseStamped(
                header=_header(t_ns - 4 * 1_000_000, f.world),
                pose=m.Pose(m.Point(x, 2.0, 0.95), m.Quaternion(0.0, 0.0, 0.0, 1.0)),
            )
        )


def _poll_until(bridge, t_ns, timeout=5.0):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        bridge.poll()
        if (
            bridge.streams["joint_states"].stamp_ns == t_ns
            and bridge.streams["wrench"].stamp_ns == t_ns
            and bridge.streams["odometry"].stamp_ns == t_ns
        ):
            return
        time.sleep(0.002)
    raise AssertionError(f"no data: {bridge.health()}")


def _repeat_until_seen(robot, bridge, w, t_ns, **kw):
    """Publish (again, discovery may still be under way) until the bridge has tick `t_ns`."""
    for _ in range(100):
        _publish(robot, w, t_ns, **kw)
        try:
            _poll_until(bridge, t_ns, timeout=0.05)
            return
        except AssertionError:
            pass
    raise AssertionError(f"no data: {bridge.health()}")


def test_observation_units_frames_and_order(rig):
    robot, bridge, w, _ = rig
    t1 = T0 + 2_000_000
    _publish(robot, w, t1, yaw=0.3, joint_order=[6, 5, 4, 3, 2, 1, 0])  # any order, extra joints
    _poll_until(bridge, t1)
    assert bridge.health() is None
    obs = bridge.read()
    assert obs.t == 0.002  # exact, from integer nanoseconds
    np.testing.assert_allclose(obs.q_arm, [0.1, 0.2, 0.3, 0.4, 0.5, 0.6])
    np.testing.assert_allclose(obs.qdot_arm, [-0.01, -0.02, -0.03, -0.04, -0.05, -0.06])
    np.testing.assert_allclose(obs.base_pose_odom, [1.0, 2.0, 0.3], atol=1e-12)
    np.testing.assert_allclose(obs.base_twist, [0.2, -0.1, 0.05])
    # the wrench in tool0 carried to ee (0.125 m along z): the torque picks up r x f
    expected = adjoint(robot.frames.T_ft_ee).T @ np.array([1.0, 2.0, 3.0, 0.1, 0.2, 0.3])
    np.testing.assert_allclose(obs.wrench_ee, expected, atol=1e-12)
    f = np.array([1.0, 2.0, 3.0])
    np.testing.assert_allclose(
        obs.wrench_ee[3:], [0.1, 0.2, 0.3] - np.cross([0, 0, 0.125], f), atol=1e-12
    )
    np.testing.assert_allclose(obs.mocap["object"], [3.0, 2.0, 0.95, 0, 0, 0, 1])
    assert obs.mocap["t_mocap"] == pytest.approx(0.002 - 0.004, abs=1e-12)


def test_odometry_yaw_stays_continuous_across_pi(rig):
    robot, bridge, w, _ = rig
    yaws = [
        3.0,
        3.1,
        -3.1,
        -3.0,
    ]  # the robot turns on past π: the message wraps, the reading must not
    got = []
    for k, yaw in enumerate(yaws):
        t = T0 + (10 + k) * 2_000_000
        _publish(robot, w, t, yaw=yaw)
        _poll_until(bridge, t)
        got.append(bridge.read().base_pose_odom[2])
    np.testing.assert_allclose(np.diff(got), [0.1, 2 * math.pi - 6.2, 0.1], atol=1e-9)


def test_bad_data_is_a_fault_that_names_the_stream(rig):
    robot, bridge, w, _ = rig
    t = T0 + 40 * 2_000_000
    _publish(robot, w, t, nan_joint=True)
    time.sleep(0.05)
    bridge.poll()
    assert "joint_states" in bridge.health() and "non-finite" in bridge.health()
    t += 2_000_000
    _publish(robot, w, t, odom_frame="world")
    time.sleep(0.05)
    bridge.poll()
    assert "odometry" in bridge.health() and "'world'" in bridge.health()
    t += 2_000_000
    _publish(robot, w, t)
    _poll_until(bridge, t)
    assert bridge.health() is None
    time.sleep(robot.limits.max_age_s["joint_states"] + 0.01)  # nothing new: stale
    assert "joint_states" in bridge.health() and "max_age_s" in bridge.health()


def _commands(readers, timeout=5.0):
    end = time.monotonic() + timeout
    arm = base = None
    while time.monotonic() < end and (arm is None or base is None):
        a = [s for s in readers["arm_command"].take(N=10) if isinstance(s, m.Float64MultiArray)]
        b = [s for s in readers["base_command"].take(N=10) if isinstance(s, m.Twist)]
        arm = a[-1] if a else arm
        base = b[-1] if b else base
        time.sleep(0.002)
    return arm, base


def test_commands_go_out_as_the_drivers_expect_them(rig):
    _robot, bridge, _, readers = rig
    for _ in range(200):  # until the command readers are matched
        bridge.send(np.arange(1, 10) * 0.01)
        arm, base = _commands(readers, timeout=0.02)
        if arm is not None and base is not None:
            break
    np.testing.assert_allclose(arm.data, [0.01, 0.02, 0.03, 0.04, 0.05, 0.06])
    assert (base.linear.x, base.linear.y, base.linear.z) == (0.07, 0.08, 0.0)
    assert (base.angular.x, base.angular.y, base.angular.z) == (0.0, 0.0, 0.09)
    # beyond the limits (base v_x 0.8 m/s): scaled as a whole, the direction kept
    u = np.array([0.2, 0, 0, 0, 0, 0, 1.6, 0.4, 0.0])
    bridge.send(u)
    arm, base = _commands(readers)
    assert bridge.last_command_scaled
    np.testing.assert_allclose([*arm.data, base.linear.x, base.linear.y, base.angular.z], u / 2.0)
    # not 9 finite numbers: zero, counted
    n = bridge.n_invalid_commands
    bridge.send([0.1, float("nan"), 0, 0, 0, 0, 0, 0, 0])
    arm, base = _commands(readers)
    assert bridge.n_invalid_commands == n + 1
    assert list(arm.data) == [0.0] * 6 and base.linear.x == 0.0


def test_failed_command_writes_are_counted_then_stop_the_robot(rig):
    from cyclonedds.core import DDSException

    from proact.ros2.interface import MAX_CONSECUTIVE_WRITE_FAILURES

    robot, bridge, w, _ = rig

    class Refusing:
        def write(self, msg):
            raise DDSException(DDSException.DDS_RETCODE_TIMEOUT, "acknowledgements overdue")

    real = bridge._base_writer
    bridge._base_writer = Refusing()
    try:
        t = T0 + 60 * 2_000_000
        for k in range(MAX_CONSECUTIVE_WRITE_FAILURES):
            _publish(robot, w, t + k * 2_000_000)
            _poll_until(bridge, t + k * 2_000_000)
            assert bridge.health() is None  # a failed write or a few are not a stop
            bridge.send(np.zeros(9))  # does not raise
        assert "commands" in bridge.health() and "acknowledgements overdue" in bridge.health()
    finally:
        bridge._base_writer = real
    bridge.send(np.zeros(9))
    assert (
        bridge.consecutive_write_failures == 0
        and bridge.n_write_failures == MAX_CONSECUTIVE_WRITE_FAILURES
    )
