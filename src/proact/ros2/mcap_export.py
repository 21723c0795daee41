"""Trial logs as ROS 2 bags (MCAP storage), so Foxglove, PlotJuggler and ``ros2 bag`` open them.

A trial log (`proact.sim.trial_log`: one row per logged tick, docs/simulator.md) becomes a rosbag2
bag written with `rosbags` (storage plugin ``mcap`` with zstd chunks, CDR serialisation, rosbag2
metadata version 8) in standard message types; `TOPICS` is the table (docs/robot_bridge.md,
"Trial logs as ROS 2 bags"). A dyad trial of a dataset (`proact.data.trial`: the object pose
only) becomes the object's topics and its TF.

Choices:

- **Time.** Every stamp (header and bag receive time) is the trial's time ``t`` (s since the trial
  start) as ROS time from 0, so a plot's x axis is the log's ``t``. The command of a row (``u``:
  the command that led to this row's state) is stamped one control period earlier, when it was
  sent; row 0 has no command (the log holds ``u = 0`` there) and none is written.
- **Frames** (REP-105): the world is ``map``; ``odom → base_link`` is the base's odometry and
  ``map → odom`` the correction that puts ``base_link`` at its true pose (so ``map → base_link``
  is the true pose, as a localisation would publish it); ``base_link → ee`` (the suction cup,
  docs/conventions.md), ``map → object``, ``map → person`` (the person's body centre on the floor).
- **What is not in the log is not invented**: no joint velocities (``JointState.velocity`` is
  empty), no base twist (the odometry's twist is not logged). The nominal object twist is the
  controller's 20 Hz trace (``controller_info.nominal_trace`` in a study log's metadata) and is
  written only where the log has it.
"""

from __future__ import annotations

import math
import os
import shutil
import tempfile
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final

import numpy as np

from proact.errors import DataFileError, InputError
from proact.geometry.lie import quat_xyzw_from_yaw
from proact.rates import CONTROL_RATE_HZ
from proact.robot.urdf import ARM_JOINTS

__all__ = ["TOPICS", "ExportSummary", "TopicSpec", "bag_messages", "export_mcap", "load_log"]

#: rosbag2 metadata version written (Iron/Jazzy's; `rosbags` writes 8 or 9).
BAG_VERSION: Final = 8
FRAME_WORLD = "map"
FRAME_ODOM = "odom"
FRAME_BASE = "base_link"
FRAME_EE = "ee"
FRAME_OBJECT = "object"
FRAME_PERSON = "person"


@dataclass(frozen=True)
class TopicSpec:
    """One topic of the bag: ROS name, message type, ``header.frame_id`` and what it holds."""

    topic: str
    msgtype: str
    frame: str
    source: str  # the log's columns (or metadata) it comes from
    rate: str  # how often: per logged row, 20 Hz, per event


