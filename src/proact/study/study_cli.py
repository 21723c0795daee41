"""`proact study`: the closed-loop pilot study (paper §V-B) in simulation.

Register with ``proact.study.study_cli.add_study_parser(subparsers)`` (a `proact.cli` command
module: `add_parser` is the same function).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from proact.errors import InputError

DESCRIPTION = """\
The closed-loop pilot study of the paper (§V-B) with simulated users: Compliance-only, MPC and
PROACT share the admittance layer and the whole-body QP (twist source at 20 Hz, admittance + QP at
500 Hz). Default: 6 users distinct from the training pairs x 18 trials (3 controllers x robot ahead
/ behind x 3 repetitions), controller order randomised per user, in the evaluation layout.
Writes OUT/trials/*.parquet (one episode log per trial), OUT/records.parquet|csv, OUT/table.md,
OUT/study.json and OUT/report.md; a rerun resumes (finished trials are kept and skipped).
Settings: a study file (--config, YAML/JSON) and/or the flags below (flags win)."""


def _names(text: str) -> tuple[str, ...]:
    """A comma-separated list flag (validated by `StudyConfig`, which names the allowed values)."""
    names = tuple(x.strip() for x in text.split(",") if x.strip())
    if not names:
        raise argparse.ArgumentTypeError(f"expected a comma-separated list of names, got {text!r}")
    return names


def add_study_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "study",
        help="the closed-loop pilot study (paper §V-B) in simulation",
        description=DESCRIPTION,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        "--config", type=Path, default=None, help="study file (YAML/JSON, docs/study.md)"
    )
    p.add_argument(
        "--layout", default=None, help="built-in layout name or layout file (default evaluation)"
    )
    p.add_argument("--cohort", default=None, help="cohort file (default: the shipped cohort)")
    p.add_argument("--users", type=int, default=None, help="simulated users (default 6)")
    p.add_argument(
        "--trials-per-condition",
        type=int,
        default=None,
        help="repetitions per controller x configuration (default 3)",
    )
    p.add_argument("--seed", type=int, default=None, help="study seed (default 0)")
    p.add_argument(
        "--controllers",
        type=_names,
        default=None,
        help="comma-separated subset of Compliance-only,MPC,PROACT (default all three; "
        "the calibration of docs/study.md runs Compliance-only alone)",
    )
    p.add_argument(
        "--configurations",
        type=_names,
        default=None,
        help="comma-separated subset of robot_ahead,robot_behind (default both)",
    )
    p.add_argument(
        "--paper-walls",
        action="store_true",
        default=None,
        help="the paper's wall rows: only the base centre's translation is bounded (default: "
        "the turning footprint, the arm and the robot's half of the object are kept off walls)",
    )
    p.add_argument(
        "--max-time",
        type=float,
        default=None,
        dest="max_time_s",
        help="trial timeout in s (default 60)",
    )
    p.add_argument(
        "--checkpoint",
        default=None,
        help="PROACT's model directory (default: the shipped default model)",
    )
    p.add_argument(
        "--training-data",
        default=None,
        help=(
            "dataset whose persons must not be study users (default data/default; checked if "
            "present)"
        ),
    )
    p.add_argument(
        "--backend",
        default=None,
        choices=("deterministic", "onnx", "torch", "torchscript", "auto"),
        help=(
            "PROACT's inference backend (default deterministic: float64 rounded to float32, the "
            "same predictions on any x86-64 CPU; onnx/auto: faster, last bits CPU-dependent)"
        ),
    )
    p.add_argument(
        "--perturb-predictions",
        type=float,
        default=None,
        dest="prediction_perturbation",
        metavar="STD",
        help=(
            "add seeded Gaussian noise of this std (m/s, rad/s) to every PROACT prediction: "
            "measures how sensitive outcomes are to the last digits (compare runs with `proact "
            "eval compare`)"
        ),
    )
    p.add_argument("--workers", type=int, default=None, help="parallel trials (default: all cores)")
    p.add_argument(
        "--executor",
        choices=("local", "ray"),
        default=None,
        help="local process pool (default) or Ray",
    )
    p.add_argument(
        "--ray-address", default=None, help="Ray cluster address (default: start a local instance)"
    )
    p.add_argument("--out", default=None, help="run directory (default runs/study)")
    p.add_argument(
        "--calibrate",
        action="store_true",
        help=(
            "the persons' calibration run (docs/study.md, 'Calibration'): Compliance-only and MPC "
            "only (PROACT is refused), calibration users (default --seed 1000, --out "
            "runs/calibration); writes OUT/calibration.json and prints the check against both "
            "baseline rows"
        ),
    )
    p.add_argument(
        "--freeze",
        action="store_true",
        help="with --calibrate: freeze the cohort, i.e. write the calibration record "
        "(cohort SHA-256, code version, check) beside the cohort file as <cohort>.calibration.json",
    )
    p.add_argument(
        "--power",
        action="store_true",
        help=(
            "the powered variant (docs/study.md): N users from the power analysis "
            "(proact.study.power; --users overrides), all six conditions per user, 1 repetition "
            "(--trials-per-condition overrides), out runs/study_power; the report adds the power "
            "analysis"
        ),
    )
    p.add_argument(
        "--dry-run",
        action="store_true",
        help=(
            "print the number of trials and the estimated time (with --power also the power "
            "analysis) and run nothing"
        ),
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--json", action="store_true", help="print the records and Table I as JSON")
    p.set_defaults(func=run)
    return p


#: `proact.cli` calls `add_parser(subparsers)` on its command modules.
add_parser = add_study_parser

_FLAG_FIELDS = (
    "layout",
    "cohort",
    "users",
    "trials_per_condition",
    "seed",
    "max_time_s",
    "checkpoint",
    "training_data",
    "workers",
    "executor",
    "ray_address",
    "out",
    "controllers",
    "configurations",
    "paper_walls",
    "backend",
    "prediction_perturbation",
)


def config_from_args(args: argparse.Namespace):
    from proact.study.config import StudyConfig, load_study_config

    config = load_study_config(args.config) if args.config is not None else StudyConfig()
    changes = {
        name: getattr(args, name) for name in _FLAG_FIELDS if getattr(args, name, None) is not None
    }
    config = config.replace(**changes) if changes else config
    if getattr(args, "power", False) or config.power:
        from proact.study.power import powered_config

        config = powered_config(config, explicit=set(changes) | _file_fields(args.config))
    return config


def _file_fields(path: Path | None) -> set[str]:
    """The fields a study file sets (they count as given, like flags)."""
    if path is None:
        return set()
    from proact.config_files import read_mapping_file

    data = read_mapping_file(path, "study config file")
    return set(data) if isinstance(data, dict) else set()


def _dry_run(args: argparse.Namespace, config) -> int:
    """`--dry-run`: the study's size and estimated wall time (and the power analysis of a powered
    study); nothing is run or written."""
    from proact.study.power import (
        DEFAULT_TRIALS_PER_MINUTE,
        default_power_analysis,
        estimate_minutes,
        power_markdown,
    )

    minutes = estimate_minutes(config.n_trials, config.n_workers())
    analysis = default_power_analysis() if config.power else None
    basis = (
        f"~{DEFAULT_TRIALS_PER_MINUTE:g} trials/min on 2 workers (docs/study.md), scaled with the "
        "workers"
    )
    if args.json:
        print(
            json.dumps(
                {
                    "dry_run": True,
                    "users": config.users,
                    "trials_per_user": config.trials_per_user,
                    "n_trials": config.n_trials,
                    "workers": config.n_workers(),
                    "executor": config.executor,
                    "estimated_minutes": minutes,
                    "estimate_basis": basis,
                    "out": config.out,
                    "power_analysis": analysis.to_dict() if analysis is not None else None,
                },
                indent=2,
            )
        )
        return 0
    if analysis is not None:
        print("Power analysis (proact.study.power):\n")
        print(power_markdown(analysis, n_used=config.users))
    print(
        f"dry run: {config.users} user(s) x {config.trials_per_user} trials = {config.n_trials} "
        f"trials; estimated {minutes:.0f} min on {config.n_workers()} worker(s) "
        f"({config.executor}) at {basis}; nothing run (out {config.out})"
    )
    return 0


def run(args: argparse.Namespace) -> int:
    from proact.study.records import records_json
    from proact.study.runner import run_study
    from proact.study.table import study_table

    config = config_from_args(args)
    if args.freeze and not args.calibrate:
        raise InputError(
            "--freeze: only with --calibrate (a cohort is frozen by its calibration run)"
        )
    if config.power and args.calibrate:
        raise InputError(
            "--power: not with --calibrate (the calibration run has its own users and controllers)"
        )
    if args.calibrate:
        config = _calibration_config(args, config)
    if args.dry_run:
        return _dry_run(args, config)
    progress = not args.no_progress and not args.json
    if not args.json:
        print(
            f"study: {config.users} user(s) x {config.trials_per_user} trials = {config.n_trials} "
            f"trials in {config.layout!r}, {config.n_workers()} worker(s) ({config.executor}), out "
            f"{config.out}",
            file=sys.stderr,
        )
    # the instrument's identity as the trials are run (not as the files are when they end)
    code_at_start = _code_identity() if args.calibrate else None
    result = run_study(config, progress=progress)
    if args.json:
        table = study_table(result.records, controllers=list(config.controllers))
        print(
            json.dumps(
                {
                    "out": str(result.out),
                    "report": str(result.report_path),
                    "ran": len(result.ran),
                    "skipped": len(result.skipped),
                    "trials_per_minute": result.trials_per_minute if result.ran else None,
                    "table": table.to_dict(orient="records"),
                    "records": records_json(result.records),
                },
                indent=2,
                default=str,
            )
        )
        return 0
    print(result.table_markdown)
    rate = f", {result.trials_per_minute:.1f} trials/min" if result.ran else ""
    print(f"{len(result.ran)} trial(s) run, {len(result.skipped)} kept from before{rate}")
    if code_at_start is not None:  # a calibration run
        _write_calibration(args, config, result, code_at_start)
    print(f"report: {result.report_path}")
    return 0


def _calibration_config(args: argparse.Namespace, config):
    """The study settings of a calibration run: the baselines only, the calibration users'
    stream."""
    from proact.study.calibration import (
        CALIBRATION_CONTROLLERS,
        CALIBRATION_SEED,
        check_calibration_controllers,
    )

    changes: dict = {}
    if args.controllers is None:
        changes["controllers"] = CALIBRATION_CONTROLLERS
    if args.seed is None:
        changes["seed"] = CALIBRATION_SEED
    if args.out is None:
        changes["out"] = "runs/calibration"
    config = config.replace(**changes) if changes else config
    check_calibration_controllers(config.controllers)
    if config.seed == 0:
        raise InputError(
            "--calibrate: seed 0 draws the study's own users; calibrate on another stream "
            "(default 1000)"
        )
    return config


def _code_identity() -> dict:
    from proact.study.calibration import code_version
    from proact.study.plan import trial_code_sha256

    return {"code_version": code_version(), "trial_code_sha256": trial_code_sha256()}


def _write_calibration(args: argparse.Namespace, config, result, code: dict) -> None:
    from proact.io_atomic import write_json
    from proact.sim.cohort import STUDY_COHORT_PATH
    from proact.study.calibration import calibration_display, calibration_record, freeze_cohort
    from proact.study.table import markdown_table

    cohort = Path(config.cohort) if config.cohort else STUDY_COHORT_PATH
    command = (
        "proact study " + " ".join(sys.argv[2:])
        if len(sys.argv) > 2
        else "proact study --calibrate"
    )
    record = calibration_record(
        result.records,
        cohort,
        seed=config.seed,
        command=command,
        settings={
            "layout": config.layout,
            "users": config.users,
            "trials_per_condition": config.trials_per_condition,
            "paper_walls": bool(config.paper_walls),
            "trial_code_sha256": code["trial_code_sha256"],
        },
        version=code["code_version"],
    )
    path = Path(config.out) / "calibration.json"
    write_json(path, record)
    print("\nCalibration against the paper's baseline rows (PROACT held out):\n")
    print(markdown_table(calibration_display(result.records), n_label_columns=2))
    behind = record["configuration_check"]
    change = behind["mean"]
    shown = "n/a" if change is None else f"{100 * change:+.1f} %"
    print(f"\nrobot_behind vs robot_ahead time: {shown} (paper {100 * behind['paper']:+.1f} %)")
    print(f"all targets met: {'yes' if record['all_targets_met'] else 'no'}; record: {path}")
    if args.freeze:
        print(
            f"frozen: {freeze_cohort(record, cohort)} (cohort sha256 "
            f"{record['cohort_sha256'][:12]})"
        )
