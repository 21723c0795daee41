"""The simulated robot: drives (lag, acceleration limits), suction grasp, F/T sensor, mocap
(proact.sim.robot_sim, grasp, ft_sensor, mocap)."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from proact.robot.model import RobotModel
from proact.sim.episode import Episode
from proact.sim.fixed_grip import FixedGripWrench
from proact.sim.ft_sensor import FTSensor, FTSensorParams
from proact.sim.grasp import GraspParams, grasp_utilisation
from proact.sim.mocap import Mocap, MocapParams
from proact.sim.objects import object_preset
from proact.sim.person_params import PersonParams
from proact.sim.robot_sim import SimRobot
from proact.sim.robot_spec import DriveParams, add_robot
from proact.sim.scene import build_walls_spec, circle_wall_clearance
from proact.sim.wall_proximity import WallProximity
from proact.workspace import builtin_workspace

DT = 0.002


@pytest.fixture(scope="module")
def evaluation():
    return builtin_workspace("evaluation")


def free_robot():
    """The robot alone on an empty floor (the object lies far away)."""
    spec = build_walls_spec(
        np.zeros((0, 2, 2)), object_preset("container"), start_xy_yaw=(-20.0, 0.0, 0.0)
    )
    drive = DriveParams()
    add_robot(spec, drive)
    model = spec.compile()
    data = mujoco.MjData(model)
    rm = RobotModel()
    robot = SimRobot(model, data, rm.qdot_arm_max, drive, DT)
    robot.place(rm.q_arm_nominal, (0.0, 0.0, 0.3))
    mujoco.mj_forward(model, data)
    return model, data, robot, drive


def tick(model, data, robot):
    robot.advance_reference()
    for j in range(2):
        mujoco.mj_step1(model, data)
        robot.write_servo(j * 0.001)
        mujoco.mj_step2(model, data)


def expected_reference(u, drive, n):
    """The documented drive model, written out independently: per component
    r += clip((u - r)(1 - exp(-dt/tau)), +-a dt); the base's planar step limited by norm."""
    tau = np.asarray(drive.time_constant)
    a = np.asarray(drive.accel_limit)
    r = np.zeros(9)
    out = []
    for _ in range(n):
        dv = np.clip((u - r) * (1 - np.exp(-DT / tau)), -a * DT, a * DT)
        norm = math.hypot(dv[6], dv[7])
        if norm > a[6] * DT:
            dv[6:8] *= a[6] * DT / norm
        r = r + dv
        out.append(r.copy())
    return np.array(out)


def test_velocity_commands_follow_the_documented_lag_and_acceleration_limits():
    model, data, robot, drive = free_robot()
    u = np.array([0.0, 0.0, 0.0, 1.0, -0.8, 0.0, 0.5, 0.3, 0.4])
    n = 400  # 0.8 s
    expected = expected_reference(u, drive, n)
    measured = []
    for _ in range(n):
        assert not robot.set_command(u)
        tick(model, data, robot)
        qd = robot.joint_velocities()
        measured.append(np.r_[qd[:6], robot.base_twist_body()])
    measured = np.array(measured)
    # the joints move as the reference does (stiff servo): a transient of a few hundredths of a
    # rad/s while the reference acceleration jumps (the first 50 ms), then within 0.01
    err = np.abs(measured - expected)
    assert err[:, :6].max() < 0.04, err[:, :6].max(axis=0)  # rad/s
    assert err[25:, :6].max() < 0.01, err[25:, :6].max(axis=0)
    assert err[100:, :6].max() < 0.003
    assert err[:, 6:8].max() < 0.01, err[:, 6:8].max(axis=0)  # m/s
    assert err[:, 8].max() < 0.01
    # the documented numbers: the wrist reaches 95 % of 1 rad/s only after the acceleration-limited
    # ramp (>= 1/25 s), the base needs >= 0.5 / 1.0 s for 0.5 m/s
    k95 = int(np.argmax(measured[:, 3] >= 0.95))
    assert 0.04 <= k95 * DT <= 0.15
    kb = int(np.argmax(measured[:, 6] >= 0.95 * 0.5))
    assert 0.4 <= kb * DT <= 0.7
    # acceleration never beyond the limits (10 % allowance for the servo)
    acc = np.diff(measured, axis=0) / DT
    limits = np.asarray(drive.accel_limit)
    assert np.all(np.abs(acc[5:, :6]) <= 1.1 * limits[:6])
    assert np.all(np.hypot(acc[5:, 6], acc[5:, 7]) <= 1.1 * limits[6])
    # and the steady state is the command
    assert measured[-1] == pytest.approx(u, abs=0.01)