TOPICS: tuple[TopicSpec, ...] = (
    TopicSpec(
        "/tf",
        "tf2_msgs/msg/TFMessage",
        "(per transform)",
        "map→odom, odom→base_link, base_link→ee, map→object, map→person (below)",
        "per row",
    ),
    TopicSpec(
        "/object/pose",
        "geometry_msgs/msg/PoseStamped",
        FRAME_WORLD,
        "x y z qx qy qz qw (true)",
        "per row",
    ),
    TopicSpec(
        "/object/twist",
        "geometry_msgs/msg/TwistStamped",
        FRAME_OBJECT,
        "obj_vx .. obj_wz (body twist)",
        "per row",
    ),
    TopicSpec(
        "/ee/pose", "geometry_msgs/msg/PoseStamped", FRAME_WORLD, "ee_x .. ee_qw (true)", "per row"
    ),
    TopicSpec(
        "/ee/twist",
        "geometry_msgs/msg/TwistStamped",
        FRAME_EE,
        "ee_vx .. ee_wz (body twist)",
        "per row",
    ),
    TopicSpec(
        "/base/pose",
        "geometry_msgs/msg/PoseStamped",
        FRAME_WORLD,
        "base_x base_y base_yaw (true)",
        "per row",
    ),
    TopicSpec(
        "/odom/pose",
        "geometry_msgs/msg/PoseStamped",
        FRAME_ODOM,
        "odom_x odom_y odom_yaw (odometry)",
        "per row",
    ),
    TopicSpec(
        "/joint_states",
        "sensor_msgs/msg/JointState",
        "",
        "q1 .. q6 as the UR10e's joint names",
        "per row",
    ),
    TopicSpec(
        "/ee/wrench",
        "geometry_msgs/msg/WrenchStamped",
        FRAME_EE,
        "wrench_fx .. wrench_tz (the F/T reading, zeroed)",
        "per row",
    ),
    TopicSpec(
        "/ee/wrench_true",
        "geometry_msgs/msg/WrenchStamped",
        FRAME_EE,
        "wrench_true_fx .. _tz (the true grasp wrench)",
        "per row",
    ),
    TopicSpec(
        "/forward_velocity_controller/commands",
        "std_msgs/msg/Float64MultiArray",
        "",
        "u_qd1 .. u_qd6 (rad/s; stamped 1 control period before the row)",
        "per row from row 1",
    ),
    TopicSpec(
        "/cmd_vel",
        "geometry_msgs/msg/Twist",
        "",
        "u_vx u_vy u_wz (base frame; bag time as above)",
        "per row from row 1",
    ),
    TopicSpec(
        "/controller/nominal_twist",
        "geometry_msgs/msg/TwistStamped",
        FRAME_OBJECT,
        "metadata controller_info.nominal_trace (the first predicted object twist)",
        "20 Hz, if logged",
    ),
    TopicSpec(
        "/person/position",
        "geometry_msgs/msg/PointStamped",
        FRAME_WORLD,
        "person_x person_y (z = 0)",
        "per row",
    ),
    TopicSpec(
        "/person/wrench",
        "geometry_msgs/msg/WrenchStamped",
        FRAME_WORLD,
        "person_fx .. person_tz (hands on the object, at the grip)",
        "per row",
    ),
    TopicSpec(
        "/grasp/load",
        "std_msgs/msg/Float64",
        "",
        "grasp_load (1 = the suction's holding limit)",
        "per row",
    ),
    TopicSpec("/grasp/attached", "std_msgs/msg/Bool", "", "grasp_attached", "per row"),
    TopicSpec(
        "/events",
        "std_msgs/msg/String",
        "",
        "metadata events, controller_info.events: 'episode: KIND: DETAIL', 'controller: ...'",
        "per event",
    ),
)
_SPECS = {s.topic: s for s in TOPICS}
#: The topics of a dyad trial (object pose only).
DYAD_TOPICS = ("/tf", "/object/pose")


@dataclass(frozen=True)
class ExportSummary:
    """What `export_mcap` wrote: the output path, the .mcap file, message counts per topic."""

    source: Path
    out: Path
    mcap_file: Path
    kind: str  # "episode" or "dyad"
    duration_s: float
    counts: dict[str, int]

    def to_dict(self) -> dict[str, Any]:
        return {
            "source": str(self.source),
            "out": str(self.out),
            "mcap_file": str(self.mcap_file),
            "kind": self.kind,
            "duration_s": self.duration_s,
            "messages": sum(self.counts.values()),
            "counts": dict(self.counts),
        }


# --------------------------------------------------------------------------- reading


def load_log(path: str | Path) -> tuple[str, Any]:
    """``("episode", TrialLog)`` for an episode log, ``("dyad", Trial)`` for a dataset trial; errors
    name the file."""
    from proact.data.trial import read_trial
    from proact.sim.trial_log import is_episode_log, read_trial_log

    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"{path}: no such trial log")
    if not path.is_file():
        raise InputError(f"{path}: not a file (expected a trial log, .parquet)")
    if is_episode_log(path):  # raises ValueError naming the file if it is no Parquet at all
        return "episode", read_trial_log(path)
    return "dyad", read_trial(path)


# --------------------------------------------------------------------------- messages


