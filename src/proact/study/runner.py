r"""The closed-loop pilot study (paper §V-B) in simulation: plan, run, resume, score, report.

**Design** (`plan_study`). ``users`` simulated persons, distinct from the training data's pairs,
each doing ``len(controllers) x len(configurations) x trials_per_condition`` trials (the paper:
3 x 2 x 3 = 18). Per user the controller order is a random permutation (seeded); the trials run
in ``trials_per_condition`` blocks, each block every configuration with every controller in the
user's order (``order`` numbers a user's trials). Object roll and pitch are held constant by the
controllers (`proact.control.transport`); the object is the paper's container.

**Users.** From the cohort (`proact.sim.cohort`): its explicit individuals that are in no
explicit pair and not in the training dataset, then new draws named ``u01, u02, …`` from their
own random stream (``SeedSequence([seed, 101])``). The dataset generator names its persons
``p01, p02, …`` and draws them from ``SeedSequence([seed, 0])``-derived streams; the study also
reads the training dataset's ``metadata.parquet`` (``training_data``, default ``data/default``)
and refuses any id in it.

**Seeds** (`numpy.random.SeedSequence`; common random numbers). The person's trial-to-trial
variation (`Cohort.trial_variant`) and the episode seed (person, sensor, mocap and odometry
noise) depend on (study seed, user, configuration, repetition) but *not* on the controller: the
three controllers meet the same person on the same day, so differences between them are not
drawn from different noise. The plan is deterministic and independent of the worker count.

**Runs** (`run_study`). Each trial builds an `Episode`, a `TransportController` (sources are
loaded once per worker process), runs it through `SimRobotInterface` to termination and writes
``OUT/trials/<trial_id>.parquet`` atomically (the episode log, plus ``study``, ``controller_info``
and ``timing`` in its metadata). **Resumable**: a trial whose log exists, finished, with the same
signature (settings, person, seed, model weights) is skipped; a log with another signature is an
error (use a new ``--out``). Adding users or repetitions to a finished study runs only the new
trials. Then ``OUT/records.parquet`` (+ ``.csv``; `proact.study.metrics`), ``OUT/table.md``,
``OUT/study.json`` and ``OUT/report.md`` (`proact.study.report.write_report`).

**Failures are attributed** (`proact.sim.collisions`): a record names the first collision's body
(base, arm, the object's robot or person end, the person), wall, time and contact point and
whether the robot caused it (``robot_caused``); ``failure`` says it in words, `failure_line`
adds the trial (``"u01 robot_ahead MPC: collision of the base with wall 7 (…) at 12.3 s"``). The
progress bar counts robot- and person-side collisions apart (``robot_collision``,
``person_collision``) and prints each failure's line as it comes.
"""

from __future__ import annotations

import hashlib
import json
import logging
import math
import platform
import sys
import time
from collections.abc import Callable, Iterable, Mapping
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from proact.control.factory import controller_slug
from proact.control.transport import ControllerParams
from proact.io_atomic import atomic_path, write_json, write_text
from proact.sim.collisions import collision_attribution, describe_collision, first_collision
from proact.study.config import StudyConfig

if TYPE_CHECKING:
    import pandas as pd

    from proact.control.params import QPParams
    from proact.sim.cohort import Cohort
    from proact.sim.person import PersonParams
    from proact.workspace import Workspace

__all__ = [
    "StudyPlan",
    "StudyResult",
    "TrialJob",
    "check_study_layout",
    "drive_episode",
    "failure_line",
    "failure_lines",
    "finished_log_meta",
    "plan_study",
    "records_json",
    "run_reduced_study",
    "run_study",
    "run_trial",
    "study_mpc_params",
    "study_records",
    "study_users",
    "training_person_ids",
]

log = logging.getLogger(__name__)

