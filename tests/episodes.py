"""Episodes driven by a constant command with the person holding on (test_episode,
test_collision_attribution)."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    import numpy as np

    from proact.robot.interface import RobotObservation
    from proact.sim.episode import Episode
    from proact.sim.person_params import PersonParams
    from proact.workspace import Workspace


def fixed_grip_episode(
    ws: Workspace, person: PersonParams, configuration: str, **kwargs: Any
) -> Episode:
    """``Episode(ws, person, configuration, **kwargs)``, reset, its person's agent a
    `FixedGripWrench` (its end of the object stays where the grip holds it: the object follows the
    robot)."""
    from proact.sim.episode import Episode
    from proact.sim.fixed_grip import FixedGripWrench

    ep = Episode(ws, person, configuration, **kwargs)
    ep.reset()
    ep.set_person_agent(FixedGripWrench(ep.obj, ep.person_end))
    return ep


def drive_to_the_end(ep: Episode, u: np.ndarray) -> RobotObservation:
    """Step `ep` with the command `u` until it ends; returns the last observation."""
    done = False
    while not done:
        obs, done, _ = ep.step(u)
    return obs
