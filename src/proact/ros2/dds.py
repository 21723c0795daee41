"""Cyclone DDS plumbing shared by the bridge and the simulator: participants, QoS, readers, writers.

Everything ROS-2-facing goes through here so both ends use the same conventions: the ``rt/``
topic names, XCDR1, the robot file's reliability and history depth, volatile durability (as
ROS 2's sensor and command topics).

**Loopback.** `participant(domain_id, loopback=True)` configures the domain to use only the
loopback interface with unicast discovery to 127.0.0.1 (no multicast, which ``lo`` lacks), for
tests and for the simulator on one machine: nothing leaves the host and parallel test runs on
other domain ids do not see each other. Without it Cyclone's defaults apply (or the
``CYCLONEDDS_URI`` the user exported), which is what a robot's network needs.
"""

from __future__ import annotations

import threading
from typing import Any

from cyclonedds.core import Policy, Qos
from cyclonedds.domain import Domain, DomainParticipant
from cyclonedds.pub import DataWriter
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic

from proact.errors import InputError
from proact.ros2 import msgs
from proact.ros2.robot_file import TopicSpec

__all__ = [
    "COMMAND_MAX_BLOCKING_S",
    "LOOPBACK_CONFIG",
    "MSG_CLASSES",
    "describe",
    "make_reader",
    "make_writer",
    "participant",
    "topic_qos",
]

#: The message class of each topic role (`proact.ros2.robot_file.TOPIC_TYPES` names them).
MSG_CLASSES = {
    "joint_states": msgs.JointState,
    "odometry": msgs.Odometry,
    "wrench": msgs.WrenchStamped,
    "mocap_object": msgs.PoseStamped,
    "mocap_robot_base": msgs.PoseStamped,
    "arm_command": msgs.Float64MultiArray,
    "base_command": msgs.Twist,
}

LOOPBACK_CONFIG = (
    "<CycloneDDS><Domain id='any'><General><Interfaces><NetworkInterface name='lo'/></Interfaces>"
    "<AllowMulticast>false</AllowMulticast></General>"
    "<Discovery><ParticipantIndex>auto</ParticipantIndex><MaxAutoParticipantIndex>20</MaxAutoParticipantIndex>"
    "<Peers><Peer address='127.0.0.1'/></Peers></Discovery></Domain></CycloneDDS>"
)

#: A throttled reliable command write waits at most this long, then fails (half a 2 ms period).
COMMAND_MAX_BLOCKING_S = 0.001

_DOMAINS: dict[int, Domain] = {}  # loopback-configured domains of this process (one per id)
_LOCK = threading.Lock()


def participant(domain_id: int, *, loopback: bool = False) -> DomainParticipant:
    """A participant on `domain_id` (ROS_DOMAIN_ID); `loopback` keeps the domain on ``lo``.

    The first call for a domain id decides its configuration for the whole process (Cyclone
    configures a domain once)."""
    if not isinstance(domain_id, int) or not 0 <= domain_id <= 232:
        raise InputError(f"domain_id: must be an integer in 0..232, got {domain_id!r}")
    if loopback:
        with _LOCK:
            if domain_id not in _DOMAINS:
                _DOMAINS[domain_id] = Domain(domain_id, LOOPBACK_CONFIG)
    return DomainParticipant(domain_id)


def topic_qos(spec: TopicSpec, max_blocking_s: float = 0.1) -> Qos:
    """The robot file's QoS for one topic (volatile, keep-last `depth`, XCDR1).

    `max_blocking_s` bounds how long a reliable write may wait when Cyclone throttles a writer
    whose readers lag with their acknowledgements; then the write fails (DDSException, timeout).
    The 500 Hz command stream passes ``COMMAND_MAX_BLOCKING_S``: the next command follows 2 ms
    later anyway, and on a loaded host the 100 ms default let single writes take milliseconds
    (docs/benchmarks.md)."""
    reliability = (
        Policy.Reliability.Reliable(max_blocking_time=int(max_blocking_s * 1e9))
        if spec.reliability == "reliable"
        else Policy.Reliability.BestEffort
    )
    return Qos(
        reliability, Policy.History.KeepLast(spec.depth), Policy.Durability.Volatile, msgs.XCDR1_QOS
    )


def _topic(dp: DomainParticipant, spec: TopicSpec) -> Topic:
    return Topic(dp, msgs.dds_topic_name(spec.name), MSG_CLASSES[spec.role], qos=topic_qos(spec))


def make_reader(dp: DomainParticipant, spec: TopicSpec) -> DataReader:
    return DataReader(dp, _topic(dp, spec), qos=topic_qos(spec))


def make_writer(dp: DomainParticipant, spec: TopicSpec, max_blocking_s: float = 0.1) -> DataWriter:
    return DataWriter(dp, _topic(dp, spec), qos=topic_qos(spec, max_blocking_s))


def describe(spec: TopicSpec) -> dict[str, Any]:
    """One row of the topic table (docs, ``--json``)."""
    return {
        "role": spec.role,
        "topic": spec.name,
        "dds_topic": msgs.dds_topic_name(spec.name),
        "type": spec.msg_type,
        "reliability": spec.reliability,
        "depth": spec.depth,
        "rate_hz": spec.rate_hz,
    }
