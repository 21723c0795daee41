r"""The 500 Hz loop of `proact robot run`: a study controller driving a robot through the bridge.

`run_robot_trial` takes a `DdsRobotInterface` and a `TransportController` (built by
`proact.control.factory.make_controller`, the objects the study runs) and does, in order:

1. wait until every sensor stream has delivered (`wait_timeout_s`), zero the F/T reading over the
   robot file's ``ft_zero_s`` (zero commands sent meanwhile), take ``t = 0``, check the data and
   `reset` the controller on the first observation;
2. every 2 ms: poll the streams, check them (the **watchdog**), compute ``u = controller.step``,
   send it, log; until the object is at the goal (the simulator's criterion on the mocap pose:
   within 0.15 m and 20° of the goal, slower than 0.05 m/s, `_GoalCheck`), `duration_s`
   passes, `stop` is set (SIGINT/SIGTERM in the CLI), or the watchdog trips.

**Timing.** By default (``trigger="clock"``) the loop is paced by this host's clock: tick k
starts at ``t_start + k·2 ms`` (sleeping in between) and uses the latest data; a tick whose work
ends after its period is a **deadline miss** (counted, the first `MAX_MISS_EVENTS` logged with
their lateness). Two 500 Hz clocks that are not synchronised make the data up to one period old
when it is used. With ``trigger="data"`` the robot's clock paces the loop: each tick starts when
a new joint state arrives (waiting at most its ``max_age_s``), as a ros2_control loop runs in step
with the hardware; its work must end within one period of the arrival. With
``lockstep`` (the simulator's lockstep mode) each tick instead waits for the sensor streams
published every tick to carry a newer stamp: the loop runs as fast as the simulator and sees every
tick exactly once, as in-process; waiting longer than ``lockstep_timeout_s`` trips the watchdog.

**Watchdog.** Before each step: a stream older than its ``limits.max_age_s`` (receive time on
this host's clock; in lockstep, sensor time), non-finite values, a wrong frame id or a missing
joint → the robot is stopped: zero commands (sent `ZERO_REPEATS` times, as a lost best-effort
packet must not leave a driver on its last velocity), the reason logged, the run ends with
``termination = "watchdog"``. No automatic restart: a person is holding the object.

**Every exit path sends zero**: the end, the watchdog, `stop`, an exception (re-raised after the
zero), lost data -- repeated until the drivers' reliable readers acknowledged it
(``zero_acked``).

**The log** is a trial log in the study's format (`proact.sim.trial_log`), from what the robot
measures: ``pose7`` the object's mocap pose; ``twist_ee_body`` = ``J(q, base) [q̇, v_base]`` (the
encoders' and the odometry's velocities); ``twist_obj_body`` = ``Ad(T_obj_ee)`` of it (the fixed
grasp); ``ee_pose7`` forward kinematics at ``base_pose`` = the controller's base estimate (mocap
advanced by odometry). Nothing measures the true grasp wrench, the person or the grasp load:
``wrench_ee_true`` repeats ``wrench_ee``, ``person_*`` are 0, ``grasp`` is (0, 1); the metadata
lists them as ``unmeasured_columns``. ``termination`` is ``goal`` or ``timeout`` (scored like a
study trial) or ``watchdog``, ``interrupted``, ``error`` (not scored).
"""

from __future__ import annotations

import logging
import math
import threading
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from proact.errors import InputError, ProactError
from proact.events import Event
from proact.ros2.interface import DdsRobotInterface
from proact.ros2.robot_file import SENSOR_TOPICS

__all__ = ["RunResult", "robot_trial_log", "run_robot_trial"]

log = logging.getLogger(__name__)

ZERO_REPEATS = 5  # zero commands sent at a stop, one control period apart
MAX_MISS_EVENTS = 20
TRIGGERS = ("clock", "data")
UNMEASURED = ("wrench_ee_true", "person_xy", "person_wrench", "grasp")


