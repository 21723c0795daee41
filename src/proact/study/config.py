"""Settings of a closed-loop pilot study (paper §V-B): `StudyConfig`, from code, CLI or a file.

A study file (YAML or JSON) holds any of the fields below; omitted fields keep their defaults,
unknown fields are refused::

    layout: evaluation            # a built-in layout name or a layout file
    cohort: null                  # a cohort file; null = the shipped, calibrated study cohort
    users: 6                      # simulated users, distinct from the training data's pairs
    trials_per_condition: 3       # repetitions per controller x starting configuration
    seed: 0
    max_time_s: 60.0              # a trial times out after this
    checkpoint: null              # PROACT's model; null = the shipped default model
    workers: null                 # null = all cores
    executor: local               # local (process pool) | ray
    ray_address: null             # null = start a local Ray instance
    out: runs/study
    training_data: data/default   # its persons must not be study users (skipped if absent)
    paper_walls: false            # true: the paper's wall rows (base translation only)
    power: false                  # true: the powered variant (`proact study --power`)
    backend: deterministic        # inference: deterministic | onnx | torch | torchscript | auto
    prediction_perturbation: 0.0  # std (m/s, rad/s) of noise on each prediction (sensitivity runs)

With the defaults a study is the paper's design: 6 users x 18 trials (3 controllers x 2 starting
configurations x 3 repetitions). Every controller's QP keeps the turning base, the arm and the
robot's half of the object off the walls (`proact.control.params.QPParams`, docs/qp.md);
``paper_walls: true`` (``--paper-walls``) runs the paper's wall rows instead, which bound only the
base centre's translation.

``power: true`` marks the powered variant (``proact study --power``): the CLI sets ``users`` to the
power analysis' N (`proact.study.power`, unless given) and ``trials_per_condition`` to 1 (unless
given), and the report adds the power analysis. The field changes no trial: a trial's signature
and outcome are the same with and without it.

PROACT's predictions come from the ``deterministic`` backend by default (float64 inference
rounded to float32, `proact.learning.predictor`): the float32 backends differ between CPUs in the
last bits, and the closed loop amplifies that into different outcomes (docs/study.md, "Machine
independence"). ``prediction_perturbation`` > 0 adds seeded Gaussian noise of that standard
deviation to every predicted twist (each trial its own stream), to measure that sensitivity.
"""

from __future__ import annotations

import dataclasses
import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from proact.config_files import read_mapping_file
from proact.control.factory import CONTROLLERS
from proact.errors import ConfigError

__all__ = [
    "DEFAULT_CHECKPOINT",
    "EXECUTORS",
    "StudyConfig",
    "default_checkpoint",
    "load_study_config",
]

EXECUTORS = ("local", "ray")
#: `proact.learning.predictor.BACKENDS` and "auto" (not imported here: that loads torch; a test
#: keeps the two equal).
INFERENCE_BACKENDS = ("deterministic", "onnx", "torch", "torchscript", "auto")
#: Where the shipped default model lives (config.json + best.safetensors).
DEFAULT_CHECKPOINT = Path(__file__).resolve().parents[1] / "models" / "default"
#: The starting configurations of §V-B ("robot ahead of the user" / "behind the user"); the same
#: as `proact.sim.episode.CONFIGURATIONS` (not imported here: that loads MuJoCo).
CONFIGURATIONS = ("robot_ahead", "robot_behind")


def default_checkpoint() -> Path:
    """The shipped default model directory (it may not exist in a source checkout yet)."""
    return DEFAULT_CHECKPOINT


def _err(source: str, name: str, message: str) -> ConfigError:
    return ConfigError(f"{source}: field {name!r}: {message}")


def _pos_int(source: str, name: str, v: Any, allow_none: bool = False) -> int | None:
    if v is None and allow_none:
        return None
    if isinstance(v, bool) or not isinstance(v, int) or v < 1:
        raise _err(source, name, f"must be a positive integer, got {v!r}")
    return int(v)


def _opt_str(source: str, name: str, v: Any) -> str | None:
    if v is None:
        return None
    if isinstance(v, os.PathLike):
        v = os.fspath(v)
    if not isinstance(v, str) or not v:
        raise _err(source, name, f"must be a non-empty string or null, got {v!r}")
    return v


