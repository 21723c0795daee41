r"""`DdsRobotInterface`: `RobotInterface` on a ROS 2 robot over Cyclone DDS (no rclpy).

It subscribes to the robot file's five sensor topics and publishes the two command topics, and
converts exactly as `proact.robot.interface.RobotObservation` defines (docs/conventions.md):

- ``q_arm``, ``qdot_arm``: ``sensor_msgs/JointState`` picked by name in the file's joint order
  (other joints in the message, e.g. a gripper's, are ignored; a missing one is a fault);
- ``base_pose_odom`` = ``(x, y, yaw)`` of ``nav_msgs/Odometry``'s pose (``odom`` frame), the
  yaw kept continuous across ±π; ``base_twist`` = its twist ``(v_x, v_y, ω_z)``, which REP-105
  puts in ``child_frame_id`` (``base_link``): the base body velocity;
- ``wrench_ee`` = ``Ad(T_ft_ee)^T`` times the ``geometry_msgs/WrenchStamped`` (force, torque) in
  the F/T frame, minus the bias of `zero_wrench` (the paper zeroes the sensor before a trial);
- ``mocap`` = ``{"object": pose7, "robot_base": pose7, "t_mocap": t}`` from the two
  ``PoseStamped`` (``[x, y, z, qx, qy, qz, qw]``, the file's ``world`` frame), ``t_mocap`` the
  object capture's stamp;
- ``t``: the joint states' stamp, in seconds since `start` (integer nanoseconds subtracted first,
  so nothing is lost to float precision at epoch-sized stamps).

`send(u)` writes ``u[:6]`` as ``std_msgs/Float64MultiArray`` (the forward velocity controller)
and ``u[6:]`` as ``geometry_msgs/Twist`` on ``cmd_vel``. A non-finite or wrongly shaped ``u``
is sent as zero; one beyond the file's limits is scaled down as a whole (its direction kept) --
both counted, neither raises.

**For the watchdog** each stream records its last receive time (monotonic clock), its stamp and a
fault (non-finite values, a wrong frame id, a missing joint). `health` names the first problem:
no message yet, a fault, or an age beyond ``limits.max_age_s``. Age is measured on this host's
clock from the receipt (clock offsets between machines do not matter) or, for the lockstep
simulator, in sensor time (`health(stamp_clock=True)`).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
from cyclonedds.core import (
    DDSException,
    InstanceState,
    ReadCondition,
    SampleState,
    ViewState,
    WaitSet,
)
from cyclonedds.domain import DomainParticipant
from cyclonedds.pub import DataWriter
from numpy.typing import ArrayLike, NDArray

from proact.errors import ProactError
from proact.geometry.lie import adjoint, angle_near
from proact.robot.interface import RobotObservation
from proact.ros2 import msgs
from proact.ros2.dds import (
    COMMAND_MAX_BLOCKING_S,
    MSG_CLASSES,
    make_reader,
    make_writer,
    participant,
)
from proact.ros2.robot_file import SENSOR_TOPICS, RobotFile

__all__ = ["DdsRobotInterface", "NoRobotDataError", "StreamState"]

Array = NDArray[np.float64]
_TAKE_N = 64  # samples taken per poll and stream (more than arrive in 2 ms at any sane rate)
_NEW = SampleState.NotRead | ViewState.Any | InstanceState.Any
MAX_CONSECUTIVE_WRITE_FAILURES = (
    5  # ticks (10 ms) of failed command writes before the watchdog stops
)


class NoRobotDataError(ProactError, TimeoutError):
    """The robot's sensor topics delivered nothing in time (the message names them): the
    ``proact`` command reports it as one line."""


@dataclass
class StreamState:
    """The latest good reading of one sensor stream and what the watchdog needs to know of it."""

    role: str
    topic: str
    count: int = 0  # messages received (good or not)
    stamp_ns: int | None = None  # header stamp of the latest good message
    recv_s: float | None = None  # monotonic receive time of the latest message
    fault: str | None = None  # what is wrong with the latest message (None: it was good)
    #: the converted reading: (q, qd) for joint states, (pose, twist) for odometry, an array for
    #: the wrench and mocap streams
    value: tuple[Array, Array] | Array | None = None

    def pair(self) -> tuple[Array, Array]:
        """`value` of a joint-state or odometry stream (after its first good message)."""
        if not isinstance(self.value, tuple):
            raise RuntimeError(f"{self.role}: no (pair) reading yet")
        return self.value

    def array(self) -> Array:
        """`value` of a wrench or mocap stream (after its first good message)."""
        if not isinstance(self.value, np.ndarray):
            raise RuntimeError(f"{self.role}: no (array) reading yet")
        return self.value

    def stamp(self) -> int:
        """`stamp_ns` (after the first good message)."""
        if self.stamp_ns is None:
            raise RuntimeError(f"{self.role}: no message yet")
        return self.stamp_ns


def _waiting(stamp_ns: int | None, newer_than_ns: int | None) -> bool:
    """A stream `wait_for_new` still waits for: no message yet, or none newer than asked."""
    return stamp_ns is None or (newer_than_ns is not None and stamp_ns <= newer_than_ns)


def _acked(writer: DataWriter, timeout_ns: int) -> bool:
    """``dds_wait_for_acks`` on a writer: True if every matched reliable reader acknowledged all
    it wrote within `timeout_ns`. (cyclonedds 11.0.1's ``DataWriter.wait_for_acks`` raises an
    AttributeError instead of returning False on a timeout, so the C call is made directly.)"""
    ret = writer._wait_for_acks(writer._ref, timeout_ns)
    if ret == 0:
        return True
    if ret == DDSException.DDS_RETCODE_TIMEOUT:
        return False
    raise DDSException(ret, "while waiting for the command readers' acknowledgements")


class DdsRobotInterface:
    """The robot of `robot` (a `RobotFile`) over DDS.

    Args:
        robot: the robot file.
        domain_id: override the file's DDS domain.
        loopback: keep DDS on the loopback interface (tests, the simulator on this host).
        dp: an existing participant to use.

    Use: `wait_for_data`, optionally `zero_wrench`, `start`, then `read` / `send` every tick;
    `health` before trusting a reading; `send_zero` / `close` at the end.
    """

    def __init__(
        self,
        robot: RobotFile,
        *,
        domain_id: int | None = None,
        loopback: bool = False,
        dp: DomainParticipant | None = None,
    ) -> None:
        self.robot = robot
        self.dp = (
            dp
            if dp is not None
            else participant(robot.domain_id if domain_id is None else domain_id, loopback=loopback)
        )
        self._readers = {role: make_reader(self.dp, robot.topics[role]) for role in SENSOR_TOPICS}
        self._classes = {role: MSG_CLASSES[role] for role in SENSOR_TOPICS}
        self._arm_writer = make_writer(self.dp, robot.topics["arm_command"], COMMAND_MAX_BLOCKING_S)
        self._base_writer = make_writer(
            self.dp, robot.topics["base_command"], COMMAND_MAX_BLOCKING_S
        )
        self.streams = {role: StreamState(role, robot.topics[role].name) for role in SENSOR_TOPICS}
        self._waitsets: dict[str, WaitSet] = {}
        self._joint_index: tuple[tuple[str, ...], list[int]] | None = None
        self._Ad_ft_ee_T = None if robot.frames.ft_is_ee else adjoint(robot.frames.T_ft_ee).T
        self.wrench_bias = np.zeros(6)
        self._yaw_prev: float | None = None
        self.t0_ns: int | None = None
        self._mocap: dict = {}
        self._mocap_key: tuple[int | None, int | None] = (None, None)
        self.u_max = np.asarray(robot.limits.u_max, dtype=float)
        self.n_sent = 0
        self.n_invalid_commands = 0
        self.n_scaled_commands = 0
        self.last_command = np.zeros(9)
        self.last_command_scaled = False
        self.stop_errors: list[str] = []  # write failures during `stop_robot`
        self.n_write_failures = 0
        self.consecutive_write_failures = 0
        self.last_write_error = ""

    # ----------------------------------------------------------------------------- receiving

    def poll(self) -> None:
        """Take every new sample of every sensor stream (non-blocking)."""
        now = time.monotonic()
        for role, reader in self._readers.items():
            # a writer that goes away leaves an InvalidSample (an instance-state change): skip it
            samples = [m for m in reader.take(N=_TAKE_N) if isinstance(m, self._classes[role])]
            if samples:
                self._ingest(role, samples[-1], now, len(samples))

    def _ingest(self, role: str, msg: object, now: float, n: int) -> None:
        st = self.streams[role]
        st.count += n
        st.recv_s = now
        try:
            value, stamp_ns = getattr(self, f"_convert_{role.split('_')[0]}")(msg)
        except (
            ValueError,
            TypeError,
            AttributeError,
            IndexError,
        ) as exc:  # a bad message: a fault, not a crash
            st.fault = f"{role} ({st.topic}): {exc}"
            return
        st.fault = None
        st.value = value
        st.stamp_ns = stamp_ns

    def _check_frame(self, got: str, want: str, what: str = "frame_id") -> None:
        if got != want:
            raise ValueError(f"{what} {got!r}, the robot file says {want!r}")

    def _convert_joint(self, msg: msgs.JointState) -> tuple[tuple[Array, Array], int]:
        names = tuple(msg.name)
        if self._joint_index is None or self._joint_index[0] != names:
            try:
                idx = [names.index(j) for j in self.robot.joints]
            except ValueError:
                missing = [j for j in self.robot.joints if j not in names]
                raise ValueError(
                    f"no joint(s) {missing} in the message (it names {list(names)})"
                ) from None
            self._joint_index = (names, idx)
        idx = self._joint_index[1]
        if len(msg.position) != len(names) or len(msg.velocity) != len(names):
            raise ValueError(
                f"{len(names)} names but {len(msg.position)} positions and "
                f"{len(msg.velocity)} velocities"
            )
        q = np.array([msg.position[i] for i in idx])
        qd = np.array([msg.velocity[i] for i in idx])
        if not (np.all(np.isfinite(q)) and np.all(np.isfinite(qd))):
            raise ValueError("non-finite joint position or velocity")
        return (q, qd), msgs.stamp_to_ns(msg.header.stamp)

    def _convert_odometry(self, msg: msgs.Odometry) -> tuple[tuple[Array, Array], int]:
        f = self.robot.frames
        self._check_frame(msg.header.frame_id, f.odom)
        self._check_frame(msg.child_frame_id, f.base, "child_frame_id")
        p, q, tw = msg.pose.pose.position, msg.pose.pose.orientation, msg.twist.twist
        values = (p.x, p.y, q.x, q.y, q.z, q.w, tw.linear.x, tw.linear.y, tw.angular.z)
        if not all(math.isfinite(v) for v in values):
            raise ValueError("non-finite pose or twist")
        yaw = msgs.yaw_from_quaternion(q)
        if self._yaw_prev is not None:  # continuous: the base may turn past ±π during a trial
            yaw = angle_near(yaw, self._yaw_prev)
        self._yaw_prev = yaw
        return (
            np.array([p.x, p.y, yaw]),
            np.array([tw.linear.x, tw.linear.y, tw.angular.z]),
        ), msgs.stamp_to_ns(msg.header.stamp)

    def _convert_wrench(self, msg: msgs.WrenchStamped) -> tuple[Array, int]:
        self._check_frame(msg.header.frame_id, self.robot.frames.ft_sensor)
        fo, to = msg.wrench.force, msg.wrench.torque
        w = np.array([fo.x, fo.y, fo.z, to.x, to.y, to.z])
        if not np.all(np.isfinite(w)):
            raise ValueError("non-finite force or torque")
        if self._Ad_ft_ee_T is not None:
            w = self._Ad_ft_ee_T @ w
        return w, msgs.stamp_to_ns(msg.header.stamp)

    def _convert_mocap(self, msg: msgs.PoseStamped) -> tuple[Array, int]:
        self._check_frame(msg.header.frame_id, self.robot.frames.world)
        p, q = msg.pose.position, msg.pose.orientation
        pose = np.array([p.x, p.y, p.z, q.x, q.y, q.z, q.w])
        if not np.all(np.isfinite(pose)) or np.linalg.norm(pose[3:]) < 1e-6:
            raise ValueError("non-finite position or orientation (or a zero quaternion)")
        return pose, msgs.stamp_to_ns(msg.header.stamp)

    def wait_for_new(
        self, roles: tuple[str, ...], newer_than_ns: dict[str, int | None], timeout_s: float
    ) -> bool:
        """Block until every stream in `roles` has a good message stamped later than
        ``newer_than_ns[role]`` (None: any), or `timeout_s` passes; True if they all have. A
        stream whose latest message is bad (a fault) ends the wait at once, returning True: the
        caller's `health` check names the fault (waiting would only delay the stop)."""
        deadline = time.monotonic() + timeout_s
        while True:
            self.poll()
            if any(self.streams[r].fault is not None for r in roles):
                return True
            pending = [r for r in roles if _waiting(self.streams[r].stamp_ns, newer_than_ns.get(r))]
            if not pending:
                return True
            left = deadline - time.monotonic()
            if left <= 0:
                return False
            self._waitset(pending[0]).wait(max(1, int(min(left, 0.05) * 1e9)))

    def _waitset(self, role: str) -> WaitSet:
        if role not in self._waitsets:
            ws = WaitSet(self.dp)
            ws.attach(ReadCondition(self._readers[role], _NEW))
            self._waitsets[role] = ws
        return self._waitsets[role]

    def wait_for_data(self, timeout_s: float = 5.0) -> None:
        """Block until every sensor stream has delivered a good message; `NoRobotDataError` (a
        TimeoutError) names those that have not (with their topics: is the driver up, the domain
        id right?)."""
        if not self.wait_for_new(SENSOR_TOPICS, {}, timeout_s):
            missing = [
                f"{r} ({s.topic}){': ' + s.fault if s.fault else ''}"
                for r, s in self.streams.items()
                if s.stamp_ns is None
            ]
            raise NoRobotDataError(
                f"{self.robot.source}: no data within {timeout_s:g} s on: {', '.join(missing)} "
                f"(DDS domain {self.dp.domain_id if hasattr(self.dp, 'domain_id') else '?'})"
            )

    # ----------------------------------------------------------------------------- trial start

    def zero_wrench(self, duration_s: float) -> int:
        """Average the F/T reading over `duration_s` (the robot at rest, zero commands sent) and
        subtract it from now on; returns the samples averaged (0: the bias stays zero)."""
        if duration_s <= 0:
            return 0
        self.wrench_bias = np.zeros(6)
        acc, n, last = np.zeros(6), 0, None
        end = time.monotonic() + duration_s
        while time.monotonic() < end:
            self.send_zero()
            self.poll()
            st = self.streams["wrench"]
            if st.fault is None and st.stamp_ns is not None and st.stamp_ns != last:
                acc += st.array()
                n += 1
                last = st.stamp_ns
            time.sleep(self.robot.control_dt)
        if n:
            self.wrench_bias = acc / n
        return n

    def start(self, t0_ns: int | None = None) -> None:
        """Set the trial's time origin: `t0_ns`, default the latest joint-state stamp."""
        self.poll()
        stamp = self.streams["joint_states"].stamp_ns
        if t0_ns is None:
            if stamp is None:
                raise RuntimeError(
                    "DdsRobotInterface.start: no joint state received yet (wait_for_data first)"
                )
            t0_ns = stamp
        self.t0_ns = int(t0_ns)

    # ----------------------------------------------------------------------------- RobotInterface

    def health(self, now: float | None = None, *, stamp_clock: bool = False) -> str | None:
        """The first problem of the sensor streams in words, None if all are fresh and good."""
        now = time.monotonic() if now is None else now
        if self.consecutive_write_failures >= MAX_CONSECUTIVE_WRITE_FAILURES:
            return (
                f"commands: {self.consecutive_write_failures} ticks in a row failed to write "
                f"(the drivers do not acknowledge): {self.last_write_error}"
            )
        ref = self.streams["joint_states"].stamp_ns
        for role, st in self.streams.items():
            if st.fault is not None:
                return st.fault
            if st.stamp_ns is None:
                return f"{role} ({st.topic}): no message yet"
            if stamp_clock:
                if role == "joint_states" or ref is None:
                    continue  # the lockstep wait bounds its own age (joint_states is checked first)
                age = (ref - st.stamp_ns) * 1e-9
            else:
                if st.recv_s is None:  # set with every message, so never here
                    return f"{role} ({st.topic}): no message yet"
                age = now - st.recv_s
            limit = self.robot.limits.max_age_s[role]
            if age > limit:
                return (
                    f"{role} ({st.topic}): last message {age * 1e3:.1f} ms old > max_age_s "
                    f"{limit * 1e3:g} ms"
                )
        return None

    def _t(self, stamp_ns: int) -> float:
        if self.t0_ns is None:
            raise RuntimeError("DdsRobotInterface: call start() first")
        return (stamp_ns - self.t0_ns) / 1e9

    def read(self) -> RobotObservation:
        """The latest observation (after `poll`). RuntimeError before `start` or before every
        stream has delivered (check `health` first in a control loop)."""
        if self.t0_ns is None:
            raise RuntimeError("DdsRobotInterface.read: call start() first")
        s = self.streams
        if any(st.value is None for st in s.values()):
            raise RuntimeError(f"DdsRobotInterface.read: no data yet: {self.health()}")
        q, qd = s["joint_states"].pair()
        pose, twist = s["odometry"].pair()
        key = (s["mocap_object"].stamp(), s["mocap_robot_base"].stamp())
        if key != self._mocap_key:  # one dict per capture, as the simulator hands them out
            self._mocap_key = key
            self._mocap = {
                "object": s["mocap_object"].array(),
                "robot_base": s["mocap_robot_base"].array(),
                "t_mocap": self._t(key[0]),
            }
        return RobotObservation(
            t=self._t(s["joint_states"].stamp()),
            q_arm=q,
            qdot_arm=qd,
            base_pose_odom=pose,
            base_twist=twist,
            wrench_ee=s["wrench"].array() - self.wrench_bias,
            mocap=self._mocap,
        )

    def send(self, u: ArrayLike) -> None:
        """Publish the command ``u`` (9,): zero if it is not 9 finite numbers, scaled down as a
        whole if a component exceeds the file's limit."""
        try:
            cmd = np.asarray(u, dtype=float).reshape(-1)
        except (TypeError, ValueError):
            cmd = np.zeros(0)
        self.last_command_scaled = False
        if cmd.shape != (9,) or not np.all(np.isfinite(cmd)):
            self.n_invalid_commands += 1
            cmd = np.zeros(9)
        else:
            ratio = float(np.max(np.abs(cmd) / self.u_max))
            if ratio > 1.0:
                cmd = cmd / ratio
                self.n_scaled_commands += 1
                self.last_command_scaled = True
        self._write(cmd)

    def send_zero(self) -> None:
        self._write(np.zeros(9))

    def _write(self, cmd: Array) -> None:
        """Both command writes; a failed one (Cyclone gave up waiting for acknowledgements after
        `COMMAND_MAX_BLOCKING_S`) is counted, not raised: the next command follows in 2 ms, and
        `health` stops the robot after `MAX_CONSECUTIVE_WRITE_FAILURES` in a row."""
        c = cmd.tolist()
        ok = True
        for writer, msg in (
            (self._arm_writer, msgs.Float64MultiArray(data=c[:6])),
            (
                self._base_writer,
                msgs.Twist(
                    linear=msgs.Vector3(c[6], c[7], 0.0), angular=msgs.Vector3(0.0, 0.0, c[8])
                ),
            ),
        ):
            try:
                writer.write(msg)
            except DDSException as exc:
                ok = False
                self.n_write_failures += 1
                self.last_write_error = str(exc)
        self.consecutive_write_failures = 0 if ok else self.consecutive_write_failures + 1
        self.last_command = cmd
        self.n_sent += 1

    def stop_robot(
        self, repeats: int = 5, ack_timeout_s: float = 0.05, max_rounds: int = 10
    ) -> bool:
        """Zero commands, `repeats` times one period apart (each writer on its own: one failing
        write must not keep the other's zero back), then wait until every matched reliable
        reader (the drivers) has acknowledged them; a round that is not acknowledged within
        `ack_timeout_s` is sent again, up to `max_rounds`. True once acknowledged; never raises
        (it is the last thing a run does)."""
        arm = msgs.Float64MultiArray(data=[0.0] * 6)
        base = msgs.Twist(linear=msgs.Vector3(0.0, 0.0, 0.0), angular=msgs.Vector3(0.0, 0.0, 0.0))
        writers = ((self._arm_writer, arm), (self._base_writer, base))
        self.last_command = np.zeros(9)
        for _ in range(max_rounds):
            for _ in range(repeats):
                for writer, msg in writers:
                    try:
                        writer.write(msg)
                    except Exception as exc:
                        self.stop_errors.append(f"{type(exc).__name__}: {exc}")
                self.n_sent += 1
                time.sleep(self.robot.control_dt)
            try:
                if all(_acked(writer, int(ack_timeout_s * 1e9)) for writer, _ in writers):
                    return True
            except Exception as exc:
                self.stop_errors.append(f"{type(exc).__name__}: {exc}")
        return False

    def close(self) -> None:
        """Stop the robot (a driver holds its last command) and drop the waitsets."""
        try:
            self.stop_robot(repeats=1, max_rounds=2)
        finally:
            self._waitsets.clear()
