"""The person model: parameters, behaviours, route tables, speed profile and the wrench law."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from proact.geometry.polyline import fillet
from proact.sim.objects import list_object_presets, object_preset, preset_from_dict
from proact.sim.person import (
    BEHAVIOURS,
    GRAVITY,
    Behaviour,
    Person,
    PersonParams,
    Route,
    apply_behaviour,
    behaviour_by_name,
    object_state,
    speed_profile,
)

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
        a, b, c = p.size
        assert p.inertia[2] == pytest.approx(p.mass / 12 * (a * a + b * b))  # solid box
        assert p.weight_share("A") + p.weight_share("B") == pytest.approx(1.0)
        assert p.weight_share("A") == pytest.approx(0.5)  # symmetric grips


def test_unknown_preset_lists_valid_names() -> None:
    with pytest.raises(ValueError, match="stretcher") as exc:
        object_preset("sofa")
    assert "container" in str(exc.value) and "sofa" in str(exc.value)


def test_custom_preset_is_validated_with_source_and_field() -> None:
    box = preset_from_dict({"name": "box", "size": [0.5, 0.4, 0.3], "mass": 5.0}, source="objs.yaml: objects[0]")
    assert box.grip_offset("A") == (0.25, 0.0, 0.0) and box.inertia[0] == pytest.approx(5 / 12 * (0.16 + 0.09))
    with pytest.raises(ValueError, match=r"objs.yaml: objects\[1\]: field 'mass' must be positive"):
        preset_from_dict({"name": "bad", "size": [0.5, 0.4, 0.3], "mass": -1.0}, source="objs.yaml: objects[1]")
    with pytest.raises(ValueError, match="objs.yaml: field 'size' must be positive"):
        preset_from_dict({"name": "bad", "size": [0.5, 0.0, 0.3], "mass": 1.0}, source="objs.yaml")
    with pytest.raises(ValueError, match="objs.yaml: missing field 'mass'"):
        preset_from_dict({"name": "bad", "size": [0.5, 0.4, 0.3]}, source="objs.yaml")
    with pytest.raises(ValueError, match="grip_offset_b"):
        preset_from_dict({"name": "bad", "size": [0.5, 0.4, 0.3], "mass": 1.0, "grip_offset_b": [0.1, 0, 0]})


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
    assert smooth.max_accel < base.max_accel and smooth.max_jerk < base.max_jerk and smooth.noise_std < base.noise_std
    assert careful.lookahead > base.lookahead and BEHAVIOURS["avoiding_obstacles"].clearance_margin > 0
    assert apply_behaviour(base, BEHAVIOURS["normal"]) == base
    with pytest.raises(ValueError, match="valid behaviours"):
        behaviour_by_name("sneakily")
    with pytest.raises(ValueError, match="speed_factor"):
        Behaviour("bad", speed_factor=0.0)


# --------------------------------------------------------------------------- route and speed


def _arc_route(radius: float = 1.0) -> np.ndarray:
    """3 m straight east, a 90 degree left turn of `radius`, 3 m straight north."""
    return fillet(np.array([[0.0, 0.0], [3.0 + radius, 0.0], [3.0 + radius, 3.0 + radius]]), radius, spacing=0.1)


def test_route_straight_lookup_and_projection() -> None:
    route = Route(np.array([[0.0, 0.0], [5.0, 0.0]]), half_chord=0.5)
    assert route.length == pytest.approx(5.0)
    x, y, tx, ty, psi, k = route.lookup(2.0)
    assert (x, y, tx, ty, psi, k) == pytest.approx((2.0, 0.0, 1.0, 0.0, 0.0, 0.0), abs=1e-9)
    s, _ = route.project(3.3, 0.4, hint=0)
    assert s == pytest.approx(3.3, abs=1e-9)
    assert route.lookup(-1.0)[0] == pytest.approx(0.0) and route.lookup(9.0)[0] == pytest.approx(5.0)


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
    assert np.all(cap[before] ** 2 <= math.sqrt(0.5 / 0.9) ** 2 + 2 * 0.5 * (s_arc - s[before]) + 1e-6)
    assert cap[0] == pytest.approx(1.3)  # far from the turn: the speed limit


# --------------------------------------------------------------------------- the wrench law


def _person(role: str = "leader", end: str = "A", **kw) -> tuple[Person, tuple]:
    obj = object_preset("stretcher")
    params = PersonParams("x", role=role, noise_std=0.0, sway_amplitude=0.0, bob_amplitude=0.0, speed_noise=0.0, **kw)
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
    far = object_state([-2.0, 1.5, 0.75, 0, 0, 0, 1], np.zeros(6))  # grip 2.5 m from the hand target
    fx, fy, fz, *_ = person.update(0.0, far)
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
    person, state = _person(role="follower", end="B", reaction_delay=0.1, start_delay=10.0)
    n_delay = round(0.1 / DT)
    # the object is pulled 5 cm forward (the partner pulls): the arm stretches at once ...
    pulled = object_state([0.05, 0.0, 0.75, 0, 0, 0, 1], np.zeros(6))
    hand0 = (person.hx, person.hy)
    fx0, *_ = person.update(0.0, pulled)
    assert fx0 == pytest.approx(person.params.arm_stiffness * -0.05, rel=1e-6)  # intrinsic, no delay
    for k in range(1, n_delay):
        person.update(k * DT, pulled)
        assert (person.hx, person.hy) == pytest.approx(hand0, abs=1e-12)  # ... the voluntary part waits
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
    # D_f dt / M_f = 800 * 0.8 * 0.005 / 0.5 = 6.4: explicit Euler would diverge, the exact step does not
    person, _ = _person(role="follower", end="B", arm_stiffness=800.0, follower_yield_time=0.8, follower_mass=0.5,
                        start_delay=100.0)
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
    path = fillet(np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 3.0]]), 0.6, spacing=0.1)  # arc from x = 0.4
    route = Route(path, half_chord=0.5 * obj.grip_separation)
    state = object_state([0.0, 0.0, obj.com_height, 0, 0, 0, 1], np.zeros(6))
    out = {}
    for steers in (False, True):
        params = PersonParams("x", noise_std=0.0, sway_amplitude=0.0, bob_amplitude=0.0, speed_noise=0.0,
                              start_delay=0.0)
        person = Person(params, route, obj, "B", DT, np.random.default_rng(0), steers_partner=steers)
        person.reset(state)
        for k in range(100):  # 0.5 s against an object held still: the intent advances
            wrench = person.update(k * DT, state)
        out[steers] = wrench
    assert abs(out[False][5]) < 0.5  # the plain leader: hardly any turning torque yet
    assert out[True][5] > 2.0 and out[True][5] > 5 * abs(out[False][5])  # steering: turning left
