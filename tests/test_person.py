"""The person model: parameters, behaviours, route tables, speed profile and the wrench law."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from proact.geometry.polyline import fillet
from proact.sim.objects import list_object_presets, object_preset, preset_from_dict
from proact.sim.person import GRAVITY, Person, object_state
from proact.sim.person_params import (
    BEHAVIOURS,
    Behaviour,
    PersonParams,
    apply_behaviour,
    behaviour_by_name,
)
from proact.sim.route import Route, speed_profile

DT = 0.005


# --------------------------------------------------------------------------- objects


def test_presets_match_the_paper() -> None:
    st = object_preset("stretcher")
    assert st.mass == 27.0 and st.size == (1.220, 0.602, 0.167)
    co = object_preset("container")
    assert co.mass == 3.75 and co.size == (0.678, 0.388, 0.464)
    assert set(list_object_presets()) >= {"stretcher", "container"}
    for p in (st, co):
        assert p.grip_offset("A")[0] > 0 > p.grip_offset("B")[0]
        a, b, _c = p.size
        assert p.inertia[2] == pytest.approx(p.mass / 12 * (a * a + b * b))  # solid box
        assert p.weight_share("A") + p.weight_share("B") == pytest.approx(1.0)
        assert p.weight_share("A") == pytest.approx(0.5)  # symmetric grips


def test_unknown_preset_lists_valid_names() -> None:
    with pytest.raises(ValueError, match="stretcher") as exc:
        object_preset("sofa")
    assert "container" in str(exc.value) and "sofa" in str(exc.value)


def test_custom_preset_is_validated_with_source_and_field() -> None:
    box = preset_from_dict(
        {"name": "box", "size": [0.5, 0.4, 0.3], "mass": 5.0}, source="objs.yaml: objects[0]"
    )
    assert box.grip_offset("A") == (0.25, 0.0, 0.0) and box.inertia[0] == pytest.approx(
        5 / 12 * (0.16 + 0.09)
    )
    with pytest.raises(ValueError, match=r"objs.yaml: objects\[1\]: field 'mass' must be positive"):
        preset_from_dict(
            {"name": "bad", "size": [0.5, 0.4, 0.3], "mass": -1.0}, source="objs.yaml: objects[1]"
        )
    with pytest.raises(ValueError, match=r"objs\.yaml: field 'size' must be positive"):
        preset_from_dict({"name": "bad", "size": [0.5, 0.0, 0.3], "mass": 1.0}, source="objs.yaml")
    with pytest.raises(ValueError, match=r"objs\.yaml: missing field 'mass'"):
        preset_from_dict({"name": "bad", "size": [0.5, 0.4, 0.3]}, source="objs.yaml")
    with pytest.raises(ValueError, match="grip_offset_b"):
        preset_from_dict(
            {"name": "bad", "size": [0.5, 0.4, 0.3], "mass": 1.0, "grip_offset_b": [0.1, 0, 0]}
        )


# --------------------------------------------------------------------------- parameters, behaviours


@pytest.mark.parametrize(
    ("changes", "field"),
    [
        ({"arm_stiffness": -5.0}, "arm_stiffness"),
        ({"follower_mass": 0.0}, "follower_mass"),
        ({"reaction_delay": -0.1}, "reaction_delay"),
        ({"route_knowledge": 1.5}, "route_knowledge"),
        ({"preferred_speed": 2.0, "max_speed": 1.5}, "preferred_speed"),
        ({"follower_yield_time": 0.1, "reaction_delay": 0.2}, "follower_yield_time"),
        ({"role": "boss"}, "role"),
    ],
)
def test_person_params_validation_names_the_field(changes: dict, field: str) -> None:
    with pytest.raises(ValueError, match=f"person 'x': field '{field}'"):
        PersonParams(person_id="x", **changes)


def test_behaviours_modify_intent_as_documented() -> None:
    base = PersonParams("x")
    quick = apply_behaviour(base, BEHAVIOURS["quickly"])
    smooth = apply_behaviour(base, BEHAVIOURS["smoothly"])
    careful = apply_behaviour(base, BEHAVIOURS["avoiding_obstacles"])
    assert quick.preferred_speed > base.preferred_speed and quick.max_accel > base.max_accel
    assert (
        smooth.max_accel < base.max_accel
        and smooth.max_jerk < base.max_jerk
        and smooth.noise_std < base.noise_std
    )
    assert (
        careful.lookahead > base.lookahead and BEHAVIOURS["avoiding_obstacles"].clearance_margin > 0
    )
    assert apply_behaviour(base, BEHAVIOURS["normal"]) == base
    with pytest.raises(ValueError, match="valid behaviours"):
        behaviour_by_name("sneakily")
    with pytest.raises(ValueError, match="speed_factor"):
        Behaviour("bad", speed_factor=0.0)


# --------------------------------------------------------------------------- route and speed


def _arc_route(radius: float = 1.0) -> np.ndarray:
    """3 m straight east, a 90 degree left turn of `radius`, 3 m straight north."""
    return fillet(
        np.array([[0.0, 0.0], [3.0 + radius, 0.0], [3.0 + radius, 3.0 + radius]]),
        radius,
        spacing=0.1,
    )


def test_route_straight_lookup_and_projection() -> None:
    route = Route(np.array([[0.0, 0.0], [5.0, 0.0]]), half_chord=0.5)
    assert route.length == pytest.approx(5.0)
    x, y, tx, ty, psi, k = route.lookup(2.0)
    assert (x, y, tx, ty, psi, k) == pytest.approx((2.0, 0.0, 1.0, 0.0, 0.0, 0.0), abs=1e-9)
    s, _ = route.project(3.3, 0.4, hint=0)
    assert s == pytest.approx(3.3, abs=1e-9)
    assert route.lookup(-1.0)[0] == pytest.approx(0.0) and route.lookup(9.0)[0] == pytest.approx(
        5.0
    )


def test_route_keeps_end_points_and_heading_follows_turn() -> None:
    path = _arc_route(1.0)
    route = Route(path, half_chord=0.3)
    assert route.xy[0] == pytest.approx(path[0]) and route.xy[-1] == pytest.approx(path[-1])
    assert route.psi[0] == pytest.approx(0.0, abs=1e-6)
    assert route.psi[-1] == pytest.approx(math.pi / 2, abs=1e-6)
    # on the arc the chord heading turns at ~1/R (smoothing spreads it a little)
    assert np.abs(route.dpsi_ds).max() == pytest.approx(1.0, rel=0.15)


def test_speed_profile_slows_before_turns() -> None:
    p = PersonParams("x", lateral_accel=0.5, max_decel=0.5, max_speed=1.3, lookahead=3.0)
    route = Route(_arc_route(1.0), half_chord=0.3)
    cap = speed_profile(route, p)
    s = route.s
    arc = np.abs(route.dpsi_ds) > 0.9
    assert cap[arc].max() <= math.sqrt(0.5 / 0.9) + 1e-9  # v <= sqrt(a_lat / |kappa|)
    s_arc = s[arc][0]
    before = (s < s_arc) & (s > s_arc - 3.0)
    # deceleration-feasible approach: v_cap(s)^2 <= v_turn^2 + 2 a_dec (s_arc - s)
    assert np.all(
        cap[before] ** 2 <= math.sqrt(0.5 / 0.9) ** 2 + 2 * 0.5 * (s_arc - s[before]) + 1e-6
    )
    assert cap[0] == pytest.approx(1.3)  # far from the turn: the speed limit


# --------------------------------------------------------------------------- the wrench law


def _person(role: str = "leader", end: str = "A", **kw) -> tuple[Person, tuple]:
    obj = object_preset("stretcher")
    params = PersonParams(
        "x", role=role, noise_std=0.0, sway_amplitude=0.0, bob_amplitude=0.0, speed_noise=0.0, **kw
    )
    route = Route(np.array([[0.0, 0.0], [6.0, 0.0]]), half_chord=0.5 * obj.grip_separation)
    person = Person(params, route, obj, end, DT, np.random.default_rng(0))
    state = object_state([0.0, 0.0, obj.com_height, 0, 0, 0, 1], np.zeros(6))
    person.reset(state)
    return person, state


def test_holding_still_carries_the_weight_share() -> None:
    person, state = _person()
    fx, fy, fz, tx, ty, tz = person.update(0.0, state)
    obj = object_preset("stretcher")
    assert fz == pytest.approx(0.5 * obj.mass * GRAVITY, abs=1e-6)
    assert (fx, fy, tx, ty, tz) == pytest.approx((0.0,) * 5, abs=1e-6)


def test_force_and_torque_saturate() -> None:
    person, _ = _person(max_force=70.0, max_torque=6.0)
    far = object_state(
        [-2.0, 1.5, 0.75, 0, 0, 0, 1], np.zeros(6)
    )  # grip 2.5 m from the hand target
    fx, fy, _fz, *_ = person.update(0.0, far)
    assert math.hypot(fx, fy) == pytest.approx(70.0)
    rolled = Rotation.from_euler("x", 60, degrees=True).as_quat()
    _, _, _, tx, ty, tz = person.update(0.0, object_state([0, 0, 0.75, *rolled], np.zeros(6)))
    assert math.sqrt(tx * tx + ty * ty + tz * tz) == pytest.approx(6.0)


def test_torque_levels_a_rolled_object() -> None:
    person, _ = _person()
    q = Rotation.from_euler("xy", [5, -3], degrees=True).as_quat()
    _, _, _, tx, ty, _ = person.update(0.0, object_state([0, 0, 0.75, *q], np.zeros(6)))
    assert tx < 0 and ty > 0  # restoring: against the +roll and the -pitch


def test_follower_reacts_to_felt_force_only_after_its_delay() -> None:
    person, _state = _person(role="follower", end="B", reaction_delay=0.1, start_delay=10.0)
    n_delay = round(0.1 / DT)
    # the object is pulled 5 cm forward (the partner pulls): the arm stretches at once ...
    pulled = object_state([0.05, 0.0, 0.75, 0, 0, 0, 1], np.zeros(6))
    hand0 = (person.hx, person.hy)
    fx0, *_ = person.update(0.0, pulled)
    assert fx0 == pytest.approx(
        person.params.arm_stiffness * -0.05, rel=1e-6
    )  # intrinsic, no delay
    for k in range(1, n_delay):
        person.update(k * DT, pulled)
        assert (person.hx, person.hy) == pytest.approx(
            hand0, abs=1e-12
        )  # ... the voluntary part waits
    for k in range(n_delay, n_delay + 40):
        person.update(k * DT, pulled)
    assert person.hx > hand0[0] + 1e-3  # then the follower yields toward the pull


def test_leader_walks_the_route_after_its_start_delay() -> None:
    person, state = _person(start_delay=0.2)
    for k in range(40):
        person.update(k * DT, state)
    assert person.v == 0.0 and person.s == pytest.approx(0.0, abs=1e-9)
    for k in range(40, 400):
        person.update(k * DT, state)
    assert 0.0 < person.s <= person.leash * 2 + 1e-9  # leashed: the object has not moved
    fx, *_ = person.update(2.0, state)
    assert fx > 0  # pulls the object forward along the route


def test_object_state_rotation_matches_scipy() -> None:
    q = Rotation.from_euler("zyx", [40, 10, -5], degrees=True).as_quat()
    st = object_state([1, 2, 3, *q], [0.1, 0.2, 0.3, 0.4, 0.5, 0.6])
    R = np.array(st[3:12]).reshape(3, 3)
    assert R == pytest.approx(Rotation.from_quat(q).as_matrix(), abs=1e-12)
    assert st[:3] == (1.0, 2.0, 3.0) and st[12:] == pytest.approx((0.1, 0.2, 0.3, 0.4, 0.5, 0.6))


def test_stiff_follower_with_light_admittance_stays_stable() -> None:
    # D_f dt / M_f = 800 * 0.8 * 0.005 / 0.5 = 6.4: explicit Euler would diverge, the exact step
    # does not
    person, _ = _person(
        role="follower",
        end="B",
        arm_stiffness=800.0,
        follower_yield_time=0.8,
        follower_mass=0.5,
        start_delay=100.0,
    )
    pulled = object_state([0.05, 0.0, 0.75, 0, 0, 0, 1], np.zeros(6))
    forces = [abs(person.update(k * DT, pulled)[0]) for k in range(600)]
    assert max(forces) < person.params.max_force
    assert forces[-1] < 0.5 * forces[0]  # the follower yielded: the arm stretch relaxed
    assert np.all(np.diff(forces[30:]) <= 1e-9)  # monotone, no oscillation


def test_route_point_at_continues_straight_beyond_the_ends() -> None:
    route = Route(_arc_route(1.0), half_chord=0.3)
    x_end, y_end = route.xy[-1]
    assert route.point_at(route.length + 0.5) == pytest.approx((x_end, y_end + 0.5), abs=1e-6)
    assert route.point_at(-0.4) == pytest.approx((-0.4, 0.0), abs=1e-6)
    assert route.point_at(1.0) == pytest.approx(route.lookup(1.0)[:2])


def test_only_a_rear_leader_steers_its_partner() -> None:
    obj = object_preset("container")
    route = Route(_arc_route(1.0), half_chord=0.5 * obj.grip_separation)
    rng = np.random.default_rng(0)
    Person(PersonParams("x"), route, obj, "B", DT, rng, steers_partner=True)
    with pytest.raises(ValueError, match="steers_partner"):
        Person(PersonParams("x"), route, obj, "A", DT, rng, steers_partner=True)  # holds the front
    with pytest.raises(ValueError, match="steers_partner"):
        Person(PersonParams("x", role="follower"), route, obj, "B", DT, rng, steers_partner=True)


def test_a_rear_leader_steering_its_partner_pushes_toward_the_turn_early() -> None:
    """Route turning left just ahead of the front grip: the plain leader still pushes along the
    straight; the one steering its partner from behind already turns the object's axis left."""
    obj = object_preset("container")
    path = fillet(
        np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 3.0]]), 0.6, spacing=0.1
    )  # arc from x = 0.4
    route = Route(path, half_chord=0.5 * obj.grip_separation)
    state = object_state([0.0, 0.0, obj.com_height, 0, 0, 0, 1], np.zeros(6))
    out = {}
    for steers in (False, True):
        params = PersonParams(
            "x",
            noise_std=0.0,
            sway_amplitude=0.0,
            bob_amplitude=0.0,
            speed_noise=0.0,
            start_delay=0.0,
        )
        person = Person(
            params, route, obj, "B", DT, np.random.default_rng(0), steers_partner=steers
        )
        person.reset(state)
        for k in range(100):  # 0.5 s against an object held still: the intent advances
            wrench = person.update(k * DT, state)
        out[steers] = wrench
    assert abs(out[False][5]) < 0.5  # the plain leader: hardly any turning torque yet
    assert out[True][5] > 2.0 and out[True][5] > 5 * abs(out[False][5])  # steering: turning left