def test_commands_are_clipped_to_the_speed_limits_and_bad_commands_rejected():
    _model, _data, robot, _ = free_robot()
    too_fast = np.zeros(9)
    too_fast[0], too_fast[6], too_fast[8] = 5.0, -2.0, 3.0
    assert robot.set_command(too_fast)
    cmd = robot.command
    assert cmd[0] == pytest.approx(RobotModel().qdot_arm_max[0])
    assert cmd[6] == pytest.approx(-0.8) and cmd[8] == pytest.approx(1.5)
    with pytest.raises(ValueError, match="shape"):
        robot.set_command(np.zeros(8))
    with pytest.raises(ValueError, match="non-finite"):
        robot.set_command([0.0] * 8 + [float("nan")])
    with pytest.raises(ValueError, match="non-finite"):
        robot.set_command([0.0] * 8 + [float("inf")])


def test_servo_holds_against_a_load_and_keeps_a_bounded_following_error():
    model, data, robot, drive = free_robot()
    ee = robot.ee_body
    q0 = robot.joint_positions().copy()
    data.xfrc_applied[ee, :3] = (
        0.0,
        0.0,
        -100.0,
    )  # 10 kg hanging from the cup (UR10e payload: 12.5 kg)
    robot.set_command(np.zeros(9))
    for _ in range(300):
        tick(model, data, robot)
    sag = np.abs(robot.joint_positions() - q0)
    assert sag[:6].max() < 0.01  # rad: the arm holds the load (wrist 1 is the softest joint)
    assert 1e-4 < sag[3]  # but it is a servo, not a rigid joint
    # a robot blocked by a load keeps its reference within the leash of the joints
    data.xfrc_applied[robot.base_body, :3] = (1100.0, 0.0, 0.0)  # beyond the base's 1000 N
    robot.set_command(np.r_[np.zeros(6), 0.5, 0.0, 0.0])  # base x = world x (yaw 0.3)
    for _ in range(500):
        tick(model, data, robot)
    gap = np.abs(robot.reference_position - robot.joint_positions())
    assert drive.tracking_leash[1] * 0.5 < gap[6] <= drive.tracking_leash[1] + 0.005


def test_wall_proximity_matches_the_scene_helper():
    rng = np.random.default_rng(0)
    walls = rng.uniform(-2, 2, size=(7, 2, 2))
    points = rng.uniform(-3, 3, size=(50, 2))
    prox = WallProximity(walls)
    ref = circle_wall_clearance(points, walls, 0.0)
    assert prox.distances(points) == pytest.approx(ref, abs=1e-12)
    assert [prox.distance(*p) for p in points] == pytest.approx(ref.tolist(), abs=1e-12)
    assert np.isinf(WallProximity(np.zeros((0, 2, 2))).distances(points)).all()


# --------------------------------------------------------------------------- grasp


def test_grasp_utilisation_is_one_at_each_documented_limit():
    p = GraspParams()
    a, fv, mu = p.cup_half_spacing, p.vacuum_force, p.friction
    assert grasp_utilisation((0, 0, -fv, 0, 0, 0), p) == pytest.approx(1.0)  # pull-off
    assert grasp_utilisation((0, 0, 0, fv * a, 0, 0), p) == pytest.approx(1.0)  # peel (bending)
    assert grasp_utilisation((mu * fv, 0, 0, 0, 0, 0), p) == pytest.approx(1.0)  # slip
    assert grasp_utilisation((0, 0, 0, 0, 0, mu * fv * math.sqrt(2) * a), p) == pytest.approx(
        1.0
    )  # twist
    # pressing the cup on raises the friction capacity; pulling lowers it
    assert grasp_utilisation((0.9 * mu * fv, 0, 50.0, 0, 0, 0), p) < 0.9
    assert grasp_utilisation((0.9 * mu * fv, 0, -50.0, 0, 0, 0), p) > 1.0
    with pytest.raises(ValueError, match="vacuum_force"):
        GraspParams(vacuum_force=0.0)