OBJECT = "container"  # the paper's pilot-study object
# SeedSequence stream keys (the dataset generator uses 0, 1, 2 under its own seed)
STREAM_USERS = 101
STREAM_ORDER = 102
STREAM_VARIANT = 103
STREAM_EPISODE = 104
FINISHED = ("goal", "collision", "grasp_loss", "timeout")
TRIALS_DIR = "trials"
STUDY_MPC_TIME_LIMIT_S = 1.0  # s per QP: see `study_mpc_params`


# --------------------------------------------------------------------------- users


def training_person_ids(dataset: str | Path | None) -> set[str] | None:
    """Person ids of a generated dataset (its ``metadata.parquet``, column ``persons``, ``;``
    separated); None when there is no such dataset."""
    if dataset is None:
        return None
    path = Path(dataset) / "metadata.parquet"
    if not path.is_file():
        return None
    import pandas as pd

    meta = pd.read_parquet(path, columns=["persons"])
    return {p for cell in meta["persons"].astype(str) for p in cell.split(";") if p}


def study_users(
    cohort: Cohort, n: int, seed: int, exclude: Iterable[str] = ()
) -> list[PersonParams]:
    """`n` study users (role leader): the cohort's explicit individuals in no explicit pair and not
    in `exclude`, then new draws ``u01, u02, …`` from the study's own stream."""
    excluded = set(exclude)
    in_pairs = {pid for _, lead, follow in cohort.pairs for pid in (lead, follow)}
    out = [
        p.replace(role="leader")
        for p in cohort.individuals
        if p.person_id not in in_pairs and p.person_id not in excluded
    ][: int(n)]
    used = {p.person_id for p in cohort.individuals} | excluded
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), STREAM_USERS]))
    k = 1
    while len(out) < n:
        pid = f"u{k:02d}"
        k += 1
        if pid in used:
            continue
        out.append(cohort.draw_person(rng, pid, role="leader"))
    return out


# --------------------------------------------------------------------------- plan


@dataclass(frozen=True)
class TrialJob:
    """One trial, self-contained and picklable (what a worker needs)."""

    trial_id: str
    user_index: int
    user: str
    controller: str
    configuration: str
    repetition: int  # 1-based
    order: int  # position in the user's sequence, 1-based
    seed: int  # episode seed
    person: PersonParams  # this trial's variant of the user
    workspace: Workspace
    max_time_s: float
    checkpoint: str | None
    backend: str
    log_every: int
    path: str  # where the log goes
    signature: str
    model_sha256: str | None = None  # the weights PROACT must load (the plan's)
    qp: QPParams | None = None  # every controller's QP (StudyConfig.qp_params); None: the paper's
    prediction_perturbation: float = (
        0.0  # std of the noise on PROACT's predictions (sensitivity runs)
    )

    def describe(self) -> dict[str, Any]:
        return {
            "trial_id": self.trial_id,
            "user": self.user,
            "user_index": self.user_index,
            "controller": self.controller,
            "configuration": self.configuration,
            "repetition": self.repetition,
            "order": self.order,
            "seed": self.seed,
        }


@dataclass(frozen=True)
class StudyPlan:
    config: StudyConfig
    users: list[PersonParams]
    controller_orders: dict[str, list[str]]
    jobs: list[TrialJob]
    settings_signature: dict[str, Any]
    training_ids: set[str] | None
    out: Path


def _seed(*keys: int) -> int:
    return int(np.random.SeedSequence([int(k) for k in keys]).generate_state(1, dtype=np.uint32)[0])


def _weights_sha(checkpoint: Path | None) -> str | None:
    if checkpoint is None:
        return None
    cfg = json.loads((checkpoint / "config.json").read_text(encoding="utf-8"))
    sha = cfg.get("weights_sha256")
    if sha:
        return str(sha)
    weights = checkpoint / str(cfg.get("weights_file", "best.safetensors"))
    return hashlib.sha256(weights.read_bytes()).hexdigest() if weights.is_file() else None


