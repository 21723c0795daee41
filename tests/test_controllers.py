"""The study's controllers: the shared stack over the robot interface, 20 Hz source, fallbacks."""

from __future__ import annotations

import numpy as np
import pytest

from proact.control.factory import CONTROLLERS, controller_slug, make_controller, make_source
from proact.control.low_level import LowLevelController
from proact.control.transport import ControllerParams, TransportController
from proact.geometry.lie import adjoint, inverse, matrix_to_pose7, pose7_to_matrix
from proact.planning.sources import Learned, SourceInput, TwistSource
from proact.robot.interface import RobotObservation
from proact.robot.model import RobotModel
from proact.sim.episode import Episode
from proact.sim.interface import SimRobotInterface
from proact.sim.person_params import PersonParams
from proact.workspace import builtin_workspace
from tiny_model import tiny_checkpoint

DT = 0.002
ROBOT = RobotModel()
WS = builtin_workspace("evaluation")


class Scripted(TwistSource):
    """A fake source: `fn(t, obs)` gives the first twist (None: raise, as a source that stops)."""

    name = "scripted"

    def __init__(self, fn, horizon: int = 4) -> None:
        self.fn = fn
        self.horizon = horizon
        self.calls: list[float] = []

    def predict(self, obs: SourceInput) -> np.ndarray:
        self.calls.append(obs.t)
        first = self.fn(obs.t, obs)
        if first is None:
            raise RuntimeError("no prediction")
        return np.repeat(np.asarray(first, dtype=float)[None], self.horizon, axis=0)


def standing_observations(n_ticks: int, freeze_mocap_after: float = np.inf):
    """Observations of a robot at rest holding the object 0.4 m ahead of its EE (120 Hz mocap
    sample-and-hold, frozen after `freeze_mocap_after` s)."""
    base = np.array([1.0, 1.0, 0.3])
    q = ROBOT.q_arm_nominal.copy()
    T_world_ee = ROBOT.ee_pose(q, base)
    T_ee_obj = np.eye(4)
    T_ee_obj[2, 3] = 0.4
    obj7 = matrix_to_pose7(T_world_ee @ T_ee_obj)
    base7 = np.array([base[0], base[1], 0.0, 0.0, 0.0, np.sin(base[2] / 2), np.cos(base[2] / 2)])
    for k in range(n_ticks):
        t = k * DT
        t_cap = min(np.floor(t * 120.0 + 1e-9) / 120.0, freeze_mocap_after)
        yield (
            RobotObservation(
                t=t,
                q_arm=q,
                qdot_arm=np.zeros(6),
                base_pose_odom=base.copy(),
                base_twist=np.zeros(3),
                wrench_ee=np.zeros(6),
                mocap={"object": obj7, "robot_base": base7, "t_mocap": float(t_cap)},
            ),
            T_ee_obj,
        )


def run_standing(source: TwistSource, n_ticks: int, **kwargs):
    ctrl = TransportController(
        "test", source, LowLevelController(robot=ROBOT), WS.reference_path, WS.goal
    )
    nominal, times = [], []
    T_ee_obj = None
    for k, (obs, T_k) in enumerate(standing_observations(n_ticks, **kwargs)):
        T_ee_obj = T_k
        if k == 0:
            ctrl.reset(obs)
        u = ctrl.step(obs)
        assert u.shape == (9,) and np.all(np.isfinite(u))
        nominal.append(ctrl.twist_ee_nominal)
        times.append(obs.t)
    return ctrl, np.array(times), np.array(nominal), T_ee_obj


def test_names_and_factory_errors(tmp_path) -> None:
    assert CONTROLLERS == ("Compliance-only", "MPC", "PROACT")
    assert [controller_slug(c) for c in CONTROLLERS] == ["compliance", "mpc", "proact"]
    with pytest.raises(ValueError, match="controller"):
        make_source("Impedance")
    with pytest.raises(ValueError, match="checkpoint"):
        make_source("PROACT")
    with pytest.raises(FileNotFoundError, match=r"config\.json"):
        make_source("PROACT", tmp_path)
    with pytest.raises(ValueError, match="whole number"):
        ControllerParams(source_rate_hz=30.0)
    assert make_controller("MPC", WS).history == 1


