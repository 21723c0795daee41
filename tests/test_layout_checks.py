"""Layout checks (`proact.workspace.team_check`) and the episode's start placement
(`proact.sim.placement`).

The shipped layouts' start states are frozen: `tests/data/start_placements_before.json` holds the
episode's start shift, object pose and base pose for every built-in layout, both configurations,
both objects and three person sizes, computed at commit 108888a, before the placement learnt the
person's margin and the room's outline. They must stay bit-identical (the study's calibration is
frozen on them).
"""

from __future__ import annotations

import json
import math
import warnings
from pathlib import Path

import numpy as np
import pytest

from proact.sim.episode import Episode
from proact.sim.person_params import PersonParams
from proact.sim.placement import START_CLEARANCE, PlacementWalls, TeamGeometry, team_clearances
from proact.sim.scene import free_floor
from proact.workspace import builtin_workspace, parse_workspace
from proact.workspace.team_check import MARGIN, check_team_fit
from proact.workspace.team_report import LayoutWarning, emit_warnings

BASELINE = Path(__file__).parent / "data" / "start_placements_before.json"


def test_the_shipped_layouts_start_states_are_unchanged() -> None:
    rows = json.loads(BASELINE.read_text())["placements"]
    assert len(rows) == 72 and {r["layout"] for r in rows} >= {"evaluation", "evaluation_doorway"}
    # the study's layouts; the training layouts' starts and goals moved on 2026-12-18 (1.6 m from
    # the walls, for the dyads' rest padding and reversed travel; docs/workspaces.md)
    rows = [r for r in rows if r["layout"].startswith("evaluation")]
    assert len(rows) == 24
    for r in rows:
        person = PersonParams(arm_reach=r["arm_reach"], body_radius=r["body_radius"])
        ep = Episode(
            builtin_workspace(r["layout"]),
            person,
            r["configuration"],
            r["object"],
            seed=0,
            max_time_s=1.0,
        )
        key = (r["layout"], r["configuration"], r["object"], r["arm_reach"], r["body_radius"])
        assert ep.start_shift_m == r["start_shift_m"], key
        assert [float(v).hex() for v in ep._start_pose] == r["start_pose"], key
        assert [float(v).hex() for v in ep._start_base] == r["start_base"], key


def test_the_margin_is_the_episodes() -> None:
    assert MARGIN == START_CLEARANCE == 0.05


# --------------------------------------------------------------------------- a bad layout


def _room(start_x: float = 0.919, goal_x: float = 7.1, **extra) -> dict:
    return {
        "name": "bad_room",
        "clearance": 0.2,
        "boundary": {"rectangle": {"xmin": 0.0, "ymin": 0.0, "xmax": 8.0, "ymax": 3.0}},
        "start": {"x": start_x, "y": 1.5, "yaw": 0.0},
        "goal": {"x": goal_x, "y": 1.5, "yaw": 0.0},
        "reference_path": [[start_x, 1.5], [goal_x, 1.5]],
        **extra,
    }


# person (arm reach 0.35 m, body radius 0.22 m) behind the container in robot_ahead: its centre is
# 0.339 + 0.35 m behind the object centre, so at x = 0.919 its body is 1 cm from the west wall
PERSON = PersonParams(arm_reach=0.35, body_radius=0.22)


def _person_clearance(ws, configuration: str, pose: tuple[float, float, float]) -> float:
    team = TeamGeometry.of(
        configuration, "container", arm_reach=PERSON.arm_reach, body_radius=PERSON.body_radius
    )
    T, base = team.placement(*pose)
    return team_clearances(team, PlacementWalls(ws.walls, free_floor(ws)), T, base)[
        "person"
    ].distance