def study_mpc_params():
    """The MPC's parameters in the study: the defaults with the offline QP time limit (1 s per
    QP instead of 20 ms), so that a trial does not depend on how loaded the machine is --
    simulated time does not pass while the solver runs. The solve times are recorded per trial
    (``controller_info.timing``) to judge the real-time budget separately."""
    import dataclasses

    from proact.planning.mpc import MPCParams

    return dataclasses.replace(MPCParams(), time_limit_s=STUDY_MPC_TIME_LIMIT_S)


#: The parts of the package a trial's outcome depends on: their files' contents enter the settings
#: signature, so a changed person model, robot description or controller never resumes old trials.
_TRIAL_CODE = ("geometry", "workspace", "robot", "control", "planning", "learning", "sim")


def trial_code_sha256() -> str:
    """SHA-256 over the source files (.py, .urdf, .yaml) of `_TRIAL_CODE`, in path order."""
    root = Path(__file__).resolve().parent.parent
    h = hashlib.sha256()
    for part in _TRIAL_CODE:
        base = root / part
        files = (
            [base]
            if base.is_file()
            else sorted(
                f
                for f in base.rglob("*")
                if f.suffix in (".py", ".urdf", ".yaml") and "__pycache__" not in f.parts
            )
        )
        for f in files:
            h.update(f.relative_to(root).as_posix().encode())
            h.update(b"\0")
            h.update(f.read_bytes())
    return h.hexdigest()


def _settings_signature(
    config: StudyConfig, workspace: Workspace, checkpoint: Path | None
) -> dict[str, Any]:
    from proact import __version__

    return {
        "proact": __version__,
        "trial_code_sha256": trial_code_sha256(),
        "workspace": workspace.to_dict(),
        "object": OBJECT,
        "max_time_s": config.max_time_s,
        "log_every": config.log_every,
        "controller_params": ControllerParams().to_dict(),
        "qp_params": asdict(config.qp_params()),
        "mpc_params": study_mpc_params().to_dict(),
        "model_weights_sha256": _weights_sha(checkpoint),
        "backend": config.backend,
        "prediction_perturbation": config.prediction_perturbation,
    }


def _digest(obj: Any) -> str:
    return hashlib.sha256(json.dumps(obj, sort_keys=True, default=str).encode()).hexdigest()[:20]


def plan_study(config: StudyConfig) -> StudyPlan:
    """The deterministic trial plan of `config` (see the module docstring)."""
    workspace = config.workspace()
    if workspace.reference_path is None:
        workspace = workspace.with_reference_path(workspace.reference_path_or_plan())
    cohort = config.load_cohort()
    checkpoint = config.checkpoint_dir()
    training = training_person_ids(config.training_data)
    users = study_users(cohort, config.users, config.seed, exclude=training or ())
    clash = sorted({u.person_id for u in users} & (training or set()))
    if clash:  # study_users excludes them; a guard against a future change of the drawing
        raise ValueError(
            f"study users {clash} are persons of the training data {config.training_data}"
        )
    settings = _settings_signature(config, workspace, checkpoint)
    settings_digest = _digest(settings)
    out = Path(config.out)
    jobs: list[TrialJob] = []
    orders: dict[str, list[str]] = {}
    for ui, user in enumerate(users):
        rng = np.random.default_rng(np.random.SeedSequence([config.seed, STREAM_ORDER, ui]))
        order = [config.controllers[i] for i in rng.permutation(len(config.controllers))]
        orders[user.person_id] = order
        k = 0
        for rep in range(config.trials_per_condition):
            for ci, configuration in enumerate(config.configurations):
                variant_rng = np.random.default_rng(
                    np.random.SeedSequence([config.seed, STREAM_VARIANT, ui, ci, rep])
                )
                person = cohort.trial_variant(user, variant_rng)
                seed = _seed(config.seed, STREAM_EPISODE, ui, ci, rep)
                for controller in order:
                    k += 1
                    trial_id = (
                        f"{user.person_id}_{configuration}_r{rep + 1}_{controller_slug(controller)}"
                    )
                    sig = _digest(
                        {
                            "settings": settings_digest,
                            "person": person.to_dict(),
                            "seed": seed,
                            "controller": controller,
                            "configuration": configuration,
                            "trial_id": trial_id,
                        }
                    )
                    jobs.append(
                        TrialJob(
                            trial_id=trial_id,
                            user_index=ui,
                            user=user.person_id,
                            controller=controller,
                            configuration=configuration,
                            repetition=rep + 1,
                            order=k,
                            seed=seed,
                            person=person,
                            workspace=workspace,
                            max_time_s=config.max_time_s,
                            checkpoint=str(checkpoint)
                            if (checkpoint is not None and controller == "PROACT")
                            else None,
                            backend=config.backend,
                            log_every=config.log_every,
                            path=str((out / TRIALS_DIR / f"{trial_id}.parquet").resolve()),
                            signature=sig,
                            model_sha256=settings["model_weights_sha256"]
                            if controller == "PROACT"
                            else None,
                            qp=config.qp_params(),
                            prediction_perturbation=config.prediction_perturbation
                            if controller == "PROACT"
                            else 0.0,
                        )
                    )
    return StudyPlan(config, users, orders, jobs, settings, training, out)