def held_episode(evaluation, seed=3, settle=500, **kw):
    """An episode whose person is replaced by a known grip wrench (weight share only), the robot
    commanded zero, settled for `settle` ticks (the stand-in has no damping of its own: the
    object's swing on the cup dies out in ~3 s)."""
    ep = Episode(evaluation, PersonParams(), "robot_ahead", seed=seed, max_time_s=10.0, **kw)
    ep.reset()
    agent = FixedGripWrench(ep.obj, ep.person_end)
    ep.set_person_agent(agent)
    run(ep, settle)
    return ep, agent


def run(ep, n, u=None, extra=None, agent=None):
    u = np.zeros(9) if u is None else u
    out = []
    for k in range(n):
        if extra is not None:
            agent.set_extra(extra(k))
        obs, done, info = ep.step(u)
        out.append((obs, info))
        if done:
            break
    return out


def ee_geometry(ep):
    mujoco.mj_kinematics(ep.model, ep.data)
    d = ep.data
    p_ee = d.xpos[ep.sim_robot.ee_body].copy()
    R_ee = d.xmat[ep.sim_robot.ee_body].reshape(3, 3).copy()
    st = ep.scene.object_state()
    R = np.array(st[3:12]).reshape(3, 3)
    grip = np.array(st[:3]) + R @ np.array(ep.obj.grip_offset(ep.person_end))
    return p_ee, R_ee, grip


def static_cup_wrench(ep, agent):
    """The wrench the object exerts on the cup in static equilibrium, from the current geometry:
    ``(F_p + m g, (p_grip - p_ee) x F_p + tau_p + (p_com - p_ee) x m g)`` in ee coordinates,
    with ``(F_p, tau_p)`` the grip wrench."""
    p_ee, R_ee, grip = ee_geometry(ep)
    com = np.array(ep.scene.object_state()[:3])
    w = np.asarray(agent.wrench)
    mg = np.array([0.0, 0.0, -ep.obj.mass * 9.81])
    return np.r_[
        R_ee.T @ (w[:3] + mg),
        R_ee.T @ (np.cross(grip - p_ee, w[:3]) + w[3:] + np.cross(com - p_ee, mg)),
    ]


def test_known_wrench_at_the_person_grip_reads_at_the_ft_sensor(evaluation):
    ep, agent = held_episode(evaluation, settle=1500)
    ep.ft.zero()  # as before a trial: the object held, the sensor zeroed
    held = static_cup_wrench(ep, agent)
    dF, dT = np.array([15.0, -8.0, 5.0]), np.array([0.0, 0.0, 1.0])
    run(ep, 1500, extra=lambda k: np.r_[dF, dT] * min(1.0, (k + 1) / 500), agent=agent)
    readings, static = [], []
    for _ in range(
        20
    ):  # average over the last 0.4 s: the sensor noise and what is left of the swing
        out = run(ep, 10)
        readings += [o.wrench_ee for o, _ in out]
        static.append(static_cup_wrench(ep, agent))
    measured = np.mean(readings, axis=0)
    # the zeroed reading is the change of the static cup wrench (the geometry moves a little with
    # the compliant cup and servos, so both are computed from the state)
    expected = np.mean(static, axis=0) - held
    assert measured[:3] == pytest.approx(expected[:3], abs=0.5)  # N: noise 0.4, drift 0.05/sqrt(s)
    assert measured[3:] == pytest.approx(expected[3:], abs=0.06)  # N m
    assert (
        np.linalg.norm(expected[:3]) > 15 and np.linalg.norm(expected[3:]) > 5
    )  # not trivially small
    # to first order it is the extra wrench moved to the cup; in the world the force reading
    # points the way the person pushes (the sign the admittance layer needs)
    p_ee, R_ee, grip = ee_geometry(ep)
    assert measured[3:] == pytest.approx(R_ee.T @ (np.cross(grip - p_ee, dF) + dT), abs=0.3)
    assert R_ee @ measured[:3] == pytest.approx(dF, abs=0.5)


def test_ft_sensor_noise_bias_and_zeroing():
    params = FTSensorParams()
    sensor = FTSensor(params, np.random.default_rng(1), DT)
    true = np.array([10.0, -3.0, 2.0, 0.5, 0.0, -0.2])
    raw = np.array([sensor.read(true) for _ in range(500)])
    # before zeroing the reading carries the initial bias, within the accuracy
    assert np.all(
        np.abs(raw.mean(axis=0) - true)
        <= np.r_[[params.bias_force] * 3, [params.bias_torque] * 3] + 0.1
    )
    assert raw[:, :3].std(axis=0) == pytest.approx([params.noise_force] * 3, rel=0.2)
    sensor.zero()
    after = np.array([sensor.read(true) for _ in range(500)])
    assert np.abs(after.mean(axis=0)[:3]).max() < 0.3  # zeroed: the held load reads ~0
    with pytest.raises(ValueError, match="no reading"):
        FTSensor(params, np.random.default_rng(1), DT).zero()


