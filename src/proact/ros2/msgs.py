"""The ROS 2 standard messages PROACT exchanges with a robot, as Cyclone DDS IDL types.

A ROS 2 node on ``rmw_cyclonedds_cpp`` puts message ``pkg/msg/Name`` on the wire as the DDS type
``pkg::msg::dds_::Name_`` and topic ``/a/b`` as the DDS topic ``rt/a/b``; the payload is plain
(XCDR1, "CDR") little-endian CDR of the message's fields in order. The structs below declare the
same fields with the same IDL types, so a ROS 2 system on the same domain sees ordinary topics
and this process needs no ``rclpy``. The wire format is checked field for field against
`rosbags`' ROS 2 serializer (tests/test_ros2_msgs.py).

Writers and readers must use XCDR1 (`XCDR1_QOS`): ROS 2 Humble and Jazzy's Cyclone RMW speaks
XCDR1 only, and the 8-byte alignment of float64 differs between XCDR1 and XCDR2.

Helpers convert between these messages and PROACT's arrays (SI units, quaternions ``(x, y, z, w)``
as in ``docs/conventions.md``; ROS messages use the same order).
"""

# no `from __future__ import annotations`: cyclonedds reads the field types at class creation
from dataclasses import dataclass, field

from cyclonedds.idl import IdlStruct
from cyclonedds.idl.types import array, float64, int32, sequence, uint32
from cyclonedds.qos import Policy

from proact.errors import InputError
from proact.geometry.lie import quat_xyzw_from_yaw, yaw_from_quat_xyzw

__all__ = [
    "ROS_TOPIC_PREFIX",
    "XCDR1_QOS",
    "Float64MultiArray",
    "Header",
    "JointState",
    "MultiArrayDimension",
    "MultiArrayLayout",
    "Odometry",
    "PoseStamped",
    "Time",
    "Twist",
    "WrenchStamped",
    "dds_topic_name",
    "stamp_from_ns",
    "stamp_to_ns",
]

#: ROS 2's prefix of a topic's DDS name (``/cmd_vel`` → ``rt/cmd_vel``).
ROS_TOPIC_PREFIX = "rt"

#: The data-representation policy every PROACT writer and reader uses (see the module docstring).
XCDR1_QOS = Policy.DataRepresentation(use_cdrv0_representation=True)


def dds_topic_name(ros_topic: str) -> str:
    """The DDS topic of a ROS 2 topic name: ``"/cmd_vel"`` → ``"rt/cmd_vel"``. The name must be
    absolute (a robot file names topics as ``ros2 topic list`` shows them)."""
    if not ros_topic.startswith("/") or ros_topic.endswith("/") or "//" in ros_topic:
        raise InputError(
            f"ROS 2 topic {ros_topic!r}: expected an absolute name like '/joint_states'"
        )
    return ROS_TOPIC_PREFIX + ros_topic


# ------------------------------------------------------------- builtin_interfaces, std_msgs


@dataclass
class Time(IdlStruct, typename="builtin_interfaces::msg::dds_::Time_"):
    sec: int32 = 0
    nanosec: uint32 = 0


@dataclass
class Header(IdlStruct, typename="std_msgs::msg::dds_::Header_"):
    stamp: Time = field(default_factory=Time)
    frame_id: str = ""


@dataclass
class MultiArrayDimension(IdlStruct, typename="std_msgs::msg::dds_::MultiArrayDimension_"):
    label: str = ""
    size: uint32 = 0
    stride: uint32 = 0


@dataclass
class MultiArrayLayout(IdlStruct, typename="std_msgs::msg::dds_::MultiArrayLayout_"):
    dim: sequence[MultiArrayDimension] = field(default_factory=list)
    data_offset: uint32 = 0


@dataclass
class Float64MultiArray(IdlStruct, typename="std_msgs::msg::dds_::Float64MultiArray_"):
    layout: MultiArrayLayout = field(default_factory=MultiArrayLayout)
    data: sequence[float64] = field(default_factory=list)


# --------------------------------------------------------------------------- geometry_msgs


@dataclass
class Vector3(IdlStruct, typename="geometry_msgs::msg::dds_::Vector3_"):
    x: float64 = 0.0
    y: float64 = 0.0
    z: float64 = 0.0


