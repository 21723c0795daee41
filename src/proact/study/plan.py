r"""The closed-loop pilot study's trial plan (paper §V-B): users, controller orders, seeds,
signatures (`plan_study`), and the layout check before any trial (`check_study_layout`).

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
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Iterable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from proact.control.factory import controller_slug
from proact.control.transport import ControllerParams
from proact.errors import ConfigError
from proact.study.config import StudyConfig

if TYPE_CHECKING:
    from proact.control.params import QPParams
    from proact.sim.cohort import Cohort
    from proact.sim.person_params import PersonParams
    from proact.workspace import Workspace

__all__ = [
    "OBJECT",
    "TRIALS_DIR",
    "StudyPlan",
    "TrialJob",
    "check_study_layout",
    "plan_study",
    "study_mpc_params",
    "study_users",
    "training_person_ids",
    "trial_code_sha256",
]

OBJECT = "container"  # the paper's pilot-study object
# SeedSequence stream keys (the dataset generator uses 0, 1, 2 under its own seed)
STREAM_USERS = 101
STREAM_ORDER = 102
STREAM_VARIANT = 103
STREAM_EPISODE = 104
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


def weights_sha256(checkpoint: Path | None) -> str | None:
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

    from proact.planning.mpc_problem import MPCParams

    return dataclasses.replace(MPCParams(), time_limit_s=STUDY_MPC_TIME_LIMIT_S)


#: The parts of the package a trial's outcome depends on: their files' contents enter the settings
#: signature, so a changed person model, robot description or controller never resumes old trials.
#: The base modules `proact.rates` (the control and source rates) and `proact.events` (the event
#: records in a log) are among them.
_TRIAL_CODE = (
    "geometry",
    "workspace",
    "robot",
    "control",
    "planning",
    "learning",
    "sim",
    "rates.py",
    "events.py",
)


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
        "model_weights_sha256": weights_sha256(checkpoint),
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
    from proact.workspace.team_check import check_team_fit
    from proact.workspace.team_report import emit_warnings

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
        raise ConfigError(
            f"layout {plan.config.layout!r}: the team cannot use it; no trial was run:\n"
            + "\n".join(f"  {f.message}" for f in check.errors)
        )
    emit_warnings(check)
    return check