def test_route_measures_how_far_a_point_lies_past_its_end() -> None:
    route = Route(_arc_route(1.0), half_chord=0.3)
    x_end, y_end = route.xy[-1]
    assert route.beyond_end(x_end, y_end + 0.4) == pytest.approx(0.4, abs=1e-6)  # end tangent: +y
    assert route.beyond_end(x_end + 0.3, y_end - 0.2) == 0.0  # short of the end


def _steering_against_a_held_object(x: float, y: float, seconds: float):
    """A rear leader steering its partner along a 3 m straight route (goal at x = 3), the object
    (aligned with the route) held still with its centre at (x, y) for `seconds`: the person and
    its last wrench."""
    obj = object_preset("container")
    route = Route(np.array([[0.0, 0.0], [3.0, 0.0]]), half_chord=0.5 * obj.grip_separation)
    params = PersonParams("x", start_delay=0.0, **_QUIET)
    person = Person(params, route, obj, "B", DT, np.random.default_rng(0), steers_partner=True)
    state = object_state([x, y, obj.com_height, 0, 0, 0, 1], np.zeros(6))
    person.reset(state)
    for k in range(int(seconds / DT)):
        wrench = person.update(k * DT, state)
    return person, wrench


def test_a_rear_leader_steering_its_partner_carries_the_object_to_the_goal() -> None:
    """The object's centre 0.2 m short of the goal, so the partner's grip (ahead) is past it: the
    leader still sees the remaining 0.2 m and pushes its intent to the route's end (the grip's
    place used to be clamped at the end, and the intent stopped ~0.2 m short: robot_ahead
    timeouts)."""
    person, wrench = _steering_against_a_held_object(2.8, 0.0, 1.4)  # < the 1.5 s stall time
    assert person.s > 2.88  # the intent heads for the goal at s = 3.0 (it stood at 2.8)
    assert wrench[0] > 5.0  # and the hands push the object on toward it


