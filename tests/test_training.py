"""Training (paper §IV-A): it learns what constant twist cannot, run files, resume, CLI, bench."""

from __future__ import annotations

import argparse
import csv
import itertools
import json
from dataclasses import dataclass

import numpy as np
import pytest
import torch

import proact.learning.train as train_mod
from proact.learning.checkpoint import read_config
from proact.learning.model import ModelConfig
from proact.learning.predictor import Predictor
from proact.learning.train import METRICS_COLUMNS, TrainConfig, lr_at, train
from train_command import train_argv, train_parser, write_dataset

DT = 0.1  # s per step of the synthetic windows
TINY = ModelConfig(
    history=8, horizon=6, path_points=12, d_model=32, n_heads=4, n_layers=1, d_ff=64, dropout=0.0
)
SMALL = ModelConfig(
    history=5, horizon=3, path_points=4, d_model=16, n_heads=2, n_layers=1, d_ff=16, dropout=0.1
)


pytestmark = pytest.mark.usefixtures("one_torch_thread")


@dataclass
class Windows:
    state: np.ndarray
    path: np.ndarray
    future: np.ndarray


def turning_windows(n: int, cfg: ModelConfig = TINY, seed: int = 0, radius: float = 1.0) -> Windows:
    """The object has moved straight at speed v (history: identical for every window up to v and
    noise); the path ahead, in the object frame, turns left or right onto an arc of `radius` at
    a distance d ahead (sometimes beyond the horizon). The future follows the path: yaw rate 0
    until the object reaches d, then +-v/radius. Only the path tokens reveal the turn."""
    rng = np.random.default_rng(seed)
    T, K, P = cfg.history, cfg.horizon, cfg.path_points
    v = rng.uniform(0.5, 1.0, n)
    d = rng.uniform(0.0, 1.2, n)
    turn = rng.choice([-1.0, 1.0], n)
    state = np.zeros((n, T, 13))
    state[:, :, 0] = v[:, None] * np.arange(-T + 1, 1) * DT
    state[:, :, 6] = 1.0  # qw: heading unchanged over the history
    state[:, :, 7] = v[:, None]
    state[:, :, 7:] += rng.normal(0.0, 0.01, (n, T, 6))
    s = np.arange(P) * 0.1
    arc = np.maximum(s[None, :] - d[:, None], 0.0) / radius
    path = np.stack(
        [
            np.minimum(s[None, :], d[:, None]) + radius * np.sin(arc),
            turn[:, None] * radius * (1.0 - np.cos(arc)),
        ],
        axis=-1,
    )
    # future step k covers ((k-1) DT, k DT]: the turned fraction of it sets the mean yaw rate
    travelled = v[:, None] * np.arange(1, K + 1) * DT
    frac = np.clip((travelled - d[:, None]) / (v[:, None] * DT), 0.0, 1.0)
    future = np.zeros((n, K, 6))
    future[:, :, 0] = v[:, None]
    future[:, :, 5] = turn[:, None] * frac * v[:, None] / radius
    return Windows(state.astype(np.float32), path.astype(np.float32), future.astype(np.float32))


def random_windows(n: int, cfg: ModelConfig = SMALL, seed: int = 0, offset: float = 0.0) -> Windows:
    rng = np.random.default_rng(seed)
    return Windows(
        rng.normal(offset, 1.0, (n, cfg.history, 13)).astype(np.float32),
        rng.normal(offset, 1.0, (n, cfg.path_points, 2)).astype(np.float32),
        rng.normal(offset, 0.3, (n, cfg.horizon, 6)).astype(np.float32),
    )


FAST = {"batch_size": 32, "num_threads": 1}


def test_learns_a_turn_that_constant_twist_cannot_anticipate(tmp_path):
    w_train, w_val = turning_windows(2048, seed=0), turning_windows(512, seed=1)
    # constant twist: the most recent twist, repeated over the horizon (paper §V baseline)
    constant = np.repeat(w_val.state[:, -1:, 7:], TINY.horizon, axis=1)
    mae_constant = np.abs(constant - w_val.future)[..., 3:].mean()
    result = train(
        w_train,
        w_val,
        TINY,
        TrainConfig(epochs=8, lr=3e-3, batch_size=64, num_threads=1),
        tmp_path,
        "turning",
        progress=False,
        tensorboard=False,
    )
    predictor = Predictor.from_checkpoint(tmp_path, backend="torch")
    pred = predictor.predict_batch(w_val.state, w_val.path)
    mae_model = np.abs(pred - w_val.future)[..., 3:].mean()
    assert mae_constant > 0.04  # the pattern is there to be learned
    assert mae_model < 0.5 * mae_constant, (mae_model, mae_constant)
    # the turn direction is read from the path: sign agreement where the object is turning
    turning = np.abs(w_val.future[..., 5]) > 0.2
    assert (np.sign(pred[..., 5][turning]) == np.sign(w_val.future[..., 5][turning])).mean() > 0.9
    assert result.metrics[-1]["val_mae_angular"] == pytest.approx(mae_model, rel=1e-4)


