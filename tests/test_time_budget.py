"""Training to a time budget: the stride/epoch rule, a clean stop at the deadline, the recorded
plan."""

from __future__ import annotations

import json
import time

import numpy as np
import pytest
import torch

from proact.learning.budget import (
    SAFETY,
    Throughput,
    measure_throughput,
    parse_duration,
    plan_budget,
    windows_at_stride,
)
from proact.learning.checkpoint import load_checkpoint, read_config
from proact.learning.model import ModelConfig
from proact.learning.train import TrainConfig, train
from train_command import train_argv, train_parser, write_dataset

SMALL = ModelConfig(
    history=5, horizon=3, path_points=4, d_model=16, n_heads=2, n_layers=1, d_ff=16, dropout=0.1
)


pytestmark = pytest.mark.usefixtures("one_torch_thread")


def _windows(n: int, seed: int = 0):
    from types import SimpleNamespace

    rng = np.random.default_rng(seed)
    return SimpleNamespace(
        state=rng.normal(0, 1, (n, 5, 13)).astype(np.float32),
        path=rng.normal(0, 1, (n, 4, 2)).astype(np.float32),
        future=rng.normal(0, 0.3, (n, 3, 6)).astype(np.float32),
    )


def test_parse_duration_accepts_s_m_h_and_names_bad_input():
    assert (
        parse_duration("60m") == 3600
        and parse_duration("90s") == 90
        and parse_duration("1.5h") == 5400
    )
    assert parse_duration("45") == 45 and parse_duration(" 2m ") == 120
    for bad in ("", "10 min", "-5m", "0s", "1d", "m"):
        with pytest.raises(ValueError, match="time budget"):
            parse_duration(bad)


RATE = Throughput(train_samples_per_s=100.0, val_samples_per_s=300.0, startup_s=1.0, probe_s=2.0)


