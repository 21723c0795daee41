"""The study's three controllers (paper §V-B) as `TransportController` objects.

Compliance-only, MPC and PROACT "share the same admittance layer and whole-body QP but differ in
how they generate the nominal end-effector twist": `make_source` builds the twist source of each,
`make_controller` the whole stack for a workspace. The study (`proact.study`), the benchmarks and
the robot bridge (`proact.ros2`) build their controllers here, so all run the same objects.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from numpy.typing import ArrayLike

from proact.control.low_level import LowLevelController
from proact.control.params import QPParams
from proact.control.transport import ControllerParams, TransportController
from proact.errors import InputError
from proact.planning.sources import TwistSource, Zero
from proact.robot.model import RobotModel
from proact.workspace import Workspace

__all__ = [
    "CONTAINER_SIZE_M",
    "CONTROLLERS",
    "controller_slug",
    "make_controller",
    "make_source",
]

#: The study's controllers in the paper's order (Table I); same names as `proact.study.table`.
CONTROLLERS = ("Compliance-only", "MPC", "PROACT")
_SLUGS = {"Compliance-only": "compliance", "MPC": "mpc", "PROACT": "proact"}

#: (x, y, z) in m of the pilot study's container, the carried object when the caller names none.
#: The same numbers as the simulator's ``"container"`` preset (`proact.sim.objects`; a test keeps
#: the two equal): held here because the control layer must not import the simulator.
CONTAINER_SIZE_M = (0.678, 0.388, 0.464)


def controller_slug(name: str) -> str:
    """A file-name-safe short name of a controller (``"Compliance-only"`` → ``"compliance"``)."""
    try:
        return _SLUGS[name]
    except KeyError:
        raise InputError(
            f"controller: must be one of {', '.join(CONTROLLERS)}, got {name!r}"
        ) from None


def make_source(
    name: str,
    checkpoint: str | Path | None = None,
    *,
    backend: str = "auto",
    mpc_params: Any = None,
) -> TwistSource:
    """The twist source of controller `name`: `Zero` (Compliance-only), `MPC` or `Learned` from
    `checkpoint` (PROACT; one inference thread, the deployment setting)."""
    controller_slug(name)
    if name == "Compliance-only":
        return Zero()
    if name == "MPC":
        from proact.planning.mpc import MPC

        return MPC(mpc_params)
    if checkpoint is None:
        raise InputError(
            "PROACT needs a model checkpoint (a directory with config.json and best.safetensors)"
        )
    directory = Path(checkpoint)
    if not (directory / "config.json").is_file():
        raise FileNotFoundError(
            f"checkpoint {directory}: no config.json there (train one with `proact train`)"
        )
    from proact.planning.sources import Learned

    return Learned.from_checkpoint(directory, backend=backend, num_threads=1)


def make_controller(
    name: str,
    workspace: Workspace,
    *,
    checkpoint: str | Path | None = None,
    source: TwistSource | None = None,
    robot: RobotModel | None = None,
    params: ControllerParams | None = None,
    backend: str = "auto",
    mpc_params: Any = None,
    qp_params: QPParams | None = None,
    object_size: ArrayLike | None = None,
) -> TransportController:
    """The study controller `name` (`CONTROLLERS`) for `workspace`: its walls for the QP, its
    reference path (planned if the layout has none) and goal for the source. `source` overrides
    the source `make_source` would build (e.g. one loaded once per worker). `object_size` is the
    carried box's (x, y, z) in m (default: the study's container, `CONTAINER_SIZE_M`), whose
    grasped half the QP keeps off the walls."""
    controller_slug(name)
    src = (
        source
        if source is not None
        else make_source(name, checkpoint, backend=backend, mpc_params=mpc_params)
    )
    low = LowLevelController(robot=robot, walls=workspace.walls, qp=qp_params)
    return TransportController(
        name,
        src,
        low,
        workspace.reference_path_or_plan(),
        workspace.goal,
        params=params,
        object_size=CONTAINER_SIZE_M if object_size is None else object_size,
    )
