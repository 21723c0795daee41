r"""The prediction benchmark of §V-A: learned model vs Constant Twist vs MPC on the test split.

For every horizon :math:`K` (default 5, 10, 20, 30, 40 steps at 20 Hz) one learned model is
trained on the dataset's ``train`` split (windows of :func:`proact.data.preprocess.build_windows`,
75/25 split by pair, the recipe of `proact.learning.train`) or loaded from a checkpoint, "as the
paper does: for each value of K we train a separate model". All three twist sources then predict
at every window of every ``test`` trial (held-out pairs in the evaluation layout) through the
one interface of `proact.planning.sources` -- the inputs the robot would have at 20 Hz, built
from the trial's poses -- and are scored against the twists the dyad actually produced:

.. math::
    \mathrm{MAE}_{trans} = \frac{1}{3 N K} \sum_{n=1}^{N} \sum_{k=1}^{K} \sum_{j=1}^{3}
        \big|\hat\xi_{n,k,j} - \xi_{n,k,j}\big| \ \text{(m/s)}, \qquad
    \mathrm{MAE}_{rot} \ \text{the same over the angular components } j = 4..6 \ \text{(rad/s)}.

The MPC plans a planar motion; the components it does not model count as its prediction 0.
Windows are the training windows' definition (current step :math:`T \le t \le N-1-K`, every
``eval_stride`` steps); MPC runs in receding horizon along each trial (warm start from the previous
window, reset at each trial's start), as it would in the closed loop.

A loaded checkpoint (``--checkpoints``) may predict more steps than K; it is then scored on its
first K steps and the report marks the row. That is not the paper's protocol (one model per K)
but shows what a deployed 1 s model predicts at the shorter horizons.

A run directory holds ``prediction.json``, ``prediction.md``, ``mae_vs_horizon.png``,
``qualitative.png``, ``models/K<K>/`` (trained models) and ``results/K<K>.json`` (one horizon's
evaluation; a rerun skips every horizon whose result matches its inputs, and training resumes
from the last finished epoch).
"""

from __future__ import annotations

import json
import string
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from proact.errors import DataFileError, InputError
from proact.study.prediction_eval import evaluate_horizon
from proact.study.prediction_report import check_targets, format_markdown
from proact.study.prediction_training import checkpoint_info, model_dir, train_horizon

# The command line is `proact.study.prediction_cli`.
__all__ = [
    "CPU_EPOCHS",
    "DEFAULT_HORIZONS",
    "PAPER_EPOCHS",
    "PredictionConfig",
    "run_prediction_benchmark",
]

DEFAULT_HORIZONS = (5, 10, 20, 30, 40)
#: The paper's 50 epochs on a GPU; on CPU the default budget is reduced to this (stated in the
#: report).
CPU_EPOCHS = 10
PAPER_EPOCHS = 50
RESULT_FORMAT = 1
#: OSQP time limit per QP (s) in the offline benchmark (the closed loop uses MPCParams' 20 ms).
OFFLINE_QP_TIME_LIMIT_S = 1.0


@dataclass(frozen=True)
class PredictionConfig:
    """Settings of one benchmark run.

    ``model`` overrides `proact.learning.model.ModelConfig` sizes (``d_model``, ``n_heads``,
    ``n_layers``, ``d_ff``, ``dropout``); empty: the paper's model. ``epochs`` None: the paper's
    50 on CUDA, `CPU_EPOCHS` on CPU. ``train_stride``/``eval_stride``: steps between window
    starts (1: every window, as the paper).
    """

    horizons: tuple[int, ...] = DEFAULT_HORIZONS
    history: int = 60
    epochs: int | None = None
    train_stride: int = 1
    eval_stride: int = 1
    batch_size: int = 256
    lr: float = 1e-3
    seed: int = 0
    train_frac: float = 0.75
    device: str = "cpu"
    threads: int | None = None
    backend: str = "auto"
    model: dict[str, Any] = field(default_factory=dict)
    qualitative_horizon: int = 20

    def __post_init__(self) -> None:
        hs = tuple(int(k) for k in self.horizons)
        if not hs or any(k < 1 for k in hs) or len(set(hs)) != len(hs):
            raise InputError(
                f"horizons: expected distinct positive integers, got {self.horizons!r}"
            )
        object.__setattr__(self, "horizons", tuple(sorted(hs)))
        for name in ("history", "train_stride", "eval_stride", "batch_size"):
            if int(getattr(self, name)) < 1:
                raise InputError(f"{name}: must be a positive integer, got {getattr(self, name)!r}")
        if self.epochs is not None and self.epochs < 1:
            raise InputError(f"epochs: must be a positive integer, got {self.epochs!r}")
        allowed = {"d_model", "n_heads", "n_layers", "d_ff", "dropout"}
        unknown = sorted(set(self.model) - allowed)
        if unknown:
            raise InputError(
                f"model: unknown ModelConfig overrides {unknown}; allowed {sorted(allowed)}"
            )

    @property
    def epochs_used(self) -> int:
        if self.epochs is not None:
            return int(self.epochs)
        return PAPER_EPOCHS if self.device.startswith("cuda") else CPU_EPOCHS

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["horizons"] = list(self.horizons)
        d["epochs_used"] = self.epochs_used
        return d