def ramp_pull(ep, agent, fraction, n):
    """Pull the person's end away from the robot along the cup axis, ramped over 1 s, to
    `fraction` of the vacuum force."""
    _, R_ee, _ = ee_geometry(ep)
    axis = R_ee[:, 2]  # cup z: out of the cup into the object; pulling away = along +z
    fv = ep.grasp_params.vacuum_force
    return run(
        ep,
        n,
        extra=lambda k: np.r_[axis * fv * fraction * min(1.0, (k + 1) / 500), 0, 0, 0],
        agent=agent,
    )


def test_grasp_holds_below_its_limit(evaluation):
    ep, agent = held_episode(evaluation, seed=4)
    out = ramp_pull(ep, agent, 0.75, 900)
    assert not ep.done and ep.grasp.attached
    loads = [info["grasp_load"] for _, info in out]
    assert 0.6 < max(loads) < 1.0


def test_grasp_breaks_above_its_limit_and_then_transmits_nothing(evaluation):
    ep, agent = held_episode(evaluation, seed=4, log_every=1)
    out = ramp_pull(ep, agent, 1.3, 900)
    assert ep.done and ep.termination == "grasp_loss"
    kinds = [e.kind for e in ep.events]
    assert kinds == ["grasp_loss"]
    # under tension the friction holding the weight share goes first (slip), before pull-off
    assert ep.events[0].detail.startswith(("slip", "pull-off"))
    loads = np.array([info["grasp_load"] for _, info in out])
    # it let go once the load had stayed above 1 for the break time (10 ms = 5 ticks), not before
    over = loads > 1.0
    assert over[-1] or over[-2]
    first = int(np.argmax(over))
    assert over[first:].all()
    held_for = (len(loads) - first) * DT
    assert ep.grasp_params.break_time - DT <= held_for <= ep.grasp_params.break_time + 2 * DT
    assert loads[:first].max() <= 1.0
    log = ep.log()
    assert log.column("grasp_attached")[-1] == 0.0 and log.column("grasp_attached")[-20] == 1.0
    # from the break on nothing is transmitted: no wrench on the cup, the object feels only the grip
    assert not ep.grasp.attached and ep.grasp.wrench_ee == (0.0,) * 6
    assert np.all(ep.data.xfrc_applied[ep.sim_robot.ee_body] == 0.0)
    with pytest.raises(RuntimeError, match="over"):
        ep.step(np.zeros(9))


# --------------------------------------------------------------------------- mocap


def test_mocap_samples_at_120_hz_with_hold_noise_and_latency():
    params = MocapParams(latency_s=0.01)
    mocap = Mocap(params, np.random.default_rng(0), ("object",))
    pose = np.array([1.0, 2.0, 0.8, 0.0, 0.0, math.sin(0.3), math.cos(0.3)])
    mocap.reset(0.0, lambda: {"object": pose})
    times, samples = [], []
    for k in range(1, 1001):  # 2 s at 500 Hz
        t = k * DT
        mocap.update(t, lambda: {"object": pose})
        s = mocap.latest()
        assert (
            s.t <= t - params.latency_s + 1e-9 or s.t == 0.0
        )  # never newer than the latency allows
        times.append(s.t)
        samples.append(s.poses["object"])
    distinct = sorted(set(times))
    assert len(distinct) == pytest.approx(2.0 * 120, abs=3)  # sample and hold at 120 Hz
    gaps = np.diff(distinct)
    assert gaps.max() <= 1 / 120 + DT + 1e-9 and gaps.min() >= 1 / 120 - DT - 1e-9
    first = dict(zip(times, samples, strict=True))
    err = np.array([first[t][:3] - pose[:3] for t in distinct])
    assert err.std(axis=0) == pytest.approx([params.position_std] * 3, rel=0.25)
    q = np.array([first[t][3:] for t in distinct])
    assert np.allclose(np.linalg.norm(q, axis=1), 1.0)
    angle = 2 * np.arccos(np.clip(np.abs(q @ pose[3:]), 0, 1))
    assert np.degrees(angle).mean() == pytest.approx(
        params.rotation_std_deg * math.sqrt(8 / math.pi), rel=0.25
    )
