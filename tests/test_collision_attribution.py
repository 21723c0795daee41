"""Every collision is attributed: which body hit which wall, when and where (proact.sim.collisions,
the episode's events, the study records, the report's failure table, the progress line)."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pandas as pd
import pytest

from episodes import drive_to_the_end, fixed_grip_episode
from proact.sim.collisions import (
    BODIES,
    RECORD_COLUMNS,
    collision_attribution,
    collision_record,
    describe_collision,
    wall_names,
)
from proact.sim.episode import Episode
from proact.sim.person_params import PersonParams
from proact.sim.trial_log import read_trial_log
from proact.study.records import failure_line, failure_lines, study_records
from proact.study.report import write_report
from proact.study.report_sections import failure_attribution_table
from proact.study.runner import _collision_outcome
from proact.workspace import Pose2D, Workspace, builtin_workspace
from rooms import rect_room

# The object (0.678 m x 0.388 m) starts centred at (5, 3) heading +x, so its half x > 5 is end A
# (the robot's in robot_ahead, the person's in robot_behind). Each case adds one short
# free-standing wall (index 4, after the room's four) just beside one body; the robot then drives
# sideways towards it (-y in the world) with the person replaced by its weight share, so that body
# is the first to touch.
BESIDE = {
    "base_ahead": [[6.0, 2.6], [6.6, 2.6]],  # the base footprint (y >= 2.675, x 5.84..6.83)
    "base_behind": [[3.4, 2.6], [3.9, 2.6]],  # the base footprint in robot_behind (x 3.17..4.16)
    "arm_ahead": [
        [5.42, 2.75],
        [5.78, 2.75],
    ],  # between the cup and the base: only the arm passes over
    "half_A": [[5.10, 2.75], [5.30, 2.75]],  # the object's +x half (y >= 2.806)
    "half_B": [[4.70, 2.75], [4.90, 2.75]],  # the object's -x half
    "person_ahead": [
        [4.2, 2.72],
        [4.4, 2.72],
    ],  # the person's body circle (centre (4.31, 3.0), r 0.22)
}


def box(wall) -> Workspace:
    return rect_room(
        10,
        6,
        Pose2D(5, 3, 0),
        Pose2D(8, 3, 0),
        name="box",
        walls=[wall],
        reference_path=[[5, 3], [8, 3]],
        clearance=0.05,
    )


def drive_sideways(case: str, configuration: str, **kw) -> Episode:
    ep = fixed_grip_episode(
        box(BESIDE[case]), PersonParams(person_id="p7"), configuration, seed=0, max_time_s=3.0, **kw
    )
    u = np.zeros(9)
    u[7] = (
        0.15 if configuration == "robot_ahead" else -0.15
    )  # base y: world -y (the robot ahead faces -x)
    drive_to_the_end(ep, u)
    assert ep.start_shift_m == 0.0 and ep.termination == "collision"
    return ep


def first_collision_event(ep: Episode):
    return next(e for e in ep.events if e.kind == "collision")


@pytest.mark.parametrize(
    ("case", "configuration", "body", "prefix"),
    [
        ("base_ahead", "robot_ahead", "base", "robot-wall"),
        ("base_behind", "robot_behind", "base", "robot-wall"),
        ("arm_ahead", "robot_ahead", "arm", "robot-wall"),
        ("half_A", "robot_ahead", "object_robot_end", "object-wall"),
        ("half_B", "robot_ahead", "object_person_end", "object-wall"),
        ("half_A", "robot_behind", "object_person_end", "object-wall"),
        ("half_B", "robot_behind", "object_robot_end", "object-wall"),
        ("person_ahead", "robot_ahead", "person", "person-wall"),
    ],
)
def test_the_body_that_touches_a_wall_and_the_wall_are_named(case, configuration, body, prefix):
    ep = drive_sideways(case, configuration)
    e = first_collision_event(ep)
    assert (e.body, e.wall) == (body, 4)  # the free-standing wall after the room's four
    assert [c.body for c in ep.events if c.kind == "collision"] == [body]  # nothing else touched
    assert e.wall_name == "free-standing wall" and e.wall_segment == tuple(map(tuple, BESIDE[case]))
    (x0, y0), (x1, _y1) = BESIDE[case]
    assert min(x0, x1) - 0.02 <= e.xy[0] <= max(x0, x1) + 0.02  # the contact point is at that wall
    assert e.xy[1] == pytest.approx(y0, abs=0.02)
    assert 0.2 < e.t < 2.0 and e.t == pytest.approx(ep.t)  # the collision ended the episode
    assert e.detail.startswith(prefix) and "wall 4" in e.detail and body in e.detail
    if body in ("base", "arm"):
        assert e.geom.startswith("robot/")
    d = e.to_dict()
    assert (
        d["body"] == body and d["wall"] == 4 and d["xy"] == [round(e.xy[0], 4), round(e.xy[1], 4)]
    )
    assert collision_attribution(d)["robot_caused"] is (body in ("base", "arm", "object_robot_end"))


def test_robot_geoms_are_base_or_arm():
    ep = Episode(box(BESIDE["base_ahead"]), PersonParams(), "robot_ahead", max_time_s=1.0)
    robot, m = ep.sim_robot, ep.model
    part = {
        mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g): p for g, p in robot.geom_part.items()
    }
    assert set(part) == {
        mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g) for g in robot.robot_geoms
    }
    for name in ("robot/base_body", "robot/cabinet", "robot/ur_base"):  # not moved by an arm joint
        assert part[name] == "base"
    for name in (
        "robot/shoulder",
        "robot/upper_arm",
        "robot/forearm",
        "robot/wrist_3",
        "robot/vg10_body",
        "robot/suction_cup",
    ):
        assert part[name] == "arm"
    # the scene maps every wall box to its segment
    assert sorted(ep.scene.wall_segment.values()) == list(range(len(ep.walls)))


def test_wall_names_follow_the_layout_geometry():
    names = wall_names(builtin_workspace("evaluation"))
    assert names[:4] == [
        "south outer wall",
        "east outer wall",
        "north outer wall",
        "west outer wall",
    ]
    assert names[4:8] == [
        "obstacle 0, south face",
        "obstacle 0, east face",
        "obstacle 0, north face",
        "obstacle 0, west face",
    ]
    assert names[8] == "obstacle 1, south face" and len(names) == 12
    assert wall_names(box(BESIDE["half_A"]))[4] == "free-standing wall"


def test_a_resting_contact_is_one_onset_and_the_person_check_holds(tmp_path):
    # logged on past the first touch: contact chatter within 0.1 s is not a new collision
    ep = fixed_grip_episode(
        box(BESIDE["base_ahead"]),
        PersonParams(),
        "robot_ahead",
        seed=0,
        max_time_s=1.5,
        terminate_on_collision=False,
    )
    u = np.zeros(9)
    u[7] = 0.15
    drive_to_the_end(ep, u)
    hits = [e for e in ep.events if e.kind == "collision"]
    assert [(e.body, e.wall) for e in hits] == [("base", 4)]
    # the events round-trip through the log file, with their attribution
    path = tmp_path / "t.parquet"
    ep.save_log(path)
    back = read_trial_log(path).events
    assert [e for e in back if e["kind"] == "collision"] == [hits[0].to_dict()]
    assert collision_record(back)["n_collisions"] == 1


def test_old_events_without_attribution_still_read():
    old = [
        {"t": 2.0, "kind": "command_saturated", "detail": "clipped"},
        {"t": 3.25, "kind": "collision", "detail": "robot-wall (robot/base_body)"},
        {"t": 3.5, "kind": "collision", "detail": "person-wall"},
    ]
    a = collision_attribution(old[1])
    assert a["body"] == "robot" and a["wall"] is None and a["robot_caused"] is True
    assert (
        collision_attribution({"t": 1, "kind": "collision", "detail": "object-wall"})[
            "robot_caused"
        ]
        is None
    )
    assert collision_attribution(old[2])["robot_caused"] is False
    rec = collision_record(old)
    assert list(rec) == list(RECORD_COLUMNS)
    assert (
        rec["collision_body"] == "robot" and rec["collision_t"] == 3.25 and rec["n_collisions"] == 2
    )
    assert math.isnan(rec["collision_x"]) and rec["collision_wall"] is None
    assert describe_collision(a) == "collision of the robot with a wall at 3.2 s"
    none = collision_record([{"t": 9.0, "kind": "goal", "detail": ""}])
    assert (
        none["collision_body"] is None
        and none["robot_caused"] is False
        and none["n_collisions"] == 0
    )
    with pytest.raises(ValueError, match="collision event"):
        collision_attribution(old[0])


def test_study_records_and_the_failure_line_name_body_wall_and_time(tmp_path):
    paths = []
    for case, cfg in (("base_ahead", "robot_ahead"), ("person_ahead", "robot_ahead")):
        ep = drive_sideways(case, cfg, controller_name="MPC", trial_id=f"t_{case}")
        paths.append(tmp_path / f"{case}.parquet")
        ep.save_log(paths[-1])
    rec = study_records(paths)
    assert set(RECORD_COLUMNS) <= set(rec.columns)
    base, person = rec.iloc[0], rec.iloc[1]
    assert (
        base["outcome"] == "collision"
        and base["collision_body"] == "base"
        and base["collision_wall"] == 4
    )
    assert bool(base["robot_caused"]) is True
    assert person["collision_body"] == "person" and bool(person["robot_caused"]) is False
    assert base["collision_wall_name"] == "free-standing wall" and 0.2 < base["collision_t"] < 2.0
    assert base["collision_y"] == pytest.approx(2.6, abs=0.02)
    t = base["collision_t"]
    assert base["failure"] == f"collision of the base with wall 4 (free-standing wall) at {t:.1f} s"
    assert (
        failure_line(base)
        == "p7 robot_ahead MPC: collision of the base with wall 4 (free-standing wall) "
        f"at {t:.1f} s"
    )
    assert failure_lines(rec)[1].startswith(
        "p7 robot_ahead MPC: collision of the person with wall 4"
    )
    # the progress bar's outcome names the side
    assert _collision_outcome("collision", True) == "robot_collision"
    assert _collision_outcome("collision", False) == "person_collision"
    assert (
        _collision_outcome("collision", None) == "collision"
        and _collision_outcome("goal", False) == "goal"
    )


def _records(rows) -> pd.DataFrame:
    """Minimal study records: the Table I columns plus outcome and the attribution."""
    out = []
    for i, (ctrl, cfg, outcome, body) in enumerate(rows):
        ok = outcome == "goal"
        out.append(
            {
                "user": f"u{i % 2}",
                "controller": ctrl,
                "configuration": cfg,
                "trial": f"t{i}",
                "success": ok,
                "outcome": outcome,
                "time_s": 10.0 if ok else math.nan,
                "avg_speed": 0.5,
                "avg_accel": 0.5,
                "avg_force": 10.0,
                "avg_torque": 2.0,
                "interaction_work": 50.0,
                **collision_record(
                    []
                    if body is None
                    else [{"t": 1.0, "kind": "collision", "detail": "x", "body": body, "wall": 3}]
                ),
            }
        )
    return pd.DataFrame(out)


def test_report_counts_failures_by_attributed_body(tmp_path):
    rows = [
        ("MPC", "robot_ahead", "collision", "base"),
        ("MPC", "robot_ahead", "collision", "person"),
        ("MPC", "robot_ahead", "goal", None),
        ("MPC", "robot_behind", "grasp_loss", None),
        ("PROACT", "robot_ahead", "collision", "object_robot_end"),
        ("PROACT", "robot_ahead", "timeout", None),
        ("PROACT", "robot_behind", "collision", "object_person_end"),
        ("PROACT", "robot_behind", "collision", "arm"),
    ]
    records = _records(rows)
    table = failure_attribution_table(records)
    assert list(table["Controller"]) == ["MPC", "MPC", "PROACT", "PROACT", "All"]
    mpc_ahead = table.iloc[0]
    assert (
        mpc_ahead["Trials"],
        mpc_ahead["Failed"],
        mpc_ahead["Base"],
        mpc_ahead["Person"],
        mpc_ahead["Robot-caused"],
    ) == (3, 2, 1, 1, 1)
    total = table.iloc[-1]
    assert [
        total[h] for h in ("Base", "Arm", "Object, robot end", "Object, person end", "Person")
    ] == [1, 1, 1, 1, 1]
    assert (total["Grasp loss"], total["Timeout"], total["Robot-caused"], total["Failed"]) == (
        1,
        1,
        3,
        7,
    )
    assert "Unattributed" not in table.columns
    report = write_report(
        tmp_path / "run", records, settings={"title": "attribution"}, controllers=("MPC", "PROACT")
    )
    text = report.read_text()
    assert "## Failures by attributed body" in text and "| Object, robot end |" in text
    assert "**3 of 5 collision(s) robot-attributed**" in text and "2 at the person's side" in text
    assert set(BODIES) == {"base", "arm", "object_robot_end", "object_person_end", "person"}


def test_a_timeout_says_where_the_team_stood() -> None:
    """A team wedged at a corner and one stalled beside the goal both time out: the failure text
    tells them apart by the object's distance to the goal and its progress along the route."""
    from proact.study.records import failure_detail

    meta = {
        "termination": "timeout",
        "duration_s": 60.0,
        "events": [{"t": 60.0, "kind": "timeout", "detail": "60 s"}],
        "reference_route": [[0.0, 0.0], [4.0, 0.0], [4.0, 2.0]],
        "workspace": {"goal": {"x": 4.0, "y": 2.0, "yaw_deg": 90.0}},
    }
    assert failure_detail(meta, (3.6, 1.7)) == (
        "timeout at 60.0 s (object 0.50 m from the goal, 5.7 of 6.0 m along the route)"
    )
    assert failure_detail(meta, (1.0, 0.4)) == (
        "timeout at 60.0 s (object 3.40 m from the goal, 1.0 of 6.0 m along the route)"
    )
    assert failure_detail(meta) == "timeout at 60.0 s"  # no position: the plain text
    assert failure_detail(meta, (float("nan"), 0.0)) == "timeout at 60.0 s"
    assert failure_detail({**meta, "reference_route": None}, (1.0, 0.4)) == "timeout at 60.0 s"