def test_grasp_estimate_and_nominal_carried_through_the_grasp() -> None:
    twist_obj = np.array([0.3, -0.1, 0.2, 0.5, -0.4, 0.25])  # v_z, ω_x, ω_y must be held at zero
    src = Scripted(lambda t, obs: twist_obj)
    ctrl, _t, nominal, T_ee_obj = run_standing(src, 60)
    np.testing.assert_allclose(ctrl.T_ee_obj, T_ee_obj, atol=1e-9)
    held = twist_obj.copy()
    held[[2, 3, 4]] = 0.0
    np.testing.assert_allclose(nominal[0], adjoint(T_ee_obj) @ held, atol=1e-12)
    # back in the object frame: v_z = ω_x = ω_y = 0 (roll, pitch, height constant)
    back = np.linalg.solve(adjoint(T_ee_obj), nominal[0])
    np.testing.assert_allclose(back[[2, 3, 4]], 0.0, atol=1e-12)
    # the source runs at 20 Hz: ticks 0, 25, 50
    assert src.calls == pytest.approx([0.0, 0.05, 0.10])
    assert ctrl.events == []


def test_stale_prediction_decays_to_zero_and_is_logged() -> None:
    twist_obj = np.array([0.4, 0.0, 0.0, 0.0, 0.0, 0.2])
    src = Scripted(lambda t, obs: twist_obj if t < 0.3 else None)  # stops producing after 0.3 s
    ctrl, t, nominal, T_ee_obj = run_standing(src, 400)
    full = adjoint(T_ee_obj) @ twist_obj
    last_pred = 0.25  # the last prediction is made from the pose at t = 0.25 s
    fresh = t <= last_pred + 0.150
    np.testing.assert_allclose(
        nominal[fresh], np.broadcast_to(full, nominal[fresh].shape), atol=1e-12
    )
    ramp = (t > last_pred + 0.150) & (t < last_pred + 0.150 + 0.2)
    scale = nominal[ramp] @ full / (full @ full)
    assert np.all(np.diff(scale) < 0) and 0 < scale[-1] < 0.05  # linear ramp down
    np.testing.assert_allclose(nominal[t >= last_pred + 0.35 + 1e-9], 0.0, atol=1e-12)
    kinds = [e.kind for e in ctrl.events]
    assert "source_error" in kinds
    stale = [e for e in ctrl.events if e.kind == "stale_prediction"]
    assert len(stale) == 1 and stale[0].t == pytest.approx(last_pred + 0.152, abs=1e-9)


def test_frozen_mocap_makes_the_prediction_stale() -> None:
    twist_obj = np.array([0.4, 0.0, 0.0, 0.0, 0.0, 0.0])
    ctrl, _t, nominal, _ = run_standing(
        Scripted(lambda t, obs: twist_obj), 300, freeze_mocap_after=0.2
    )
    assert np.linalg.norm(nominal[-1]) == 0.0 and np.linalg.norm(nominal[100]) > 0.3
    assert [e.kind for e in ctrl.events] == ["stale_prediction"]


def test_non_finite_prediction_is_compliance_only_for_that_cycle() -> None:
    twist_obj = np.array([0.3, 0.0, 0.0, 0.0, 0.0, 0.1])
    bad = np.full(6, np.nan)
    src = Scripted(lambda t, obs: bad if abs(t - 0.1) < 1e-9 else twist_obj)
    ctrl, t, nominal, T_ee_obj = run_standing(src, 100)
    full = adjoint(T_ee_obj) @ twist_obj
    cycle = (t >= 0.1 - 1e-9) & (t < 0.15 - 1e-9)  # ticks 50..74
    assert cycle.sum() == 25
    np.testing.assert_allclose(nominal[cycle], 0.0, atol=0)
    np.testing.assert_allclose(
        nominal[~cycle], np.broadcast_to(full, nominal[~cycle].shape), atol=1e-12
    )
    events = [(e.t, e.kind) for e in ctrl.events]
    assert events == [(pytest.approx(0.1), "non_finite_prediction")]


