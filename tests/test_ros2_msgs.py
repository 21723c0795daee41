"""The DDS message types put the same bytes on the wire as ROS 2 does: every type's CDR from
cyclonedds equals `rosbags`' ROS 2 serializer's for the same values, and decodes back."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("cyclonedds")
rosbags_typesys = pytest.importorskip("rosbags.typesys")

from proact.ros2 import msgs as m  # noqa: E402

TS = rosbags_typesys.get_typestore(rosbags_typesys.Stores.ROS2_HUMBLE)
T = TS.types


def _r_time(sec, nsec):
    return T["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec)


def _r_header(sec, nsec, frame):
    return T["std_msgs/msg/Header"](stamp=_r_time(sec, nsec), frame_id=frame)


def _r_vec(x, y, z):
    return T["geometry_msgs/msg/Vector3"](x=x, y=y, z=z)


def _r_pose(p, q):
    return T["geometry_msgs/msg/Pose"](
        position=T["geometry_msgs/msg/Point"](x=p[0], y=p[1], z=p[2]),
        orientation=T["geometry_msgs/msg/Quaternion"](x=q[0], y=q[1], z=q[2], w=q[3]),
    )


def _d_header(sec, nsec, frame):
    return m.Header(stamp=m.Time(sec=sec, nanosec=nsec), frame_id=frame)


def _d_pose(p, q):
    return m.Pose(position=m.Point(*p), orientation=m.Quaternion(*q))


def _check(dds_msg, ros_msg, typename):
    ours = bytes(dds_msg.serialize(use_version_2=False))
    theirs = bytes(TS.serialize_cdr(ros_msg, typename))
    assert ours[:4] == b"\x00\x01\x00\x00"  # CDR little endian, as ROS 2 writes it
    assert ours == theirs, f"{typename}: bytes differ\n ours   {ours.hex()}\n theirs {theirs.hex()}"
    assert type(dds_msg).deserialize(theirs) == dds_msg


RNG = np.random.default_rng(3)
COV = [float(v) for v in RNG.normal(size=36)]
COV2 = [float(v) for v in RNG.normal(size=36)]


def test_type_names_are_ros2_dds_names():
    assert m.JointState.__idl_typename__ == "sensor_msgs::msg::dds_::JointState_"
    assert m.Odometry.__idl_typename__ == "nav_msgs::msg::dds_::Odometry_"
    assert m.Float64MultiArray.__idl_typename__ == "std_msgs::msg::dds_::Float64MultiArray_"
    assert m.dds_topic_name("/ft_sensor/wrench") == "rt/ft_sensor/wrench"
    with pytest.raises(ValueError, match="absolute"):
        m.dds_topic_name("cmd_vel")


@pytest.mark.parametrize("sec,nsec", [(0, 0), (1_765_000_000, 999_999_999), (-3, 7)])
def test_time(sec, nsec):
    _check(m.Time(sec=sec, nanosec=nsec), _r_time(sec, nsec), "builtin_interfaces/msg/Time")


@pytest.mark.parametrize("frame", ["", "b", "base_link", "a_frame_name_of_odd_length"])
def test_header(frame):
    _check(_d_header(12, 345, frame), _r_header(12, 345, frame), "std_msgs/msg/Header")


@pytest.mark.parametrize("n", [0, 1, 6, 7])
def test_joint_state(n):
    names = [f"joint_{i}" + "x" * i for i in range(n)]
    pos = [float(v) for v in RNG.normal(size=n)]
    vel = [float(v) for v in RNG.normal(size=n)]
    eff = [float(v) for v in RNG.normal(size=max(0, n - 1))]  # lengths may differ (ROS allows it)
    ours = m.JointState(
        header=_d_header(5, 6, "base"), name=names, position=pos, velocity=vel, effort=eff
    )
    theirs = T["sensor_msgs/msg/JointState"](
        header=_r_header(5, 6, "base"),
        name=names,
        position=np.array(pos, dtype=np.float64),
        velocity=np.array(vel, dtype=np.float64),
        effort=np.array(eff, dtype=np.float64),
    )
    _check(ours, theirs, "sensor_msgs/msg/JointState")


@pytest.mark.parametrize("frame,child", [("odom", "base_link"), ("o", "bl_"), ("", "")])
def test_odometry(frame, child):
    p, q = (1.5, -2.25, 0.0), (0.0, 0.0, 0.38268343, 0.92387953)
    lin, ang = (0.3, -0.1, 0.0), (0.0, 0.0, 0.7)
    ours = m.Odometry(
        header=_d_header(9, 10, frame),
        child_frame_id=child,
        pose=m.PoseWithCovariance(pose=_d_pose(p, q), covariance=COV),
        twist=m.TwistWithCovariance(
            twist=m.Twist(m.Vector3(*lin), m.Vector3(*ang)), covariance=COV2
        ),
    )
    theirs = T["nav_msgs/msg/Odometry"](
        header=_r_header(9, 10, frame),
        child_frame_id=child,
        pose=T["geometry_msgs/msg/PoseWithCovariance"](
            pose=_r_pose(p, q), covariance=np.array(COV)
        ),
        twist=T["geometry_msgs/msg/TwistWithCovariance"](
            twist=T["geometry_msgs/msg/Twist"](linear=_r_vec(*lin), angular=_r_vec(*ang)),
            covariance=np.array(COV2),
        ),
    )
    _check(ours, theirs, "nav_msgs/msg/Odometry")


@pytest.mark.parametrize("frame", ["tool0", "ft_sensor_link_"])
def test_wrench_stamped(frame):
    f, tau = (1.0, -2.5, 30.125), (0.5, 0.25, -0.75)
    ours = m.WrenchStamped(
        header=_d_header(1, 2, frame), wrench=m.Wrench(m.Vector3(*f), m.Vector3(*tau))
    )
    theirs = T["geometry_msgs/msg/WrenchStamped"](
        header=_r_header(1, 2, frame),
        wrench=T["geometry_msgs/msg/Wrench"](force=_r_vec(*f), torque=_r_vec(*tau)),
    )
    _check(ours, theirs, "geometry_msgs/msg/WrenchStamped")


@pytest.mark.parametrize("frame", ["map", "world_"])
def test_pose_stamped(frame):
    p, q = (3.0, 4.0, 0.95), (0.1, -0.2, 0.3, 0.9)
    ours = m.PoseStamped(header=_d_header(100, 200, frame), pose=_d_pose(p, q))
    theirs = T["geometry_msgs/msg/PoseStamped"](
        header=_r_header(100, 200, frame), pose=_r_pose(p, q)
    )
    _check(ours, theirs, "geometry_msgs/msg/PoseStamped")


def test_twist():
    lin, ang = (0.25, -0.5, 0.0), (0.0, 0.0, -1.25)
    ours = m.Twist(linear=m.Vector3(*lin), angular=m.Vector3(*ang))
    theirs = T["geometry_msgs/msg/Twist"](linear=_r_vec(*lin), angular=_r_vec(*ang))
    _check(ours, theirs, "geometry_msgs/msg/Twist")


@pytest.mark.parametrize(
    "dims,n", [([], 0), ([("joints", 6, 6)], 6), ([("a", 2, 6), ("bcd", 3, 3)], 9)]
)
def test_float64_multi_array(dims, n):
    data = [float(v) for v in RNG.normal(size=n)]
    ours = m.Float64MultiArray(
        layout=m.MultiArrayLayout(
            dim=[m.MultiArrayDimension(label=a, size=b, stride=c) for a, b, c in dims],
            data_offset=3,
        ),
        data=data,
    )
    theirs = T["std_msgs/msg/Float64MultiArray"](
        layout=T["std_msgs/msg/MultiArrayLayout"](
            dim=[
                T["std_msgs/msg/MultiArrayDimension"](label=a, size=b, stride=c) for a, b, c in dims
            ],
            data_offset=3,
        ),
        data=np.array(data, dtype=np.float64),
    )
    _check(ours, theirs, "std_msgs/msg/Float64MultiArray")


def test_stamps_round_trip_exactly():
    for t_ns in (0, 1, 1_765_432_100_123_456_789, -1):
        assert m.stamp_to_ns(m.stamp_from_ns(t_ns)) == t_ns
    assert m.stamp_from_ns(-1) == m.Time(sec=-1, nanosec=999_999_999)
