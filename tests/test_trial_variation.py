"""Trial-to-trial variation of a person: symmetric around the individual, inside its variation
range.

Before, a variant was clipped to the population range, widened only to the individual's own value:
an individual at the population's edge (or an explicit one outside it) never varied beyond its own
value, and half of its trials sat exactly on it. Now the variation is symmetric (in log space)
around the individual everywhere, and shrunk alike on both sides only at a hard domain bound.
"""

from __future__ import annotations

import math

import numpy as np

from proact.sim.cohort import TRUNCATION, parse_cohort, study_cohort
from proact.sim.person_params import PersonParams

N = 400


def _cohort(cv: float = 0.10):
    return parse_cohort(
        {
            "name": "edges",
            "population": {
                "arm_stiffness": {"dist": "uniform", "min": 200.0, "max": 800.0},
                "preferred_speed": {"dist": "uniform", "min": 0.6, "max": 0.65},
                "route_knowledge": {"dist": "uniform", "min": 0.4, "max": 0.9},
            },
            "trial_variation": {
                "default": 0.0,
                "arm_stiffness": cv,
                "preferred_speed": cv,
                "route_knowledge": cv,
            },
        },
        "edges.yaml",
    )


def _log_ratios(cohort, person: PersonParams, name: str) -> np.ndarray:
    base = getattr(person, name)
    return np.array(
        [
            math.log(getattr(cohort.trial_variant(person, np.random.default_rng(k)), name) / base)
            for k in range(N)
        ]
    )


def test_an_individual_at_the_population_edge_varies_both_ways_like_one_inside() -> None:
    c = _cohort()
    reach = 0.10 * TRUNCATION
    inside = _log_ratios(c, PersonParams(arm_stiffness=500.0), "arm_stiffness")
    for edge in (200.0, 800.0):  # both edges of the population range
        r = _log_ratios(c, PersonParams(arm_stiffness=edge), "arm_stiffness")
        np.testing.assert_allclose(
            r, inside, atol=1e-12
        )  # the same draws give the same relative variation
        assert r.min() < -0.05 and r.max() > 0.05  # both ways, clearly
        assert 0.4 < np.mean(r > 0) < 0.6 and abs(np.median(r)) < 0.02  # symmetric
        assert np.all(np.abs(r) <= reach + 1e-12)
        assert (
            np.mean(r == 0.0) == 0.0
        )  # no trial sits exactly on the individual (the old clip's point mass)


def test_an_explicit_individual_outside_the_population_varies_both_ways() -> None:
    c = _cohort()
    slow = PersonParams(preferred_speed=0.3, max_speed=1.4)  # a very slow person, outside 0.6-0.65
    r = _log_ratios(c, slow, "preferred_speed")
    assert r.min() < -0.05 and r.max() > 0.05 and 0.4 < np.mean(r > 0) < 0.6


def test_variants_stay_in_the_variation_range_and_shrink_symmetrically_at_a_domain_bound() -> None:
    c = _cohort(cv=0.10)
    # route_knowledge is a weight in [0, 1]: at 0.99 the room above is log(1/0.99) ~ 0.01 < reach
    # 0.2, so the variation shrinks to +-0.01 on both sides, keeping its shape
    near = PersonParams(route_knowledge=0.99)
    r = _log_ratios(c, near, "route_knowledge")
    room = math.log(1 / 0.99)
    assert r.max() <= room + 1e-12 and r.min() >= -room - 1e-12
    assert r.max() > 0.5 * room and r.min() < -0.5 * room
    lo, hi = c.variation_range("route_knowledge", 0.99)
    assert hi == 1.0 and lo < 0.4
    inside = _log_ratios(c, PersonParams(route_knowledge=0.6), "route_knowledge")
    np.testing.assert_allclose(r, inside * room / (0.10 * TRUNCATION), atol=1e-12)
    # at the bound itself a symmetric variation has no room: the person does not vary there
    at = _log_ratios(c, PersonParams(route_knowledge=1.0), "route_knowledge")
    assert np.all(at == 0.0)


def test_the_study_cohorts_variants_lie_in_their_ranges() -> None:
    c = study_cohort()
    users = c.draw_persons(6, np.random.default_rng(3))
    for user in users:
        for k in range(20):
            v = c.trial_variant(user, np.random.default_rng(k))
            for name in c.distributions:
                lo, hi = c.variation_range(name, getattr(user, name))
                assert lo <= getattr(v, name) <= hi, (user.person_id, name)
            assert v.max_speed >= v.preferred_speed and v.follower_yield_time >= v.reaction_delay