def test_run_directory_metrics_tensorboard_and_best_checkpoint(tmp_path):
    w_train, w_val = random_windows(96, seed=0), random_windows(40, seed=1, offset=0.5)
    result = train(
        w_train,
        w_val,
        SMALL,
        TrainConfig(epochs=3, **FAST),
        tmp_path,
        "fp-1",
        progress=False,
        window_cfg={"history": 5},
        extra_config={"data": {"pairs": ["p1"]}},
    )
    with open(tmp_path / "metrics.csv") as f:
        rows = list(csv.DictReader(f))
    assert tuple(rows[0]) == METRICS_COLUMNS and [int(r["epoch"]) for r in rows] == [1, 2, 3]
    val = [float(r["val_loss"]) for r in rows]
    config = read_config(tmp_path)
    best = int(np.argmin(val)) + 1
    assert config["epoch"] == best == result.best_epoch
    assert config["val_loss"] == pytest.approx(min(val))
    assert config["data_fingerprint"] == "fp-1" and config["window"] == {"history": 5}
    assert config["data"] == {"pairs": ["p1"]} and config["train"]["lr"] == 1e-3
    # normalisation from the training windows only (validation is shifted by +0.5)
    np.testing.assert_allclose(
        config["normalization"]["state_mean"], w_train.state.reshape(-1, 13).mean(0), atol=1e-5
    )
    assert list((tmp_path / "tb").glob("events.out.tfevents.*"))
    assert float(rows[0]["lr"]) > float(rows[-1]["lr"])  # cosine decay
    state = torch.load(tmp_path / "last.pt", weights_only=True)
    assert state["epoch"] == 3 and len(state["metrics"]) == 3


def test_interrupted_run_resumes_and_matches_an_uninterrupted_one(tmp_path, monkeypatch):
    w_train, w_val = random_windows(96, seed=0), random_windows(40, seed=1)
    cfg = TrainConfig(epochs=3, **FAST)  # dropout on: the RNG state must be restored too
    full = train(
        w_train, w_val, SMALL, cfg, tmp_path / "full", "fp", progress=False, tensorboard=False
    )

    calls = {"n": 0}
    real_validate = train_mod._validate

    def crash_in_epoch_2(*args, **kwargs):
        calls["n"] += 1
        if calls["n"] == 2:
            raise KeyboardInterrupt
        return real_validate(*args, **kwargs)

    monkeypatch.setattr(train_mod, "_validate", crash_in_epoch_2)
    with pytest.raises(KeyboardInterrupt):
        train(w_train, w_val, SMALL, cfg, tmp_path / "cut", "fp", progress=False, tensorboard=False)
    monkeypatch.setattr(train_mod, "_validate", real_validate)
    with open(tmp_path / "cut" / "metrics.csv") as f:
        assert len(list(csv.DictReader(f))) == 1  # only the finished epoch was recorded

    resumed = train(
        w_train, w_val, SMALL, cfg, tmp_path / "cut", "fp", progress=False, tensorboard=False
    )
    assert resumed.resumed_from == 1 and resumed.last_epoch == 3
    keys = ("train_loss", "val_loss", "val_mae_linear", "val_mae_angular", "lr")
    for a, b in zip(full.metrics, resumed.metrics, strict=True):
        assert [a[k] for k in keys] == pytest.approx([b[k] for k in keys], rel=1e-6, abs=1e-9)

    again = train(
        w_train, w_val, SMALL, cfg, tmp_path / "cut", "fp", progress=False, tensorboard=False
    )
    assert again.resumed_from == 3 and len(again.metrics) == 3  # finished: nothing to do


