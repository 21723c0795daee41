"""A carrier steps aside from a wall: `proact.sim.placement.stepped_body_centre`."""

from __future__ import annotations

import math

import numpy as np
import pytest

from proact.sim.placement import BODY_TURN_MAX, carrier_body_centre, stepped_body_centre
from proact.sim.wall_proximity import WallProximity

REACH, RADIUS, CLEAR = 0.35, 0.22, 0.1


def step(grip, axis, walls, end="B", previous=0.0):
    return stepped_body_centre(
        grip[0],
        grip[1],
        axis[0],
        axis[1],
        end,
        REACH,
        RADIUS,
        CLEAR,
        WallProximity(walls),
        previous,
    )


def test_far_from_walls_the_body_stands_on_the_axis() -> None:
    walls = np.array([[[-5.0, -5.0], [5.0, -5.0]]])
    x, y, turn = step((0.0, 0.0), (1.0, 0.0), walls)
    assert (x, y, turn) == (*carrier_body_centre(0.0, 0.0, 1.0, 0.0, "B", REACH), 0.0)


def test_the_body_turns_away_from_a_wall_by_the_smallest_turn_that_clears_it() -> None:
    # the object heads east, the rear carrier 0.35 m behind its grip; a wall 0.29 m south of the
    # body's place on the axis (0.07 m clearance): it must turn north (counter-clockwise about the
    # grip moves a point behind it south, so the turn is clockwise, negative)
    walls = np.array([[[-3.0, -0.29], [3.0, -0.29]]])
    x, y, turn = step((0.0, 0.0), (1.0, 0.0), walls)
    assert turn < 0.0
    clearance = y + 0.29 - RADIUS
    assert clearance >= CLEAR - 1e-12
    # the smallest such turn: one step less would not clear
    smaller = turn + math.radians(2.5)
    assert REACH * math.sin(-smaller) + 0.29 - RADIUS < CLEAR
    assert math.hypot(x, y) == pytest.approx(REACH)  # still the arm's reach from the grip


def test_between_two_walls_it_keeps_the_side_it_took_and_else_does_its_best() -> None:
    # walls north and south at the same distance: either side is equally good (neither clears)
    walls = np.array([[[-3.0, -0.3], [3.0, -0.3]], [[-3.0, 0.3], [3.0, 0.3]]])
    _, _, turn = step((0.0, 0.0), (1.0, 0.0), walls)
    assert turn == 0.0  # no turn helps: the farthest from both walls is on the axis
    # a wall only to the north-west: the body turns south; a tie of two sides keeps the previous
    walls = np.array([[[-3.0, 0.3], [3.0, 0.3]]])
    _, _, turn = step((0.0, 0.0), (1.0, 0.0), walls)
    assert 0.0 < turn <= BODY_TURN_MAX
    # a wall in line behind the body (head-on): the turns on both sides are equal; the previous
    # side wins the tie
    walls = np.array([[[-0.66, -1.0], [-0.66, 1.0]]])
    _, _, left = step((0.0, 0.0), (1.0, 0.0), walls, previous=0.1)
    _, _, right = step((0.0, 0.0), (1.0, 0.0), walls, previous=-0.1)
    assert left == pytest.approx(-right) and left > 0.0


def test_a_wall_too_close_for_any_turn_gives_the_farthest_place() -> None:
    walls = np.array([[[-3.0, -0.1], [3.0, -0.1]]])
    _, y, turn = step((0.0, 0.0), (1.0, 0.0), walls)
    assert turn == pytest.approx(-BODY_TURN_MAX)
    assert y == pytest.approx(REACH * math.sin(BODY_TURN_MAX))


def test_the_front_carrier_steps_aside_too() -> None:
    walls = np.array([[[-3.0, -0.25], [3.0, -0.25]]])
    x, y, turn = step((0.0, 0.0), (1.0, 0.0), walls, end="A")
    assert turn > 0.0 and x > 0.0 and y + 0.25 - RADIUS >= CLEAR - 1e-12


def test_an_episode_places_the_person_stepped_aside_near_partition_a() -> None:
    """The object heading west in the middle lane just north of partition A (its north face at
    y = 1.95 m): the rigid body 0.35 m behind the grip would stand 0.05 m from the face, so the
    episode's person turns about its grip and keeps its clearance."""
    from proact.sim.episode import Episode
    from proact.sim.person_params import PersonParams
    from proact.sim.placement import person_centre
    from proact.workspace import builtin_workspace

    params = PersonParams(arm_reach=0.35, body_radius=0.22, wall_clearance=0.1)
    ep = Episode(builtin_workspace("evaluation"), params, "robot_ahead", seed=0, max_time_s=1.0)
    ep.reset()
    yaw = math.radians(165.0)  # heading west, the rear (east) end swung south
    c, s = math.cos(yaw), math.sin(yaw)
    # the person holds end B: its grip lies behind the centre (east); pick the centre so that the
    # rigid body centre lies 0.27 m north of the face
    gx_off, gy_off, _ = ep.obj.grip_offset("B")
    rigid_x, rigid_y = 2.0, 1.95 + 0.27
    back = -params.arm_reach  # body = grip + back * axis
    gx, gy = rigid_x - back * c, rigid_y - back * s
    px, py = gx - (c * gx_off - s * gy_off), gy - (s * gx_off + c * gy_off)
    R = (c, -s, 0.0, s, c, 0.0)
    assert person_centre(ep.obj, "B", params.arm_reach, px, py, *R) == pytest.approx(
        (rigid_x, rigid_y)
    )
    x, y = ep._person_xy(px, py, *R)
    assert y - 1.95 - params.body_radius >= params.wall_clearance - 1e-9
    assert math.hypot(x - gx, y - gy) == pytest.approx(params.arm_reach)
