"""The dataset generator: the `small` preset end to end through the CLI hook, and its pieces."""

from __future__ import annotations

import argparse
import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from proact.data.trial import open_dataset
from proact.geometry.polyline import cumulative_arc_length
from proact.sim.cohort import default_cohort
from proact.sim.dyad import GOAL_SPEED
from proact.sim.generate import (
    PRESETS,
    REST_EXTRA_AFTER_S,
    REST_EXTRA_BEFORE_S,
    REST_PADDING_S,
    REVERSE_SUFFIX,
    add_generate_parser,
    average_object_path,
    generate_dataset,
    plan_jobs,
    run_job,
    train_layouts,
)


@pytest.fixture(scope="module")
def small_dataset(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict]:
    """`proact data generate --preset small` through the parser hook (2 workers)."""
    out = tmp_path_factory.mktemp("gen") / "small"
    parser = argparse.ArgumentParser(prog="proact data")
    add_generate_parser(parser.add_subparsers(dest="data_command"))
    args = parser.parse_args(
        [
            "generate",
            "--out",
            str(out),
            "--preset",
            "small",
            "--seed",
            "3",
            "--workers",
            "2",
            "--no-progress",
            "--json",
        ]
    )
    printed: list[str] = []
    assert args.func(args, echo=printed.append) == 0
    return out, json.loads(printed[0])


def test_small_preset_is_a_valid_dataset(small_dataset: tuple[Path, dict]) -> None:
    out, summary = small_dataset
    ds = open_dataset(out)
    spec = PRESETS["small"]
    n_train = spec.train_pairs * spec.trials_per_pair
    n_test = spec.test_pairs * spec.test_trials_per_pair
    assert len(ds) == n_train + n_test == summary["n_trials"]
    assert summary["splits"] == {"train": n_train, "test": n_test}
    md = ds.metadata
    train, test = md[md["split"] == "train"], md[md["split"] == "test"]
    assert set(train["object"]) == {"stretcher"} and set(test["object"]) == {"container"}
    variants = {n + suffix for n in spec.train_layouts for suffix in ("", REVERSE_SUFFIX)}
    assert set(train["layout"]) <= variants and set(test["layout"]) == {"evaluation"}
    assert set(train["pair"]).isdisjoint(set(test["pair"]))  # the test pairs are held out
    train_persons = {p for s in train["persons"] for p in s.split(";")}
    assert train_persons.isdisjoint({p for s in test["persons"] for p in s.split(";")})
    assert set(md["behaviour"]) <= set(spec.behaviours)
    assert (md["rate_hz"] == 200.0).all() and ds.info["preset"] == "small" and ds.info["seed"] == 3
    for trial in ds.trials():
        assert np.diff(trial.t) == pytest.approx(0.005)
        assert trial.meta["source"] == "sim" and trial.meta["outcome"] in (
            "goal",
            "collision",
            "timeout",
        )
    outcomes = ds.info["outcomes"]
    assert outcomes.get("goal", 0) >= 0.8 * len(ds)  # simulated dyads mostly succeed


def test_layouts_carry_the_average_demonstrated_path(small_dataset: tuple[Path, dict]) -> None:
    out, _ = small_dataset
    ds = open_dataset(out)
    assert sorted(ds.layout_names()) == sorted(p.stem for p in (out / "layouts").glob("*.yaml"))
    for name in ds.layout_names():
        ws = ds.layout(name)
        path = ws.reference_path
        steps = np.diff(cumulative_arc_length(path))
        # chords of 0.1 m arcs (a radius >= 0.18 m: the evaluation's corners are 0.6 m, and a team
        # coming to rest settles a few centimetres sideways)
        assert steps[:-1] == pytest.approx(0.1, abs=5e-3) and 0 < steps[-1] <= 0.1 + 1e-9
        # the average of the trials' object paths of that layout (first point ~ where the team
        # starts: the end of the rest padding, during which the persons settle their hold)
        trials = [t for t in ds.trials() if t.meta["layout"] == name]
        starts = np.array([t.pose7[round(t.meta["rest_before_s"] / 0.005), :2] for t in trials])
        assert path[0] == pytest.approx(starts.mean(axis=0), abs=0.01)
        assert np.linalg.norm(path[-1] - [ws.goal.x, ws.goal.y]) < 0.2