def test_resume_with_other_config_or_data_is_refused(tmp_path):
    w_train, w_val = random_windows(64, seed=0), random_windows(32, seed=1)

    def run(cfg: TrainConfig, fingerprint: str, **kwargs):
        """`train` on the same windows into the same run directory."""
        return train(
            w_train,
            w_val,
            SMALL,
            cfg,
            tmp_path,
            fingerprint,
            progress=False,
            tensorboard=False,
            **kwargs,
        )

    run(TrainConfig(epochs=1, **FAST), "fp-a")
    with pytest.raises(ValueError, match=r"train\.lr: 0\.001 -> 0\.002"):
        run(TrainConfig(epochs=1, lr=2e-3, **FAST), "fp-a")
    with pytest.raises(ValueError, match="data_fingerprint: 'fp-a' -> 'fp-b'"):
        run(TrainConfig(epochs=1, **FAST), "fp-b")
    # device / thread count are execution settings, not part of the run's identity
    ok = run(TrainConfig(epochs=1, batch_size=32, num_threads=2), "fp-a")
    assert ok.resumed_from == 1
    fresh = run(TrainConfig(epochs=1, **FAST), "fp-b", resume=False)
    assert fresh.resumed_from is None and read_config(tmp_path)["data_fingerprint"] == "fp-b"


def test_bad_windows_and_settings_are_refused(tmp_path):
    good = random_windows(16)
    with pytest.raises(ValueError, match=r"training windows: state must be \(N, 5, 13\)"):
        train(
            random_windows(
                16, ModelConfig(history=6, horizon=3, path_points=4, d_model=16, n_heads=2)
            ),
            good,
            SMALL,
            TrainConfig(epochs=1),
            tmp_path,
            "x",
            progress=False,
            tensorboard=False,
        )
    empty = Windows(good.state[:0], good.path[:0], good.future[:0])
    with pytest.raises(ValueError, match="validation windows are empty"):
        train(
            good,
            empty,
            SMALL,
            TrainConfig(epochs=1),
            tmp_path,
            "x",
            progress=False,
            tensorboard=False,
        )
    with pytest.raises(ValueError, match="lr_schedule"):
        TrainConfig(lr_schedule="step")
    if not torch.cuda.is_available():
        with pytest.raises(ValueError, match="CUDA is not available"):
            train(
                good,
                good,
                SMALL,
                TrainConfig(epochs=1, device="cuda"),
                tmp_path,
                "x",
                progress=False,
            )


def test_training_fast_path_is_the_encoder_layers_function():
    from proact.learning.model import TwistTransformer, _dropout, _encode_queries

    torch.manual_seed(0)
    cfg = ModelConfig(
        history=7, horizon=3, path_points=5, d_model=32, n_heads=4, n_layers=2, d_ff=48, dropout=0.0
    )
    model = (
        TwistTransformer(cfg).double().train()
    )  # float64: differences are then the function's, not rounding
    state, path = (
        torch.randn(5, 7, 13, dtype=torch.float64),
        torch.randn(5, 5, 2, dtype=torch.float64),
    )

    def reference(m):  # nn.TransformerEncoderLayer's own forward (its training path)
        b = state.shape[0]
        x = torch.cat(
            (
                m.state_proj(state) + m.pos_history,
                m.path_proj(path) + m.pos_path,
                (m.query_tokens + m.pos_query).unsqueeze(0).expand(b, -1, -1),
            ),
            dim=1,
        )
        x = m.layers[0](x)
        return m.head(_encode_queries(m.layers[1], x, cfg.horizon))

    fast, ref = model(state, path), reference(model)
    torch.testing.assert_close(fast, ref, rtol=1e-10, atol=1e-12)
    g_fast = torch.autograd.grad(fast.square().sum(), list(model.parameters()))
    g_ref = torch.autograd.grad(ref.square().sum(), list(model.parameters()))
    for a, b in zip(g_fast, g_ref, strict=True):
        torch.testing.assert_close(a, b, rtol=1e-9, atol=1e-12)
    # dropout: keep rate 1 - p, kept values scaled by 1 / (1 - p), reproducible from the seed
    x = torch.ones(200_000)
    torch.manual_seed(3)
    y = _dropout(x, 0.1)
    assert torch.unique(y).tolist() == [0.0, pytest.approx(1 / 0.9)]
    assert (y > 0).float().mean().item() == pytest.approx(0.9, abs=0.003)
    torch.manual_seed(3)
    assert torch.equal(_dropout(x, 0.1), y) and _dropout(x, 0.0) is x


def test_cosine_schedule_starts_at_the_papers_rate():
    cfg = TrainConfig()
    lrs = [lr_at(s, 100, cfg) for s in range(100)]
    assert lrs[0] == 1e-3 and lrs[-1] == pytest.approx(1e-5)
    assert all(a >= b for a, b in itertools.pairwise(lrs))
    assert lr_at(57, 100, TrainConfig(lr_schedule="constant")) == 1e-3


