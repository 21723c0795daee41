r"""The closed-loop pilot study (paper §V-B) in simulation: plan, run, resume, score, report.

The trial plan is `proact.study.plan`, one trial `proact.study.trial`, the records and their
failure lines `proact.study.records`; this module runs a whole study.

**Runs** (`run_study`). Each trial builds an `Episode`, a `TransportController` (sources are
loaded once per worker process), runs it through `SimRobotInterface` to termination and writes
``OUT/trials/<trial_id>.parquet`` atomically (the episode log, plus ``study``, ``controller_info``
and ``timing`` in its metadata). **Resumable**: a trial whose log exists, finished, with the same
signature (settings, person, seed, model weights) is skipped; a log with another signature is an
error (use a new ``--out``). Adding users or repetitions to a finished study runs only the new
trials. Then ``OUT/records.parquet`` (+ ``.csv``; `proact.study.metrics`), ``OUT/table.md``,
``OUT/study.json`` and ``OUT/report.md`` (`proact.study.report.write_report`).

**Failures** are attributed in the records (`proact.study.records`); the progress bar counts
robot- and person-side collisions apart (``robot_collision``, ``person_collision``) and prints
each failure's line (`failure_line`) as it comes.
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from proact.errors import InputError
from proact.io_atomic import write_json, write_text
from proact.study.config import StudyConfig
from proact.study.plan import (
    OBJECT,
    TRIALS_DIR,
    StudyPlan,
    TrialJob,
    check_study_layout,
    plan_study,
)
from proact.study.records import (
    failure_line,
    study_records,
    write_records,
)
from proact.study.trial import finished_log_meta, run_trial

if TYPE_CHECKING:
    import pandas as pd

__all__ = [
    "StudyResult",
    "run_reduced_study",
    "run_study",
]


def _collision_outcome(outcome: str, robot_caused: bool | None) -> str:
    """The progress bar's name of an outcome: a collision by the side that caused it."""
    if outcome != "collision" or robot_caused is None:
        return outcome
    return "robot_collision" if robot_caused else "person_collision"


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
    from proact.study.report import package_versions, write_report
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
            raise InputError(
                f"{job.path}: this trial log was made with other settings (signature {old!r}, now "
                f"{job.signature!r}: layout, cohort, seed, max_time_s, model or code version "
                "changed); use a new --out or remove the old trials"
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
        {**settings, "versions": package_versions(), "trials": [j.describe() for j in plan.jobs]},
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
    write_records(out, records)
    table_md = study_report_markdown(records, controllers=list(config.controllers))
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
            "versions": package_versions(),
            "last_run": run_info,
            "trials": [j.describe() for j in plan.jobs],
        },
    )
    report_path = out / "report.md"
    if report:
        report_settings = {**settings, "last_run": run_info}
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