def _plan(available_s: float, n1: int = 60_000, **kw):
    return plan_budget(
        available_s,
        available_s,
        lambda s: -(-n1 // s),
        lambda s: -(-n1 // (3 * s)),
        RATE,
        overhead_s=0.0,
        **kw,
    )


def test_rule_keeps_every_window_while_min_epochs_fit():
    # stride 1: 600 s train + 66.7 s val = 666.7 s per epoch
    plan = _plan(12 * 666.7 / SAFETY)
    assert plan.fits and plan.stride == 1 and plan.epochs == 12
    assert plan.epoch_s == pytest.approx(666.67, rel=1e-3) and plan.n_train_windows == 60_000
    # a generous budget: the paper's 50 epochs at most
    assert _plan(1e7).epochs == 50 and _plan(1e7).stride == 1


def test_rule_raises_the_stride_until_min_epochs_fit():
    plan = _plan(3000.0)  # stride 1 fits 4 epochs, stride 3 (222 s) fits 13
    assert (
        plan.fits and plan.stride == 3 and plan.epochs == int(3000 * SAFETY // plan.epoch_s) >= 10
    )
    assert _plan(3000.0, min_epochs=4).stride == 1  # the minimum decides
    assert plan.estimated_s <= 3000.0


def test_rule_never_plans_fewer_than_min_epochs():
    plan = _plan(60.0, max_stride=5)  # even stride 5 (133 s per epoch) does not fit one epoch
    assert not plan.fits and plan.stride == 5 and plan.epochs == 10 and plan.epochs_that_fit == 0
    assert "stops at the budget after ~0 epoch(s)" in plan.summary()
    assert _plan(3 * 133.4 / SAFETY, max_stride=5).epochs_that_fit == 3
    with pytest.raises(ValueError, match="min_epochs"):
        _plan(60.0, min_epochs=0)


def test_windows_at_stride_matches_build_windows_starts():
    t = np.concatenate([np.arange(60, 90), np.arange(60, 75)])  # two trials, T = 60, stride 1
    assert windows_at_stride(t, 60, 1).all()
    assert t[windows_at_stride(t, 60, 4)].tolist() == [
        60,
        64,
        68,
        72,
        76,
        80,
        84,
        88,
        60,
        64,
        68,
        72,
    ]


def test_measure_throughput_is_positive_for_a_tiny_model():
    w = _windows(8)
    tp = measure_throughput(
        SMALL,
        TrainConfig(batch_size=16, num_threads=1),
        w.state,
        w.path,
        w.future,
        steps=1,
        warmup=1,
    )
    assert tp.train_samples_per_s > 0 and tp.val_samples_per_s > 0 and tp.startup_s > 0


def test_choose_threads_takes_the_fastest_candidate(monkeypatch):
    import proact.learning.budget as budget

    speed = {1: 30.0, 2: 12.0, 3: 20.0}  # a loaded machine: one thread wins
    monkeypatch.setattr(
        budget,
        "measure_throughput",
        lambda m, cfg, *a, **k: Throughput(speed[cfg.num_threads], 100.0, 0.1, 0.2),
    )
    best, rates = budget.choose_threads(
        SMALL, TrainConfig(), None, None, None, candidates=(1, 2, 3)
    )
    assert best == 1 and sorted(rates) == [1, 2, 3] and rates[3].train_samples_per_s == 20.0


def test_deadline_stops_after_a_finished_epoch_with_a_loadable_checkpoint_and_resumes(tmp_path):
    w_train, w_val = _windows(96), _windows(32, seed=1)
    cfg = TrainConfig(epochs=4, batch_size=16, num_threads=1)
    # a deadline already past: the first epoch still finishes (a run always leaves a checkpoint)
    cut = train(
        w_train,
        w_val,
        SMALL,
        cfg,
        tmp_path,
        "fp",
        progress=False,
        tensorboard=False,
        deadline=time.monotonic() - 1.0,
        extra_config={"time_budget": {"stride": 1, "epochs": 4}},
    )
    assert cut.stopped_at_deadline and cut.last_epoch == 1
    _model, config = load_checkpoint(tmp_path)
    assert config["epoch"] == 1 and config["time_budget"] == {"stride": 1, "epochs": 4}
    state = torch.load(tmp_path / "last.pt", weights_only=True)
    assert state["epoch"] == 1
    # rerun without a deadline: resumes and finishes, like an uninterrupted run
    done = train(w_train, w_val, SMALL, cfg, tmp_path, "fp", progress=False, tensorboard=False)
    assert done.resumed_from == 1 and done.last_epoch == 4 and not done.stopped_at_deadline
    full = train(
        w_train, w_val, SMALL, cfg, tmp_path / "full", "fp", progress=False, tensorboard=False
    )
    assert [r["val_loss"] for r in full.metrics] == pytest.approx(
        [r["val_loss"] for r in done.metrics], rel=1e-6
    )


def test_deadline_during_an_epoch_drops_that_epoch(tmp_path, monkeypatch):
    w_train, w_val = _windows(96), _windows(32, seed=1)
    cfg = TrainConfig(epochs=3, batch_size=16, num_threads=1)
    train(
        w_train,
        w_val,
        SMALL,
        TrainConfig(epochs=3, batch_size=16, num_threads=1),
        tmp_path,
        "fp",
        progress=False,
        tensorboard=False,
        deadline=time.monotonic() - 1.0,
    )  # leaves epoch 1
    # the next call's deadline falls inside its first epoch: it must stop without writing epoch 2
    clock = iter(np.arange(0.0, 1e4, 1.0))
    monkeypatch.setattr("proact.learning.train.time.monotonic", lambda: float(next(clock)))
    cut = train(
        w_train, w_val, SMALL, cfg, tmp_path, "fp", progress=False, tensorboard=False, deadline=3.5
    )
    assert cut.stopped_at_deadline and cut.last_epoch == 1
    assert torch.load(tmp_path / "last.pt", weights_only=True)["epoch"] == 1


def test_proact_train_time_budget_records_the_plan_and_resumes_it(tmp_path, capsys, monkeypatch):
    pytest.importorskip("proact.data.preprocess")
    import proact.learning.budget as budget

    # without --threads, proact train measures thread counts; here only 1 (keeps the test fast)
    real_choose, chose = budget.choose_threads, []
    monkeypatch.setattr(
        budget,
        "choose_threads",
        lambda *a, **k: chose.append(1) or real_choose(*a, candidates=(1,)),
    )
    data, run = tmp_path / "data", tmp_path / "run"
    write_dataset(data)
    parser = train_parser()
    options = "--epochs 2 --batch-size 128 --time-budget 10m --min-epochs 1 --max-stride 4"
    argv = train_argv(data, run, *options.split())
    args = parser.parse_args(argv)
    assert args.func(args) == 0
    summary = json.loads(capsys.readouterr().out)
    plan = summary["time_budget"]
    assert plan["budget_s"] == 600 and plan["fits"] and plan["stride"] == 1 and plan["epochs"] == 2
    assert (
        plan["throughput"]["train_samples_per_s"] > 0
        and plan["settings"]["fused_optimizer"] is True
    )
    assert chose == [1] and plan["settings"]["threads"] == 1  # measured: no --threads given
    assert read_config(run)["train"]["num_threads"] == plan["settings"]["threads"]
    assert summary["epochs"] == 2 and not summary["stopped_at_budget"]
    config = read_config(run)
    assert config["time_budget"]["stride"] == 1 and config["window"]["stride"] == 1
    assert json.loads((run / "plan.json").read_text())["epochs"] == 2

    # a rerun resumes with the stored plan instead of measuring again (finished: no thread probe)
    assert args.func(parser.parse_args(argv[:-1])) == 0
    assert "resuming the plan" in capsys.readouterr().out and chose == [1]
    with pytest.raises(ValueError, match="exclude each other"):
        args.func(parser.parse_args([*argv, "--stride", "2"]))
    # a budget in which not even one epoch fits is refused, with the time it would need
    tiny = [a if a != "10m" else "0.01s" for a in argv]
    tiny[tiny.index(str(run))] = str(tmp_path / "tiny")
    with pytest.raises(ValueError, match=r"one epoch at stride 4 takes .* give at least"):
        args.func(parser.parse_args(tiny))
