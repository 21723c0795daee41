r"""The closed-loop transport controller (paper §IV-§V): one twist source over the shared low layer.

Compliance-only, MPC and PROACT "share the same admittance layer and whole-body QP but differ in
how they generate the nominal end-effector twist". `TransportController` is that shared stack,
written against what a real robot offers (`proact.robot.interface.RobotObservation`: joint states,
odometry, the F/T reading and motion-capture poses) so the same code drives the simulated and the
real MMO-700 (the study's three controllers are built by `proact.control.factory`):

- **20 Hz** (every ``N = 500/20 = 25`` control ticks): the object pose of the latest 120 Hz mocap
  capture enters a history buffer of :math:`T+1` poses :math:`T_{t-T..t}`; the twist source
  (`proact.planning.sources.TwistSource`) maps the buffer and the layout's reference path to
  :math:`K` predicted object body twists, and the **first** one, :math:`\hat\xi^o_{t+1}`, is the
  nominal object motion until the next update (§IV);
- **500 Hz**: the nominal object twist is carried to the EE through the fixed grasp,
  :math:`\xi^{ee,nom} = \mathrm{Ad}(T_{ee,obj})\,\hat\xi^o_{t+1}` (`proact.geometry.lie.adjoint`),
  and `proact.control.low_level.LowLevelController.tick` (wrench filter, admittance, whole-body
  QP) turns it into the command :math:`u = [\dot q_{1..6}, v_x, v_y, \omega_z]`.

Choices the paper leaves open (docs/study.md):

- **Grasp transform.** :math:`T_{ee,obj} = T_{world,ee}^{-1} T_{world,obj}` is estimated once, at
  `reset`, from the mocap object pose and the EE pose :math:`T_{world,ee} = T_{world,base}\,
  \mathrm{FK}(q_{arm})`, then held: the grasp is fixed (§III). With the box size
  (``object_size``) it also tells the QP where the robot's half of the object is, so that half is
  kept off the walls too (`proact.control.low_level.LowLevelController.set_carried_object`;
  with ``QPParams.obstacle_parts``, the default).
- **Base pose.** The QP's walls are in the world frame, so the base pose is the latest mocap
  robot-base pose advanced by the odometry increment since that capture
  (:math:`T_{mocap} \oplus (T^{odom}_{t_{mocap}})^{-1} T^{odom}_t` in SE(2)): mocap holds each
  sample for 8.3 ms and odometry drifts; together they are current and drift-free. Without a
  robot-base capture the odometry alone is used.
- **Start of a trial.** The learned model needs :math:`T` history steps (3 s). The buffer starts
  filled with the initial object pose: before ``t = 0`` the object *was* at rest there (the team
  stands at the start while the F/T sensor is zeroed), so this is the history a mocap system
  running before the trial would hold, and PROACT can be proactive from the first motion rather
  than Compliance-only for 3 s.
- **Roll and pitch held constant** ("we keep object roll and pitch constant during trials", §V-B):
  the predicted :math:`v_z, \omega_x, \omega_y` (object frame) are set to zero before the
  transform; the admittance layer still yields to the person in those directions.
- **Stale prediction.** Its age is the time since the newest mocap pose it was computed from
  (so a frozen mocap stream ages it as much as a source that stops producing). Beyond
  ``stale_after_s`` = 150 ms the nominal ramps linearly to zero over ``stale_decay_s`` (0.2 s:
  a step would ask the base to stop within one 2 ms tick; the drives' 1 m/s² bound the
  deceleration anyway); event ``stale_prediction``.
- **Non-finite prediction** (or a wrongly shaped one): zero nominal for that 20 Hz cycle, i.e.
  Compliance-only, event ``non_finite_prediction``. A source that raises: the previous
  prediction is kept (and ages), event ``source_error``. The controller never raises from
  `step`; the low layer's safety stops are logged as ``safety_stop`` onsets.

Timing: the source's compute time per 20 Hz update and the whole controller time per tick are
measured (`TransportController.timing`), for the study's real-time factor.
"""

from __future__ import annotations

import math
import time
from collections import deque
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from proact.control.low_level import LowLevelController
from proact.errors import InputError
from proact.events import Event
from proact.geometry.lie import adjoint, angle_near, inverse, pose7_to_matrix, yaw_from_quat_xyzw
from proact.planning.sources import SourceInput, TwistSource
from proact.rates import CONTROL_RATE_HZ, SOURCE_RATE_HZ
from proact.robot.interface import RobotObservation
from proact.robot.model import RobotModel
from proact.workspace import Pose2D