def test_a_rear_leader_steering_its_partner_places_the_object_on_the_goal() -> None:
    """The object's centre level with the goal but 0.35 m beside it, aligned with the route (a
    front held at the end wall, off the mark): no turn is left, and the leader pulls its own end
    sideways onto the goal line instead of only aiming the object's axis (pure pursuit pushed
    along the axis, ~0 N sideways, and the team stayed off the mark until the timeout)."""
    person, wrench = _steering_against_a_held_object(3.0, 0.35, 0.5)
    pull = min(person.params.arm_stiffness * 0.35, person.params.max_force)
    assert wrench[1] < -0.8 * pull  # toward the goal line, nearly the arm's full pull
    assert abs(wrench[0]) < 0.2 * abs(wrench[1])  # not along the axis


# ------------------------------------------------------------------------ walls, stalls, partners

_QUIET = {"noise_std": 0.0, "sway_amplitude": 0.0, "bob_amplitude": 0.0, "speed_noise": 0.0}


def _straight_person(walls=None, **changes) -> tuple[Person, object, Route]:
    obj = object_preset("container")
    route = Route(np.array([[0.0, 0.0], [6.0, 0.0]]), half_chord=0.5 * obj.grip_separation)
    params = PersonParams("x", **{**_QUIET, **changes})
    person = Person(params, route, obj, "A", DT, np.random.default_rng(0), walls=walls)
    return person, obj, route