def check_study_layout(plan: StudyPlan) -> Any:
    """The layout checks (`proact.workspace.team_check`) for the plan's trials: their persons,
    configurations and object, on the plan's layout and route, as the episodes will place them.
    A layout that cannot work raises ValueError (every error, naming the layout file, the field and
    the values); each warning (a shifted start, a tight place) is a `LayoutWarning`. Returns the
    `TeamCheck`."""
    from proact.workspace.team_check import check_team_fit, emit_warnings

    if not plan.jobs:
        return None
    workspace = plan.jobs[0].workspace
    check = check_team_fit(
        workspace,
        configurations=tuple(plan.config.configurations),
        object_preset=OBJECT,
        persons=[j.person for j in plan.jobs],
    )
    if check.errors:
        raise ValueError(
            f"layout {plan.config.layout!r}: the team cannot use it; no trial was run:\n"
            + "\n".join(f"  {f.message}" for f in check.errors)
        )
    emit_warnings(check)
    return check


# --------------------------------------------------------------------------- one trial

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
        before = _weights_sha(Path(checkpoint)) if model_sha256 is not None and checkpoint else None
        source = make_source(
            controller,
            checkpoint,
            backend=backend,
            mpc_params=study_mpc_params() if controller == "MPC" else None,
        )
        if model_sha256 is not None and checkpoint:
            after = _weights_sha(Path(checkpoint))
            if not (before == after == model_sha256):
                raise ValueError(
                    f"checkpoint {checkpoint}: its weights changed since the study was planned "
                    f"(sha256 {model_sha256[:12]}… planned, {str(after)[:12]}… now); a training run "
                    "writing there? Point --checkpoint at a finished model"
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
        "failure": _failure_detail(trial_log.meta),
        "collision_body": first["body"] if first else None,
        "robot_caused": first["robot_caused"] if first else False,
        **timing,
    }


# --------------------------------------------------------------------------- records


def _failure_detail(meta: Mapping[str, Any]) -> str:
    """Where a trial failed, in words: its first collision (attributed, `describe_collision`) or
    grasp loss, else a timeout; "" for a success."""
    for e in meta.get("events", []):
        if e.get("kind") == "collision":
            return describe_collision(collision_attribution(e))
        if e.get("kind") == "grasp_loss":
            return f"grasp loss ({e.get('detail', '')}) at {float(e['t']):.1f} s"
    if meta.get("termination") == "timeout":
        return f"timeout at {float(meta.get('duration_s') or 0.0):.1f} s"
    return ""


def _collision_outcome(outcome: str, robot_caused: bool | None) -> str:
    """The progress bar's name of an outcome: a collision by the side that caused it."""
    if outcome != "collision" or robot_caused is None:
        return outcome
    return "robot_collision" if robot_caused else "person_collision"


