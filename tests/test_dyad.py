"""Dyad trials in MuJoCo: the scene, human-like plausibility, mocap noise, determinism,
collisions."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from proact.sim.cohort import default_cohort
from proact.sim.dyad import MOCAP_POS_STD, MOCAP_ROT_STD_DEG, simulate_dyad
from proact.sim.objects import object_preset
from proact.sim.person_params import PersonParams
from proact.sim.scene import (
    GRIP_SITE,
    PHYSICS_TIMESTEP,
    Scene,
    build_scene_spec,
    circle_wall_clearance,
)
from proact.workspace import Pose2D, Workspace, builtin_workspace


@pytest.fixture(scope="module")
def evaluation() -> Workspace:
    return builtin_workspace("evaluation")


@pytest.fixture(scope="module")
def eval_trials(evaluation: Workspace) -> list:
    """Three default-cohort pairs carry the container through the evaluation layout."""
    cohort = default_cohort()
    rng = np.random.default_rng(11)
    out = []
    for k, pair in enumerate(cohort.draw_pairs(3, rng)):
        out.append(
            simulate_dyad(
                evaluation,
                "container",
                pair.leader,
                pair.follower,
                "normal",
                seed=k,
                max_time_s=40.0,
            )
        )
    return out


def _windowed_speed_accel(pose7: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The paper's metric: average over non-overlapping 50 ms windows, then differentiate."""
    n = (len(pose7) // 10) * 10
    pos = pose7[:n, :2].reshape(-1, 10, 2).mean(axis=1)
    vel = np.diff(pos, axis=0) / 0.05
    acc = np.diff(vel, axis=0) / 0.05
    return np.linalg.norm(vel, axis=1), np.linalg.norm(acc, axis=1)


def test_scene_is_built_from_the_workspace(evaluation: Workspace) -> None:
    obj = object_preset("stretcher")
    spec = build_scene_spec(evaluation, obj)
    scene = Scene.from_spec(spec)
    m = scene.model
    assert m.opt.timestep == PHYSICS_TIMESTEP <= 1e-3
    assert len(scene.wall_geoms) == evaluation.walls.shape[0]
    assert m.body_mass[scene.body_id] == pytest.approx(27.0)
    assert m.body_inertia[scene.body_id] == pytest.approx(obj.inertia)
    mujoco.mj_forward(m, scene.data)
    for end, name in GRIP_SITE.items():
        sid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, name)
        expected = np.array([evaluation.start.x, evaluation.start.y, obj.com_height]) + np.array(
            obj.grip_offset(end)
        )
        assert scene.data.site_xpos[sid] == pytest.approx(expected)
    # a robot can be attached to the same spec later, and the scene still finds the object
    child = mujoco.MjSpec()
    body = child.worldbody.add_body()
    body.name = "base"
    geom = body.add_geom()
    geom.type = mujoco.mjtGeom.mjGEOM_BOX
    geom.size = [0.3, 0.3, 0.2]
    spec.attach(child, prefix="robot/", frame=spec.worldbody.add_frame())
    attached = Scene.from_spec(spec)
    assert attached.model.nbody == m.nbody + 1 and attached.body_id == scene.body_id


def test_scene_state_velocity_is_world_frame(evaluation: Workspace) -> None:
    scene = Scene.from_spec(build_scene_spec(evaluation, object_preset("container")))
    q = Rotation.from_euler("x", 90, degrees=True).as_quat()
    scene.set_object_pose([1.0, 1.0, 1.0, *q], twist_world=[0.1, 0.0, 0.0, 0.0, 0.0, 0.5])
    st = scene.object_state()
    assert st[12:15] == pytest.approx((0.1, 0.0, 0.0)) and st[15:18] == pytest.approx(
        (0.0, 0.0, 0.5)
    )
    assert scene.object_pose7() == pytest.approx([1.0, 1.0, 1.0, *q])


def test_evaluation_trials_are_human_like(eval_trials: list, evaluation: Workspace) -> None:
    for r in eval_trials:
        assert r.outcome == "goal", r.events
        assert not any(e.kind == "collision" for e in r.events)
        # route ~9 m: paper's human-robot trials 17-20 s at 0.45-0.52 m/s; human dyads similar or
        # faster
        assert 10.0 <= r.completion_time_s <= 30.0
        speed, accel = _windowed_speed_accel(r.pose7_true)
        moving = speed > 0.05
        assert 0.3 <= speed[moving].mean() <= 0.9
        assert speed.max() < 1.5  # below comfortable unloaded walking (1.2-1.4 m/s) plus margin
        assert accel.mean() < 1.5  # paper's object accelerations 0.5-0.84 m/s^2
        for person in (r.leader, r.follower):
            f_h = np.linalg.norm(person.wrench[:, :2], axis=1)
            assert (
                1.0 <= f_h.mean() <= 40.0
            )  # dyadic interaction forces ~10-30 N (Sawers et al. 2017)
            assert f_h.max() <= 120.0 + 1e-6  # the cohort's force limit
            assert circle_wall_clearance(person.body[:, :2], evaluation.walls, 0.2).min() > 0.0
        euler = Rotation.from_quat(r.pose7_true[:, 3:]).as_euler("xyz", degrees=True)
        assert np.abs(euler[:, :2]).max() < 5.0  # roll and pitch stay near level
        assert np.abs(r.pose7_true[:, 2] - r.pose7_true[0, 2]).max() < 0.05
        assert np.diff(r.t) == pytest.approx(0.005)  # 200 Hz