def _moving(obj, x: float, y: float = 0.0, vx: float = 0.0, vy: float = 0.0):
    return object_state([x, y, obj.com_height, 0, 0, 0, 1], [vx, vy, 0, 0, 0, 0])


def test_a_person_keeps_its_body_off_a_wall_beside_it() -> None:
    """A wall 0.2 m beside the front carrier's body (radius 0.22: it overlaps): the hand target
    moves away from the wall by the overlap plus the clearance; without walls there is no push."""
    obj = object_preset("container")
    grip_x = obj.grip_offset("A")[0]
    body_x = grip_x + 0.6 * 0.35  # FRONT_REACH_FRACTION * arm_reach
    wall = np.array([[[body_x - 1.0, 0.2], [body_x + 1.0, 0.2]]])  # north of the body centre
    forces = {}
    for walls in (None, wall):
        person, obj, _ = _straight_person(
            walls=walls, start_delay=10.0, wall_clearance=0.1, arm_damping=0.0
        )
        state = _moving(obj, 0.0)
        person.reset(state)
        forces[walls is None] = person.update(0.0, state)
    assert forces[True][:2] == pytest.approx((0.0, 0.0), abs=1e-9)
    # overlap 0.02 m + clearance 0.1 m, pushed south (-y) at K = 400 N/m
    assert forces[False][1] == pytest.approx(-400.0 * 0.12, rel=1e-6)
    assert forces[False][0] == pytest.approx(0.0, abs=1e-9)