def failure_line(row: Mapping[str, Any]) -> str:
    """``"<user> <configuration> <controller>: <failure>"`` of a record (or a `run_trial` result)."""
    detail = row.get("failure") or str(row.get("outcome", "failed"))
    return f"{row.get('user')} {row.get('configuration')} {row.get('controller')}: {detail}"


def failure_lines(records: pd.DataFrame) -> list[str]:
    """`failure_line` of every failed trial of `records`, in user, controller, configuration order."""
    failed = records[~records["success"].astype(bool)]
    keys = [
        c for c in ("user", "controller", "configuration", "order", "trial") if c in failed.columns
    ]
    return [failure_line(r) for r in failed.sort_values(keys).to_dict(orient="records")]


def study_records(paths: Iterable[str | Path]) -> pd.DataFrame:
    """The records of study logs: `proact.study.metrics.trial_record` (user, controller,
    configuration, trial, success, outcome, the metrics, the first collision's attribution:
    ``collision_body``, ``collision_wall``, ``collision_wall_name``, ``collision_t``,
    ``collision_x``/``_y``, ``robot_caused``, ``n_collisions``) plus the plan (user_index,
    repetition, order, seed), the trial's duration, where it failed in words (``failure``) and
    timings and the controller's event counts."""
    import pandas as pd

    from proact.sim.trial_log import read_trial_log
    from proact.study.metrics import metrics_from_log, trial_record

    rows = []
    for p in paths:
        lg = read_trial_log(p)
        row = trial_record(lg, metrics_from_log(lg))
        meta = lg.meta
        study = meta.get("study", {})
        info = meta.get("controller_info", {})
        timing = meta.get("timing", {})
        counts = info.get("event_counts", {})
        row.update(
            {
                "user_index": study.get("user_index"),
                "repetition": study.get("repetition"),
                "order": study.get("order"),
                "seed": meta.get("seed"),
                "duration_s": meta.get("duration_s"),
                "start_shift_m": meta.get("start_shift_m"),
                "failure": _failure_detail(meta),
                "wall_s": timing.get("wall_s"),
                "real_time_factor": timing.get("real_time_factor"),
                "source_mean_ms": 1e3
                * float(info.get("timing", {}).get("source_mean_s", math.nan)),
                "stale_predictions": counts.get("stale_prediction", 0),
                "non_finite_predictions": counts.get("non_finite_prediction", 0),
                "source_errors": counts.get("source_error", 0),
                "safety_stops": counts.get("safety_stop", 0),
                "path": str(p),
            }
        )
        rows.append(row)
    if not rows:
        raise ValueError("study_records: no trial logs")
    return pd.DataFrame(rows)


# --------------------------------------------------------------------------- the study


@dataclass
class StudyResult:
    out: Path
    records: pd.DataFrame
    table_markdown: str
    report_path: Path
    ran: list[dict[str, Any]] = field(default_factory=list)
    skipped: list[str] = field(default_factory=list)
    wall_s: float = 0.0

    @property
    def trials_per_minute(self) -> float:
        return 60.0 * len(self.ran) / self.wall_s if self.ran and self.wall_s > 0 else math.nan


def _versions() -> dict[str, str]:
    try:
        from proact.study.report import package_versions

        return package_versions()
    except ImportError:
        from importlib import metadata

        from proact import __version__

        out = {"proact": __version__, "python": platform.python_version()}
        for dist in (
            "numpy",
            "scipy",
            "pandas",
            "mujoco",
            "torch",
            "pin",
            "qpsolvers",
            "daqp",
            "osqp",
            "onnxruntime",
        ):
            try:
                out[dist] = metadata.version(dist)
            except metadata.PackageNotFoundError:
                out[dist] = "not installed"
        return out


