r"""The simulator as a robot on the wire: an `Episode` served over ROS 2 topics (Cyclone DDS).

`SimServer` publishes what the real MMO-700's drivers would -- ``JointState`` (arm), ``Odometry``
(base), ``WrenchStamped`` (F/T, in the file's sensor frame), ``PoseStamped`` of the object and the
base (motion capture) -- at the robot file's rates, and consumes the ``Float64MultiArray`` arm and
``Twist`` base commands. The person is the simulated one of the study (`proact.sim.person`).

Two ways to keep time:

- **real time** (default): a 500 Hz loop paced to the wall clock; each tick executes the latest
  command. Like the drivers, it stops the robot when commands stop: no command for
  ``limits.command_timeout_s`` → zero (the drives' lag and acceleration limits then bring the
  robot to rest), event ``command_timeout``. Ticks that overrun are counted (``overruns``).
- **lockstep**: after publishing the observation of tick k it waits for one arm and one base
  command, executes them for one 2 ms period, publishes tick k+1. Deterministic (the sim runs
  exactly as in-process, whatever the load), for tests and for runs slower than real time. With
  no command for ``lockstep_timeout_s`` it ends (``no_commands``).

Stamps: lockstep, ``epoch_ns + t`` with ``t`` the episode's time (deterministic); real time, the
wall clock at publication, as a driver stamps its readings (a bridge measures its latency from
them), the mocap capture's stamp that minus the capture's age.

Publication order within a tick is mocap, odometry, wrench, joint states: a reader that waits for
the joint states of tick k has the other streams of tick k by then. When the episode ends (goal,
collision, grasp loss, timeout) the server publishes the last observation and stops publishing,
as a simulator that is over; a bridge's watchdog then sees its data go stale.

Faults for tests of the watchdog (`Fault`): from sim time ``t`` a stream stops or carries NaN.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from cyclonedds.core import InstanceState, ReadCondition, SampleState, ViewState, WaitSet

from proact.errors import InputError
from proact.events import Event
from proact.geometry.lie import adjoint, inverse
from proact.ros2 import msgs
from proact.ros2.dds import make_reader, make_writer, participant
from proact.ros2.robot_file import SENSOR_TOPICS, RobotFile

__all__ = ["Fault", "SimServer", "parse_fault"]

log = logging.getLogger(__name__)
_NEW = SampleState.NotRead | ViewState.Any | InstanceState.Any
FAULT_KINDS = ("stop", "nan")


@dataclass(frozen=True)
class Fault:
    """From sim time `t` (s) stream `role` stops (``"stop"``) or carries NaN (``"nan"``)."""

    role: str
    t: float
    kind: str

    def __post_init__(self) -> None:
        if self.role not in SENSOR_TOPICS:
            raise InputError(
                f"fault: stream must be one of {', '.join(SENSOR_TOPICS)}, got {self.role!r}"
            )
        if self.kind not in FAULT_KINDS:
            raise InputError(
                f"fault: kind must be one of {', '.join(FAULT_KINDS)}, got {self.kind!r}"
            )
        if not (math.isfinite(self.t) and self.t >= 0):
            raise InputError(f"fault: time must be >= 0 s, got {self.t!r}")


def parse_fault(text: str) -> Fault:
    """``ROLE:T:KIND`` (``wrench:2.0:nan``) → `Fault`."""
    parts = text.split(":")
    if len(parts) != 3:
        raise InputError(f"--fault {text!r}: expected STREAM:T:KIND, e.g. wrench:2.0:nan")
    try:
        t = float(parts[1])
    except ValueError:
        raise InputError(f"--fault {text!r}: time {parts[1]!r} is not a number") from None
    return Fault(parts[0], t, parts[2])


@dataclass
class _Stats:
    ticks: int = 0
    published: dict[str, int] = field(default_factory=dict)
    commands: int = 0
    invalid_commands: int = 0
    command_timeouts: int = 0
    overruns: int = 0
    wall_s: float = 0.0


class SimServer:
    """Serve `episode` (an `Episode`, not yet reset) as the robot of `robot` (see the module
    docstring). `run()` resets the episode and serves it to its end (or until `stop` is set);
    ``episode.log()`` has the trial afterwards (the simulator's truth)."""

    def __init__(
        self,
        robot: RobotFile,
        episode: Any,
        *,
        lockstep: bool = False,
        loopback: bool = False,
        domain_id: int | None = None,
        faults: tuple[Fault, ...] = (),
        lockstep_timeout_s: float = 5.0,
        epoch_ns: int | None = None,
    ) -> None:
        self.robot = robot
        self.episode = episode
        self.lockstep = bool(lockstep)
        self.lockstep_timeout_s = float(lockstep_timeout_s)
        self.faults = tuple(faults)
        self.epoch_ns = epoch_ns
        self.dp = participant(
            robot.domain_id if domain_id is None else domain_id, loopback=loopback
        )
        t = robot.topics
        self._w = {role: make_writer(self.dp, t[role]) for role in SENSOR_TOPICS}
        self._arm = make_reader(self.dp, t["arm_command"])
        self._base = make_reader(self.dp, t["base_command"])
        self._ws = WaitSet(self.dp)
        self._ws.attach(ReadCondition(self._arm, _NEW))
        self._ws.attach(ReadCondition(self._base, _NEW))
        rate = robot.control_rate_hz
        self._every = {
            role: max(1, round(rate / t[role].rate_hz))
            for role in ("joint_states", "odometry", "wrench")
        }
        self._Ad_ee_ft_T = (
            None if robot.frames.ft_is_ee else adjoint(inverse(robot.frames.T_ft_ee)).T
        )
        self.stats = _Stats(published=dict.fromkeys(SENSOR_TOPICS, 0))
        self.events: list[dict[str, Any]] = []
        self.end_reason: str | None = None
        self.ready = threading.Event()  # set once the first observation is out
        self.last_u: list[float] = [0.0] * 9  # the command executed last (arm, base)

    # ----------------------------------------------------------------------------- publishing

    def _fault(self, role: str, t: float) -> str | None:
        for f in self.faults:
            if f.role == role and t >= f.t - 1e-9:
                return f.kind
        return None

    def _publish(self, obs: Any, tick: int, mocap_new: bool) -> None:
        t = float(obs.t)
        fr = self.robot.frames
        # lockstep: sim time on the epoch (deterministic); real time: the wall clock now, as a
        # driver stamps its readings (so a bridge measures its latency from the publication)
        if not self.lockstep:
            base_ns = time.time_ns()
        elif self.epoch_ns is not None:
            base_ns = self.epoch_ns + round(t * 1e9)
        else:
            raise RuntimeError("SimServer: publishing before run() set the epoch")
        stamp = msgs.stamp_from_ns(base_ns)
        nan = float("nan")

        def go(role: str, msg_factory) -> None:
            kind = self._fault(role, t)
            if kind == "stop":
                return
            self._w[role].write(msg_factory(kind == "nan"))
            self.stats.published[role] += 1

        if mocap_new:
            t_cap = msgs.stamp_from_ns(base_ns - round((t - float(obs.mocap["t_mocap"])) * 1e9))
            for role, key in (("mocap_object", "object"), ("mocap_robot_base", "robot_base")):
                p = [float(v) for v in obs.mocap[key]]
                go(
                    role,
                    lambda bad, p=p: msgs.PoseStamped(
                        header=msgs.Header(stamp=t_cap, frame_id=fr.world),
                        pose=msgs.Pose(
                            position=msgs.Point(nan if bad else p[0], p[1], p[2]),
                            orientation=msgs.Quaternion(p[3], p[4], p[5], p[6]),
                        ),
                    ),
                )
        if tick % self._every["odometry"] == 0:
            x, y, yaw = (float(v) for v in obs.base_pose_odom)
            vx, vy, wz = (float(v) for v in obs.base_twist)
            go(
                "odometry",
                lambda bad: msgs.Odometry(
                    header=msgs.Header(stamp=stamp, frame_id=fr.odom),
                    child_frame_id=fr.base,
                    pose=msgs.PoseWithCovariance(
                        pose=msgs.Pose(
                            position=msgs.Point(nan if bad else x, y, 0.0),
                            orientation=msgs.quaternion_from_yaw(yaw),
                        )
                    ),
                    twist=msgs.TwistWithCovariance(
                        twist=msgs.Twist(msgs.Vector3(vx, vy, 0.0), msgs.Vector3(0.0, 0.0, wz))
                    ),
                ),
            )
        if tick % self._every["wrench"] == 0:
            w = np.asarray(obs.wrench_ee, dtype=float)
            if self._Ad_ee_ft_T is not None:
                w = self._Ad_ee_ft_T @ w
            w = w.tolist()
            go(
                "wrench",
                lambda bad: msgs.WrenchStamped(
                    header=msgs.Header(stamp=stamp, frame_id=fr.ft_sensor),
                    wrench=msgs.Wrench(
                        msgs.Vector3(nan if bad else w[0], w[1], w[2]),
                        msgs.Vector3(w[3], w[4], w[5]),
                    ),
                ),
            )
        if tick % self._every["joint_states"] == 0:
            q, qd = obs.q_arm.tolist(), obs.qdot_arm.tolist()
            go(
                "joint_states",
                lambda bad: msgs.JointState(
                    header=msgs.Header(stamp=stamp, frame_id=""),
                    name=list(self.robot.joints),
                    position=[nan, *q[1:]] if bad else q,
                    velocity=qd,
                    effort=[],
                ),
            )

    # ----------------------------------------------------------------------------- commands

    def _take_commands(self) -> tuple[list[float] | None, list[float] | None]:
        """The newest arm (6) and base (3) commands received since the last call (None: none)."""
        arm = [
            m for m in self._arm.take(N=64) if isinstance(m, msgs.Float64MultiArray)
        ]  # skip InvalidSamples
        base = [m for m in self._base.take(N=64) if isinstance(m, msgs.Twist)]
        a = None
        if arm:
            data = list(arm[-1].data)
            if len(data) == 6 and all(math.isfinite(v) for v in data):
                a = data
            else:
                self.stats.invalid_commands += 1
                a = [0.0] * 6
        b = None
        if base:
            tw = base[-1]
            b = [tw.linear.x, tw.linear.y, tw.angular.z]
            if not all(math.isfinite(v) for v in b):
                self.stats.invalid_commands += 1
                b = [0.0] * 3
        return a, b

    def _event(self, t: float, kind: str, detail: str) -> None:
        self.events.append(Event(t, kind, detail).to_dict())
        log.info("sim server: %s at %.3f s: %s", kind, t, detail)

    # ----------------------------------------------------------------------------- loop

    def run(self, stop: threading.Event | None = None) -> dict[str, Any]:
        """Serve the episode to its end; returns a summary (termination, counts)."""
        stop = stop or threading.Event()
        ep = self.episode
        if self.epoch_ns is None:
            self.epoch_ns = time.time_ns()
        wall0 = time.perf_counter()
        obs = ep.reset()
        tick, last_cap = 0, obs.mocap.get("t_mocap")
        self._publish(obs, tick, True)
        self.ready.set()
        dt = self.robot.control_dt
        u_arm, u_base = [0.0] * 6, [0.0] * 3
        last_cmd = last_pub = time.monotonic()
        timed_out = False
        next_t = time.perf_counter()
        try:
            while not ep.done and not stop.is_set():
                if self.lockstep:
                    got_arm = got_base = None
                    deadline = time.monotonic() + self.lockstep_timeout_s
                    while (got_arm is None or got_base is None) and not stop.is_set():
                        a, b = self._take_commands()
                        got_arm = a if a is not None else got_arm
                        got_base = b if b is not None else got_base
                        if got_arm is not None and got_base is not None:
                            break
                        left = deadline - time.monotonic()
                        if self.stats.commands == 0 and time.monotonic() - last_pub > 0.1:
                            # nobody has commanded yet: a bridge may have joined after the first
                            # publication (volatile topics keep nothing), so offer it again
                            self._publish(obs, tick, True)
                            last_pub = time.monotonic()
                        if left <= 0:
                            self.end_reason = "no_commands"
                            self._event(
                                ep.t,
                                "no_commands",
                                f"no command for {self.lockstep_timeout_s:g} s (lockstep)",
                            )
                            return self._summary(wall0)
                        self._ws.wait(max(1, int(min(left, 0.05) * 1e9)))
                    if stop.is_set() or got_arm is None or got_base is None:
                        break  # (both are set unless stopped)
                    u_arm, u_base = got_arm, got_base
                    self.stats.commands += 1
                else:
                    now_wall = time.perf_counter()
                    if now_wall < next_t:
                        time.sleep(next_t - now_wall)
                    elif now_wall - next_t > dt:
                        self.stats.overruns += 1
                        if now_wall - next_t > 0.1:  # far behind (a stall): do not race to catch up
                            next_t = now_wall
                    next_t += dt
                    a, b = self._take_commands()
                    now = time.monotonic()
                    if a is not None or b is not None:
                        u_arm = a if a is not None else u_arm
                        u_base = b if b is not None else u_base
                        self.stats.commands += 1
                        last_cmd = now
                        timed_out = False
                    elif not timed_out and now - last_cmd > self.robot.limits.command_timeout_s:
                        timed_out = True
                        self.stats.command_timeouts += 1
                        u_arm, u_base = [0.0] * 6, [0.0] * 3
                        self._event(
                            ep.t,
                            "command_timeout",
                            f"no command for {self.robot.limits.command_timeout_s:g} "
                            "s: robot stopped",
                        )
                self.last_u = u_arm + u_base
                obs, _done, _ = ep.step(self.last_u)
                tick += 1
                self.stats.ticks += 1
                cap = obs.mocap.get("t_mocap")
                self._publish(obs, tick, cap != last_cap)
                last_cap = cap
        finally:
            self.stats.wall_s = time.perf_counter() - wall0
        if self.end_reason is None:
            self.end_reason = ep.termination or ("stopped" if stop.is_set() else "ended")
        return self._summary(wall0)

    def _summary(self, wall0: float) -> dict[str, Any]:
        self.stats.wall_s = time.perf_counter() - wall0
        ep = self.episode
        s = self.stats
        return {
            "termination": ep.termination,
            "end": self.end_reason,
            "t_s": ep.t,
            "completion_time_s": next((e.t for e in ep.events if e.kind == "goal"), None),
            "ticks": s.ticks,
            "wall_s": s.wall_s,
            "real_time_factor": ep.t / s.wall_s if s.wall_s > 0 else None,
            "published": dict(s.published),
            "commands": s.commands,
            "invalid_commands": s.invalid_commands,
            "command_timeouts": s.command_timeouts,
            "overruns": s.overruns,
            "lockstep": self.lockstep,
            "last_command": list(self.last_u),
            "events": list(self.events),
        }