def test_same_seed_same_dataset_whatever_the_worker_count(
    small_dataset: tuple[Path, dict], tmp_path: Path
) -> None:
    out, summary = small_dataset  # made with 2 workers
    again = generate_dataset(tmp_path / "again", "small", seed=3, workers=1, progress=False)
    assert (
        open_dataset(again).fingerprint()
        == summary["fingerprint"]
        == open_dataset(out).fingerprint()
    )


def test_jobs_and_trials_are_deterministic() -> None:
    cohort = default_cohort()
    jobs = plan_jobs(PRESETS["small"], cohort, seed=9)
    assert jobs == plan_jobs(PRESETS["small"], cohort, seed=9)
    assert jobs != plan_jobs(PRESETS["small"], cohort, seed=10)
    default_jobs = plan_jobs(PRESETS["default"], cohort, seed=0)
    train = [j for j in default_jobs if j.split == "train"]
    test = [j for j in default_jobs if j.split == "test"]
    assert len(train) == 31 * 16 and len(test) == 22
    layouts = train_layouts(PRESETS["default"])
    assert len(layouts) >= 8 and not any(n.startswith("evaluation") for n in layouts)
    assert {
        "train_corner",
        "train_corner_right",
        "train_zigzag",
        "train_uturn",
        "train_doorway",
    } <= set(layouts)
    assert {j.object_name for j in test} == {"container"} and {j.layout for j in test} == {
        "evaluation"
    }


def test_default_design_is_balanced() -> None:
    """Every pair travels every layout; every layout x direction x instruction appears 6-7 times."""
    spec = PRESETS["default"]
    train = [j for j in plan_jobs(spec, default_cohort(), seed=0) if j.split == "train"]
    layouts = train_layouts(spec)
    for pair in {j.pair_id for j in train}:
        assert {j.layout.removesuffix(REVERSE_SUFFIX) for j in train if j.pair_id == pair} == set(
            layouts
        )
    counts: dict[tuple[str, str], int] = {}
    for j in train:
        counts[(j.layout, j.behaviour)] = counts.get((j.layout, j.behaviour), 0) + 1
    n_combos = 2 * len(layouts) * len(spec.behaviours)
    assert len(counts) == n_combos and set(counts.values()) <= {
        len(train) // n_combos,
        len(train) // n_combos + 1,
    }
    jobs = plan_jobs(spec, default_cohort(), seed=0)
    before = np.array([j.rest_before_s for j in jobs])
    after = np.array([j.rest_after_s for j in jobs])
    # at least the model's history, then a per-trial draw: a rest's length does not tell the start
    assert before.min() >= REST_PADDING_S and after.min() >= REST_PADDING_S
    assert before.max() <= REST_PADDING_S + REST_EXTRA_BEFORE_S
    assert after.max() <= REST_PADDING_S + REST_EXTRA_AFTER_S
    assert np.std(before) > 0.8 and np.std(after) > 0.4  # ~U(3, 7) and ~U(3, 5)
    # on the 20 Hz grid, and drawn from a stream of their own: the persons do not change with them
    assert np.allclose(before * 20, np.round(before * 20))
    flat = replace(spec, rest_extra_before_s=0.0, rest_extra_after_s=0.0)
    flat_jobs = plan_jobs(flat, default_cohort(), seed=0)
    assert [(j.leader, j.follower, j.seed) for j in flat_jobs] == [
        (j.leader, j.follower, j.seed) for j in jobs
    ]
    assert all(j.rest_before_s == REST_PADDING_S for j in flat_jobs)