def test_a_stalled_leader_backs_off_and_then_tries_again() -> None:
    person, obj, _ = _straight_person(start_delay=0.0, reaction_delay=0.1)
    stuck = _moving(obj, 1.0)  # the object never moves (the team is blocked 1 m along the route)
    person.reset(stuck)
    for k in range(int(1.5 / DT)):
        person.update(k * DT, stuck)
    assert person.s > 1.05  # pushing its intent ahead of the blocked object
    for k in range(int(1.5 / DT), int(3.0 / DT)):
        person.update(k * DT, stuck)
    assert person.s < 0.9  # backed off behind the object: it pulls the object back
    fx = person.update(3.0, stuck)[0]
    assert fx < 0
    s_after = []
    for k in range(int(3.0 / DT) + 1, int(6.0 / DT)):
        person.update(k * DT, stuck)
        s_after.append(person.s)
    assert max(s_after) > 1.05  # and then walks on again (and backs off once more: still stuck)
    assert person.s < 0.9


def test_a_leader_takes_over_the_tempo_of_a_partner_that_agrees() -> None:
    """The object moves along the route at 1.0 m/s (faster than v_pref = 0.6): the leader adapts its
    tempo and keeps up (small force); the same motion 0.5 m off its path is not adopted."""
    results = {}
    for offset in (0.0, 0.5):
        person, obj, _ = _straight_person(
            start_delay=0.0, preferred_speed=0.6, max_speed=1.3, adapt_gain=1.0, agree_tolerance=0.2
        )
        person.reset(_moving(obj, 0.0, offset))
        forces = []
        for k in range(int(6.0 / DT)):
            t = k * DT
            fx, *_ = person.update(t, _moving(obj, 1.0 * t, offset, vx=1.0))
            forces.append(fx)
        results[offset] = (person.v_adapt, float(np.mean(forces[-200:])))
    v_adapt, f_agree = results[0.0]
    assert v_adapt > 0.3  # most of the 0.4 m/s difference taken over
    v_adapt_off, f_off = results[0.5]
    assert v_adapt_off == 0.0
    assert f_agree > f_off  # the adapted leader holds the object back less (f < 0: braking)