def _settings(plan: StudyPlan) -> dict[str, Any]:
    cfg = plan.config
    return {
        "title": "PROACT closed-loop pilot study (simulation)",
        "config": cfg.to_dict(),
        "seed": cfg.seed,
        "n_trials": len(plan.jobs),
        "users": {u.person_id: u.to_dict() for u in plan.users},
        "controller_orders": plan.controller_orders,
        "training_data_checked": plan.training_ids is not None,
        "training_persons": len(plan.training_ids) if plan.training_ids is not None else None,
        "checkpoint": plan.jobs[0].checkpoint if plan.jobs else None,
        "model_weights_sha256": plan.settings_signature["model_weights_sha256"],
        "controller_params": plan.settings_signature["controller_params"],
        "object": OBJECT,
        "layout": plan.settings_signature["workspace"].get("name"),
    }


def _plain_report(
    out: Path, records: pd.DataFrame, settings: Mapping[str, Any], table_md: str
) -> Path:
    """report.md without figures, for when `proact.study.report` is not available."""
    from proact.study.stats import significance_markdown, study_tests

    try:
        tests_md = significance_markdown(study_tests(records))
    except ValueError as exc:
        tests_md = f"No tests: {exc}"
    versions = _versions()
    parts = [
        f"# {settings.get('title', 'PROACT study')}",
        "",
        "## Table I",
        "",
        table_md,
        "",
        "## Significance tests",
        "",
        tests_md,
        "",
        "## Settings",
        "",
        "```json",
        json.dumps(dict(settings), indent=2, default=str),
        "```",
        "",
        "## Versions",
        "",
    ]
    parts += [f"- {k}: {v}" for k, v in versions.items()]
    parts += [
        "",
        f"Platform: {platform.platform()}.",
        "",
        "## Seed",
        "",
        f"`{settings.get('seed')}`",
        "",
    ]
    path = out / "report.md"
    write_text(path, "\n".join(parts))
    return path


def _write_records(out: Path, records: pd.DataFrame) -> None:
    with atomic_path(out / "records.parquet") as tmp:
        records.to_parquet(tmp, index=False)
    with atomic_path(out / "records.csv") as tmp:
        records.to_csv(tmp, index=False)


