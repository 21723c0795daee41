"""Machine independence of PROACT's predictions and the tools that measure the study's sensitivity
(issue 15): the deterministic inference backend, noise on predictions, run-to-run comparison."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
import torch

from proact.learning.model import ModelConfig, TwistTransformer
from proact.learning.normalization import Normalization
from proact.learning.predictor import BACKENDS, Predictor
from proact.planning.sources import ConstantTwist, Perturbed, SourceInput
from proact.study.compare import compare_runs, comparison_markdown
from proact.study.config import INFERENCE_BACKENDS, StudyConfig

CFG = ModelConfig(history=8, horizon=4, path_points=6, d_model=32, n_heads=4, n_layers=2, d_ff=64)


def _predictor(backend: str) -> Predictor:
    torch.manual_seed(0)
    model = TwistTransformer(CFG)
    norm = Normalization.identity(CFG.state_dim, CFG.path_dim, CFG.out_dim)
    return Predictor.from_model(model, norm, backend=backend)


def _inputs(n: int):
    rng = np.random.default_rng(3)
    return rng.normal(size=(n, CFG.history, CFG.state_dim)), rng.normal(
        size=(n, CFG.path_points, CFG.path_dim)
    )


def test_deterministic_predictions_do_not_depend_on_the_kernel_that_computes_them():
    """One at a time or in a batch of 16, GEMM picks other kernels and blockings: float32 torch
    then differs in the last bits, the deterministic backend (float64, rounded to float32) not."""
    states, paths = _inputs(16)
    det = _predictor("deterministic")
    one = np.stack([det.predict(s, p) for s, p in zip(states, paths, strict=True)])
    batch = det.predict_batch(states, paths)
    np.testing.assert_array_equal(one, batch)
    # it is float32's rounding of the float64 function, and close to the float32 model
    assert np.array_equal(one, one.astype(np.float32).astype(np.float64))
    fast = _predictor("torch")
    np.testing.assert_allclose(
        np.stack([fast.predict(s, p) for s, p in zip(states, paths, strict=True)]), one, atol=1e-5
    )
    assert det.backend == "deterministic"


def test_the_study_knows_every_inference_backend():
    assert set(INFERENCE_BACKENDS) == set(BACKENDS) | {"auto"}
    assert StudyConfig().backend == "deterministic"
    with pytest.raises(ValueError, match="backend"):
        StudyConfig(backend="cuda")
    with pytest.raises(ValueError, match="prediction_perturbation"):
        StudyConfig(prediction_perturbation=-1e-6)


def _obs() -> SourceInput:
    rng = np.random.default_rng(0)
    n = 10
    poses = np.tile(np.eye(4), (n, 1, 1))
    poses[:, 0, 3] = np.arange(n) * 0.02
    return SourceInput(
        poses, rng.normal(size=(n - 1, 6)), np.array([[0.0, 0.0], [5.0, 0.0]]), rate_hz=20.0
    )


def test_perturbed_source_adds_seeded_noise_of_the_given_size():
    obs = _obs()
    inner = ConstantTwist(horizon=50)
    clean = inner.predict(obs)
    a, b = Perturbed(inner, 1e-3, seed=7), Perturbed(inner, 1e-3, seed=7)
    first = a.predict(obs)
    np.testing.assert_array_equal(first, b.predict(obs))  # same seed, same noise
    assert 0.5e-3 < np.std(first - clean) < 2e-3
    a.predict(obs)
    a.reset()
    np.testing.assert_array_equal(a.predict(obs), first)  # reset restarts the stream
    assert not np.array_equal(Perturbed(inner, 1e-3, seed=8).predict(obs), first)
    np.testing.assert_array_equal(Perturbed(inner, 0.0).predict(obs), clean)
    with pytest.raises(ValueError, match="std"):
        Perturbed(inner, -1.0)


def test_a_perturbed_learned_source_gets_the_models_history_in_the_controller():
    """The controller sizes its history buffer from the source's ``history``: a perturbed learned
    model must get the model's T, not 1 (which made every prediction fail)."""
    from proact.control.low_level import LowLevelController
    from proact.control.transport import TransportController
    from proact.planning.sources import Learned
    from proact.workspace import builtin_workspace

    learned = Learned(_predictor("deterministic"))
    wrapped = Perturbed(learned, 1e-6, seed=1)
    assert wrapped.history == learned.history == CFG.history
    ws = builtin_workspace("evaluation")
    ctrl = TransportController(
        "PROACT", wrapped, LowLevelController(walls=ws.walls), ws.reference_path
    )
    assert ctrl.history == CFG.history


