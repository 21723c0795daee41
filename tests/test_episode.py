"""Human-robot episodes and their logs (proact.sim.episode, interface, trial_log)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from episodes import drive_to_the_end, fixed_grip_episode
from proact.data.trial import read_trial
from proact.robot.interface import RobotInterface, RobotObservation
from proact.sim.episode import Episode, run_episode
from proact.sim.interface import SimRobotInterface
from proact.sim.person_params import PersonParams
from proact.sim.trial_log import COLUMNS, read_trial_log, write_trial_log
from proact.workspace import Pose2D, builtin_workspace


@pytest.fixture(scope="module")
def evaluation():
    return builtin_workspace("evaluation")


def zero(obs):
    return np.zeros(9)


def scripted(obs):
    """A deterministic command that depends on the observation (so the loop is closed)."""
    u = np.zeros(9)
    u[6] = -0.05 * math.tanh(obs.wrench_ee[2] / 20.0)
    u[3] = 0.1 * math.sin(2 * math.pi * obs.t)
    return u


def test_reset_places_object_robot_and_person_as_documented(evaluation):
    ep = Episode(evaluation, PersonParams(), "robot_ahead", seed=0, max_time_s=1.0)
    obs = ep.reset()
    assert isinstance(obs, RobotObservation) and obs.t == 0.0
    start = evaluation.start
    obj = obs.mocap["object"]
    assert obj[:2] == pytest.approx(
        [start.x, start.y], abs=2e-3
    )  # at the start (mocap noise 0.2 mm)
    # carried at the robot's nominal cup height; robot ahead: it faces back along the travel
    # direction
    assert obj[2] + ep.obj.grip_offset("A")[2] == pytest.approx(
        ep.robot_model.ee_pose(ep.robot_model.q_arm_nominal, np.zeros(3))[2, 3], abs=5e-3
    )
    yaw = obs.base_pose_odom[2]
    assert math.cos(yaw - (start.yaw + math.pi)) == pytest.approx(1.0, abs=1e-4)
    T_ee = ep.robot_model.ee_pose(obs.q_arm, obs.base_pose_odom)
    front_face = np.array([start.x + 0.5 * ep.obj.size[0], start.y])
    assert T_ee[:2, 3] == pytest.approx(front_face, abs=3e-3)  # the cup on the front end face
    assert obs.q_arm == pytest.approx(ep.robot_model.q_arm_nominal, abs=5e-3)
    # the F/T sensor is zeroed with the object held: the reading is noise
    assert np.abs(obs.wrench_ee[:3]).max() < 2.0
    assert ep.person_end == "B" and ep.person_params.role == "leader"
    assert ep.start_shift_m == 0.0


def test_robot_behind_is_moved_forward_until_the_robot_clears_the_walls(evaluation):
    ep = Episode(evaluation, PersonParams(), "robot_behind", seed=0, max_time_s=1.0)
    obs = ep.reset()
    # 1.8 m from the west wall is not enough for the robot's 1.5 m behind its cup
    assert ep.start_shift_m > 0.0
    assert ep.person_end == "A"
    assert math.cos(obs.base_pose_odom[2] - evaluation.start.yaw) > 0.99
    base_x = obs.base_pose_odom[0]
    assert (
        base_x - 0.495 > 0.05
    )  # the footprint's rear edge clears the west wall by START_CLEARANCE


def run_log(ep, controller, seconds):
    obs = ep.reset()
    for _ in range(int(seconds * 500)):
        obs, done, _ = ep.step(controller(obs))
        if done:
            break
    return ep.log()


def test_a_seed_reproduces_an_episode_bit_for_bit(evaluation):
    kw = {"configuration": "robot_ahead", "max_time_s": 5.0, "log_every": 1}
    a = run_log(Episode(evaluation, PersonParams(), seed=11, **kw), scripted, 1.2)
    b = run_log(Episode(evaluation, PersonParams(), seed=11, **kw), scripted, 1.2)
    c = run_log(Episode(evaluation, PersonParams(), seed=12, **kw), scripted, 1.2)
    assert a.data.shape == b.data.shape == (601, len(COLUMNS))
    assert np.array_equal(a.data, b.data)  # bitwise
    assert a.meta == b.meta
    assert not np.array_equal(a.data, c.data)  # the seed matters (noise of the person and sensors)
    # the same Episode reset again with the same seed repeats itself too
    ep = Episode(evaluation, PersonParams(), seed=11, **kw)
    run_log(ep, scripted, 0.4)
    again = run_log(ep, scripted, 1.2)
    assert np.array_equal(again.data, a.data)


def test_log_round_trips_and_reads_as_a_trial(evaluation, tmp_path):
    ep = Episode(
        evaluation,
        PersonParams(person_id="p99"),
        "robot_ahead",
        seed=5,
        max_time_s=0.3,
        controller_name="zero",
        trial_id="ep_roundtrip",
    )
    log = run_episode(ep, zero)
    assert ep.termination == "timeout" and log.meta["termination"] == "timeout"
    assert len(log) == 0.3 * 100 + 1  # 100 Hz rows (log_every 5) and the t = 0 row
    path = tmp_path / "logs" / "ep.parquet"
    write_trial_log(path, log)
    back = read_trial_log(path)
    assert np.array_equal(back.data, log.data)
    assert back.meta == log.meta
    assert back.events == [{"t": 0.3, "kind": "timeout", "detail": "0.3 s"}]
    assert back.workspace().name == "evaluation"
    assert back.meta["person"]["person_id"] == "p99" and back.meta["controller"] == "zero"
    trial = read_trial(path)  # the trial contract: the object pose of the episode
    assert trial.trial_id == "ep_roundtrip" and trial.meta["persons"] == ["p99"]
    assert np.array_equal(trial.pose7, log.pose7)
    with pytest.raises(ValueError, match="not an episode log"):
        from proact.data.trial import Trial, write_trial

        other = tmp_path / "dyad.parquet"
        write_trial(
            other,
            Trial(
                "d1",
                trial.t,
                trial.pose7,
                {
                    **{
                        k: trial.meta[k]
                        for k in (
                            "pair",
                            "persons",
                            "layout",
                            "behaviour",
                            "object",
                            "seed",
                            "rate_hz",
                            "split",
                            "source",
                        )
                    }
                },
            ),
        )
        read_trial_log(other)
    with pytest.raises(FileNotFoundError):
        read_trial_log(tmp_path / "missing.parquet")


def test_termination_goal_yaw_and_timeout(rect_room):
    path = [[3.0, 2.0], [3.05, 2.0]]
    ws = rect_room(
        6, 4, Pose2D(3.0, 2.0, 0.0), Pose2D(3.05, 2.0, 0.0), name="box", reference_path=path
    )
    ep = Episode(ws, PersonParams(), "robot_ahead", seed=0, max_time_s=0.2)
    run_episode(ep, zero)
    assert ep.termination == "goal" and ep.t == pytest.approx(0.002)
    # the same place with the goal heading reversed is not the goal pose: it runs to the timeout
    ws2 = rect_room(
        6, 4, Pose2D(3.0, 2.0, 0.0), Pose2D(3.05, 2.0, math.pi), name="box", reference_path=path
    )
    ep2 = Episode(ws2, PersonParams(), "robot_ahead", seed=0, max_time_s=0.2)
    run_episode(ep2, zero)
    assert ep2.termination == "timeout" and ep2.t == pytest.approx(0.2)
    assert [e.kind for e in ep2.events] == ["timeout"]
    with pytest.raises(RuntimeError, match="over"):
        ep2.step(np.zeros(9))


def test_robot_commanded_into_a_wall_is_stopped_by_collision_reporting(evaluation):
    ep = fixed_grip_episode(evaluation, PersonParams(), "robot_ahead", seed=0, max_time_s=5.0)
    u = np.zeros(9)
    u[6] = -0.6  # backwards: the robot faces -x, so towards the east wall at x = 4.5
    obs = drive_to_the_end(ep, u)
    assert ep.termination == "collision"
    assert any(e.kind == "collision" and e.detail.startswith("robot-wall") for e in ep.events)
    # stopped at the wall: the footprint's rear edge is at the wall's face, which is the segment
    # x = 4.5 m itself (the wall box stands behind it), not through it
    rear = obs.mocap["robot_base"][0] + 0.495
    assert 4.48 < rear < 4.51
    assert 1.0 < ep.t < 3.0


def test_object_and_person_wall_collisions_are_detected(evaluation):
    ep = fixed_grip_episode(
        evaluation,
        PersonParams(),
        "robot_ahead",
        seed=0,
        max_time_s=2.0,
        terminate_on_collision=False,
    )
    u = np.zeros(9)
    u[8] = 0.5  # turning on the spot swings the object and the person towards the wall at y = 0
    done = False
    while not done and not any(e.detail.startswith("object-wall") for e in ep.events):
        _, done, _info = ep.step(u)
    assert not done  # collisions are logged, the episode goes on
    kinds = [(e.kind, e.detail) for e in ep.events]
    details = [d for k, d in kinds if k == "collision"]
    assert any(d.startswith("person-wall") for d in details) and any(
        d.startswith("object-wall") for d in details
    )
    t_person = next(e.t for e in ep.events if e.detail.startswith("person-wall"))
    t_object = next(e.t for e in ep.events if e.detail.startswith("object-wall"))
    assert t_person < t_object  # the person's body reaches the wall before the object's corner
    assert not any(d.startswith("robot-wall") for d in details)
    # the same run ending at the first collision
    ep2 = fixed_grip_episode(evaluation, PersonParams(), "robot_ahead", seed=0, max_time_s=2.0)
    drive_to_the_end(ep2, u)
    assert ep2.termination == "collision" and ep2.t == pytest.approx(t_person)


def test_sim_robot_interface_is_what_a_controller_needs(evaluation):
    ep = Episode(evaluation, PersonParams(), "robot_ahead", seed=1, max_time_s=0.1)
    ep.reset()
    robot = SimRobotInterface(ep)
    assert isinstance(robot, RobotInterface)
    n = 0
    t_mocap = set()
    while not robot.done:
        obs = robot.read()
        robot.send(np.zeros(9))
        n += 1
        t_mocap.add(obs.mocap["t_mocap"])
        assert (
            obs.q_arm.shape == (6,) and obs.wrench_ee.shape == (6,) and obs.base_twist.shape == (3,)
        )
        assert obs.mocap["object"].shape == (7,) and obs.mocap["robot_base"].shape == (7,)
    assert n == 50 and robot.info["termination"] == "timeout"
    assert 11 <= len(t_mocap) <= 14  # 120 Hz over 0.1 s
    with pytest.raises(ValueError, match="shape"):
        ep.reset()
        ep.step(np.zeros(6))


def test_bad_settings_raise(evaluation):
    with pytest.raises(ValueError, match="configuration"):
        Episode(evaluation, PersonParams(), "robot_beside")
    with pytest.raises(ValueError, match="max_time_s"):
        Episode(evaluation, PersonParams(), max_time_s=0)
    with pytest.raises(ValueError, match="unknown object preset"):
        Episode(evaluation, PersonParams(), object_preset="piano")
    with pytest.raises(RuntimeError, match="reset"):
        Episode(evaluation, PersonParams()).step(np.zeros(9))


def test_logged_twists_match_the_kinematics_and_the_poses(evaluation):
    from proact.geometry.lie import body_twists_from_poses, pose7_to_matrix

    ep = Episode(evaluation, PersonParams(), "robot_behind", seed=3, max_time_s=1.0, log_every=1)
    ep.reset()
    u = np.array(
        [0.2, -0.1, 0.15, 0.0, 0.1, 0.05, 0.0, 0.0, 0.0]
    )  # arm only: the base stays away from walls
    while not ep.done:
        _obs, _done, _ = ep.step(u)
    log = ep.log()
    # ee body twist = J(q) u_measured (Pinocchio's Jacobian against MuJoCo's velocities)
    qd = ep.sim_robot.joint_velocities()
    u_meas = np.r_[qd[:6], ep.sim_robot.base_twist_body()]
    q = ep.sim_robot.joint_positions()
    _, J = ep.robot_model.kinematics(q[:6], q[6:])
    assert log.group("twist_ee_body")[-1] == pytest.approx(J @ u_meas, abs=1e-6)
    T_ee = ep.robot_model.ee_pose(q[:6], q[6:])
    assert log.group("ee_pose7")[-1, :3] == pytest.approx(T_ee[:3, 3], abs=1e-6)
    # object body twist = log6(T_k^-1 T_k+1)/dt of the logged poses, up to what the velocity
    # changes within the tick (the two 1 ms physics steps are not logged)
    T = pose7_to_matrix(log.pose7)
    fd = body_twists_from_poses(T, 0.002)
    tw = log.group("twist_obj_body")
    change = np.abs(tw[1:] - tw[:-1])
    err = np.abs(fd - 0.5 * (tw[:-1] + tw[1:]))
    assert np.all(err <= change + 5e-4)
    assert np.median(err) < 2e-4
    assert np.abs(log.group("twist_obj_body")).max() > 0.01  # the object moved with the arm
    assert log.group("u")[-1] == pytest.approx(u)