# --------------------------------------------------------------------------- the whole benchmark


def run_prediction_benchmark(
    data_dir: str | Path,
    out_dir: str | Path,
    cfg: PredictionConfig | None = None,
    train: bool = False,
    checkpoints: str | None = None,
    progress: bool = True,
    command: str | None = None,
) -> dict[str, Any]:
    """Run (or resume) the benchmark; writes the run directory and returns the JSON result.

    Models: ``train`` trains one per horizon into ``out_dir/models/K<K>`` (resuming);
    ``checkpoints`` is a directory pattern with ``{K}`` (e.g. ``runs/model_k{K}``) to load, or one
    directory for every horizon;
    neither: the models already in ``out_dir/models``.
    """
    from tqdm.auto import tqdm

    from proact.data.preprocess import downsample
    from proact.data.reference_paths import reference_paths_by_layout
    from proact.data.trial import open_dataset
    from proact.io_atomic import write_json, write_text
    from proact.planning.mpc_problem import MPCParams
    from proact.planning.sources import Learned
    from proact.study.prediction_figures import plot_mae_vs_horizon, plot_qualitative

    cfg = cfg or PredictionConfig()
    if train and checkpoints:
        raise InputError("pass either --train or --checkpoints, not both")
    if checkpoints is not None and not _format_fields(checkpoints) <= {"K"}:
        raise InputError(
            f"--checkpoints {checkpoints!r}: the only field a pattern may hold is {{K}} (e.g. "
            "runs/model_k{K} or runs/K{K:02d}); without it one model serves every horizon"
        )
    run_dir = Path(out_dir)
    dataset = open_dataset(data_dir)
    md = dataset.metadata
    test_ids = dataset.trial_ids("test")
    if not test_ids:
        raise DataFileError(
            f"{data_dir}: the dataset has no 'test' trials (metadata split == 'test')"
        )
    train_pairs = sorted(set(md[md["split"] == "train"]["pair"]))
    test_pairs = sorted(set(md[md["split"] == "test"]["pair"]))
    dataset_fp = dataset.fingerprint()
    reference_paths = reference_paths_by_layout(dataset)
    goals = {
        name: dataset.layout(name).goal
        for name in dataset.layout_names()
        if (dataset.root / "layouts" / f"{name}.yaml").is_file()
    }
    test_trials = [downsample(tr) for tr in dataset.trials("test")]
    train_trials: list[Any] = []

    def get_train_trials() -> list[Any]:  # read once, and only if some model needs training
        if not train_trials:
            train_trials.extend(dataset.trials("train"))
            if not train_trials:
                raise DataFileError(f"{data_dir}: the dataset has no 'train' trials to train on")
        return train_trials

    # Offline, a slow moment of a shared machine must not turn a solve into a fallback: the
    # benchmark scores what the MPC computes (its real-time budget is `proact bench mpc`'s).
    mpc_params = MPCParams(time_limit_s=OFFLINE_QP_TIME_LIMIT_S)
    q_horizon = min(cfg.horizons, key=lambda k: (abs(k - cfg.qualitative_horizon), k))

    results: dict[str, Any] = {}
    training: dict[str, Any] = {}
    for K in tqdm(cfg.horizons, desc="horizons", unit="K", disable=not progress):
        if train:
            ckpt = model_dir(run_dir, K)
            training[str(K)] = train_horizon(
                get_train_trials, reference_paths, dataset_fp, K, cfg, ckpt, progress, str(data_dir)
            )
        else:
            ckpt = Path(checkpoints.format(K=K)) if checkpoints else model_dir(run_dir, K)
            if not (ckpt / "config.json").is_file():
                raise FileNotFoundError(
                    f"no model for K = {K} at {ckpt}: pass --train to train one, or "
                    "--checkpoints PATTERN with {K}"
                )
            training[str(K)] = checkpoint_info(ckpt)
        info = training[str(K)]
        signature = {
            "format": RESULT_FORMAT,
            "dataset_fingerprint": dataset_fp,
            "horizon": K,
            "eval_stride": cfg.eval_stride,
            "weights_sha256": info["weights_sha256"],
            "model_horizon": (info.get("model") or {}).get("horizon"),
            "mpc": mpc_params.to_dict(),
            "qualitative": K == q_horizon,
        }
        res_path = run_dir / "results" / f"K{K:02d}.json"
        cached = _read_json(res_path)
        if cached is not None and cached.get("signature") == signature:
            results[str(K)] = cached["result"]
            continue
        learned = Learned.from_checkpoint(ckpt, backend=cfg.backend)
        if learned.horizon < K:
            raise DataFileError(
                f"checkpoint {ckpt} predicts K = {learned.horizon} steps, fewer than the horizon "
                f"{K} (a longer model is scored on its first {K} steps, a shorter one cannot be)"
            )
        res = evaluate_horizon(
            test_trials,
            reference_paths,
            goals,
            K,
            learned,
            cfg.eval_stride,
            mpc_params,
            progress,
            qualitative=K == q_horizon,
        )
        write_json(res_path, {"signature": signature, "result": res})
        results[str(K)] = res

    summary: dict[str, Any] = {
        "benchmark": "prediction (paper §V-A)",
        "format_version": RESULT_FORMAT,
        "command": command,
        "run_dir": str(run_dir),
        "dataset": {
            "path": str(data_dir),
            "fingerprint": dataset_fp,
            "preset": dataset.info.get("preset"),
            "n_test_trials": len(test_ids),
            "test_pairs": test_pairs,
            "train_pairs": train_pairs,
            "test_pairs_held_out": not (set(test_pairs) & set(train_pairs)),
            "test_layouts": sorted(set(md[md["split"] == "test"]["layout"])),
        },
        "config": cfg.to_dict(),
        "budget": _budget(cfg, training),
        "training": training,
        "mpc_params": mpc_params.to_dict(),
        "horizons": list(cfg.horizons),
        "results": {
            k: {kk: vv for kk, vv in v.items() if kk != "qualitative"} for k, v in results.items()
        },
        "targets": check_targets(results),
        "qualitative": {"horizon": q_horizon, **(results[str(q_horizon)].get("qualitative") or {})},
        "files": {
            "json": "prediction.json",
            "markdown": "prediction.md",
            "mae_vs_horizon": "mae_vs_horizon.png",
            "qualitative": "qualitative.png",
        },
    }
    plot_mae_vs_horizon(summary, run_dir / "mae_vs_horizon.png")
    workspace = (
        dataset.layout(summary["qualitative"]["layout"])
        if summary["qualitative"].get("layout")
        else None
    )
    plot_qualitative(
        summary["qualitative"],
        run_dir / "qualitative.png",
        workspace=workspace,
        reference_path=reference_paths.get(summary["qualitative"].get("layout", "")),
    )
    write_json(run_dir / "prediction.json", summary)
    write_text(run_dir / "prediction.md", format_markdown(summary))
    return summary