def test_recordings_start_and_end_at_rest(small_dataset: tuple[Path, dict]) -> None:
    """Motion capture runs at least `rest_s` before the team starts and after it stops: windows
    see rest -> motion and motion -> rest."""
    out, _ = small_dataset
    rest_min = PRESETS["small"].rest_s
    lengths = []
    for trial in open_dataset(out).trials():
        rest = trial.meta["rest_before_s"]
        lengths.append(rest)
        assert rest >= rest_min and trial.meta["rest_after_s"] >= rest_min
        speed = np.linalg.norm(np.diff(trial.pose7[:, :2], axis=0), axis=1) / np.diff(trial.t)
        n_rest = round(rest / 0.005) // 10  # 50 ms windows
        # the paper's windowed speed (50 ms means, then differences): mocap noise averages out
        n = (trial.n_samples // 10) * 10
        means = trial.pose7[:n, :2].reshape(-1, 10, 2).mean(axis=1)
        slow = np.linalg.norm(np.diff(means, axis=0), axis=1) / 0.05
        # standing, the persons settle their hold and turn the object onto their route's heading
        # (up to ~0.1 m/s where the route leaves at an angle), then rest before the go
        assert slow[: n_rest - 1].max() < 3 * GOAL_SPEED, trial.trial_id
        assert slow[n_rest - 1 - min(n_rest - 1, 20) : n_rest - 1].max() < GOAL_SPEED, (
            trial.trial_id
        )
        start = next(e["t"] for e in trial.meta["events"] if e["kind"] == "motion_start")
        assert start >= rest
        if trial.meta["outcome"] == "goal":
            n_after = round(rest_min / 0.005) // 10
            assert slow[-(n_after - 1) :].max() < 1.5 * GOAL_SPEED, (
                trial.trial_id
            )  # swaying below GOAL_SPEED
        assert speed.size == trial.n_samples - 1
    assert len(set(lengths)) > 1  # the pre-roll's length varies from trial to trial


def test_run_job_reproduces_its_trial(tmp_path: Path) -> None:
    from proact.data.trial import read_trial

    job = plan_jobs(PRESETS["small"], default_cohort(), seed=1)[0]
    job = type(job)(**{**job.__dict__, "max_time_s": 3.0})
    (tmp_path / "a" / "trials").mkdir(parents=True)
    (tmp_path / "b" / "trials").mkdir(parents=True)
    ra, rb = run_job(job, str(tmp_path / "a")), run_job(job, str(tmp_path / "b"))
    assert ra["row"] == rb["row"]
    ta = read_trial(tmp_path / "a" / ra["row"]["file"])
    tb = read_trial(tmp_path / "b" / rb["row"]["file"])
    assert np.array_equal(ta.pose7, tb.pose7) and ta.meta == tb.meta


def test_average_object_path() -> None:
    a = np.column_stack([np.linspace(0, 4, 41), np.zeros(41)])
    b = np.column_stack([np.linspace(0, 4, 17), np.full(17, 0.4)])
    avg = average_object_path([a, b])
    assert avg[:, 1] == pytest.approx(0.2)
    assert avg[0] == pytest.approx([0.0, 0.2]) and avg[-1] == pytest.approx([4.0, 0.2])
    assert np.diff(avg[:, 0]) == pytest.approx(0.1)
    with pytest.raises(ValueError, match="at least one path"):
        average_object_path([])


def test_generate_refuses_bad_input(small_dataset: tuple[Path, dict], tmp_path: Path) -> None:
    out, _ = small_dataset
    with pytest.raises(ValueError, match="already exists"):
        generate_dataset(out, "small", progress=False)
    with pytest.raises(ValueError, match="valid presets: default, small"):
        generate_dataset(tmp_path / "x", "huge", progress=False)
    with pytest.raises(ValueError, match="seed"):
        generate_dataset(tmp_path / "x", "small", seed=-1, progress=False)
