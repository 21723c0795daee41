"""ROS 2 bags (rosbag2: sqlite3 ``.db3`` or MCAP ``.mcap``) through the ``rosbags`` library.

No ROS installation is needed: ``rosbags.highlevel.AnyReader`` reads the bag and deserialises
with the message definitions stored in it (or, for bags without them, the standard ROS 2 types
of ``rosbags.typesys.Stores.LATEST``).

Topics understood:

- ``geometry_msgs/msg/PoseStamped``: the pose of ``header.frame_id``'s child (the tracked
  object) in ``header.frame_id``;
- ``geometry_msgs/msg/TransformStamped`` and ``tf2_msgs/msg/TFMessage`` (``/tf``): the transform
  ``parent -> child`` with ``header.frame_id == frame`` and ``child_frame_id == child_frame``
  (leading ``/`` ignored). Only that edge is read; chains are not composed.

Time stamps are the message header stamps (the capture time). Where every header stamp is zero
(publishers that leave it unset) the bag's receive time is used, with a warning; ``time_source
="bag"`` always uses it. ROS poses are metres and z-up (REP 103); the unit check still runs.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any, Literal

import numpy as np

from proact.data.checks import CleanOptions, data_warning, segments_to_trials, validate_and_clean
from proact.data.trial import Trial
from proact.errors import DataFileError, InputError

__all__ = ["POSE_STAMPED", "TF_MESSAGE", "TRANSFORM_STAMPED", "import_rosbag", "is_rosbag"]

POSE_STAMPED = "geometry_msgs/msg/PoseStamped"
TRANSFORM_STAMPED = "geometry_msgs/msg/TransformStamped"
TF_MESSAGE = "tf2_msgs/msg/TFMessage"
_SUPPORTED = (POSE_STAMPED, TRANSFORM_STAMPED, TF_MESSAGE)


def is_rosbag(path: str | Path) -> bool:
    """A rosbag2 directory (``metadata.yaml``) or a raw ``.mcap`` / ``.db3`` storage file."""
    p = Path(path)
    return (p.is_dir() and (p / "metadata.yaml").is_file()) or (
        p.is_file() and p.suffix in (".mcap", ".db3")
    )


def _stamp(header: Any) -> float:
    return float(header.stamp.sec) + 1e-9 * float(header.stamp.nanosec)


def _pose_of(position: Any, orientation: Any) -> list[float]:
    return [
        position.x,
        position.y,
        position.z,
        orientation.x,
        orientation.y,
        orientation.z,
        orientation.w,
    ]


def _frame(name: str) -> str:
    return name.lstrip("/")


def import_rosbag(
    path: str | Path,
    topic: str | None = None,
    frame: str | None = None,
    child_frame: str | None = None,
    *,
    time_source: Literal["header", "bag"] = "header",
    clean: CleanOptions | None = None,
    meta: Mapping[str, Any] | None = None,
    trial_id: str | None = None,
) -> list[Trial]:
    """Trials of one object's pose from a ROS 2 bag.

    Args:
        path: bag directory (with ``metadata.yaml``) or a ``.mcap`` / ``.db3`` file.
        topic: the topic; may be omitted when the choice is unique (one PoseStamped or
            TransformStamped topic, or TF topics when ``child_frame`` is given).
        frame: parent frame. For TF: the transform's ``header.frame_id`` (may be omitted when one
            parent publishes ``child_frame``). For PoseStamped: checked against ``header.frame_id``.
        child_frame: for TF, the object's frame (may be omitted when the topic carries one edge).
        time_source: ``"header"`` stamps (default) or ``"bag"`` receive times.
        clean: cleaning options; meta: trial metadata over the import defaults;
        trial_id: default the bag's name.
    """
    from rosbags.highlevel import AnyReader, AnyReaderError
    from rosbags.rosbag2 import ReaderError
    from rosbags.typesys import Stores, get_typestore

    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"{path}: bag not found")
    if not is_rosbag(path):
        raise DataFileError(
            f"{path}: not a rosbag2 bag (a directory with metadata.yaml, or a .mcap/.db3 file)"
        )
    if time_source not in ("header", "bag"):
        raise InputError(f"time_source must be 'header' or 'bag', got {time_source!r}")
    try:
        reader = AnyReader([path], default_typestore=get_typestore(Stores.LATEST))
        reader.open()
    except (AnyReaderError, ReaderError) as exc:
        raise DataFileError(f"{path}: cannot read bag: {exc}") from None
    try:
        conns = _choose_connections(path, reader.connections, topic, child_frame)
        chosen_topic = conns[0].topic
        msgtype = conns[0].msgtype
        records: dict[tuple[str, str], list[tuple[float, float, list[float]]]] = {}
        for conn, bag_ns, raw in reader.messages(connections=conns):
            # the typestore makes the message classes at run time: no static type to name
            msg: Any = reader.deserialize(raw, conn.msgtype)
            recv_t = bag_ns * 1e-9
            if conn.msgtype == POSE_STAMPED:
                key = (_frame(msg.header.frame_id), "")
                records.setdefault(key, []).append(
                    (_stamp(msg.header), recv_t, _pose_of(msg.pose.position, msg.pose.orientation))
                )
            else:
                transforms = msg.transforms if conn.msgtype == TF_MESSAGE else [msg]
                for tf in transforms:
                    key = (_frame(tf.header.frame_id), _frame(tf.child_frame_id))
                    tr = tf.transform
                    records.setdefault(key, []).append(
                        (_stamp(tf.header), recv_t, _pose_of(tr.translation, tr.rotation))
                    )
    except (AnyReaderError, ReaderError) as exc:
        raise DataFileError(f"{path}: cannot read bag: {exc}") from None
    finally:
        reader.close()

    where = f"{path}:{chosen_topic}"
    key = _choose_edge(where, msgtype, records, frame, child_frame)
    rec = records[key]
    header_t = np.array([r[0] for r in rec])
    bag_t = np.array([r[1] for r in rec])
    pose7 = np.array([r[2] for r in rec], dtype=np.float64)
    if time_source == "bag":
        t = bag_t
    elif np.all(header_t == 0.0):
        data_warning(
            where, "every header stamp is zero; using the bag's receive times (--time-source bag)"
        )
        t = bag_t
    else:
        t = header_t
    parent, child = key
    if msgtype == POSE_STAMPED:
        edge = f"frame {parent!r}"
        source_meta: dict[str, Any] = {"topic": chosen_topic, "frame": parent}
    else:
        edge = f"transform {parent!r} -> {child!r}"
        source_meta = {"topic": chosen_topic, "frame": parent, "child_frame": child}
    opts = clean or CleanOptions()
    segments = validate_and_clean(
        t,
        pose7,
        f"{where} ({edge})",
        row_labels=[f"message {i}" for i in range(len(rec))],
        columns=[
            "stamp",
            "position.x",
            "position.y",
            "position.z",
            "orientation.x",
            "orientation.y",
            "orientation.z",
            "orientation.w",
        ],
        **opts.kwargs(),
    )
    name = path.name if path.is_dir() else path.stem
    return segments_to_trials(
        segments,
        trial_id or name,
        f"rosbag:{path.name}:{chosen_topic}",
        meta,
        source_meta=source_meta,
    )


def _choose_connections(
    path: Path, connections: list[Any], topic: str | None, child_frame: str | None
) -> list[Any]:
    available = sorted({(c.topic, c.msgtype) for c in connections})
    listing = ", ".join(f"{t} [{m}]" for t, m in available) or "none"
    if topic is not None:
        conns = [c for c in connections if c.topic == topic]
        if not conns:
            raise DataFileError(f"{path}: no topic {topic!r}; topics: {listing}")
        if conns[0].msgtype not in _SUPPORTED:
            raise DataFileError(
                f"{path}: topic {topic!r} has type {conns[0].msgtype}; supported: "
                f"{list(_SUPPORTED)}"
            )
        return conns
    if child_frame is not None:
        conns = [c for c in connections if c.msgtype in (TF_MESSAGE, TRANSFORM_STAMPED)]
        if not conns:
            raise DataFileError(
                f"{path}: child_frame given but no TF/TransformStamped topic; topics: {listing}"
            )
        by_topic = sorted({c.topic for c in conns})
        if len(by_topic) > 1 and TF_MESSAGE in {c.msgtype for c in conns}:
            # /tf and /tf_static both carry TFMessage; a moving object is on /tf.
            dynamic = [c for c in conns if c.topic.rstrip("/").endswith("tf")]
            if len({c.topic for c in dynamic}) == 1:
                return dynamic
        if len(by_topic) > 1:
            raise DataFileError(
                f"{path}: several transform topics {by_topic}; choose one with topic= (--topic)"
            )
        return conns
    conns = [c for c in connections if c.msgtype in (POSE_STAMPED, TRANSFORM_STAMPED)]
    topics = sorted({c.topic for c in conns})
    if len(topics) == 1:
        return [c for c in conns if c.topic == topics[0]]
    if not topics:
        raise DataFileError(
            f"{path}: no PoseStamped/TransformStamped topic; for TF give child_frame= "
            f"(--child-frame) and maybe frame=; topics: {listing}"
        )
    raise DataFileError(f"{path}: several pose topics {topics}; choose one with topic= (--topic)")


def _choose_edge(
    where: str,
    msgtype: str,
    records: dict[tuple[str, str], list[Any]],
    frame: str | None,
    child_frame: str | None,
) -> tuple[str, str]:
    if not records:
        raise DataFileError(f"{where}: no messages")
    if msgtype == POSE_STAMPED:
        frames = sorted(k[0] for k in records)
        if frame is not None:
            key = (_frame(frame), "")
            if key not in records:
                raise DataFileError(f"{where}: poses are in frame(s) {frames}, not {frame!r}")
            return key
        if len(frames) > 1:
            raise DataFileError(
                f"{where}: poses in several frames {frames}; choose one with frame= (--frame)"
            )
        return next(iter(records))
    edges = sorted(records)
    cands = [
        k
        for k in edges
        if (frame is None or k[0] == _frame(frame))
        and (child_frame is None or k[1] == _frame(child_frame))
    ]
    listing = ", ".join(f"{p} -> {c}" for p, c in edges)
    if not cands:
        raise DataFileError(
            f"{where}: no transform {frame or '*'} -> {child_frame or '*'}; transforms: {listing}"
        )
    if len(cands) > 1:
        raise DataFileError(
            f"{where}: several transforms match ({', '.join(f'{p} -> {c}' for p, c in cands)}); "
            f"give frame= and child_frame= (--frame, --child-frame)"
        )
    return cands[0]