def test_a_partner_moving_along_the_path_is_the_leaders_go() -> None:
    person, obj, _ = _straight_person(start_delay=5.0, reaction_delay=0.1)
    person.reset(_moving(obj, 0.0))
    for k in range(40):  # 0.2 s standing, nobody moves
        person.update(k * DT, _moving(obj, 0.0))
    assert not person.started
    for k in range(40, 200):  # the partner starts the object along the route
        t = k * DT
        person.update(t, _moving(obj, 0.3 * (t - 0.2), vx=0.3))
    assert person.started and person.v > 0.0  # long before its own start delay of 5 s
    frozen, obj, _ = _straight_person(start_delay=5.0, reaction_delay=0.1, adapt_gain=0.0)
    frozen.reset(_moving(obj, 0.0))
    for k in range(200):
        t = k * DT
        frozen.update(t, _moving(obj, 0.3 * max(t - 0.2, 0.0), vx=0.3 if t > 0.2 else 0.0))
    assert not frozen.started  # without adaptation only its own start delay starts it


# ------------------------------------------------------------------------ closed loop


def test_the_study_trial_that_stalled_beside_the_goal_now_reaches_it(tmp_path) -> None:
    """`u02_robot_ahead_r1_compliance` of the default study (seed 0, the frozen cohort;
    Compliance-only, so no model): before the placing the team left the last turn 0.2 m north of
    the goal line, the robot's base reached the east wall and the trial ran to the timeout with the
    object beside the goal (`runs/study_v3`); with it the team reaches the goal (21.9 s in
    `runs/study_v4`, 22.3 s in `runs/study_v5` with the 200-400 N/m cohort)."""
    import dataclasses

    from proact.study.config import StudyConfig
    from proact.study.plan import plan_study
    from proact.study.trial import run_trial

    plan = plan_study(StudyConfig(max_time_s=35.0, controllers=("Compliance-only",)))
    job = next(j for j in plan.jobs if j.trial_id == "u02_robot_ahead_r1_compliance")
    result = run_trial(dataclasses.replace(job, path=str(tmp_path / "trial.parquet")))
    assert result["outcome"] == "goal", result["failure"]


def test_a_stalled_rear_leader_steering_its_partner_sidesteps_instead_of_backing_off() -> None:
    """The object held still 0.2 m left of a straight route: past the stall time the rear leader
    steering its partner keeps its intent (no back-off) and pushes only across the object (toward
    the route), no longer along its axis; before the stall it pushed forward too."""
    person, before = _steering_against_a_held_object(1.0, 0.2, 1.4)  # < the 1.5 s stall time
    assert before[0] > 5.0  # pushing the partner on along the axis (+x)
    s_stalled = person.s
    state = object_state([1.0, 0.2, person.obj.com_height, 0, 0, 0, 1], np.zeros(6))
    t0 = 1.4
    wrenches = [person.update(t0 + k * DT, state) for k in range(1, int(0.6 / DT))]
    after = wrenches[-1]
    assert person.s == pytest.approx(s_stalled, abs=0.05)  # held: no 0.3 m back-off
    assert after[1] < -5.0  # across the object, toward the route (-y)
    assert after[0] < 0.1 * abs(after[1])  # nothing forward along the axis