def test_bench_train_reports_samples_per_second(capsys):
    from proact.bench import train as bench_train

    parser = argparse.ArgumentParser()
    bench_train.add_arguments(parser)
    args = parser.parse_args(
        ["--batch-size", "4", "--steps", "2", "--warmup", "1", "--threads", "1", "--json"]
    )
    assert bench_train.run(args) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["parameters"] == 2_147_590 and out["batch_size"] == 4
    assert out["samples_per_s"] > 0
    assert out["settings"]["fused_optimizer"] is True and out["settings"]["torch_threads"] == 1


def test_bench_train_compare_runs_baseline_and_chosen_in_alternating_rounds(capsys):
    from proact.bench import train as bench_train

    parser = argparse.ArgumentParser()
    bench_train.add_arguments(parser)
    args = parser.parse_args(
        [
            "--compare",
            "--rounds",
            "2",
            "--batch-size",
            "2",
            "--steps",
            "1",
            "--warmup",
            "1",
            "--threads",
            "1",
            "--history",
            "4",
            "--horizon",
            "2",
            "--path-points",
            "3",
            "--json",
        ]
    )
    assert bench_train.run(args) == 0
    out = json.loads(capsys.readouterr().out)
    base, chosen = out["baseline"], out["chosen"]
    assert (
        base["settings"]["fused_optimizer"] is False
        and base["settings"]["allocator_tuned"] is False
    )
    assert (
        base["settings"]["fast_train_layers"] is False
        and chosen["settings"]["fast_train_layers"] is True
    )
    assert (
        chosen["settings"]["fused_optimizer"] is True and chosen["settings"]["torch_threads"] == 1
    )
    assert len(base["per_round_samples_per_s"]) == len(chosen["per_round_samples_per_s"]) == 2
    assert out["speedup"] == pytest.approx(
        chosen["samples_per_s"] / base["samples_per_s"], rel=0.02
    )


# ---------------------------------------------------------------------- `proact train` on a dataset


def test_proact_train_and_export_commands(tmp_path, capsys):
    pytest.importorskip("proact.data.preprocess")
    from proact.data.preprocess import WindowConfig, build_windows
    from proact.data.reference_paths import reference_paths_by_layout
    from proact.data.trial import open_dataset

    data, run, onnx_file = tmp_path / "data", tmp_path / "run", tmp_path / "model.onnx"
    write_dataset(data)
    parser = train_parser()
    argv = train_argv(data, run, "--epochs", "1", "--batch-size", "512", "--threads", "1")
    args = parser.parse_args(argv)
    assert args.func(args) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["epochs"] == 1 and summary["best_epoch"] == 1 and summary["n_val_windows"] > 0
    config = read_config(run)
    assert config["model"]["d_model"] == 256 and config["model"]["history"] == 8
    assert config["window"]["path_points"] == 10 and len(config["data"]["train_pairs"]) == 3
    assert config["data"]["val_pairs"] and not set(config["data"]["val_pairs"]) & set(
        config["data"]["train_pairs"]
    )

    # the online path (poses -> tokens -> predictor) reproduces the training windows' path
    dataset = open_dataset(data)
    wcfg = WindowConfig(history=8, horizon=4, path_points=10)
    windows = build_windows(dataset, cfg=wcfg)
    predictor = Predictor.from_checkpoint(run, backend="torch", expect_history=8, expect_horizon=4)
    trial = next(dataset.trials())
    i = 20  # window i of the first trial has current step t = T + i
    T_world_obj = trial.T_world_obj()[i : i + wcfg.history + 1]
    ref = reference_paths_by_layout(dataset)["lab"]
    online = predictor.predict_from_poses(T_world_obj, ref)
    offline = predictor.predict(windows.state[i], windows.path[i])
    np.testing.assert_allclose(online, offline, atol=1e-5)

    with pytest.raises(ValueError, match="history T: requested 60, checkpoint has 8"):
        Predictor.from_checkpoint(run, expect_history=60)

    args = parser.parse_args(
        ["export", "onnx", "--checkpoint", str(run), "--out", str(onnx_file), "--check"]
    )
    assert args.func(args) == 0
    out = capsys.readouterr().out
    assert "max |difference|" in out
    err = float(out.split("max |difference|")[1].split()[0])
    assert err < 1e-4