def test_a_person_1cm_from_a_wall_and_a_goal_by_a_wall_are_reported(tmp_path: Path) -> None:
    ws = parse_workspace(_room(), str(tmp_path / "bad_room.yaml"))
    assert _person_clearance(ws, "robot_ahead", (0.919, 1.5, 0.0)) == pytest.approx(0.01, abs=1e-6)
    check = check_team_fit(ws, persons=[PERSON])
    start = [f for f in check.findings if f.where == "start" and f.configuration == "robot_ahead"]
    assert len(start) == 1 and start[0].level == "warning"
    msg = start[0].message
    assert "bad_room.yaml: start (x 0.92, y 1.50, yaw 0 deg): robot_ahead" in msg
    assert (
        "the person's body is 0.01 m from the west outer wall (margin 0.05 m)" in msg
        and "m along the route" in msg
    )
    # the goal 0.9 m from the east wall: in robot_ahead the base (1.3-1.8 m ahead of the object
    # centre) would stand outside the room, also 0.15 m before the goal
    goal = [f for f in check.errors if f.where == "goal"]
    assert [f.configuration for f in goal] == ["robot_ahead"]
    assert (
        "goal (x 7.10, y 1.50, yaw 0 deg): robot_ahead: the team cannot reach the goal"
        in goal[0].message
    )
    assert (
        "the robot's footprint stands 0.93 m outside the room (nearest wall: the east outer wall)"
        in goal[0].message
    )
    assert not check.ok
    with pytest.raises(
        ValueError, match=r"bad_room\.yaml: goal .* robot_ahead: the team cannot reach the goal"
    ):
        check.raise_for_errors()
    data = check.to_dict()
    assert data["goal"]["robot_ahead"]["clearance"]["robot"]["outside"] is True
    assert data["start"]["robot_ahead"]["clearance"]["person"]["clearance_m"] == pytest.approx(
        0.01, abs=1e-4
    )


def test_the_person_is_placed_with_the_robots_margin(tmp_path: Path) -> None:
    ws = parse_workspace(_room(), str(tmp_path / "bad_room.yaml"))
    ep = Episode(ws, PERSON, "robot_ahead", seed=0, max_time_s=1.0)
    assert ep.start_shift_m > 0  # the old placement started here, the person 1 cm from the wall
    assert _person_clearance(ws, "robot_ahead", ep._start_pose) >= START_CLEARANCE
    shifts = check_team_fit(ws, persons=[PERSON]).start["robot_ahead"]["shift_m"]
    assert shifts == [ep.start_shift_m]  # the check predicts the episode's shift


def test_a_start_the_team_cannot_leave_is_an_error(tmp_path: Path) -> None:
    # a 2.7 m long room: robot_behind has its base 1.3-1.8 m behind the object centre, which is
    # never more than 1.5 m from the west wall on the route (it ends at the goal)
    data = _room(start_x=1.2, goal_x=1.5)
    data["boundary"] = {"rectangle": {"xmin": 0.0, "ymin": 0.0, "xmax": 2.7, "ymax": 3.0}}
    ws = parse_workspace(data, str(tmp_path / "short.yaml"))
    check = check_team_fit(ws, persons=[PERSON], configurations=("robot_behind",))
    err = [f for f in check.errors if f.where == "start"]
    assert (
        len(err) == 1
        and "short.yaml: start (x 1.20, y 1.50, yaw 0 deg): robot_behind: the team cannot start"
        in err[0].message
    )
    assert "the robot's footprint stands" in err[0].message
    with pytest.raises(ValueError, match="no start for configuration 'robot_behind'"):
        Episode(ws, PERSON, "robot_behind", seed=0, max_time_s=1.0)


@pytest.mark.parametrize("gap, level", [(0.70, "warning"), (0.60, "error")])
def test_a_narrow_corridor_is_reported_with_its_place(
    tmp_path: Path, gap: float, level: str
) -> None:
    half = gap / 2
    data = _room(
        start_x=1.5,
        goal_x=6.0,
        obstacles=[
            {"rectangle": {"xmin": 3.5, "ymin": 0.0, "xmax": 4.5, "ymax": 1.5 - half}},
            {"rectangle": {"xmin": 3.5, "ymin": 1.5 + half, "xmax": 4.5, "ymax": 3.0}},
        ],
    )
    data["boundary"] = {"rectangle": {"xmin": 0.0, "ymin": 0.0, "xmax": 8.5, "ymax": 3.0}}
    ws = parse_workspace(data, str(tmp_path / "slot.yaml"))
    check = check_team_fit(ws, persons=[PERSON])
    nar = check.route["narrowest"]
    assert nar["width_m"] == pytest.approx(gap, abs=1e-6) and 2.0 - 1e-6 <= nar["s_m"] <= 3.0 + 1e-6
    found = [f for f in check.findings if f.where == "route" and f.configuration is None]
    assert len(found) == 1 and found[0].level == level
    assert (
        "slot.yaml: route at s = " in found[0].message
        and f"the corridor is {gap:.2f} m wide" in found[0].message
    )
    assert check.route["team_width_m"] == pytest.approx(0.65)  # the base's width


