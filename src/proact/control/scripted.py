"""A scripted run of the 500 Hz stack: a person's wrench given as a function of time, the robot
integrated kinematically from its own commands. Used by `proact demo` and `proact bench control`
(the benchmark times the real tick along this realistic moving configuration).

There is no physics here: the wrench does not react to the robot's motion. The closed loop with a
simulated person lives in `proact.sim`.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from proact.control.low_level import LowLevelController
from proact.rates import CONTROL_DT
from proact.robot.model import RobotState


@dataclass(frozen=True)
class Phase:
    """A phase of the scripted demonstration: constant world-frame wrench and EE-frame nominal
    twist."""

    name: str
    duration_s: float
    wrench_world: tuple[float, float, float, float, float, float] = (0, 0, 0, 0, 0, 0)
    twist_ee_nominal: tuple[float, float, float, float, float, float] = (0, 0, 0, 0, 0, 0)


# Pull along the route, turn, push toward the wall (the obstacle constraint holds the base back),
# let go (the admittance velocity decays), then a nominal twist alone moves the robot.
DEFAULT_PHASES = (
    Phase("pull forward 20 N", 2.5, wrench_world=(20.0, 0, 0, 0, 0, 0)),
    Phase("turn 3 N·m", 2.0, wrench_world=(0, 0, 0, 0, 0, 3.0)),
    Phase("push toward wall 25 N", 3.0, wrench_world=(0, -25.0, 0, 0, 0, 0)),
    Phase("release", 1.5),
    Phase("nominal 0.3 m/s", 2.0, twist_ee_nominal=(0, 0, 0.3, 0, 0, 0)),
)


@dataclass
class ScriptedLog:
    """Per-tick records of a scripted run (SI units)."""

    t: np.ndarray
    u: np.ndarray  # (N, 9)
    base_pose: np.ndarray  # (N, 3)
    ee_position: np.ndarray  # (N, 3) world
    alpha: np.ndarray
    ok: np.ndarray
    status: list[str]
    phase: list[str]
    tick_time_s: np.ndarray  # wall clock per tick
    tick_cpu_s: np.ndarray  # this thread's CPU time per tick (insensitive to other processes)


def wrench_world_to_ee(T_world_ee: np.ndarray, wrench_world: np.ndarray) -> np.ndarray:
    """Re-express a wrench acting at the EE origin from world axes into EE axes (no lever arm)."""
    R_ee_world = T_world_ee[:3, :3].T
    return np.concatenate([R_ee_world @ wrench_world[:3], R_ee_world @ wrench_world[3:]])


def run_scripted(
    controller: LowLevelController,
    start: RobotState,
    phases: tuple[Phase, ...] = DEFAULT_PHASES,
    dt: float = CONTROL_DT,
    progress: Callable[[int, int], None] | None = None,
) -> ScriptedLog:
    """Run the phases tick by tick; the commanded `u` is integrated as the next state."""
    robot = controller.robot
    schedule = [(p, round(p.duration_s / dt)) for p in phases]
    n = sum(k for _, k in schedule)
    log = ScriptedLog(
        t=np.arange(n) * dt,
        u=np.zeros((n, 9)),
        base_pose=np.zeros((n, 3)),
        ee_position=np.zeros((n, 3)),
        alpha=np.zeros(n),
        ok=np.zeros(n, bool),
        status=[],
        phase=[],
        tick_time_s=np.zeros(n),
        tick_cpu_s=np.zeros(n),
    )
    state = start
    i = 0
    for phase, ticks in schedule:
        wrench_world = np.asarray(phase.wrench_world, dtype=float)
        nominal = np.asarray(phase.twist_ee_nominal, dtype=float)
        for _ in range(ticks):
            T_world_ee = robot.ee_pose(state.q_arm, state.base_pose)
            wrench_ee = wrench_world_to_ee(T_world_ee, wrench_world)
            c0, t0 = time.thread_time(), time.perf_counter()
            cmd = controller.tick(state.q_arm, state.base_pose, wrench_ee, nominal)
            log.tick_time_s[i] = time.perf_counter() - t0
            log.tick_cpu_s[i] = time.thread_time() - c0
            log.u[i], log.alpha[i], log.ok[i] = cmd.u, cmd.alpha, cmd.ok
            log.base_pose[i], log.ee_position[i] = state.base_pose, T_world_ee[:3, 3]
            log.status.append(cmd.status)
            log.phase.append(phase.name)
            state = robot.integrate(state, cmd.u, dt)
            i += 1
            if progress is not None and i % 500 == 0:
                progress(i, n)
    return log