@dataclass
class RunResult:
    """What a run did: why it ended, its timing, its events and the raw rows for the log."""

    termination: str = "error"
    reason: str = ""
    completion_time_s: float | None = None
    duration_s: float = 0.0
    ticks: int = 0
    deadline_misses: int = 0
    max_lateness_s: float = 0.0
    latency_s: list[float] = field(
        default_factory=list
    )  # observation stamp → command written (wall clock)
    tick_work_s: list[float] = field(default_factory=list)  # wake-up (or data) → command written
    controller_s: list[float] = field(default_factory=list)  # controller.step alone
    wake_jitter_s: list[float] = field(
        default_factory=list
    )  # clock trigger: wake-up minus the tick's scheduled start
    events: list[dict[str, Any]] = field(default_factory=list)
    rows: list[list[float]] = field(default_factory=list)
    zero_sent: int = 0
    zero_acked: bool = False  # every matched reliable command reader acknowledged the zero
    write_failures: int = 0  # command writes Cyclone refused (acknowledgements overdue)
    commands_scaled: int = 0
    commands_invalid: int = 0
    lockstep: bool = False
    trigger: str = "clock"
    watchdog_wall_s: float | None = None  # monotonic time the watchdog tripped

    def event(self, t: float, kind: str, detail: str = "") -> None:
        self.events.append(Event(float(t), kind, detail).to_dict())
        log.info("robot run: %s at %.3f s: %s", kind, t, detail)

    def timing(self) -> dict[str, Any]:
        lat = np.asarray(self.latency_s) * 1e3
        work = np.asarray(self.tick_work_s) * 1e3
        ctrl = np.asarray(self.controller_s) * 1e3
        bridge = work - ctrl if work.size == ctrl.size else np.zeros(0)
        jitter = np.asarray(self.wake_jitter_s) * 1e3

        def pct(a: np.ndarray, p: float) -> float | None:
            return round(float(np.percentile(a, p)), 4) if a.size else None

        return {
            "ticks": self.ticks,
            "lockstep": self.lockstep,
            "trigger": self.trigger,
            "deadline_misses": self.deadline_misses,
            "max_lateness_ms": round(self.max_lateness_s * 1e3, 3),
            "latency_ms_p50": pct(lat, 50),
            "latency_ms_p99": pct(lat, 99),
            "latency_ms_max": round(float(lat.max()), 4) if lat.size else None,
            "tick_work_ms_p50": pct(work, 50),
            "tick_work_ms_p99": pct(work, 99),
            "tick_work_ms_max": round(float(work.max()), 4) if work.size else None,
            "controller_ms_p50": pct(ctrl, 50),
            "controller_ms_p99": pct(ctrl, 99),
            "bridge_ms_p50": pct(bridge, 50),
            "bridge_ms_p99": pct(bridge, 99),
            "wake_jitter_ms_p50": pct(jitter, 50),
            "wake_jitter_ms_p99": pct(jitter, 99),
        }


class _GoalCheck:
    """The episode's goal criterion (`proact.sim.episode`) on what the robot measures: the mocap
    object pose within 0.15 m and 20° of the goal, and the object's planar speed below 0.05 m/s,
    that speed from the encoders and the odometry carried through the grasp (``J [q̇, v_base]``
    at the ee, then ``Ad(T_obj_ee)``), computed only near the goal."""

    def __init__(self, workspace: Any, controller: Any) -> None:
        from proact.sim.dyad import GOAL_SPEED, GOAL_TOLERANCE
        from proact.sim.episode import GOAL_YAW_TOLERANCE

        self.goal = workspace.goal
        self.tol, self.yaw_tol, self.speed = GOAL_TOLERANCE, GOAL_YAW_TOLERANCE, GOAL_SPEED
        self.controller = controller
        self._Ad_obj_ee: np.ndarray | None = None

    def __call__(self, obs: Any) -> bool:
        from proact.geometry.lie import (
            adjoint,
            inverse,
            pose7_to_matrix,
            wrap_angle,
            yaw_from_quat_xyzw,
        )

        p = obs.mocap["object"]
        g = self.goal
        if math.hypot(p[0] - g.x, p[1] - g.y) >= self.tol:
            return False
        qx, qy, qz, qw = (float(v) for v in p[3:7])
        if abs(wrap_angle(yaw_from_quat_xyzw(qx, qy, qz, qw) - g.yaw)) >= self.yaw_tol:
            return False
        c = self.controller
        if self._Ad_obj_ee is None:
            self._Ad_obj_ee = adjoint(inverse(c.T_ee_obj))
        _, J = c.robot.kinematics(obs.q_arm, c.base_pose_estimate)
        twist_obj = self._Ad_obj_ee @ (J @ np.concatenate([obs.qdot_arm, obs.base_twist]))
        v_world = pose7_to_matrix(np.asarray(p, dtype=float))[:3, :3] @ twist_obj[:3]
        return math.hypot(v_world[0], v_world[1]) < self.speed


def _miss(res: RunResult, t: float, tick: int, late: float) -> None:
    res.deadline_misses += 1
    res.max_lateness_s = max(res.max_lateness_s, late)
    if res.deadline_misses <= MAX_MISS_EVENTS:
        res.event(t, "deadline_miss", f"tick {tick} ended {late * 1e3:.2f} ms after its period")