def run_study(
    config: StudyConfig,
    *,
    progress: bool = True,
    on_result: Callable[[dict[str, Any]], None] | None = None,
    report: bool = True,
    rerun_stale: bool = False,
) -> StudyResult:
    """Run (or resume) the study of `config`; see the module docstring for what it writes.
    A finished trial log made with other settings raises ValueError, or with `rerun_stale` the
    trial is run again (its log replaced atomically; the main job's choice, where nothing is
    lost by it)."""
    from proact.study.executors import make_executor
    from proact.study.table import study_report_markdown

    plan = plan_study(config)
    check_study_layout(
        plan
    )  # before any trial: a layout that cannot work raises, a marginal one warns
    out = plan.out
    (out / TRIALS_DIR).mkdir(parents=True, exist_ok=True)
    todo: list[TrialJob] = []
    skipped: list[str] = []
    stale = 0
    for job in plan.jobs:
        meta = finished_log_meta(job.path)
        if meta is None:
            todo.append(job)
            continue
        old = meta.get("study", {}).get("signature")
        if old != job.signature:
            if rerun_stale:
                todo.append(job)
                stale += 1
                continue
            raise ValueError(
                f"{job.path}: this trial log was made with other settings (signature {old!r}, now "
                f"{job.signature!r}: layout, cohort, seed, max_time_s, model or code version changed); "
                "use a new --out or remove the old trials"
            )
        skipped.append(job.trial_id)
    if stale:
        print(
            f"study: {stale} trial log(s) in {out} were made with other settings (code, model or "
            "layout changed): running them again",
            file=sys.stderr,
        )
    settings = _settings(plan)
    write_json(
        out / "study.json",
        {**settings, "versions": _versions(), "trials": [j.describe() for j in plan.jobs]},
    )
    # longest trials first (PROACT loads a model, MPC solves a QP at 20 Hz): a shorter tail
    rank = {"PROACT": 0, "MPC": 1}
    todo.sort(key=lambda j: (rank.get(j.controller, 2), j.user_index, j.order))
    ran: list[dict[str, Any]] = []
    wall0 = time.perf_counter()
    if todo:
        bar = None
        if progress:
            from tqdm import tqdm

            bar = tqdm(
                total=len(plan.jobs),
                initial=len(skipped),
                unit="trial",
                desc="study",
                dynamic_ncols=True,
            )
        outcomes: dict[str, int] = {"robot_collision": 0, "person_collision": 0}
        executor = make_executor(
            config.executor, min(config.n_workers(), len(todo)), config.ray_address
        )
        try:
            for result in executor.map(run_trial, todo):
                ran.append(result)
                key = _collision_outcome(result["outcome"], result.get("robot_caused"))
                outcomes[key] = outcomes.get(key, 0) + 1
                if bar is not None:
                    if result["outcome"] != "goal":
                        bar.write(failure_line(result))
                    bar.set_postfix(outcomes, refresh=False)
                    bar.update(1)
                if on_result is not None:
                    on_result(result)
        finally:
            executor.close()
            if bar is not None:
                bar.close()
    wall_s = time.perf_counter() - wall0
    records = study_records([j.path for j in plan.jobs])
    _write_records(out, records)
    table_md = study_report_markdown(records, controllers=[c for c in config.controllers])
    write_text(out / "table.md", table_md)
    run_info = {
        "ran": len(ran),
        "skipped": len(skipped),
        "wall_s": wall_s,
        "trials_per_minute": 60.0 * len(ran) / wall_s if ran and wall_s > 0 else None,
        "workers": config.n_workers(),
        "executor": config.executor,
    }
    write_json(
        out / "study.json",
        {
            **settings,
            "versions": _versions(),
            "last_run": run_info,
            "trials": [j.describe() for j in plan.jobs],
        },
    )
    report_path = out / "report.md"
    if report:
        report_settings = {**settings, "last_run": run_info}
        try:
            from proact.study.report import write_report
        except ImportError:
            report_path = _plain_report(out, records, report_settings, table_md)
        else:
            report_path = write_report(
                out,
                records,
                settings=report_settings,
                log_paths={j.trial_id: j.path for j in plan.jobs},
                seed=config.seed,
                controllers=list(config.controllers),
            )
    return StudyResult(out, records, table_md, Path(report_path), ran, skipped, wall_s)


def run_reduced_study(
    out_dir: str | Path,
    users: int = 2,
    trials_per_condition: int = 1,
    *,
    checkpoint: str | Path | None = None,
    workers: int | None = None,
    seed: int = 0,
    max_time_s: float = 60.0,
    progress: bool = True,
) -> tuple[str, Path]:
    """The main job's reduced study (default 2 users x 6 trials with the shipped default model):
    returns Table I as Markdown and the report path. Resumes like `run_study`; trials made with
    other settings (an older checkout) are run again."""
    config = StudyConfig(
        users=users,
        trials_per_condition=trials_per_condition,
        out=str(out_dir),
        checkpoint=None if checkpoint is None else str(checkpoint),
        workers=workers,
        seed=seed,
        max_time_s=max_time_s,
    )
    result = run_study(
        config, progress=progress, rerun_stale=True
    )  # a demo after an update just reruns
    return result.table_markdown, result.report_path


def records_json(records: pd.DataFrame) -> list[dict[str, Any]]:
    """Records as JSON-ready dicts (NaN → None)."""
    out = []
    for row in records.to_dict(orient="records"):
        out.append(
            {
                k: (
                    None
                    if isinstance(v, float) and not math.isfinite(v)
                    else (v.item() if isinstance(v, np.generic) else v)
                )
                for k, v in row.items()
            }
        )
    return out