def _format_fields(pattern: str) -> set[str]:
    try:
        return {name for _, name, _, _ in string.Formatter().parse(pattern) if name is not None}
    except ValueError as exc:
        raise InputError(f"--checkpoints {pattern!r}: not a valid pattern ({exc})") from None


def _read_json(path: Path) -> dict[str, Any] | None:
    if not path.is_file():
        return None
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError:
        return None  # a damaged result is recomputed


def _budget(cfg: PredictionConfig, training: dict[str, Any]) -> dict[str, Any]:
    """What the models were trained with, read from their checkpoints (loaded ones included)."""

    def shared(key: str) -> Any:
        values = [t.get(key) for t in training.values()]
        return values[0] if values and all(v == values[0] for v in values) else values

    epochs = sorted({t.get("epochs") for t in training.values() if t.get("epochs") is not None})
    # The model sizes shared by every horizon (history and horizon differ per K).
    models = [
        {k: v for k, v in t["model"].items() if k != "horizon"}
        for t in training.values()
        if t.get("model")
    ]
    return {
        "epochs": epochs,
        "paper_epochs": PAPER_EPOCHS,
        "reduced": any(e < PAPER_EPOCHS for e in epochs),
        "device": shared("device"),
        "train_stride": shared("train_stride"),
        "eval_stride": cfg.eval_stride,
        "model": models[0] if models and all(m == models[0] for m in models) else models,
        # a model loaded for several horizons was trained once
        "train_seconds_total": float(
            sum(
                {
                    t.get("weights_sha256") or k: t.get("train_seconds_total") or 0.0
                    for k, t in training.items()
                }.values()
            )
        ),
    }