def _stop_robot(bridge: DdsRobotInterface, result: RunResult) -> None:
    """Zero commands until the drivers acknowledged them (`DdsRobotInterface.stop_robot`); never
    raises."""
    n0 = bridge.n_sent
    try:
        result.zero_acked = bridge.stop_robot(ZERO_REPEATS)
    except Exception as exc:
        log.error("robot run: zero command failed: %s", exc)
    result.zero_sent = bridge.n_sent - n0
    for err in bridge.stop_errors:
        log.error("robot run: zero command write failed: %s", err)
    if not result.zero_acked:
        log.error("robot run: the zero command was not acknowledged by the drivers' readers")


def run_robot_trial(
    bridge: DdsRobotInterface,
    controller: Any,
    workspace: Any,
    *,
    duration_s: float = 120.0,
    lockstep: bool = False,
    lockstep_timeout_s: float = 2.0,
    wait_timeout_s: float = 10.0,
    log_every: int = 5,
    stop: threading.Event | None = None,
    stop_at_goal: bool = True,
    trigger: str = "clock",
) -> RunResult:
    """Run one trial (see the module docstring); the robot is commanded zero whenever this
    returns or raises. With ``stop_at_goal=False`` the goal is logged but the loop goes on (to
    let a simulator end the trial by its own criterion)."""
    if trigger not in TRIGGERS:
        raise InputError(f"trigger: must be one of {', '.join(TRIGGERS)}, got {trigger!r}")
    stop = stop or threading.Event()
    res = RunResult(lockstep=lockstep, trigger="lockstep" if lockstep else trigger)
    robot = bridge.robot
    dt = robot.control_dt
    per_tick = tuple(
        r for r in SENSOR_TOPICS if robot.topics[r].rate_hz >= robot.control_rate_hz - 1e-9
    )
    goal_check = _GoalCheck(workspace, controller)
    max_wait = robot.limits.max_age_s["joint_states"]
    t = 0.0
    try:
        bridge.wait_for_data(wait_timeout_s)
        n_zero = bridge.zero_wrench(robot.ft_zero_s)
        if robot.ft_zero_s > 0:
            res.event(
                0.0,
                "ft_zeroed",
                f"bias of {n_zero} readings: {np.round(bridge.wrench_bias, 3).tolist()}",
            )
        bridge.start()
        problem = bridge.health(stamp_clock=lockstep)
        if problem:
            res.termination, res.reason = "watchdog", problem
            res.event(0.0, "watchdog", problem)
            return res
        obs = bridge.read()
        controller.reset(obs)
        u_prev = np.zeros(9)
        last = {r: bridge.streams[r].stamp_ns for r in per_tick}
        next_t = t_work = time.perf_counter()
        tick = 0
        while True:
            t = float(obs.t)
            if tick % log_every == 0:
                res.rows.append(_raw_row(obs, u_prev, controller))
            if stop.is_set():
                res.termination, res.reason = "interrupted", "stop requested (signal)"
                res.event(t, "interrupted", res.reason)
                break
            if res.completion_time_s is None and goal_check(obs):
                res.completion_time_s = t
                res.event(t, "goal", "object at the goal pose (mocap)")
                if stop_at_goal:
                    res.termination = "goal"
                    break
            if t >= duration_s:
                res.termination, res.reason = "timeout", f"{duration_s:g} s"
                res.event(t, "timeout", res.reason)
                break
            # ---- this tick: command from the observation
            t_step = time.perf_counter()
            u = controller.step(obs)
            res.controller_s.append(time.perf_counter() - t_step)
            bridge.send(u)
            u_prev = bridge.last_command
            done = time.perf_counter()
            if not lockstep:  # stamps are wall-clock times only when the robot keeps real time
                res.latency_s.append(
                    (time.time_ns() - bridge.streams["joint_states"].stamp()) / 1e9
                )
            res.tick_work_s.append(done - t_work)
            if bridge.last_command_scaled:
                res.commands_scaled += 1
                if res.commands_scaled == 1:
                    res.event(
                        t,
                        "command_scaled",
                        f"command beyond the robot file's limits, scaled: "
                        f"{np.round(u, 3).tolist()}",
                    )
            tick += 1
            res.ticks = tick
            # ---- the next tick's data
            if lockstep:
                ok = bridge.wait_for_new(per_tick, last, lockstep_timeout_s)
                t_work = time.perf_counter()  # the data is in: the tick's work starts
                if not ok:
                    stale = [r for r in per_tick if bridge.streams[r].stamp_ns == last[r]]
                    problem = bridge.health(stamp_clock=True) or (
                        f"{', '.join(stale)}: no new message within "
                        f"{lockstep_timeout_s:g} s (lockstep)"
                    )
                else:
                    problem = bridge.health(stamp_clock=True)
                last = {r: bridge.streams[r].stamp_ns for r in per_tick}
            elif trigger == "data":
                # the robot's clock paces the loop: react to each new joint state as it arrives
                late = done - (t_work + dt)
                if late > 0:
                    _miss(res, t, tick, late)
                ok = bridge.wait_for_new(
                    ("joint_states",), {"joint_states": last["joint_states"]}, max_wait
                )
                t_work = time.perf_counter()
                last["joint_states"] = bridge.streams["joint_states"].stamp_ns
                problem = bridge.health() or (
                    None if ok else f"joint_states: no new message within {max_wait * 1e3:g} ms"
                )
            else:
                late = done - (next_t + dt)
                if late > 0:
                    _miss(res, t, tick, late)
                    if late > 0.1:
                        next_t = (
                            done - dt
                        )  # a stall of > 100 ms: restart the schedule rather than race
                next_t += dt
                delay = next_t - time.perf_counter()
                if delay > 0:
                    time.sleep(delay)
                t_work = time.perf_counter()
                res.wake_jitter_s.append(t_work - next_t)
                bridge.poll()
                problem = bridge.health()
            if problem:
                res.termination, res.reason = "watchdog", problem
                res.watchdog_wall_s = time.monotonic()
                res.event(t, "watchdog", f"{problem} -> zero command")
                break
            obs = bridge.read()
        if not res.rows or res.rows[-1][0] != float(obs.t):
            res.rows.append(
                _raw_row(obs, u_prev, controller)
            )  # the last state, as an episode log ends
    except BaseException as exc:
        res.termination, res.reason = "error", f"{type(exc).__name__}: {exc}"
        res.event(t, "error", f"{res.reason} -> zero command")
        raise
    finally:
        _stop_robot(bridge, res)
        res.duration_s = t
        res.commands_invalid = bridge.n_invalid_commands
        res.write_failures = bridge.n_write_failures
    return res


