"""Regression: the 500 Hz tick's commands on the control benchmark's scripted trajectory, recorded
before the QP's refactor (issue 13 §1), must stay the same.

The fixture ``tests/data/qp_regression_commands.npz`` holds, for two programs (the default: the
rotation-aware footprint rows and the rows of the arm's links and of the carried container; and
the paper's rows, ``--paper-walls``), the commands of the closed loop `proact.control.scripted`
runs along `DEFAULT_PHASES` (the trajectory `proact bench control` times; every
`STRIDE`-th tick is kept), and a few ticks' QP inputs with their commands for an open-loop check of
`WholeBodyQP.solve` alone. The closed loop is chaotic near the walls: a change in the last bit
of one command can grow, so the comparison is at 1e-12 and the report gives the largest
difference (bit-identical is the aim: 0.0).

Regenerate (only when the numerics are meant to change): ``.venv/bin/python
    tests/test_qp_regression.py``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

FIXTURE = Path(__file__).resolve().parent / "data" / "qp_regression_commands.npz"
STRIDE = 10  # keep every 10th tick's command (the loop's later ticks depend on every earlier one)
SNAPSHOT_TICKS = (
    40,
    1300,
    2400,
    2600,
    2900,
    3300,
    3700,
    5000,
)  # QP inputs kept for the open-loop check
VARIANTS = ("default", "paper")
ATOL = 1e-12


def _controller(variant: str):
    from proact.bench.control import container_grasp
    from proact.control.low_level import LowLevelController
    from proact.control.params import QPParams
    from proact.demo import demo_start

    controller, start = demo_start()
    if variant == "paper":
        controller = LowLevelController(
            robot=controller.robot, walls=controller.walls, qp=QPParams.paper()
        )
    else:
        controller.set_carried_object(*container_grasp())
    return controller, start


def _qp_inputs(controller, state, u_prev, target) -> dict[str, np.ndarray]:
    """The QP's inputs at this tick, computed through the public entry points."""
    from proact.control.obstacles import WallObstacles

    robot, params = controller.robot, controller.qp.params
    _, J = robot.kinematics(state.q_arm, state.base_pose)
    radius = float(np.sqrt((robot.footprint_base**2).sum(axis=1).max()))
    walls = WallObstacles(
        controller.walls,
        robot.footprint_base,
        params.near_distance_for(radius),
        params.obstacle_margin,
    )
    hp = walls.halfplanes(state.base_pose, with_points=params.obstacle_rotation_aware)
    caps = controller.capsule_halfplanes(state.q_arm, state.base_pose)
    out = {
        "jacobian": J,
        "twist_ee_target": np.array(target),
        "u_prev": np.array(u_prev),
        "q_arm": state.q_arm.copy(),
        "base_pose": state.base_pose.copy(),
        "normals_base": hp.normals_base,
        "clearances": hp.clearances,
        "capsule_rates": caps.rates,
        "capsule_clearances": caps.clearances,
    }
    if hp.points_base is not None:  # the rotation-aware rows only
        out["points_base"] = hp.points_base
    return out


def run_variant(variant: str) -> dict[str, np.ndarray]:
    """The closed loop of `proact.control.scripted.run_scripted`, with the QP inputs of
    `SNAPSHOT_TICKS`."""
    from proact.control.scripted import DEFAULT_PHASES, wrench_world_to_ee

    controller, state = _controller(variant)
    robot = controller.robot
    u, alpha, rows, caps, snapshots = [], [], [], [], []
    i = 0
    for phase in DEFAULT_PHASES:
        wrench_world = np.asarray(phase.wrench_world, dtype=float)
        nominal = np.asarray(phase.twist_ee_nominal, dtype=float)
        for _ in range(round(phase.duration_s / 0.002)):
            wrench_ee = wrench_world_to_ee(
                robot.ee_pose(state.q_arm, state.base_pose), wrench_world
            )
            u_prev = controller.u_prev.copy()
            cmd = controller.tick(state.q_arm, state.base_pose, wrench_ee, nominal)
            assert cmd.ok, cmd.reason
            if i in SNAPSHOT_TICKS:
                snap = _qp_inputs(controller, state, u_prev, cmd.twist_ee_target)
                snap["u"] = cmd.u.copy()
                snapshots.append(snap)
            if i % STRIDE == 0:
                u.append(cmd.u.copy())
                alpha.append(cmd.alpha)
                snap = _qp_inputs(controller, state, u_prev, cmd.twist_ee_target)
                rows.append(len(snap["clearances"]))
                caps.append(len(snap["capsule_clearances"]))
            state = robot.integrate(state, cmd.u, 0.002)
            i += 1
    out = {
        "u": np.array(u),
        "alpha": np.array(alpha),
        "footprint_rows": np.array(rows, dtype=np.int16),
        "capsule_rows": np.array(caps, dtype=np.int16),
    }
    for k, snap in zip(SNAPSHOT_TICKS, snapshots, strict=True):
        for name, value in snap.items():
            out[f"snap{k}_{name}"] = value
    return out