class _Msgs:
    """Message constructors from the typestore (ROS 2 Humble's definitions, the same as Jazzy's
    for these standard types)."""

    def __init__(self, typestore: Any) -> None:
        t = typestore.types
        self.Time = t["builtin_interfaces/msg/Time"]
        self.Header = t["std_msgs/msg/Header"]
        self.Point = t["geometry_msgs/msg/Point"]
        self.Quaternion = t["geometry_msgs/msg/Quaternion"]
        self.Pose = t["geometry_msgs/msg/Pose"]
        self.PoseStamped = t["geometry_msgs/msg/PoseStamped"]
        self.Vector3 = t["geometry_msgs/msg/Vector3"]
        self.Twist = t["geometry_msgs/msg/Twist"]
        self.TwistStamped = t["geometry_msgs/msg/TwistStamped"]
        self.Wrench = t["geometry_msgs/msg/Wrench"]
        self.WrenchStamped = t["geometry_msgs/msg/WrenchStamped"]
        self.Transform = t["geometry_msgs/msg/Transform"]
        self.TransformStamped = t["geometry_msgs/msg/TransformStamped"]
        self.TFMessage = t["tf2_msgs/msg/TFMessage"]
        self.JointState = t["sensor_msgs/msg/JointState"]
        self.PointStamped = t["geometry_msgs/msg/PointStamped"]
        self.MultiArrayLayout = t["std_msgs/msg/MultiArrayLayout"]
        self.MultiArrayDimension = t["std_msgs/msg/MultiArrayDimension"]
        self.Float64MultiArray = t["std_msgs/msg/Float64MultiArray"]
        self.Float64 = t["std_msgs/msg/Float64"]
        self.Bool = t["std_msgs/msg/Bool"]
        self.String = t["std_msgs/msg/String"]

    def header(self, ns: int, frame: str) -> Any:
        return self.Header(
            stamp=self.Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000), frame_id=frame
        )

    def vec(self, v: np.ndarray) -> Any:
        return self.Vector3(x=float(v[0]), y=float(v[1]), z=float(v[2]))

    def quat(self, q: np.ndarray) -> Any:  # q = (qx, qy, qz, qw), ROS's order too
        return self.Quaternion(x=float(q[0]), y=float(q[1]), z=float(q[2]), w=float(q[3]))

    def pose(self, ns: int, frame: str, p7: np.ndarray) -> Any:
        return self.PoseStamped(
            header=self.header(ns, frame),
            pose=self.Pose(
                position=self.Point(x=float(p7[0]), y=float(p7[1]), z=float(p7[2])),
                orientation=self.quat(p7[3:7]),
            ),
        )

    def twist(self, v6: np.ndarray) -> Any:
        return self.Twist(linear=self.vec(v6[:3]), angular=self.vec(v6[3:6]))

    def twist_stamped(self, ns: int, frame: str, v6: np.ndarray) -> Any:
        return self.TwistStamped(header=self.header(ns, frame), twist=self.twist(v6))

    def wrench(self, ns: int, frame: str, w6: np.ndarray) -> Any:
        return self.WrenchStamped(
            header=self.header(ns, frame),
            wrench=self.Wrench(force=self.vec(w6[:3]), torque=self.vec(w6[3:6])),
        )

    def transform(self, ns: int, parent: str, child: str, p7: np.ndarray) -> Any:
        return self.TransformStamped(
            header=self.header(ns, parent),
            child_frame_id=child,
            transform=self.Transform(translation=self.vec(p7[:3]), rotation=self.quat(p7[3:7])),
        )


def _ns(t: float) -> int:
    return round(t * 1e9)


def _planar_pose7(x: float, y: float, yaw: float) -> np.ndarray:
    return np.array([x, y, 0.0, *quat_xyzw_from_yaw(yaw)])