def test_a_stalled_rear_leader_with_its_end_at_a_wall_backs_off() -> None:
    """The same stall with a wall just behind the person's end face: its own end is not clear,
    so it backs off (its intent falls behind the object) instead of sidestepping."""
    obj = object_preset("container")
    route = Route(np.array([[0.0, 0.0], [3.0, 0.0]]), half_chord=0.5 * obj.grip_separation)
    face_x = 1.0 - 0.5 * obj.size[0]  # the person's (rear) end face, the object's centre at x = 1
    wall = np.array([[[face_x - 0.05, -1.0], [face_x - 0.05, 1.0]]])
    params = PersonParams("x", start_delay=0.0, wall_clearance=0.1, **_QUIET)
    person = Person(
        params, route, obj, "B", DT, np.random.default_rng(0), steers_partner=True, walls=wall
    )
    state = object_state([1.0, 0.2, obj.com_height, 0, 0, 0, 1], np.zeros(6))
    person.reset(state)
    for k in range(int(2.5 / DT)):
        person.update(k * DT, state)
    assert person.s < 1.0 - 0.1  # backed off behind where it stood at the stall


def test_a_person_keeps_its_half_of_the_object_off_a_wall_corner() -> None:
    """A wall ending 3 cm beside the long side of the front carrier's half of the object, far
    from its end-face corners and its body: the hand target moves away from the corner by the
    clearance less those 3 cm; a wall past the object's centre (the partner's half) gives no
    push."""
    obj = object_preset("container")
    half_w = 0.5 * obj.size[1]
    forces = {}
    for corner_x in (0.15, -0.15):  # own half (x > 0, end A) / partner's half
        wall = np.array([[[corner_x, half_w + 0.03], [corner_x, half_w + 1.0]]])  # runs north
        person, obj, _ = _straight_person(
            walls=wall, start_delay=10.0, wall_clearance=0.1, arm_damping=0.0
        )
        state = _moving(obj, 0.0)
        person.reset(state)
        forces[corner_x > 0] = person.update(0.0, state)
    # deficit 0.1 - 0.03 m, pushed south (-y) at K = 400 N/m
    assert forces[True][1] == pytest.approx(-400.0 * 0.07, rel=1e-6)
    assert forces[True][0] == pytest.approx(0.0, abs=1e-9)
    assert forces[False][:2] == pytest.approx((0.0, 0.0), abs=1e-9)


def _pulled_across(wall: np.ndarray) -> tuple[float, float]:
    """The front carrier's force on an object held 0.3 m south of its route (its hand target on
    the route pulls its end 0.3 m north), with `wall` in between."""
    person, obj, _ = _straight_person(
        walls=wall, start_delay=10.0, wall_clearance=0.1, arm_damping=0.0, max_force=1000.0
    )
    state = _moving(obj, 0.0, -0.3)
    person.reset(state)
    fx, fy, *_ = person.update(0.0, state)
    return fx, fy


def test_a_hand_target_across_a_wall_pulls_the_end_back_to_its_side() -> None:
    """A short wall on the route (y = 0) between the own end face's north corner now (y = -0.106)
    and where the hand target puts it (y = +0.194): the push brings that corner back to the wall's
    south side with the clearance (0.194 + 0.1 m south), instead of on through the wall."""
    grip_x = object_preset("container").grip_offset("A")[0]
    wall = np.array([[[0.0, 0.0], [grip_x + 0.06, 0.0]]])
    fx, fy = _pulled_across(wall)
    # the hand target is pushed 0.294 m south of the route: 0.006 m north of the grip, K = 400
    assert fy == pytest.approx(400.0 * (0.3 - 0.194 - 0.1), abs=1e-6)
    assert fx == pytest.approx(0.0, abs=1e-9)


def test_a_hand_target_swinging_a_side_over_a_wall_corner_pulls_it_back() -> None:
    """A wall ending 5 cm north of the route, beside the middle of the own half's long side: the
    hand target would carry that side (now at y = -0.106) over the corner (to y = +0.194). The
    push brings it back to the corner's south with the clearance (0.144 + 0.1 m)."""
    wall = np.array([[[0.17, 0.05], [0.17, 1.0]]])
    fx, fy = _pulled_across(wall)
    assert fy == pytest.approx(400.0 * (0.3 - 0.144 - 0.1), abs=1e-6)
    assert fx == pytest.approx(0.0, abs=1e-9)