def _raw_row(obs: Any, u_prev: np.ndarray, controller: Any) -> list[float]:
    """What the log needs of one tick, cheaply (the derived columns are computed afterwards)."""
    base = getattr(controller, "base_pose_estimate", obs.base_pose_odom)
    return [
        float(obs.t),
        *map(float, obs.mocap["object"]),
        *obs.q_arm.tolist(),
        *obs.qdot_arm.tolist(),
        *obs.base_twist.tolist(),
        *obs.base_pose_odom.tolist(),
        *map(float, base),
        *np.asarray(obs.wrench_ee, dtype=float).tolist(),
        *u_prev.tolist(),
    ]


def robot_trial_log(
    result: RunResult, controller: Any, workspace: Any, meta: dict[str, Any]
) -> Any:
    """The study-format `TrialLog` of a run (see the module docstring for each column)."""
    from proact.geometry.lie import adjoint, inverse, matrix_to_pose7
    from proact.sim.trial_log import COLUMNS, TrialLogRecorder

    if not result.rows:
        raise ProactError("robot run: nothing to log (the run ended before t = 0)")
    robot_model = controller.robot
    T_ee_obj = controller.T_ee_obj if controller.T_ee_obj is not None else np.eye(4)
    Ad_obj_ee = adjoint(inverse(T_ee_obj))
    rec = TrialLogRecorder(len(result.rows))
    for r in result.rows:
        t, pose = r[0], r[1:8]
        q, qd, vb, odom, base, wrench, u = (
            r[8:14],
            r[14:20],
            r[20:23],
            r[23:26],
            r[26:29],
            r[29:35],
            r[35:44],
        )
        T_world_ee, J = robot_model.kinematics(q, base)
        twist_ee = J @ np.array(qd + vb)
        twist_obj = Ad_obj_ee @ twist_ee
        ee7 = matrix_to_pose7(T_world_ee).tolist()
        row = [
            t,
            *pose,
            *twist_obj.tolist(),
            *ee7,
            *twist_ee.tolist(),
            *wrench,
            *wrench,
            *u,
            *q,
            *base,
            *odom,
            0.0,
            0.0,
            *([0.0] * 6),
            0.0,
            1.0,
        ]
        assert len(row) == len(COLUMNS)
        rec.append(row)
    full = {
        **meta,
        "events": sorted(meta.get("events", []) + result.events, key=lambda e: e["t"]),
        "termination": result.termination,
        "outcome": result.termination,
        "duration_s": result.duration_s,
        "completion_time_s": result.completion_time_s,
        "unmeasured_columns": list(UNMEASURED),
        "bridge": {
            "reason": result.reason,
            **result.timing(),
            "zero_commands_sent": result.zero_sent,
            "zero_acknowledged": result.zero_acked,
            "commands_scaled": result.commands_scaled,
            "commands_invalid": result.commands_invalid,
            "command_write_failures": result.write_failures,
        },
        "controller_info": controller.summary() if getattr(controller, "_started", False) else None,
    }
    return rec.finish(full)