def _records(success: list[bool], work: list[float]) -> pd.DataFrame:
    n = len(success)
    return pd.DataFrame(
        {
            "trial": [f"t{i}" for i in range(n)],
            "controller": ["PROACT"] * n,
            "success": success,
            "outcome": ["goal" if s else "timeout" for s in success],
            "interaction_work": work,
            "time_s": [20.0] * n,
        }
    )


def test_compare_counts_flips_and_metric_changes():
    a = _records([True, True, True, False], [100.0, 50.0, 80.0, 10.0])
    b = _records([True, False, True, False], [100.0, 60.0, 90.0, 10.0])
    result = compare_runs(a, b)
    c = result["controllers"]["PROACT"]
    assert (c["trials"], c["flips"], c["both_succeeded"]) == (4, 1, 2)
    assert c["flipped_trials"] == ["t1: goal -> timeout"]
    work = c["metrics"]["interaction_work"]
    assert work["max_abs"] == pytest.approx(10.0) and work["identical"] == 1
    assert c["metrics"]["time_s"]["identical"] == 2
    text = comparison_markdown(result, "A", "B")
    assert "| PROACT | 4 | 3 | 2 | 1 | 2 |" in text and "t1: goal -> timeout" in text
    assert compare_runs(a, a)["controllers"]["PROACT"]["flips"] == 0


def _study_records(proact_work_shift: float, n_users: int = 10, seed: int = 0) -> pd.DataFrame:
    rng = np.random.default_rng(seed)
    rows = []
    for u in range(n_users):
        for controller, work in (
            ("Compliance-only", 120.0),
            ("MPC", 100.0),
            ("PROACT", 100.0 + proact_work_shift),
        ):
            rows.append(
                {
                    "user": f"u{u:02d}",
                    "controller": controller,
                    "configuration": "robot_behind",
                    "trial": f"u{u:02d}_{controller}",
                    "success": True,
                    "time_s": 20 + rng.normal(0, 1),
                    "avg_speed": 0.45 + rng.normal(0, 0.01),
                    "avg_accel": 0.5 + rng.normal(0, 0.05),
                    "avg_force": 12 + rng.normal(0, 1),
                    "avg_torque": 3 + rng.normal(0, 0.2),
                    "interaction_work": work + rng.normal(0, 2),
                }
            )
    return pd.DataFrame(rows)


def test_conclusions_name_the_best_controller_and_the_significant_differences():
    from proact.study.conclusions import compare_conclusions, conclusions, conclusions_markdown

    clear = conclusions(_study_records(-40.0))
    work = clear[(clear.scope == "all") & (clear.metric == "interaction_work")].iloc[0]
    assert work.best == "PROACT"
    assert "PROACT < Compliance-only" in work.significant and "PROACT < MPC" in work.significant
    assert "MPC < Compliance-only" in work.significant
    # another seed of the same effects concludes the same on work; reversing PROACT's effect does
    # not
    table = compare_conclusions(
        {"a": _study_records(-40.0), "b": _study_records(-40.0, seed=1), "c": _study_records(+40.0)}
    )
    row = table[(table.scope == "all") & (table.metric == "interaction_work")].iloc[0]
    assert (
        row["best: a"] == row["best: b"] == "PROACT" and row["best: c"] == "MPC" and not row["same"]
    )
    same_seed = compare_conclusions({"a": _study_records(-40.0), "b": _study_records(-40.0)})
    assert same_seed["same"].all()
    assert "conclusions the same in every run" in conclusions_markdown(table)