@dataclass(frozen=True)
class StudyConfig:
    """Everything that defines a study run; see the module docstring for the fields."""

    layout: str = "evaluation"
    cohort: str | None = None
    users: int = 6
    trials_per_condition: int = 3
    seed: int = 0
    max_time_s: float = 60.0
    checkpoint: str | None = None
    workers: int | None = None
    executor: str = "local"
    ray_address: str | None = None
    out: str = "runs/study"
    training_data: str | None = "data/default"
    controllers: tuple[str, ...] = CONTROLLERS
    configurations: tuple[str, ...] = CONFIGURATIONS
    log_every: int = 5
    backend: str = "deterministic"
    paper_walls: bool = False
    power: bool = False
    prediction_perturbation: float = 0.0

    def __post_init__(self) -> None:
        self.validate("StudyConfig")

    def validate(self, source: str) -> None:
        s = source
        for name in ("layout", "out", "executor", "backend"):
            v = getattr(self, name)
            if isinstance(v, os.PathLike):
                object.__setattr__(self, name, os.fspath(v))
                v = getattr(self, name)
            if not isinstance(v, str) or not v:
                raise _err(s, name, f"must be a non-empty string, got {v!r}")
        for name in ("cohort", "checkpoint", "ray_address", "training_data"):
            object.__setattr__(self, name, _opt_str(s, name, getattr(self, name)))
        _pos_int(s, "users", self.users)
        _pos_int(s, "trials_per_condition", self.trials_per_condition)
        _pos_int(s, "workers", self.workers, allow_none=True)
        _pos_int(s, "log_every", self.log_every)
        if self.backend not in INFERENCE_BACKENDS:
            raise _err(
                s,
                "backend",
                f"must be one of {', '.join(INFERENCE_BACKENDS)}, got {self.backend!r}",
            )
        eps = self.prediction_perturbation
        if (
            isinstance(eps, bool)
            or not isinstance(eps, (int, float))
            or not math.isfinite(eps)
            or eps < 0
        ):
            raise _err(
                s,
                "prediction_perturbation",
                f"must be a non-negative number (m/s, rad/s), got {eps!r}",
            )
        object.__setattr__(self, "prediction_perturbation", float(eps))
        if not isinstance(self.paper_walls, bool):
            raise _err(s, "paper_walls", f"must be true or false, got {self.paper_walls!r}")
        if not isinstance(self.power, bool):
            raise _err(s, "power", f"must be true or false, got {self.power!r}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise _err(s, "seed", f"must be a non-negative integer, got {self.seed!r}")
        if (
            isinstance(self.max_time_s, bool)
            or not isinstance(self.max_time_s, (int, float))
            or not math.isfinite(self.max_time_s)
            or self.max_time_s <= 0
        ):
            raise _err(
                s, "max_time_s", f"must be a positive number of seconds, got {self.max_time_s!r}"
            )
        object.__setattr__(self, "max_time_s", float(self.max_time_s))
        if self.executor not in EXECUTORS:
            raise _err(
                s, "executor", f"must be one of {', '.join(EXECUTORS)}, got {self.executor!r}"
            )
        for name, allowed in (("controllers", CONTROLLERS), ("configurations", CONFIGURATIONS)):
            v = getattr(self, name)
            if isinstance(v, str) or not all(isinstance(x, str) for x in v) or not v:
                raise _err(
                    s, name, f"must be a non-empty list of names from {list(allowed)}, got {v!r}"
                )
            bad = [x for x in v if x not in allowed]
            if bad or len(set(v)) != len(v):
                raise _err(s, name, f"must be distinct names from {list(allowed)}, got {list(v)}")
            object.__setattr__(self, name, tuple(v))

    # ----------------------------------------------------------------------------- derived

    @property
    def trials_per_user(self) -> int:
        return len(self.controllers) * len(self.configurations) * self.trials_per_condition

    @property
    def n_trials(self) -> int:
        return self.users * self.trials_per_user

    def n_workers(self) -> int:
        return self.workers if self.workers is not None else max(1, os.cpu_count() or 1)

    def checkpoint_dir(self) -> Path | None:
        """PROACT's model directory (None when PROACT is not in the study); FileNotFoundError if
        it is missing."""
        if "PROACT" not in self.controllers:
            return None
        path = Path(self.checkpoint) if self.checkpoint is not None else DEFAULT_CHECKPOINT
        if not (path / "config.json").is_file():
            hint = (
                "the shipped default model is missing; pass --checkpoint DIR (a `proact train` run)"
                if self.checkpoint is None
                else "not a model checkpoint (no config.json)"
            )
            raise FileNotFoundError(f"checkpoint {path}: {hint}")
        return path.resolve()

    def workspace(self):
        """The layout: a built-in name or a layout file."""
        from proact.workspace import builtin_workspace, list_builtin_workspaces, load_workspace

        if self.layout in list_builtin_workspaces():
            return builtin_workspace(self.layout)
        path = Path(self.layout)
        if not path.is_file():
            raise FileNotFoundError(
                f"layout {self.layout!r}: neither a built-in layout "
                f"({', '.join(list_builtin_workspaces())}) nor a file"
            )
        return load_workspace(path)

    def load_cohort(self):
        from proact.sim.cohort import load_cohort, study_cohort

        return study_cohort() if self.cohort is None else load_cohort(self.cohort)

    def qp_params(self):
        """The whole-body QP's parameters of every controller: the paper's values with the default
        wall rows (rotation-aware footprint, arm and object capsules), or with `paper_walls` the
        paper's rows (`proact.control.params.QPParams.paper`)."""
        from proact.control.params import QPParams

        return QPParams.paper() if self.paper_walls else QPParams()

    def replace(self, **changes: Any) -> StudyConfig:
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["controllers"] = list(self.controllers)
        d["configurations"] = list(self.configurations)
        return d

    @classmethod
    def from_dict(cls, data: Any, source: str = "study config") -> StudyConfig:
        if not isinstance(data, dict):
            raise ConfigError(
                f"{source}: expected a mapping of study settings, got {type(data).__name__}"
            )
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - names)
        if unknown:
            raise ConfigError(
                f"{source}: unknown field(s) {unknown}; valid fields are {sorted(names)}"
            )
        cfg = cls.__new__(cls)
        values = {
            f.name: data.get(f.name, getattr(cls, f.name, None)) for f in dataclasses.fields(cls)
        }
        for k in ("controllers", "configurations"):
            value = values[k]
            if isinstance(value, list):
                values[k] = tuple(value)
        for k, v in values.items():
            object.__setattr__(cfg, k, v)
        cfg.validate(source)
        return cfg


def load_study_config(path: str | Path) -> StudyConfig:
    """Read and validate a study file (YAML or JSON)."""
    data = read_mapping_file(path, "study config file")
    return StudyConfig.from_dict(data if data is not None else {}, str(path))