def _se2_mul_inv(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a b⁻¹ for planar poses (x, y, yaw): here map→odom = (map→base)(odom→base)⁻¹."""
    yaw = a[2] - b[2]
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([a[0] - (c * b[0] - s * b[1]), a[1] - (s * b[0] + c * b[1]), yaw])


def _ee_in_base(base: np.ndarray, ee7: np.ndarray) -> np.ndarray:
    """The ee poses (N, 7) in ``base_link`` from the true base poses (N, 3: x, y, yaw) and the
    world ee poses (N, 7); the base frame is on the floor (z = 0), as in docs/robot.md."""
    c, s = np.cos(base[:, 2]), np.sin(base[:, 2])
    dx, dy = ee7[:, 0] - base[:, 0], ee7[:, 1] - base[:, 1]
    p = np.column_stack([c * dx + s * dy, -s * dx + c * dy, ee7[:, 2]])
    # q_base⁻¹ ⊗ q_ee with q_base⁻¹ = (0, 0, -sin(yaw/2), cos(yaw/2)) (x, y, z, w)
    bz, bw = -np.sin(0.5 * base[:, 2]), np.cos(0.5 * base[:, 2])
    x, y, z, w = ee7[:, 3], ee7[:, 4], ee7[:, 5], ee7[:, 6]
    q = np.column_stack([bw * x - bz * y, bw * y + bz * x, bw * z + bz * w, bw * w - bz * z])
    return np.column_stack([p, q])


def _check_times(t: np.ndarray, where: str) -> None:
    if t.size == 0:
        raise DataFileError(f"{where}: the log has no rows")
    if not np.all(np.isfinite(t)) or t[0] < 0.0 or np.any(np.diff(t) < 0.0):
        raise DataFileError(
            f"{where}: column 't' must be finite, >= 0 and non-decreasing (ROS time "
            "from the trial start)"
        )


def bag_messages(
    kind: str, log: Any, typestore: Any, where: str = "trial log"
) -> Iterator[tuple[str, int, Any]]:
    """``(topic, stamp_ns, message)`` of the bag in time order (ties in `TOPICS` order)."""
    m = _Msgs(typestore)
    out: list[tuple[int, int, str, Any]] = []
    order = {spec.topic: i for i, spec in enumerate(TOPICS)}

    def add(topic: str, ns: int, msg: Any) -> None:
        out.append((ns, order[topic], topic, msg))

    if kind == "dyad":
        _check_times(log.t, where)
        for t, p7 in zip(log.t, log.pose7, strict=True):
            ns = _ns(float(t))
            add("/tf", ns, m.TFMessage(transforms=[m.transform(ns, FRAME_WORLD, FRAME_OBJECT, p7)]))
            add("/object/pose", ns, m.pose(ns, FRAME_WORLD, p7))
        yield from ((topic, ns, msg) for ns, _, topic, msg in sorted(out, key=lambda e: e[:2]))
        return

    t_all = log.t
    _check_times(t_all, where)
    g = {
        name: log.group(name)
        for name in (
            "pose7",
            "twist_obj_body",
            "ee_pose7",
            "twist_ee_body",
            "wrench_ee",
            "wrench_ee_true",
            "u",
            "q_arm",
            "base_pose",
            "base_pose_odom",
            "person_xy",
            "person_wrench",
            "grasp",
        )
    }
    control_dt = 1.0 / float(log.meta.get("control_rate_hz", CONTROL_RATE_HZ))
    names = list(ARM_JOINTS)
    layout = m.MultiArrayLayout(
        dim=[m.MultiArrayDimension(label="joints", size=6, stride=6)], data_offset=0
    )
    empty = np.zeros(0)
    ee_in_base = _ee_in_base(g["base_pose"], g["ee_pose7"])
    for i, t in enumerate(t_all):
        ns = _ns(float(t))
        obj7, ee7 = g["pose7"][i], g["ee_pose7"][i]
        base, odom = g["base_pose"][i], g["base_pose_odom"][i]
        px, py = g["person_xy"][i]
        add(
            "/tf",
            ns,
            m.TFMessage(
                transforms=[
                    m.transform(
                        ns, FRAME_WORLD, FRAME_ODOM, _planar_pose7(*_se2_mul_inv(base, odom))
                    ),
                    m.transform(ns, FRAME_ODOM, FRAME_BASE, _planar_pose7(*odom)),
                    m.transform(ns, FRAME_BASE, FRAME_EE, ee_in_base[i]),
                    m.transform(ns, FRAME_WORLD, FRAME_OBJECT, obj7),
                    m.transform(
                        ns, FRAME_WORLD, FRAME_PERSON, np.array([px, py, 0.0, 0.0, 0.0, 0.0, 1.0])
                    ),
                ]
            ),
        )
        add("/object/pose", ns, m.pose(ns, FRAME_WORLD, obj7))
        add("/object/twist", ns, m.twist_stamped(ns, FRAME_OBJECT, g["twist_obj_body"][i]))
        add("/ee/pose", ns, m.pose(ns, FRAME_WORLD, ee7))
        add("/ee/twist", ns, m.twist_stamped(ns, FRAME_EE, g["twist_ee_body"][i]))
        add("/base/pose", ns, m.pose(ns, FRAME_WORLD, _planar_pose7(*base)))
        add("/odom/pose", ns, m.pose(ns, FRAME_ODOM, _planar_pose7(*odom)))
        add(
            "/joint_states",
            ns,
            m.JointState(
                header=m.header(ns, ""),
                name=names,
                position=np.array(g["q_arm"][i], dtype=np.float64),
                velocity=empty,
                effort=empty,
            ),
        )
        add("/ee/wrench", ns, m.wrench(ns, FRAME_EE, g["wrench_ee"][i]))
        add("/ee/wrench_true", ns, m.wrench(ns, FRAME_EE, g["wrench_ee_true"][i]))
        if i > 0:  # row 0 has no command yet
            u = g["u"][i]
            ns_u = max(0, _ns(float(t) - control_dt))
            add(
                "/forward_velocity_controller/commands",
                ns_u,
                m.Float64MultiArray(layout=layout, data=np.array(u[:6], dtype=np.float64)),
            )
            add(
                "/cmd_vel",
                ns_u,
                m.Twist(
                    linear=m.Vector3(x=float(u[6]), y=float(u[7]), z=0.0),
                    angular=m.Vector3(x=0.0, y=0.0, z=float(u[8])),
                ),
            )
        add(
            "/person/position",
            ns,
            m.PointStamped(
                header=m.header(ns, FRAME_WORLD), point=m.Point(x=float(px), y=float(py), z=0.0)
            ),
        )
        add("/person/wrench", ns, m.wrench(ns, FRAME_WORLD, g["person_wrench"][i]))
        add("/grasp/load", ns, m.Float64(data=float(g["grasp"][i, 0])))
        add("/grasp/attached", ns, m.Bool(data=bool(g["grasp"][i, 1] >= 0.5)))

    info = log.meta.get("controller_info") or {}
    trace = info.get("nominal_trace") or {}
    t_trace, twists = trace.get("t") or [], trace.get("twist_obj") or []
    if len(t_trace) != len(twists):
        raise DataFileError(
            f"{where}: controller_info.nominal_trace has {len(t_trace)} times but "
            f"{len(twists)} twists"
        )
    for t, v in zip(t_trace, twists, strict=True):
        v = np.asarray(v, dtype=float)
        if v.shape != (6,) or not np.all(np.isfinite(v)) or not math.isfinite(float(t)) or t < 0:
            raise DataFileError(
                f"{where}: controller_info.nominal_trace at t={t!r}: expected 6 "
                f"finite numbers, got {v}"
            )
        ns = _ns(float(t))
        add("/controller/nominal_twist", ns, m.twist_stamped(ns, FRAME_OBJECT, v))
    for origin, events in (
        ("episode", log.meta.get("events") or []),
        ("controller", info.get("events") or []),
    ):
        for e in events:
            t = float(e.get("t", 0.0))
            add(
                "/events",
                _ns(max(0.0, t)),
                m.String(data=f"{origin}: {e.get('kind', '')}: {e.get('detail', '')}"),
            )
    yield from ((topic, ns, msg) for ns, _, topic, msg in sorted(out, key=lambda e: e[:2]))


# --------------------------------------------------------------------------- writing


def _publish(tmp_target: Path, out: Path, overwrite: bool) -> None:
    """Move the finished `tmp_target` (file or bag directory) to `out`, replacing an old one only
    with `overwrite`; the old one is moved aside first, so `out` is never half-written."""
    if out.exists() or out.is_symlink():
        if not overwrite:
            raise InputError(f"{out}: exists already (pass --force to replace it)")
        if out.is_dir() and not tmp_target.is_dir():
            raise InputError(
                f"{out}: is a directory; the export would write a single .mcap file there"
            )
        if (
            out.is_dir() or tmp_target.is_dir()
        ):  # os.replace cannot swap a directory: move the old one aside
            trash = out.with_name(f".{out.name}.old-{os.getpid()}")
            os.rename(out, trash)
            os.rename(tmp_target, out)
            if trash.is_dir():
                shutil.rmtree(trash, ignore_errors=True)
            else:
                trash.unlink()
            return
    os.replace(tmp_target, out)


def default_out(trial: Path) -> Path:
    """``TRIAL.parquet`` → ``TRIAL.mcap`` next to it."""
    return trial.with_suffix(".mcap")


def export_mcap(
    trial: str | Path, out: str | Path | None = None, *, overwrite: bool = False
) -> ExportSummary:
    """Write the trial log `trial` as a ROS 2 bag in MCAP storage.

    `out` ending in ``.mcap`` (the default: ``TRIAL.mcap``) is one self-contained MCAP file (the
    bag's data file, with rosbag2's metadata inside): what Foxglove and PlotJuggler open and
    ``ros2 bag play`` (Iron and later) accepts. Any other `out` is a rosbag2 bag directory
    (``OUT/metadata.yaml`` + ``OUT/OUT.mcap``), what ``ros2 bag play OUT`` expects on every
    distribution. The output appears complete or not at all (written beside it, then renamed).
    """
    from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    trial = Path(trial)
    kind, log = load_log(trial)
    out = default_out(trial) if out is None else Path(out)
    single = out.suffix == ".mcap"
    if (out.exists() or out.is_symlink()) and not overwrite:
        raise InputError(f"{out}: exists already (pass --force to replace it)")
    typestore = get_typestore(Stores.ROS2_HUMBLE)
    topics = DYAD_TOPICS if kind == "dyad" else tuple(s.topic for s in TOPICS)
    counts = dict.fromkeys(topics, 0)
    out.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix=f".{out.name}.", dir=out.parent) as tmp:
        bag = Path(tmp) / (out.stem if single else out.name)
        writer = Writer(bag, version=BAG_VERSION, storage_plugin=StoragePlugin.MCAP)
        # zstd-compressed MCAP chunks (rosbag2's "storage" compression): every MCAP reader decodes
        # them
        writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
        with writer:
            writer.set_custom_data("proact.source", trial.name)
            meta = log.meta
            for key in ("trial_id", "layout", "configuration", "controller", "outcome"):
                value = getattr(log, "trial_id", None) if key == "trial_id" else meta.get(key)
                if value is not None:
                    writer.set_custom_data(f"proact.{key}", str(value))
            conns = {
                topic: writer.add_connection(topic, _SPECS[topic].msgtype, typestore=typestore)
                for topic in topics
            }
            for topic, ns, msg in bag_messages(kind, log, typestore, where=str(trial)):
                writer.write(conns[topic], ns, typestore.serialize_cdr(msg, _SPECS[topic].msgtype))
                counts[topic] += 1
        produced = bag / f"{bag.name}.mcap" if single else bag
        if single:
            os.chmod(produced, 0o644)
        _publish(produced, out, overwrite)
    t = log.t
    return ExportSummary(
        source=trial,
        out=out,
        mcap_file=out if single else out / f"{out.name}.mcap",
        kind=kind,
        duration_s=float(t[-1] - t[0]),
        counts=counts,
    )
