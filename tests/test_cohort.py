"""Cohort files: population draws, explicit individuals and pairs, per-trial variation,
validation."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml

from proact.sim.cohort import default_cohort, load_cohort, study_cohort
from proact.sim.person_params import PARAM_SPECS, PersonParams


def test_default_cohort_covers_every_parameter() -> None:
    c = default_cohort()
    assert set(c.distributions) == set(PARAM_SPECS)
    assert set(c.behaviours) >= {"normal", "quickly", "smoothly", "avoiding_obstacles"}
    for name, d in c.distributions.items():
        assert d.low <= d.high, name


def test_study_cohort_is_calibrated_within_the_published_ranges() -> None:
    """The calibration may only narrow the default (published) ranges, never leave them."""
    default, study = default_cohort(), study_cohort()
    assert set(study.distributions) == set(default.distributions)
    narrowed = []
    for name, d in study.distributions.items():
        ref = default.distributions[name]
        assert ref.low <= d.low <= d.high <= ref.high, name
        if (d.low, d.high) != (ref.low, ref.high):
            narrowed.append(name)
    # the four calibrations narrowed these, nothing else (docs/study.md, "Calibration")
    assert sorted(narrowed) == sorted(
        [
            "preferred_speed",
            "max_accel",
            "max_decel",
            "lateral_accel",
            "lookahead",
            "sway_amplitude",
            "bob_amplitude",
            "adapt_gain",
            "steer_lead",
            "arm_stiffness",
            "rot_stiffness",
        ]
    )
    assert dict(study.trial_variation) == dict(default.trial_variation)


def test_draw_persons_are_distinct_in_range_and_reproducible() -> None:
    c = default_cohort()
    people = c.draw_persons(20, np.random.default_rng(3))
    assert len({p.person_id for p in people}) == 20
    assert len({p.preferred_speed for p in people}) == 20
    for p in people:
        for name, d in c.distributions.items():
            assert d.low - 1e-12 <= getattr(p, name) <= d.high + 1e-12 or name in (
                "max_speed",
                "follower_yield_time",
            )
    again = c.draw_persons(20, np.random.default_rng(3))
    assert again == people
    assert c.draw_persons(20, np.random.default_rng(4)) != people


def test_draw_pairs_assigns_roles_and_never_reuses_a_person() -> None:
    pairs = default_cohort().draw_pairs(6, np.random.default_rng(0))
    ids = [pid for p in pairs for pid in p.person_ids]
    assert len(set(ids)) == 12
    assert [p.pair_id for p in pairs] == [f"pair{k:02d}" for k in range(1, 7)]
    assert all(p.leader.role == "leader" and p.follower.role == "follower" for p in pairs)
    later = default_cohort().draw_pairs(2, np.random.default_rng(0), first_index=7)
    assert {p.pair_id for p in later} == {"pair07", "pair08"} and not set(
        later[0].person_ids
    ) & set(ids)


def test_trial_variant_is_the_same_person_slightly_changed() -> None:
    c = default_cohort()
    base = c.draw_persons(1, np.random.default_rng(1))[0]
    variants = [c.trial_variant(base, np.random.default_rng(k)) for k in range(30)]
    speeds = np.array([v.preferred_speed for v in variants])
    assert all(v.person_id == base.person_id and v.role == base.role for v in variants)
    assert np.std(speeds) > 0 and np.all(np.abs(speeds / base.preferred_speed - 1) < 0.1)
    assert np.all(
        np.abs(np.array([v.reaction_delay for v in variants]) / base.reaction_delay - 1) < 0.3
    )
    assert all(v.body_radius == base.body_radius for v in variants)  # cv 0 in the default cohort


def _write(tmp_path: Path, data: dict, name: str = "c.yaml") -> Path:
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data) if name.endswith(".yaml") else json.dumps(data))
    return path


def _minimal() -> dict:
    return {
        "name": "mine",
        "population": {"preferred_speed": {"dist": "uniform", "min": 0.7, "max": 0.9}},
    }


def test_explicit_individuals_and_pairs_come_first(tmp_path: Path) -> None:
    data = _minimal()
    data["individuals"] = [
        {"person_id": "alice", "preferred_speed": 0.95, "arm_stiffness": 500.0},
        {"person_id": "bob", "role": "follower"},
    ]
    data["pairs"] = [{"pair_id": "ab", "leader": "alice", "follower": "bob"}]
    data["behaviours"] = {"quickly": {"speed_factor": 1.4}, "carefully": {"speed_factor": 0.7}}
    c = load_cohort(_write(tmp_path, data, "c.json"))
    pairs = c.draw_pairs(3, np.random.default_rng(0))
    assert pairs[0].pair_id == "ab" and pairs[0].leader.person_id == "alice"
    assert pairs[0].leader.preferred_speed == 0.95 and pairs[0].leader.arm_stiffness == 500.0
    assert 0.7 <= pairs[0].follower.preferred_speed <= 0.9  # drawn from the population
    assert (
        pairs[0].follower.arm_stiffness == PersonParams().arm_stiffness
    )  # not in the population: default
    assert len({pid for p in pairs for pid in p.person_ids}) == 6
    assert c.behaviour("quickly").speed_factor == 1.4 and c.behaviour("quickly").accel_factor == 1.3
    assert c.behaviour("carefully").speed_factor == 0.7
    # the same file always gives the same explicit persons
    assert load_cohort(tmp_path / "c.json").individuals == c.individuals


@pytest.mark.parametrize(
    ("mutate", "message"),
    [
        (lambda d: d.pop("population"), r"population: missing field"),
        (
            lambda d: d["population"].update(
                arm_stiffness={"dist": "uniform", "min": -5, "max": 100}
            ),
            r"population\.arm_stiffness\.min: must be > 0 \(N/m\), got -5",
        ),
        (
            lambda d: d["population"].update(follower_mass={"dist": "fixed", "value": -2.0}),
            r"population\.follower_mass\.value: must be > 0 \(kg\)",
        ),
        (
            lambda d: d["population"].update(lookahead={"dist": "uniform", "min": 3.0, "max": 1.0}),
            r"population\.lookahead: min \(3\) > max \(1\)",
        ),
        (
            lambda d: d["population"].update(lookahead={"dist": "uniform", "min": 1.0}),
            r"population\.lookahead\.max: missing field",
        ),
        (
            lambda d: d["population"].update(lookahead={"dist": "beta", "min": 1.0, "max": 2.0}),
            r"population\.lookahead\.dist: unknown distribution 'beta'",
        ),
        (
            lambda d: d["population"].update(charisma={"dist": "fixed", "value": 1.0}),
            r"population\.charisma: unknown parameter",
        ),
        (
            lambda d: d.update(individuals=[{"person_id": "a", "role": "captain"}]),
            r"individuals\[0\]\.role: unknown role 'captain'",
        ),
        (
            lambda d: d.update(individuals=[{"role": "leader"}]),
            r"individuals\[0\]\.person_id: missing field",
        ),
        (
            lambda d: d.update(individuals=[{"person_id": "a", "arm_damping": -1.0}]),
            r"individuals\[0\]\.arm_damping: must be >= 0",
        ),
        (
            lambda d: d.update(
                individuals=[{"person_id": "a"}],
                pairs=[{"pair_id": "x", "leader": "a", "follower": "zed"}],
            ),
            r"pairs\[0\]\.follower: unknown person 'zed'",
        ),
        (
            lambda d: d.update(trial_variation={"preferred_speed": 2.0}),
            r"trial_variation\.preferred_speed: must be",
        ),
        (
            lambda d: d.update(behaviours={"quickly": {"speed_factor": -1}}),
            r"behaviours\.quickly: field 'speed_factor'",
        ),
        (lambda d: d.update(colour="red"), r"unknown key\(s\) \['colour'\]"),
    ],
)
def test_bad_cohort_files_name_the_file_and_field(tmp_path: Path, mutate, message: str) -> None:
    data = _minimal()
    mutate(data)
    path = _write(tmp_path, data)
    with pytest.raises(ValueError, match=message) as exc:
        load_cohort(path)
    assert str(exc.value).startswith(str(path))


def test_missing_cohort_file(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match=r"nope\.yaml"):
        load_cohort(tmp_path / "nope.yaml")
