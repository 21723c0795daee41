"""Where the 500 Hz tick's time goes: `LowLevelController.tick`'s fast path replayed stage by stage.

`staged_run` drives the scripted trajectory (`proact.control.scripted.run_scripted`) with a
stand-in for the controller whose `tick` makes the fast path's calls in the fast path's order
with this thread's CPU clock (`time.thread_time`: insensitive to preemption by other processes
on a shared machine; a read costs ~1 µs, charged to the stages) read between the stages:

- ``filter_admittance``: the one-pass input check, the wrench filter and the admittance;
- ``kinematics``: the 6x9 Jacobian and the robot parts' end points and their Jacobians;
- ``rows``: the walls' rows, split into ``footprint_rows`` (the footprint's half-planes),
  ``part_rows`` (the robot parts' half-planes) and ``qp_rows`` (the QP's terms writing the
  workspace);
- ``solve``: DAQP and the feasibility check of its solution.

It skips what only a fault needs (the QP's input checks, the safety-stop bookkeeping; the
``other`` stage of the split is the real tick's time less the stages'). The replica reads the
layers' private fast paths, so it is a benchmark tool only; every command it produces is
compared with the real tick's along the same trajectory, and a mismatch is an error (the split
would then time something else).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from proact.control.latency import latency_summary
from proact.control.low_level import LowLevelController, _checked_inputs
from proact.control.obstacles import CapsuleHalfPlanes
from proact.control.qp_terms import ALPHA, QPInputs, U

__all__ = ["STAGES", "staged_run"]

#: The stages, in tick order (``rows`` is the sum of the three ``*_rows``).
STAGES = ("filter_admittance", "kinematics", "footprint_rows", "part_rows", "qp_rows", "solve")


@dataclass
class _Command:
    u: np.ndarray
    alpha: float
    ok: bool = True
    status: str = "ok"


class _StagedController:
    """`run_scripted`'s view of a controller: `robot` and a `tick` that records its stages'
    times."""

    def __init__(self, controller: LowLevelController, n: int) -> None:
        self.controller = controller
        self.robot = controller.robot
        self.times = np.zeros((n, len(STAGES)))
        self.i = 0

    def tick(
        self,
        q_arm: np.ndarray,
        base_pose: np.ndarray,
        wrench_ee: np.ndarray,
        twist_ee_nominal: np.ndarray,
    ) -> _Command:
        ctrl, qp, clock = self.controller, self.controller.qp, time.thread_time
        t0 = clock()
        checked = _checked_inputs(q_arm, base_pose, wrench_ee, twist_ee_nominal)
        if checked is None:
            raise RuntimeError("staged tick: the scripted inputs failed the fast path's check")
        wrench, nominal, (x, y, _) = checked
        target = ctrl.admittance._update(wrench, nominal)
        t1 = clock()
        J = ctrl.robot._jacobian(q_arm, base_pose)
        geometry = ctrl._capsule_geometry()
        points = (
            ctrl.robot._capsule_points(ctrl._resolved)
            if ctrl._resolved is not None and geometry is not None
            else None
        )
        t2 = clock()
        halfplanes = qp._halfplanes(ctrl.walls, base_pose, ctrl.robot.footprint_base)
        t3 = clock()
        capsules = (
            geometry._halfplanes(points[0], points[1], ctrl._row_radius, x, y)
            if points is not None and geometry is not None
            else CapsuleHalfPlanes.empty()
        )
        t4 = clock()
        if isinstance(halfplanes, str):
            raise RuntimeError(f"staged tick: {halfplanes}")
        ws = qp.workspace(
            QPInputs(J, target, ctrl.u_prev, q_arm, ctrl.robot.q_arm_nominal, halfplanes, capsules)
        )
        t5 = clock()
        z, what = qp._backend(ws)
        if z is None or not ws.max_excess(z) <= qp.params.feasibility_tolerance:
            raise RuntimeError(
                f"staged tick: the QP failed ({what}); the split covers the fast path only"
            )
        t6 = clock()
        self.times[self.i] = (t1 - t0, t2 - t1, t3 - t2, t4 - t3, t5 - t4, t6 - t5)
        self.i += 1
        ctrl.u_prev = z[U]
        return _Command(z[U], float(z[ALPHA]))


def staged_run(
    make_controller, start, phases, reference_u: np.ndarray, timed: slice
) -> dict[str, dict[str, float]]:
    """Per-stage latency (µs) over the `timed` ticks of the scripted run of `phases` from `start`
    with a fresh controller from `make_controller()`; raises if a command differs from
    `reference_u` (N, 9), the real tick's along the same run."""
    from proact.control.scripted import run_scripted

    n = reference_u.shape[0]
    staged = _StagedController(make_controller(), n)
    log = run_scripted(staged, start, phases)  # type: ignore[arg-type]
    if not np.array_equal(log.u, reference_u):
        bad = int(np.flatnonzero(np.any(log.u != reference_u, axis=1))[0])
        raise RuntimeError(
            f"staged tick: command {bad} differs from the real tick's; the replica is stale"
        )
    times = staged.times[timed]
    out = {name: latency_summary(times[:, k]) for k, name in enumerate(STAGES)}
    out["rows"] = latency_summary(times[:, 2:5].sum(axis=1))
    return out