def test_mocap_noise_level_and_quaternion_continuity(eval_trials: list) -> None:
    r = eval_trials[0]
    err = r.pose7[:, :3] - r.pose7_true[:, :3]
    assert np.std(err) == pytest.approx(MOCAP_POS_STD, rel=0.15)
    rel = Rotation.from_quat(r.pose7_true[:, 3:]).inv() * Rotation.from_quat(r.pose7[:, 3:])
    per_axis = np.degrees(rel.as_rotvec()).std(axis=0)
    assert per_axis == pytest.approx([MOCAP_ROT_STD_DEG] * 3, rel=0.15)
    q = r.pose7[:, 3:]
    assert np.linalg.norm(q, axis=1) == pytest.approx(1.0, abs=1e-12)
    assert np.all(np.sum(q[1:] * q[:-1], axis=1) > 0)


def test_a_seed_reproduces_a_trial_exactly() -> None:
    ws = builtin_workspace("train_open")
    lead, follow = PersonParams("a"), PersonParams("b", role="follower")
    r1 = simulate_dyad(ws, "stretcher", lead, follow, "quickly", seed=5, max_time_s=6.0)
    r2 = simulate_dyad(ws, "stretcher", lead, follow, "quickly", seed=5, max_time_s=6.0)
    r3 = simulate_dyad(ws, "stretcher", lead, follow, "quickly", seed=6, max_time_s=6.0)
    assert np.array_equal(r1.pose7, r2.pose7) and np.array_equal(r1.leader.wrench, r2.leader.wrench)
    assert r1.events == r2.events
    assert not np.array_equal(r1.pose7, r3.pose7)


def test_leader_may_hold_the_rear_end() -> None:
    ws = builtin_workspace("train_open")
    r = simulate_dyad(
        ws,
        "container",
        PersonParams("a"),
        PersonParams("b", role="follower"),
        seed=1,
        max_time_s=30.0,
        leader_end="B",
    )
    assert r.leader.end == "B" and r.follower.end == "A"
    assert r.outcome == "goal"


def test_collisions_are_reported(rect_room) -> None:
    ws = rect_room(
        6.0, 3.0, Pose2D(1.5, 1.5, 0.0), Pose2D(4.5, 1.5, 0.0), name="box", clearance=0.45
    )
    # a route that leads through the north wall. Each person keeps its own end on this side of
    # it (docs/person_model.md, "Across a wall"), so the object reaches the wall only because
    # the follower, who knows the route and holds it stiffly (K = 800 N/m, the published top),
    # pushes it there against the leader
    route = np.array([[1.5, 1.5], [3.0, 1.5], [3.0, 4.0]])
    r = simulate_dyad(
        ws,
        "stretcher",
        PersonParams("a"),
        PersonParams("b", role="follower", route_knowledge=1.0, arm_stiffness=800.0),
        seed=0,
        max_time_s=8.0,
        route=route,
    )
    kinds = {(e.kind, e.detail.split(" ")[0]) for e in r.events}
    assert ("collision", "object-wall") in kinds and ("collision", "person-wall") in kinds
    assert r.outcome == "collision" and not r.success
    assert r.pose7_true[:, 1].max() < 3.0  # MuJoCo contact keeps the object inside the room
    assert math.isclose(r.t[-1], 8.0)


def test_dyad_statistics_summarise_simulated_demonstrations() -> None:
    from proact.sim.dyad_stats import dyad_statistics

    stats = dyad_statistics("small", every=8, seed=0)
    assert stats["n"] == 2 and sum(stats["outcomes"].values()) == 2
    assert 0.2 < stats["speed_mps"]["mean"] < 1.5  # carrying pace
    assert (
        stats["force_leader_n"]["mean"] > 0.0
        and stats["abs_wz_radps"]["p95"] >= stats["abs_wz_radps"]["p50"]
    )
    with pytest.raises(ValueError, match="preset"):
        dyad_statistics("nope")