__all__ = ["ControllerParams", "TransportController"]

Array = NDArray[np.float64]

#: Odometry readings kept (2 ms apart) to find the odometry at a late mocap capture's time.
ODOMETRY_RING_TICKS = 64

#: Object body-twist components held at zero: v_z, ω_x, ω_y (roll and pitch constant, height kept).
HELD_COMPONENTS = (2, 3, 4)


@dataclass(frozen=True)
class ControllerParams:
    """Rates and fallbacks of `TransportController` (units in the names)."""

    control_rate_hz: float = CONTROL_RATE_HZ  # admittance + QP, the UR10e control rate (§V)
    source_rate_hz: float = SOURCE_RATE_HZ  # "MPC and PROACT run at 20 Hz" (§V)
    stale_after_s: float = 0.150  # a prediction older than this lets the nominal decay
    stale_decay_s: float = 0.2  # linear ramp from the last prediction to zero after that
    hold_roll_pitch: bool = True  # zero v_z, ω_x, ω_y of the predicted object twist (§V-B)

    def __post_init__(self) -> None:
        for name in ("control_rate_hz", "source_rate_hz", "stale_after_s", "stale_decay_s"):
            v = getattr(self, name)
            if (
                isinstance(v, bool)
                or not isinstance(v, (int, float))
                or not math.isfinite(v)
                or v <= 0
            ):
                raise InputError(f"ControllerParams.{name}: must be a positive number, got {v!r}")
        ratio = self.control_rate_hz / self.source_rate_hz
        if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
            raise InputError(
                f"ControllerParams: control_rate_hz / source_rate_hz must be a whole number "
                f"of ticks, got {self.control_rate_hz:g} / {self.source_rate_hz:g}"
            )

    @property
    def ticks_per_update(self) -> int:
        return round(self.control_rate_hz / self.source_rate_hz)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


@dataclass
class _Timing:
    ticks: int = 0
    step_s: float = 0.0  # whole `step` (source updates included)
    step_max_s: float = 0.0
    low_level_s: float = 0.0
    source_times_s: list[float] = field(default_factory=list)