def test_the_shipped_evaluation_layouts_pass() -> None:
    for name in ("evaluation", "evaluation_doorway"):
        check = check_team_fit(builtin_workspace(name))
        assert check.ok, [f.message for f in check.errors]
        assert check.route["narrowest"]["width_m"] >= 1.4
    ev = check_team_fit(builtin_workspace("evaluation"))
    # the frozen robot_behind start shift (0.10 m) is named, as is the goal reached within tolerance
    assert ev.start["robot_behind"]["shift_m"] == [0.1, 0.1]
    assert [(f.where, f.configuration) for f in ev.warnings] == [
        ("start", "robot_behind"),
        ("goal", "robot_ahead"),
    ]
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        emit_warnings(ev)
    assert [type(w.message) for w in caught] == [LayoutWarning, LayoutWarning]
    assert all(
        "\n" not in str(w.message) and str(w.message).startswith("builtin:evaluation: ")
        for w in caught
    )
    assert all(math.isfinite(v["clearance_m"]) for v in ev.route["sweep"]["robot_ahead"].values())
    assert np.isfinite(ev.route["length_m"])


# --------------------------------------------------------------------------- before a study


def test_a_study_on_a_layout_that_cannot_work_stops_before_any_trial(tmp_path: Path) -> None:
    import yaml

    from proact.study.config import StudyConfig
    from proact.study.runner import run_study

    layout = tmp_path / "bad_room.yaml"
    layout.write_text(yaml.safe_dump(_room()))
    out = tmp_path / "study"
    cfg = StudyConfig(
        layout=str(layout),
        users=1,
        trials_per_condition=1,
        out=str(out),
        training_data=None,
        controllers=("Compliance-only",),
        max_time_s=1.0,
    )
    with pytest.raises(ValueError) as info:
        run_study(cfg, progress=False)
    text = str(info.value)
    assert (
        "no trial was run" in text
        and f"{layout}: goal (x 7.10, y 1.50, yaw 0 deg): robot_ahead" in text
    )
    assert not (out / "trials").exists() or not any((out / "trials").iterdir())


def test_a_study_warns_about_its_shifted_starts_before_the_trials() -> None:
    from proact.study.config import StudyConfig
    from proact.study.plan import check_study_layout, plan_study

    plan = plan_study(
        StudyConfig(
            users=2, trials_per_condition=1, training_data=None, controllers=("Compliance-only",)
        )
    )
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check = check_study_layout(plan)
    assert check.ok and sorted(check.persons) == sorted(
        {(j.person.arm_reach, j.person.body_radius) for j in plan.jobs}
    )
    texts = [str(w.message) for w in caught if isinstance(w.message, LayoutWarning)]
    assert any(
        "robot_behind" in t and "the trial starts 0.10 m along the route" in t for t in texts
    )


# --------------------------------------------------------------------------- the workspace CLI


def test_workspace_check_and_show_report_the_team(tmp_path: Path, capsys) -> None:
    import yaml

    from proact.cli import main

    layout = tmp_path / "bad_room.yaml"
    layout.write_text(yaml.safe_dump(_room()))
    assert main(["workspace", "check", str(layout)]) == 1
    out = capsys.readouterr().out
    assert "bad_room (" in out and "cannot work" in out
    assert (
        f"error: {layout}: goal (x 7.10, y 1.50, yaw 0 deg): robot_ahead: "
        "the team cannot reach the goal" in out
    )
    # the study cohort's extreme persons (arm reach 0.4 m, body radius 0.24 m) overlap the wall here
    assert (
        "warning: " in out
        and "robot_ahead: the person's body overlaps the west outer wall by 0.06 m" in out
    )
    assert main(["workspace", "check", "evaluation_doorway", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data[0]["errors"] == [] and data[0]["route"]["narrowest"]["width_m"] == pytest.approx(
        1.4, abs=0.01
    )
    assert main(["workspace", "show", "evaluation"]) == 0  # show describes; it does not fail
    out = capsys.readouterr().out
    assert (
        "team check (container, margin 0.05 m" in out
        and "robot_behind" in out
        and "start shift 0.10 m" in out
    )