@dataclass
class Point(IdlStruct, typename="geometry_msgs::msg::dds_::Point_"):
    x: float64 = 0.0
    y: float64 = 0.0
    z: float64 = 0.0


@dataclass
class Quaternion(IdlStruct, typename="geometry_msgs::msg::dds_::Quaternion_"):
    x: float64 = 0.0
    y: float64 = 0.0
    z: float64 = 0.0
    w: float64 = 1.0  # the ROS message's default: the identity rotation


@dataclass
class Pose(IdlStruct, typename="geometry_msgs::msg::dds_::Pose_"):
    position: Point = field(default_factory=Point)
    orientation: Quaternion = field(default_factory=Quaternion)


@dataclass
class PoseStamped(IdlStruct, typename="geometry_msgs::msg::dds_::PoseStamped_"):
    header: Header = field(default_factory=Header)
    pose: Pose = field(default_factory=Pose)


@dataclass
class PoseWithCovariance(IdlStruct, typename="geometry_msgs::msg::dds_::PoseWithCovariance_"):
    pose: Pose = field(default_factory=Pose)
    covariance: array[float64, 36] = field(default_factory=lambda: [0.0] * 36)


@dataclass
class Twist(IdlStruct, typename="geometry_msgs::msg::dds_::Twist_"):
    linear: Vector3 = field(default_factory=Vector3)
    angular: Vector3 = field(default_factory=Vector3)


@dataclass
class TwistWithCovariance(IdlStruct, typename="geometry_msgs::msg::dds_::TwistWithCovariance_"):
    twist: Twist = field(default_factory=Twist)
    covariance: array[float64, 36] = field(default_factory=lambda: [0.0] * 36)


@dataclass
class Wrench(IdlStruct, typename="geometry_msgs::msg::dds_::Wrench_"):
    force: Vector3 = field(default_factory=Vector3)
    torque: Vector3 = field(default_factory=Vector3)


@dataclass
class WrenchStamped(IdlStruct, typename="geometry_msgs::msg::dds_::WrenchStamped_"):
    header: Header = field(default_factory=Header)
    wrench: Wrench = field(default_factory=Wrench)


# --------------------------------------------------------------------------- sensor_msgs, nav_msgs


@dataclass
class JointState(IdlStruct, typename="sensor_msgs::msg::dds_::JointState_"):
    header: Header = field(default_factory=Header)
    name: sequence[str] = field(default_factory=list)
    position: sequence[float64] = field(default_factory=list)
    velocity: sequence[float64] = field(default_factory=list)
    effort: sequence[float64] = field(default_factory=list)


@dataclass
class Odometry(IdlStruct, typename="nav_msgs::msg::dds_::Odometry_"):
    header: Header = field(default_factory=Header)
    child_frame_id: str = ""
    pose: PoseWithCovariance = field(default_factory=PoseWithCovariance)
    twist: TwistWithCovariance = field(default_factory=TwistWithCovariance)


# --------------------------------------------------------------------------- conversions

_NS = 1_000_000_000


def stamp_from_ns(t_ns: int) -> Time:
    """A ROS time from integer nanoseconds (``sec`` floors, so ``nanosec`` is in [0, 1e9))."""
    sec, nsec = divmod(int(t_ns), _NS)
    if not -(2**31) <= sec < 2**31:
        raise ValueError(f"time {t_ns} ns: out of the int32 seconds of builtin_interfaces/Time")
    return Time(sec=sec, nanosec=nsec)


def stamp_to_ns(stamp: Time) -> int:
    """Integer nanoseconds of a ROS time (exact: differences of stamps lose nothing)."""
    return int(stamp.sec) * _NS + int(stamp.nanosec)


def yaw_from_quaternion(q: Quaternion) -> float:
    """Rotation about z of a quaternion (rad, in (-π, π]), as REP-103/105 planar odometry uses
    it."""
    return yaw_from_quat_xyzw(q.x, q.y, q.z, q.w)


def quaternion_from_yaw(yaw: float) -> Quaternion:
    x, y, z, w = quat_xyzw_from_yaw(yaw)
    return Quaternion(x=x, y=y, z=z, w=w)