def record(path: Path = FIXTURE) -> None:
    arrays = {}
    for variant in VARIANTS:
        for name, value in run_variant(variant).items():
            arrays[f"{variant}_{name}"] = value
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(path, **arrays)


@pytest.fixture(scope="module")
def fixture():
    if not FIXTURE.exists():
        pytest.fail(
            f"{FIXTURE} is missing: regenerate it with `.venv/bin/python {Path(__file__).name}`"
        )
    with np.load(FIXTURE) as data:
        return dict(data)


@pytest.mark.parametrize("variant", VARIANTS)
def test_scripted_commands_are_unchanged(fixture, variant):
    """The closed loop's commands (every STRIDE-th tick) equal the recorded ones, within 1e-12."""
    now = run_variant(variant)
    expected = fixture[f"{variant}_u"]
    assert now["u"].shape == expected.shape
    diff = float(np.max(np.abs(now["u"] - expected)))
    print(
        f"{variant}: max |u - u_recorded| = {diff:.3g} over {expected.shape[0]} ticks"
        f" (bit-identical: {np.array_equal(now['u'], expected)})"
    )
    assert diff <= ATOL
    np.testing.assert_allclose(now["alpha"], fixture[f"{variant}_alpha"], rtol=0.0, atol=ATOL)
    # the trajectory exercises every kind of row (else the check would prove less than it claims)
    assert (fixture[f"{variant}_footprint_rows"] > 0).sum() > 50
    if variant == "default":
        assert (fixture[f"{variant}_capsule_rows"] > 0).sum() > 50
    else:
        assert not fixture[f"{variant}_capsule_rows"].any()


def _solve(qp, snap: dict[str, np.ndarray], q_arm_nominal: np.ndarray):
    """`WholeBodyQP.solve` on a recorded tick's inputs."""
    from proact.control.obstacles import CapsuleHalfPlanes, ObstacleHalfPlanes
    from proact.control.qp_terms import QPInputs

    hp = ObstacleHalfPlanes(snap["normals_base"], snap["clearances"], snap.get("points_base"))
    k = len(snap["capsule_clearances"])
    caps = (
        CapsuleHalfPlanes(
            snap["capsule_rates"].reshape(k, 9),
            snap["capsule_clearances"],
            np.zeros(k, int),
            np.zeros(k, int),
        )
        if k
        else None
    )
    return qp.solve(
        QPInputs(
            snap["jacobian"],
            snap["twist_ee_target"],
            snap["u_prev"],
            snap["q_arm"],
            q_arm_nominal,
            hp,
            caps,
        )
    )


@pytest.mark.parametrize("variant", VARIANTS)
def test_recorded_qp_inputs_give_the_recorded_commands(fixture, variant):
    """Open loop, the QP alone: each snapshot's inputs give its recorded command."""
    from proact.control.params import QPParams
    from proact.control.qp import WholeBodyQP
    from proact.robot.model import RobotModel

    qp = WholeBodyQP(QPParams.paper() if variant == "paper" else QPParams())
    q_nom = RobotModel().q_arm_nominal
    worst = 0.0
    for k in SNAPSHOT_TICKS:
        snap = {
            name[len(f"{variant}_snap{k}_") :]: fixture[name]
            for name in fixture
            if name.startswith(f"{variant}_snap{k}_")
        }
        res = _solve(qp, snap, q_nom)
        assert res.ok, res.reason
        worst = max(worst, float(np.max(np.abs(res.u - snap["u"]))))
    print(
        f"{variant}: open-loop max |u - u_recorded| = {worst:.3g} over {len(SNAPSHOT_TICKS)} ticks"
    )
    assert worst <= ATOL


if __name__ == "__main__":
    record()
    print(f"wrote {FIXTURE} ({FIXTURE.stat().st_size} bytes)")
