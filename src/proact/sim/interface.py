"""The simulator's implementation of `proact.robot.interface.RobotInterface`.

`RobotInterface` and `RobotObservation` (what a real robot offers a controller) live in the robot
layer; this module only binds them to a simulated `Episode`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from numpy.typing import ArrayLike

from proact.robot.interface import RobotObservation

if TYPE_CHECKING:
    from proact.sim.episode import Episode

__all__ = ["SimRobotInterface"]


class SimRobotInterface:
    """`RobotInterface` on a simulated `Episode`: `send` executes the command for one control
    period (the simulated robot advances 2 ms), `read` returns the observation after it.

    ``done`` and ``info`` hold the episode's termination state after each `send`; sending after
    the episode is over raises RuntimeError (as a real robot refuses commands after a protective
    stop until it is reset).
    """

    def __init__(self, episode: Episode) -> None:
        self.episode = episode
        self._obs = episode.observation()
        self.done = False
        self.info: dict = {}

    def read(self) -> RobotObservation:
        return self._obs

    def send(self, u: ArrayLike) -> None:
        self._obs, self.done, self.info = self.episode.step(u)
