"""The prediction benchmark (proact.study.prediction) end to end on the `small` generated
dataset."""

from __future__ import annotations

import argparse
import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from matplotlib.image import imread

import proact.data.preprocess as preprocess
import proact.study.prediction as prediction
from proact.data.preprocess import downsample, object_twists
from proact.data.trial import open_dataset
from proact.errors import DataFileError
from proact.geometry.lie import pose7_to_matrix
from proact.sim.generate import generate_dataset
from proact.study import cli as study_cli
from proact.study.prediction import PredictionConfig, run_prediction_benchmark

HORIZONS = (5, 10)
TINY = PredictionConfig(
    horizons=HORIZONS,
    history=20,
    epochs=1,
    train_stride=3,
    eval_stride=5,
    batch_size=128,
    threads=1,
    backend="torch",
    qualitative_horizon=10,
    model={"d_model": 16, "n_heads": 2, "n_layers": 1, "d_ff": 32},
)


pytestmark = pytest.mark.usefixtures("torch_threads_restored")


@pytest.fixture(scope="module")
def small(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("data") / "small"
    generate_dataset(out, "small", seed=0, workers=2, progress=False)
    return out


@pytest.fixture(scope="module")
def trained_run(small: Path, tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict]:
    run = tmp_path_factory.mktemp("runs") / "bench"
    summary = run_prediction_benchmark(small, run, TINY, train=True, progress=False, command="test")
    return run, summary


def test_benchmark_writes_table_json_and_figures(trained_run: tuple[Path, dict]) -> None:
    run, _summary = trained_run
    for name in (
        "prediction.json",
        "prediction.md",
        "mae_vs_horizon.png",
        "qualitative.png",
        "models/K05/config.json",
        "models/K10/best.safetensors",
        "results/K05.json",
        "results/K10.json",
    ):
        assert (run / name).is_file(), name
    on_disk = json.loads((run / "prediction.json").read_text())
    assert on_disk["horizons"] == list(HORIZONS) and on_disk["results"].keys() == {"5", "10"}
    for K in HORIZONS:
        r = on_disk["results"][str(K)]
        assert r["n_windows"] > 0
        for source in ("learned", "constant_twist", "mpc"):
            s = r["sources"][source]
            assert 0 < s["mae_translation"] < 1.0 and 0 < s["mae_rotation"] < 2.0
            assert len(s["mae_per_step_translation"]) == K and len(s["mae_per_component"]) == 6
            assert np.mean(s["mae_per_component"][:3]) == pytest.approx(s["mae_translation"])
    assert on_disk["dataset"]["test_pairs_held_out"] and on_disk["dataset"]["n_test_trials"] == 4
    assert on_disk["budget"]["epochs"] == [1] and on_disk["budget"]["reduced"]
    assert on_disk["budget"]["model"]["d_model"] == 16
    assert set(on_disk["targets"]["learned_below_baselines"]) == {"5", "10"}
    q = on_disk["qualitative"]
    assert q["horizon"] == 10 and len(q["future_twists"]) == 10 and len(q["history_xy"]) == 21
    assert set(q["rollout_xy"]) == {"learned", "constant_twist", "mpc"}
    md = (run / "prediction.md").read_text()
    assert (
        "| K | horizon (s) | windows |" in md and "\n| 5 | 0.25 |" in md and "\n| 10 | 0.50 |" in md
    )
    assert "Training budget: [1] epoch(s) per horizon (paper: 50)" in md
    for fig in ("mae_vs_horizon.png", "qualitative.png"):
        img = imread(run / fig)
        assert img.shape[0] > 300 and img.shape[1] > 600 and img.std() > 0.05  # drawn, not blank


def test_metrics_match_an_independent_computation(
    small: Path, trained_run: tuple[Path, dict]
) -> None:
    """Constant Twist's MAE and MPC's error on the components it does not model (it predicts 0),
    recomputed here from the raw test trials."""
    _, summary = trained_run
    K, T, stride = 10, TINY.history, TINY.eval_stride
    errors_ct, truth_abs, n = np.zeros(6), np.zeros(6), 0
    for trial in open_dataset(small).trials("test"):
        tr = downsample(trial)
        xi = object_twists(pose7_to_matrix(tr.pose7), 0.05)  # xi[j] = ξ_{j+1}
        for t in range(T, tr.n_samples - K, stride):
            future = xi[t : t + K]
            errors_ct += np.abs(future - xi[t - 1]).sum(axis=0)
            truth_abs += np.abs(future).sum(axis=0)
            n += 1
    r = summary["results"][str(K)]
    assert r["n_windows"] == n
    ct = r["sources"]["constant_twist"]
    assert ct["mae_translation"] == pytest.approx(errors_ct[:3].mean() / (n * K), rel=1e-9)
    assert ct["mae_rotation"] == pytest.approx(errors_ct[3:].mean() / (n * K), rel=1e-9)
    mpc = r["sources"]["mpc"]["mae_per_component"]
    np.testing.assert_allclose([mpc[2], mpc[3], mpc[4]], truth_abs[[2, 3, 4]] / (n * K), rtol=1e-9)


def test_rerun_skips_finished_horizons_and_checkpoints_load(
    small: Path, trained_run: tuple[Path, dict], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    run, first = trained_run

    def no_evaluation(*args, **kwargs):
        raise AssertionError("a finished horizon was evaluated again")

    def no_windows(*args, **kwargs):
        raise AssertionError("finished models were trained again")

    with monkeypatch.context() as m:
        m.setattr(prediction, "evaluate_horizon", no_evaluation)
        m.setattr(preprocess, "build_windows", no_windows)
        again = run_prediction_benchmark(
            small, run, TINY, train=True, progress=False, command="test"
        )
    assert again["results"] == first["results"]
    assert all(t["epochs"] == 1 for t in again["training"].values())
    # The trained models loaded by pattern into a fresh run give the same numbers.
    loaded = run_prediction_benchmark(
        small,
        tmp_path / "loaded",
        TINY,
        checkpoints=str(run / "models" / "K{K:02d}"),
        progress=False,
    )
    for K in HORIZONS:
        for source in ("learned", "constant_twist", "mpc"):
            a = loaded["results"][str(K)]["sources"][source]["mae_translation"]
            assert a == pytest.approx(
                first["results"][str(K)]["sources"][source]["mae_translation"], rel=1e-6
            )
    assert loaded["training"]["5"]["source"] == "loaded"
    assert loaded["budget"]["train_stride"] == TINY.train_stride and loaded["budget"]["epochs"] == [
        1
    ]  # from the checkpoints
    with pytest.raises(FileNotFoundError, match="K = 5"):
        run_prediction_benchmark(small, tmp_path / "empty", TINY, progress=False)
    with pytest.raises(ValueError, match=r"only field a pattern may hold is \{K\}"):
        run_prediction_benchmark(
            small, tmp_path / "x", TINY, checkpoints=str(run / "{H}"), progress=False
        )
    with pytest.raises(FileNotFoundError, match="K = 5"):  # one directory, not a model
        run_prediction_benchmark(
            small, tmp_path / "x", TINY, checkpoints=str(run / "models"), progress=False
        )


def test_a_longer_model_is_scored_on_its_first_steps(
    small: Path, trained_run: tuple[Path, dict], tmp_path: Path
) -> None:
    """A loaded K = 10 model is scored at K = 5 (on its first 5 steps, `_FirstSteps` below) and
    the report marks the row; a K = 5 model cannot serve K = 10."""
    run, first = trained_run
    cfg = replace(TINY, horizons=(5,), qualitative_horizon=5)
    out = run_prediction_benchmark(
        small, tmp_path / "long", cfg, checkpoints=str(run / "models" / "K10"), progress=False
    )
    r5 = out["results"]["5"]
    assert r5["learned_horizon"] == 10 and first["results"]["5"]["learned_horizon"] == 5
    # another model than the K = 5 one, on the same windows: another error
    assert r5["n_windows"] == first["results"]["5"]["n_windows"]
    assert r5["sources"]["learned"] != first["results"]["5"]["sources"]["learned"]
    per_step = r5["sources"]["learned"]["mae_per_step_translation"]
    assert len(per_step) == 5 and 0 < r5["sources"]["learned"]["mae_translation"] < 1.0
    assert "¹ (K = 10 model)" in (tmp_path / "long" / "prediction.md").read_text()
    both = run_prediction_benchmark(
        small,
        tmp_path / "both",
        replace(TINY, horizons=(5, 10)),
        checkpoints=str(run / "models" / "K10"),
        progress=False,
    )
    once = both["training"]["10"]["train_seconds_total"]
    assert once > 0 and both["budget"]["train_seconds_total"] == pytest.approx(once)  # not twice
    with pytest.raises(DataFileError, match="fewer than the horizon 10"):
        run_prediction_benchmark(
            small,
            tmp_path / "short",
            replace(TINY, horizons=(10,)),
            checkpoints=str(run / "models" / "K05"),
            progress=False,
        )


def test_first_steps_source_returns_the_first_predictions() -> None:
    from proact.study.prediction_eval import _FirstSteps

    class Source:
        history, horizon = 3, 4

        def reset(self) -> None:
            self.was_reset = True

        def predict_many(self, obs):
            return np.arange(len(obs) * 4 * 6, dtype=float).reshape(len(obs), 4, 6)

    src = Source()
    short = _FirstSteps(src, 2)
    short.reset()
    assert src.was_reset and short.horizon == 2 and short.history == 3
    np.testing.assert_array_equal(short.predict_many([0, 1]), src.predict_many([0, 1])[:, :2])


def test_cli_eval_prediction_prints_json(
    small: Path, trained_run: tuple[Path, dict], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    run, _ = trained_run
    parser = argparse.ArgumentParser(prog="proact")
    study_cli.add_parser(parser.add_subparsers(dest="command"))
    out = tmp_path / "cli"
    args = parser.parse_args(
        [
            "eval",
            "prediction",
            "--data",
            str(small),
            "--horizons",
            "5",
            "--checkpoints",
            str(run / "models" / "K{K:02d}"),
            "--history",
            "20",
            "--eval-stride",
            "5",
            "--backend",
            "torch",
            "--out",
            str(out),
            "--no-progress",
            "--json",
        ]
    )
    assert args.func(args) == 0
    printed = json.loads(capsys.readouterr().out)
    assert printed["command"].startswith("proact eval prediction --data ")
    assert "--eval-stride 5" in printed["command"] and printed["run_dir"] == str(out)
    assert (out / "prediction.json").is_file() and (out / "qualitative.png").is_file()
    with pytest.raises(SystemExit):  # `eval` needs an evaluation name
        parser.parse_args(["eval"])
    assert "prediction" in study_cli.EVAL_COMMANDS