class TransportController:
    """The shared controller stack: a twist source at 20 Hz over the 500 Hz low layer.

    Args:
        name: the controller's name (recorded; one of `proact.control.factory.CONTROLLERS` for the
            study).
        source: the nominal object-twist source (`Zero` for Compliance-only).
        low_level: the admittance + whole-body QP tick (its walls in the world frame).
        reference_path: ``(M, 2)`` the layout's reference path (m), what the source sees.
        goal: the object's goal pose (None: the end of the path).
        T_ee_obj: the fixed grasp ``(4, 4)``; None estimates it at `reset` from mocap and FK.
        history: T, history twists the source receives (T + 1 poses); default the source's
            ``history`` attribute (the learned model's T), else 1.
        params: rates and fallbacks.
        object_size: the carried box's (x, y, z) dimensions in m; at `reset` the QP is told to keep
            its grasped half off the walls (None: it is not, only the robot's own parts are).

    Use: ``controller.reset(obs)`` once with the observation at ``t = 0``, then
    ``u = controller.step(obs)`` every control tick (500 Hz).

    After `reset`: ``T_ee_obj`` (the grasp estimate), ``base_pose_estimate`` (the world base pose
    of the last tick), ``events`` (`proact.events.Event` list), ``n_updates`` (source updates that
    returned), ``timing`` and `summary` (all of it as JSON-ready data).
    """

    def __init__(
        self,
        name: str,
        source: TwistSource,
        low_level: LowLevelController,
        reference_path: ArrayLike,
        goal: Pose2D | None = None,
        T_ee_obj: ArrayLike | None = None,
        *,
        history: int | None = None,
        params: ControllerParams | None = None,
        object_size: ArrayLike | None = None,
    ) -> None:
        if not isinstance(source, TwistSource):
            raise ValueError(f"source: expected a TwistSource, got {type(source).__name__}")
        if not isinstance(low_level, LowLevelController):
            raise ValueError(
                f"low_level: expected a LowLevelController, got {type(low_level).__name__}"
            )
        path = np.asarray(reference_path, dtype=float)
        if (
            path.ndim != 2
            or path.shape[1] != 2
            or path.shape[0] < 2
            or not np.all(np.isfinite(path))
        ):
            raise ValueError(
                f"reference_path: expected finite (M, 2) points with M >= 2, got shape {path.shape}"
            )
        hist = int(history if history is not None else getattr(source, "history", 1))
        if hist < 1:
            raise ValueError(f"history: must be >= 1 twist, got {hist}")
        self.name = str(name)
        self.source = source
        self.low_level = low_level
        self.robot: RobotModel = low_level.robot
        self.reference_path = path
        self.goal = goal
        self.history = hist
        self.params = params or ControllerParams()
        self._T_ee_obj_given = (
            None if T_ee_obj is None else np.asarray(T_ee_obj, dtype=float).copy()
        )
        if self._T_ee_obj_given is not None and self._T_ee_obj_given.shape != (4, 4):
            raise ValueError(
                f"T_ee_obj: expected a (4, 4) transform, got shape {self._T_ee_obj_given.shape}"
            )
        self.object_size: tuple[float, float, float] | None = None
        if object_size is not None:
            size = np.asarray(object_size, dtype=float).reshape(-1)
            if size.shape != (3,) or not np.all(np.isfinite(size)) or np.any(size <= 0.0):
                raise ValueError(
                    f"object_size: expected three positive box dimensions in m, got {size.tolist()}"
                )
            self.object_size = (float(size[0]), float(size[1]), float(size[2]))
        self.T_ee_obj: Array | None = None
        self.events: list[Event] = []
        self._started = False

    # ----------------------------------------------------------------------------- reset

    def reset(self, obs: RobotObservation) -> None:
        """Start of a trial with the observation at ``t = 0`` (object held, F/T zeroed): estimate
        the grasp, fill the history with the initial pose, reset the source and the low layer."""
        T_world_obj = self._mocap_matrix(obs, "object")
        if T_world_obj is None:
            raise ValueError(
                "TransportController.reset: the observation has no finite mocap pose of the object"
            )
        self._tick = 0
        self._odom_ring: deque[tuple[float, float, float, float]] = deque(
            maxlen=ODOMETRY_RING_TICKS
        )
        self._anchor_t: float | None = None  # the mocap capture time of the anchor
        self._anchor: tuple[float, float, float] | None = None
        self._anchor_odom: tuple[float, float, float] = (0.0, 0.0, 0.0)
        base_pose = self._base_pose(obs)
        self.base_pose_estimate = base_pose
        if self._T_ee_obj_given is not None:
            self.T_ee_obj = self._T_ee_obj_given.copy()
        else:
            T_world_ee = self.robot.ee_pose(np.asarray(obs.q_arm, dtype=float), base_pose)
            self.T_ee_obj = inverse(T_world_ee) @ T_world_obj
        self._Ad_ee_obj = adjoint(self.T_ee_obj)
        t_pose = float(obs.mocap.get("t_mocap", obs.t))
        self._hist = np.repeat(T_world_obj[None], self.history + 1, axis=0)
        self._hist_t = t_pose
        self._twist_obj = np.zeros(6)  # the nominal object twist of the current cycle
        self._twist_ee_full = np.zeros(6)  # ... carried to the EE (computed once per cycle)
        self._pred_t = t_pose  # time of the newest pose of the prediction in use
        self._stale = False
        self._twist_ee_nominal = np.zeros(6)
        self._last_ok = True
        self.events = []
        self.timing = _Timing()
        self.n_updates = 0
        self._trace_t: list[float] = []
        self._trace: list[list[float]] = []
        self.source.reset()
        self.low_level.reset()
        if self.object_size is not None:
            self.low_level.set_carried_object(self.T_ee_obj, self.object_size)
        else:
            self.low_level.clear_carried_object()
        self._started = True

    # ----------------------------------------------------------------------------- tick

    def step(self, obs: RobotObservation) -> Array:
        """One 2 ms control tick: the command ``u`` (9,) for the robot. After `reset` it never
        raises: faults become logged events and a zero or decayed nominal."""
        if not self._started:
            raise RuntimeError("TransportController.step: call reset(obs) first")
        start = time.perf_counter()
        t = float(obs.t)
        try:
            base_pose = self._base_pose(obs)
        except Exception as exc:
            self._event(t, "bad_observation", f"base pose: {type(exc).__name__}: {exc}")
            base_pose = np.asarray(obs.base_pose_odom, dtype=float)
        self.base_pose_estimate = base_pose
        if self._tick % self.params.ticks_per_update == 0:
            self._update_source(obs, t)
        self._tick += 1
        twist_ee_nominal = self._nominal_ee_twist(t)
        self._twist_ee_nominal = twist_ee_nominal
        t0 = time.perf_counter()
        cmd = self.low_level.tick(obs.q_arm, base_pose, obs.wrench_ee, twist_ee_nominal)
        t1 = time.perf_counter()
        if not cmd.ok and self._last_ok:
            self._event(t, "safety_stop", f"{cmd.status}: {cmd.reason}")
        self._last_ok = cmd.ok
        tm = self.timing
        tm.ticks += 1
        tm.low_level_s += t1 - t0
        dt = t1 - start
        tm.step_s += dt
        tm.step_max_s = max(tm.step_max_s, dt)
        return cmd.u

    @property
    def twist_ee_nominal(self) -> Array:
        """The nominal EE body twist sent to the low layer at the last tick (m/s, rad/s)."""
        return self._twist_ee_nominal.copy()

    # ----------------------------------------------------------------------------- 20 Hz

    def _update_source(self, obs: RobotObservation, t: float) -> None:
        """Sample the mocap object pose into the history and run the source once."""
        T_world_obj = self._mocap_matrix(obs, "object")
        if T_world_obj is None:
            self._event(
                t, "bad_observation", "no finite mocap pose of the object: history not advanced"
            )
        else:
            self._hist[:-1] = self._hist[1:]
            self._hist[-1] = T_world_obj
            self._hist_t = float(obs.mocap.get("t_mocap", t))
        start = time.perf_counter()
        try:
            # a copy: the buffer shifts at the next update, and a source may keep its input; every
            # pose in it is a `_mocap_matrix` (pose7_to_matrix of a finite pose), so a valid
            # transform: the twists skip the checks
            inp = SourceInput.from_poses(
                self._hist.copy(),
                self.reference_path,
                self.goal,
                t=self._hist_t,
                rate_hz=self.params.source_rate_hz,
                validate=False,
            )
            twists = np.asarray(self.source.predict(inp), dtype=float)
        except Exception as exc:
            self.timing.source_times_s.append(time.perf_counter() - start)
            self._event(t, "source_error", f"{type(exc).__name__}: {exc}")
            self._record_trace(t)
            return
        self.timing.source_times_s.append(time.perf_counter() - start)
        self.n_updates += 1
        info = getattr(self.source, "last_info", None)
        if info is not None and getattr(info, "fallback", False):
            self._event(t, "source_fallback", f"{getattr(info, 'status', '')}")
        if (
            twists.ndim != 2
            or twists.shape[0] < 1
            or twists.shape[1] != 6
            or not np.all(np.isfinite(twists[0]))
        ):
            # Compliance-only for this cycle: a zero nominal, fresh (it is not a stale prediction)
            self._event(
                t,
                "non_finite_prediction",
                "first predicted twist "
                f"{twists[0] if twists.ndim == 2 and len(twists) else twists.shape} "
                "-> zero nominal this cycle",
            )
            self._twist_obj = np.zeros(6)
        else:
            first = twists[0].copy()
            if self.params.hold_roll_pitch:
                first[list(HELD_COMPONENTS)] = 0.0
            self._twist_obj = first
        self._twist_ee_full = self._Ad_ee_obj @ self._twist_obj
        self._pred_t = self._hist_t
        self._record_trace(t)

    def _nominal_ee_twist(self, t: float) -> Array:
        """The nominal EE twist at time `t`, Ad(T_ee_obj) ξ̂ᵒ, decayed if the prediction is stale
        (the array is shared until the next update: read-only)."""
        p = self.params
        age = t - self._pred_t
        if age <= p.stale_after_s + 1e-9:  # tick times are sums of 2 ms steps: allow for rounding
            self._stale = False
            return self._twist_ee_full
        if not self._stale:
            self._stale = True
            self._event(
                t,
                "stale_prediction",
                f"prediction {1000 * age:.0f} ms old (> {1000 * p.stale_after_s:.0f} ms): "
                f"nominal ramps to zero over {1000 * p.stale_decay_s:.0f} ms",
            )
        scale = max(0.0, 1.0 - (age - p.stale_after_s) / p.stale_decay_s)
        return self._twist_ee_full * scale

    def _record_trace(self, t: float) -> None:
        self._trace_t.append(t)
        self._trace.append(self._twist_obj.tolist())

    # ----------------------------------------------------------------------------- sensing

    @staticmethod
    def _mocap_matrix(obs: RobotObservation, body: str) -> Array | None:
        pose = obs.mocap.get(body) if isinstance(obs.mocap, Mapping) else None
        if pose is None:
            return None
        pose = np.asarray(pose, dtype=float)
        if pose.shape != (7,) or not np.all(np.isfinite(pose)) or np.linalg.norm(pose[3:]) < 1e-9:
            return None
        return pose7_to_matrix(pose)

    def _base_pose(self, obs: RobotObservation) -> Array:
        """World base pose (x, y, yaw): the latest mocap capture of the base advanced by odometry.

        Plain floats rather than numpy: this runs every 2 ms and numpy's per-call overhead on
        3-vectors would be most of its cost."""
        odom = obs.base_pose_odom
        ox, oy, oyaw = float(odom[0]), float(odom[1]), float(odom[2])
        ring = self._odom_ring
        ring.append((float(obs.t), ox, oy, oyaw))
        mocap = obs.mocap
        raw_t = mocap.get("t_mocap") if isinstance(mocap, Mapping) else None
        t_cap = None if raw_t is None else float(raw_t)
        if t_cap is not None and t_cap != self._anchor_t:
            pose = mocap.get("robot_base")
            values = (
                [float(v) for v in pose]
                if pose is not None and not isinstance(pose, float) and len(pose) == 7
                else []
            )
            if values and all(math.isfinite(v) for v in values):
                # the odometry at the capture's time (mocap latency): the ring entry closest in time
                best = ring[-1]
                for entry in reversed(ring):
                    if abs(entry[0] - t_cap) < abs(best[0] - t_cap):
                        best = entry
                    if entry[0] < t_cap:
                        break
                self._anchor_t = t_cap
                _, bx, by, byaw = best
                # continuous with the odometry's yaw (mocap wraps to (-π, π], the base turns on)
                yaw = angle_near(yaw_from_quat_xyzw(*values[3:7]), byaw)
                self._anchor = (values[0], values[1], yaw)
                self._anchor_odom = (bx, by, byaw)
        if self._anchor is None:
            return np.array([ox, oy, oyaw])
        ax, ay, ayaw = self._anchor
        bx, by, byaw = self._anchor_odom
        c, s = math.cos(byaw), math.sin(byaw)
        dx, dy = ox - bx, oy - by
        lx, ly = (
            c * dx + s * dy,
            -s * dx + c * dy,
        )  # the increment in the odometry frame at the capture
        ca, sa = math.cos(ayaw), math.sin(ayaw)
        return np.array([ax + ca * lx - sa * ly, ay + sa * lx + ca * ly, ayaw + (oyaw - byaw)])

    # ----------------------------------------------------------------------------- records

    def _event(self, t: float, kind: str, detail: str) -> None:
        self.events.append(Event(float(t), kind, detail))

    def summary(self) -> dict[str, Any]:
        """JSON-serialisable account of the trial so far: events, timing, the 20 Hz nominal
        trace."""
        tm = self.timing
        src = np.asarray(tm.source_times_s) if tm.source_times_s else np.zeros(0)
        counts: dict[str, int] = {}
        for e in self.events:
            counts[e.kind] = counts.get(e.kind, 0) + 1
        return {
            "name": self.name,
            "source": getattr(self.source, "name", type(self.source).__name__),
            "history": self.history,
            "params": self.params.to_dict(),
            "T_ee_obj": None if self.T_ee_obj is None else self.T_ee_obj.tolist(),
            "events": [e.to_dict(t_digits=None) for e in self.events],
            "event_counts": counts,
            "timing": {
                "ticks": tm.ticks,
                "updates": int(src.size),
                "step_mean_s": tm.step_s / tm.ticks if tm.ticks else float("nan"),
                "step_max_s": tm.step_max_s,
                "low_level_mean_s": tm.low_level_s / tm.ticks if tm.ticks else float("nan"),
                "source_total_s": float(src.sum()),
                "source_mean_s": float(src.mean()) if src.size else float("nan"),
                "source_p99_s": float(np.percentile(src, 99)) if src.size else float("nan"),
                "source_max_s": float(src.max()) if src.size else float("nan"),
                "controller_total_s": tm.step_s,
            },
            "nominal_trace": {
                "t": [round(x, 4) for x in self._trace_t],
                "twist_obj": [[round(v, 6) for v in row] for row in self._trace],
            },
        }