def test_compliance_only_robot_follows_the_person_pushing_along_the_route() -> None:
    """Closed loop through the robot interface: the person behind pushes the object along the
    route (start heading +x); the compliant robot ahead of it moves along too."""
    ep = Episode(
        WS,
        PersonParams(),
        "robot_ahead",
        "container",
        seed=3,
        max_time_s=3.0,
        controller_name="Compliance-only",
    )
    ctrl = make_controller("Compliance-only", WS, robot=ROBOT)
    ep.reset()
    robot = SimRobotInterface(ep)
    obs0 = robot.read()
    ctrl.reset(obs0)
    true_T_world_ee = ROBOT.ee_pose(obs0.q_arm, ep.sim_robot.joint_positions()[6:9])
    true_T_world_obj = pose7_to_matrix(ep.log().pose7[0])
    np.testing.assert_allclose(
        ctrl.T_ee_obj, inverse(true_T_world_ee) @ true_T_world_obj, atol=2e-3
    )
    base_err = []
    while not robot.done:
        robot.send(ctrl.step(robot.read()))
        base_err.append(np.abs(ctrl.base_pose_estimate - ep.sim_robot.joint_positions()[6:9]).max())
    log = ep.log()
    assert log.meta["termination"] == "timeout" and log.meta["controller"] == "Compliance-only"
    heading = np.array([np.cos(WS.start.yaw), np.sin(WS.start.yaw)])
    base_xy = np.column_stack([log.column("base_x"), log.column("base_y")])
    moved = (base_xy[-1] - base_xy[0]) @ heading
    obj_moved = (log.pose7[-1, :2] - log.pose7[0, :2]) @ heading
    assert moved > 0.25, f"the robot moved only {moved:.3f} m along the route"
    ee_xy = np.column_stack([log.column("ee_x"), log.column("ee_y")])
    ee_moved = (ee_xy[-1] - ee_xy[0]) @ heading
    assert abs(ee_moved - obj_moved) < 0.01  # the cup went with the object (the grasp held)
    assert obj_moved - moved < 0.25  # the arm reached out some of the way, the base did the rest
    assert max(base_err[1:]) < 0.01  # mocap + odometry base pose within 1 cm of the truth
    assert all(e.kind != "safety_stop" for e in ctrl.events)


def test_learned_source_runs_in_the_loop_on_its_real_inputs(tmp_path) -> None:
    """PROACT with a (tiny) checkpoint in closed loop: the model sees the mocap history at 20 Hz
    (T + 1 poses, padded with the initial pose at the start) and the layout's reference path."""
    seen: list[SourceInput] = []

    class Recording(Learned):
        def predict(self, obs: SourceInput) -> np.ndarray:
            seen.append(obs)
            return super().predict(obs)

    inner = Learned.from_checkpoint(tiny_checkpoint(tmp_path / "m"), backend="torch")
    src = Recording(inner.predictor)
    ep = Episode(
        WS,
        PersonParams(),
        "robot_behind",
        "container",
        seed=1,
        max_time_s=1.0,
        controller_name="PROACT",
    )
    ctrl = make_controller("PROACT", WS, source=src, robot=ROBOT)
    ep.reset()
    robot = SimRobotInterface(ep)
    ctrl.reset(robot.read())
    captures: dict[float, np.ndarray] = {}
    k = 0
    while not robot.done:
        obs = robot.read()
        if k % 25 == 0:
            captures[round(obs.t, 6)] = np.array(obs.mocap["object"])
        robot.send(ctrl.step(obs))
        k += 1
    assert len(seen) == 20 == ctrl.n_updates  # 1 s at 20 Hz
    first, last = seen[0], seen[-1]
    assert first.T_world_obj_hist.shape == (13, 4, 4)
    np.testing.assert_allclose(
        first.T_world_obj_hist, np.broadcast_to(first.T_world_obj, (13, 4, 4))
    )
    np.testing.assert_array_equal(last.reference_path, WS.reference_path)
    # the newest pose of every input is the mocap capture at that 20 Hz instant, 50 ms apart
    for inp in seen:
        np.testing.assert_allclose(
            matrix_to_pose7(inp.T_world_obj)[:3], captures[round(inp.t, 6)][:3], atol=1e-12
        )
    np.testing.assert_allclose(np.diff([inp.t for inp in seen]), 0.05, atol=1e-9)
    summary = ctrl.summary()
    assert summary["timing"]["updates"] == 20 and summary["timing"]["source_mean_s"] > 0
    assert len(summary["nominal_trace"]["t"]) == 20


def test_a_person_steering_from_behind_takes_a_compliant_robot_round_the_first_corner() -> None:
    """robot_ahead, Compliance-only: the person at the rear steers the robot's end into the first
    (left) turn of the evaluation layout before the base reaches the east wall."""
    ep = Episode(
        WS,
        PersonParams(),
        "robot_ahead",
        "container",
        seed=3,
        max_time_s=12.0,
        controller_name="Compliance-only",
    )
    ctrl = make_controller("Compliance-only", WS, robot=ROBOT)
    from proact.study.trial import drive_episode

    drive_episode(ep, ctrl)
    log = ep.log()
    assert log.meta["termination"] == "timeout", log.meta.get("events")
    yaw = 2.0 * np.arctan2(log.pose7[:, 5], log.pose7[:, 6])
    assert np.degrees(yaw[-1]) > 45.0  # the object has turned north
    assert log.column("base_y")[-1] > 1.5  # the base went up the east passage
