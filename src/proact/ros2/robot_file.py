"""The robot file: how a ROS 2 robot offers what `RobotInterface` needs (YAML → frozen dataclasses).

One file names, for one robot, the topics (ROS names, QoS, nominal rates), the arm's joint names
in PROACT's order (``u[:6]``, base to wrist 3), the frames (REP-105: ``map`` the motion-capture
world, ``odom``, ``base_link``; the F/T sensor's frame and where ``ee`` sits in it), the command
limits, the watchdog's maximum sensor ages, the driver-side command timeout the simulator imitates,
and the DDS domain. The shipped example is ``robots/mmo700_ur10e.yaml`` (`builtin_robot_file`);
docs/robot_bridge.md has the whole schema.

Errors name the file and the field: ``robot.yaml: topics.wrench: missing``,
``robot.yaml: limits.max_age_s.joint_states: must be > 0, got -1``. Unknown keys are errors too
(a misspelt ``max_age_s`` must not fall back to a default silently).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from proact.config_files import read_mapping_file
from proact.errors import ConfigError
from proact.rates import CONTROL_RATE_HZ

__all__ = [
    "COMMAND_TOPICS",
    "SENSOR_TOPICS",
    "TOPIC_TYPES",
    "FramesSpec",
    "LimitsSpec",
    "RobotFile",
    "TopicSpec",
    "builtin_robot_file",
    "load_robot_file",
    "parse_robot_file",
    "resolve_robot_file",
]

#: The streams a controller reads (the watchdog watches each) and the commands it writes.
SENSOR_TOPICS = ("joint_states", "odometry", "wrench", "mocap_object", "mocap_robot_base")
COMMAND_TOPICS = ("arm_command", "base_command")
#: The ROS 2 message type of each topic role (fixed: the bridge converts exactly these).
TOPIC_TYPES = {
    "joint_states": "sensor_msgs/msg/JointState",
    "odometry": "nav_msgs/msg/Odometry",
    "wrench": "geometry_msgs/msg/WrenchStamped",
    "mocap_object": "geometry_msgs/msg/PoseStamped",
    "mocap_robot_base": "geometry_msgs/msg/PoseStamped",
    "arm_command": "std_msgs/msg/Float64MultiArray",
    "base_command": "geometry_msgs/msg/Twist",
}
RELIABILITY = ("reliable", "best_effort")
N_ARM_JOINTS = 6


@dataclass(frozen=True)
class TopicSpec:
    """One topic: its ROS name (``/joint_states``), QoS and nominal rate (Hz; commands: the
    control rate)."""

    role: str
    name: str
    reliability: str
    depth: int
    rate_hz: float

    @property
    def msg_type(self) -> str:
        return TOPIC_TYPES[self.role]


@dataclass(frozen=True)
class FramesSpec:
    """Frame ids as the robot's messages carry them (REP-105) and the F/T mounting.

    ``world`` is the motion-capture frame (REP-105's ``map``); ``odom`` and ``base`` the
    odometry's ``header.frame_id`` and ``child_frame_id``; ``ft_sensor`` the wrench's frame id;
    ``T_ft_ee`` (4, 4) the pose of PROACT's ``ee`` frame (the suction cup's face) in the F/T frame,
    so ``wrench_ee = Ad(T_ft_ee)^T wrench_ft``."""

    world: str
    odom: str
    base: str
    ft_sensor: str
    T_ft_ee_rows: tuple[
        tuple[float, ...], ...
    ]  # rows of T_ft_ee (a tuple: the dataclass stays comparable)

    @property
    def T_ft_ee(self) -> NDArray[np.float64]:
        return np.array(self.T_ft_ee_rows)

    @property
    def ft_is_ee(self) -> bool:
        """True when the sensor reports in ``ee`` itself (no transform needed)."""
        return bool(np.array_equal(self.T_ft_ee, np.eye(4)))


@dataclass(frozen=True)
class LimitsSpec:
    """Command limits (|u_i| at most, rad/s ×6, m/s ×2, rad/s: a command beyond them is scaled
    down as a whole and logged), the watchdog's maximum age per sensor stream (s), and the
    drivers' command timeout (s: with no command for this long they stop; the simulator imitates
    it)."""

    u_max: tuple[float, ...]
    max_age_s: dict[str, float]
    command_timeout_s: float


@dataclass(frozen=True)
class RobotFile:
    """A parsed robot file (see the module docstring)."""

    name: str
    source: str
    domain_id: int
    control_rate_hz: float
    joints: tuple[str, ...]
    frames: FramesSpec
    topics: dict[str, TopicSpec]
    limits: LimitsSpec
    ft_zero_s: float  # seconds of F/T readings averaged into the bias at the trial start (0: none)

    @property
    def control_dt(self) -> float:
        return 1.0 / self.control_rate_hz


# --------------------------------------------------------------------------- parsing


class _Where:
    def __init__(self, source: str) -> None:
        self.source = source

    def error(self, field: str, what: str) -> ConfigError:
        return ConfigError(f"{self.source}: {field}: {what}")


def _mapping(
    w: _Where, field: str, value: Any, allowed: tuple[str, ...], required: tuple[str, ...]
) -> dict:
    if not isinstance(value, dict):
        raise w.error(field or "(top level)", f"expected a mapping, got {type(value).__name__}")
    prefix = f"{field}." if field else ""
    for key in value:
        if key not in allowed:
            raise w.error(f"{prefix}{key}", f"unknown key (allowed: {', '.join(allowed)})")
    for key in required:
        if key not in value:
            raise w.error(f"{prefix}{key}", "missing")
    return value


def _number(
    w: _Where, field: str, value: Any, *, positive: bool = True, allow_zero: bool = False
) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise w.error(field, f"must be a finite number, got {value!r}")
    if positive and (value < 0 or (value == 0 and not allow_zero)):
        raise w.error(field, f"must be {'>= 0' if allow_zero else '> 0'}, got {value!r}")
    return float(value)


def _string(w: _Where, field: str, value: Any) -> str:
    if not isinstance(value, str) or not value.strip():
        raise w.error(field, f"must be a non-empty string, got {value!r}")
    return value


def _numbers(w: _Where, field: str, value: Any, n: int) -> list[float]:
    if not isinstance(value, (list, tuple)) or len(value) != n:
        raise w.error(field, f"expected a list of {n} numbers, got {value!r}")
    return [_number(w, f"{field}[{i}]", v, positive=False) for i, v in enumerate(value)]


def _topic(w: _Where, role: str, value: Any) -> TopicSpec:
    field = f"topics.{role}"
    if isinstance(value, str):
        value = {"name": value}
    d = _mapping(w, field, value, ("name", "type", "reliability", "depth", "rate_hz"), ("name",))
    name = _string(w, f"{field}.name", d["name"])
    if (
        not name.startswith("/")
        or name.endswith("/")
        or "//" in name
        or any(c.isspace() for c in name)
    ):
        raise w.error(
            f"{field}.name",
            f"expected an absolute ROS 2 topic name like '/joint_states', got {name!r}",
        )
    if "type" in d and d["type"] != TOPIC_TYPES[role]:
        raise w.error(
            f"{field}.type", f"the bridge reads {role} as {TOPIC_TYPES[role]}, got {d['type']!r}"
        )
    sensor = role in SENSOR_TOPICS
    reliability = d.get("reliability", "best_effort" if sensor else "reliable")
    if reliability not in RELIABILITY:
        raise w.error(
            f"{field}.reliability", f"must be one of {', '.join(RELIABILITY)}, got {reliability!r}"
        )
    depth = d.get("depth", 1 if sensor else 10)
    if isinstance(depth, bool) or not isinstance(depth, int) or depth < 1:
        raise w.error(
            f"{field}.depth", f"must be an integer >= 1 (history keep-last depth), got {depth!r}"
        )
    if sensor and "rate_hz" not in d:
        raise w.error(f"{field}.rate_hz", "missing (the rate the robot publishes it at)")
    rate = _number(w, f"{field}.rate_hz", d.get("rate_hz", CONTROL_RATE_HZ))
    return TopicSpec(role, name, reliability, depth, rate)


def _quat_matrix(q: list[float]) -> NDArray[np.float64]:
    x, y, z, qw = (v / math.sqrt(sum(c * c for c in q)) for v in q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * qw), 2 * (x * z + y * qw)],
            [2 * (x * y + z * qw), 1 - 2 * (x * x + z * z), 2 * (y * z - x * qw)],
            [2 * (x * z - y * qw), 2 * (y * z + x * qw), 1 - 2 * (x * x + y * y)],
        ]
    )


def _frames(w: _Where, value: Any) -> FramesSpec:
    d = _mapping(
        w,
        "frames",
        value,
        ("world", "odom", "base", "ft_sensor", "ee_in_ft_sensor"),
        ("world", "odom", "base", "ft_sensor"),
    )
    names = {k: _string(w, f"frames.{k}", d[k]) for k in ("world", "odom", "base", "ft_sensor")}
    T = np.eye(4)
    if "ee_in_ft_sensor" in d:
        e = _mapping(
            w, "frames.ee_in_ft_sensor", d["ee_in_ft_sensor"], ("xyz", "quat_xyzw"), ("xyz",)
        )
        T[:3, 3] = _numbers(w, "frames.ee_in_ft_sensor.xyz", e["xyz"], 3)
        if "quat_xyzw" in e:
            q = _numbers(w, "frames.ee_in_ft_sensor.quat_xyzw", e["quat_xyzw"], 4)
            if math.sqrt(sum(c * c for c in q)) < 1e-6:
                raise w.error(
                    "frames.ee_in_ft_sensor.quat_xyzw",
                    f"must be a unit quaternion (x, y, z, w), got {q}",
                )
            if q != [0.0, 0.0, 0.0, 1.0]:
                T[:3, :3] = _quat_matrix(q)
    return FramesSpec(T_ft_ee_rows=tuple(tuple(float(v) for v in row) for row in T), **names)


def _limits(w: _Where, value: Any) -> LimitsSpec:
    d = _mapping(
        w,
        "limits",
        value,
        ("joint_velocity_rad_s", "base_velocity", "max_age_s", "command_timeout_s"),
        ("joint_velocity_rad_s", "base_velocity", "max_age_s"),
    )
    joints = _numbers(w, "limits.joint_velocity_rad_s", d["joint_velocity_rad_s"], N_ARM_JOINTS)
    b = _mapping(
        w,
        "limits.base_velocity",
        d["base_velocity"],
        ("vx_m_s", "vy_m_s", "wz_rad_s"),
        ("vx_m_s", "vy_m_s", "wz_rad_s"),
    )
    base = [_number(w, f"limits.base_velocity.{k}", b[k]) for k in ("vx_m_s", "vy_m_s", "wz_rad_s")]
    for i, v in enumerate(joints):
        if v <= 0:
            raise w.error(f"limits.joint_velocity_rad_s[{i}]", f"must be > 0, got {v!r}")
    ages = _mapping(w, "limits.max_age_s", d["max_age_s"], SENSOR_TOPICS, SENSOR_TOPICS)
    max_age = {k: _number(w, f"limits.max_age_s.{k}", ages[k]) for k in SENSOR_TOPICS}
    timeout = _number(w, "limits.command_timeout_s", d.get("command_timeout_s", 0.1))
    return LimitsSpec(tuple(joints + base), max_age, timeout)


def parse_robot_file(data: Any, source: str = "robot file") -> RobotFile:
    """A `RobotFile` from parsed YAML/JSON `data`; errors say ``source: field: what``."""
    w = _Where(source)
    d = _mapping(
        w,
        "",
        data,
        (
            "name",
            "description",
            "domain_id",
            "control_rate_hz",
            "joints",
            "frames",
            "topics",
            "limits",
            "ft_zero_s",
        ),
        ("name", "joints", "frames", "topics", "limits"),
    )
    name = _string(w, "name", d["name"])
    domain = d.get("domain_id", 0)
    if isinstance(domain, bool) or not isinstance(domain, int) or not 0 <= domain <= 232:
        raise w.error(
            "domain_id",
            f"must be an integer DDS domain id in 0..232 (ROS_DOMAIN_ID), got {domain!r}",
        )
    rate = _number(w, "control_rate_hz", d.get("control_rate_hz", CONTROL_RATE_HZ))
    joints = d["joints"]
    if not isinstance(joints, list) or len(joints) != N_ARM_JOINTS:
        raise w.error(
            "joints",
            f"expected the {N_ARM_JOINTS} arm joint names, base to wrist 3, got {joints!r}",
        )
    joints = tuple(_string(w, f"joints[{i}]", j) for i, j in enumerate(joints))
    if len(set(joints)) != len(joints):
        raise w.error("joints", f"names must be distinct, got {list(joints)}")
    frames = _frames(w, d["frames"])
    t = _mapping(
        w, "topics", d["topics"], SENSOR_TOPICS + COMMAND_TOPICS, SENSOR_TOPICS + COMMAND_TOPICS
    )
    topics = {role: _topic(w, role, t[role]) for role in SENSOR_TOPICS + COMMAND_TOPICS}
    seen: dict[str, str] = {}
    for role, spec in topics.items():
        if spec.name in seen:
            raise w.error(f"topics.{role}.name", f"{spec.name!r} is also topics.{seen[spec.name]}")
        seen[spec.name] = role
    limits = _limits(w, d["limits"])
    ft_zero = _number(w, "ft_zero_s", d.get("ft_zero_s", 0.0), allow_zero=True)
    return RobotFile(name, source, int(domain), rate, joints, frames, topics, limits, ft_zero)


def load_robot_file(path: str | Path) -> RobotFile:
    """Read and validate a robot file (YAML or JSON); errors name the file and the field."""
    path = Path(path)
    return parse_robot_file(read_mapping_file(path, "robot file"), source=str(path))


def resolve_robot_file(arg: str | Path) -> RobotFile:
    """`--robot`'s value: a file path, else the name of a shipped robot file."""
    path = Path(arg)
    if path.suffix.lower() in (".yaml", ".yml", ".json") or path.exists():
        return load_robot_file(path)
    return load_robot_file(builtin_robot_file(str(arg)))


def builtin_robot_file(name: str = "mmo700_ur10e") -> Path:
    """The path of a shipped robot file (``src/proact/ros2/robots/NAME.yaml``)."""
    path = Path(__file__).resolve().parent / "robots" / f"{name}.yaml"
    if not path.is_file():
        names = sorted(p.stem for p in path.parent.glob("*.yaml"))
        raise FileNotFoundError(f"robot file {name!r}: not shipped (shipped: {', '.join(names)})")
    return path
