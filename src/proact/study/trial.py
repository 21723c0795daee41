"""One trial of the closed-loop study: build the episode and the controller, run it to
termination and write its log (`run_trial`, module-level so process pools and Ray can ship
it); `finished_log_meta` tells a resumed study which trials are done.

Each trial builds an `Episode`, a `TransportController` (sources are loaded once per worker
process), runs it through `SimRobotInterface` to termination and writes
``OUT/trials/<trial_id>.parquet`` atomically (the episode log, plus ``study``,
``controller_info`` and ``timing`` in its metadata).
"""

from __future__ import annotations

import json
import math
import time
from pathlib import Path
from typing import Any

from proact.errors import DataFileError
from proact.sim.collisions import first_collision
from proact.study.plan import OBJECT, TrialJob, study_mpc_params, weights_sha256
from proact.study.records import failure_detail, final_object_xy

__all__ = [
    "FINISHED",
    "drive_episode",
    "finished_log_meta",
    "run_trial",
]

FINISHED = ("goal", "collision", "grasp_loss", "timeout")


_SOURCES: dict[
    tuple[str, str | None, str, str | None], Any
] = {}  # per process: loading a model takes seconds
_ROBOT: list[Any] = []


def _source(controller: str, checkpoint: str | None, backend: str, model_sha256: str | None = None):
    """The worker's source of `controller`, loaded once. With `model_sha256`, the checkpoint's
    weights must still be the plan's (a training run may replace them while a study runs)."""
    from proact.control.factory import make_source

    key = (controller, checkpoint, backend, model_sha256)
    if key not in _SOURCES:
        before = (
            weights_sha256(Path(checkpoint)) if model_sha256 is not None and checkpoint else None
        )
        source = make_source(
            controller,
            checkpoint,
            backend=backend,
            mpc_params=study_mpc_params() if controller == "MPC" else None,
        )
        if model_sha256 is not None and checkpoint:
            after = weights_sha256(Path(checkpoint))
            if not (before == after == model_sha256):
                raise DataFileError(
                    f"checkpoint {checkpoint}: its weights changed since the study was planned "
                    f"(sha256 {model_sha256[:12]}… planned, {str(after)[:12]}… now); a training "
                    "run writing there? Point --checkpoint at a finished model"
                )
        _SOURCES[key] = source
    return _SOURCES[key]


def _robot_model():
    from proact.robot.model import RobotModel

    if not _ROBOT:
        _ROBOT.append(RobotModel())
    return _ROBOT[0]


def finished_log_meta(path: str | Path) -> dict[str, Any] | None:
    """The metadata of a finished episode log at `path` (schema only, no data read), else None."""
    import pyarrow.parquet as pq

    from proact.sim.trial_log import EPISODE_META_KEY

    path = Path(path)
    if not path.is_file():
        return None
    try:
        raw = (pq.read_schema(path).metadata or {}).get(EPISODE_META_KEY)
        meta = json.loads(raw) if raw is not None else None
    except Exception:
        return None
    if not isinstance(meta, dict) or meta.get("termination") not in FINISHED:
        return None
    return meta


def drive_episode(episode: Any, controller: Any) -> dict[str, Any]:
    """Reset `episode` and run `controller` on it through `SimRobotInterface` to termination;
    returns the timings (s): wall clock, process CPU, simulated, the controller's share (its
    source included) and the source's, the rest (simulator), and the real-time factors."""
    from proact.sim.interface import SimRobotInterface

    wall0, cpu0 = time.perf_counter(), time.process_time()
    episode.reset()
    robot = SimRobotInterface(episode)
    controller.reset(robot.read())
    while not robot.done:
        robot.send(controller.step(robot.read()))
    wall_s, cpu_s = time.perf_counter() - wall0, time.process_time() - cpu0
    tm = controller.summary()["timing"]
    sim_s = float(episode.t)
    return {
        "wall_s": wall_s,
        "cpu_s": cpu_s,
        "simulated_s": sim_s,
        "ticks": tm["ticks"],
        "controller_s": tm["controller_total_s"],
        "source_s": tm["source_total_s"],
        "low_level_s": tm["low_level_mean_s"] * tm["ticks"] if tm["ticks"] else 0.0,
        "simulator_s": max(0.0, wall_s - tm["controller_total_s"]),
        "source_updates": tm["updates"],
        "source_p99_s": tm["source_p99_s"],
        "source_max_s": tm["source_max_s"],
        "real_time_factor": sim_s / wall_s if wall_s > 0 else math.nan,
        "real_time_factor_cpu": sim_s / cpu_s if cpu_s > 0 else math.nan,
    }


def run_trial(job: TrialJob) -> dict[str, Any]:
    """Run one trial to termination and write its log; returns a short result (timings, outcome).

    Module-level so process pools and Ray can ship it."""
    from proact.control.factory import make_controller
    from proact.sim.episode import Episode
    from proact.sim.trial_log import write_trial_log

    t_setup = time.perf_counter()
    source = _source(job.controller, job.checkpoint, job.backend, job.model_sha256)
    if job.prediction_perturbation > 0.0:
        from proact.planning.sources import Perturbed

        source = Perturbed(source, job.prediction_perturbation, seed=job.seed)
    robot_model = _robot_model()
    episode = Episode(
        job.workspace,
        job.person,
        job.configuration,
        OBJECT,
        seed=job.seed,
        max_time_s=job.max_time_s,
        controller_name=job.controller,
        log_every=job.log_every,
        robot=robot_model,
        trial_id=job.trial_id,
    )
    controller = make_controller(
        job.controller,
        job.workspace,
        source=source,
        robot=robot_model,
        qp_params=job.qp,
        object_size=episode.obj.size,
    )
    setup_s = time.perf_counter() - t_setup

    timing = {"setup_s": setup_s, **drive_episode(episode, controller)}
    summary = controller.summary()
    trial_log = episode.log()
    trial_log.meta["study"] = {**job.describe(), "signature": job.signature}
    trial_log.meta["controller_info"] = summary
    trial_log.meta["timing"] = timing
    write_trial_log(job.path, trial_log)
    first = first_collision(trial_log.meta["events"])
    return {
        **job.describe(),
        "outcome": trial_log.meta["termination"],
        "path": job.path,
        "skipped": False,
        "failure": failure_detail(trial_log.meta, final_object_xy(trial_log)),
        "collision_body": first["body"] if first else None,
        "robot_caused": first["robot_caused"] if first else False,
        **timing,
    }
