"""Cohorts of simulated persons: population distributions, explicit individuals and pairs,
behaviours.

A cohort file (YAML or JSON; the shipped one is ``cohorts/default.yaml``) has these keys::

    name: default
    description: free text
    population:              # one entry per PersonParams field; omitted fields keep the default
      preferred_speed: {dist: uniform, min: 0.6, max: 1.0}
      reaction_delay: {dist: normal, mean: 0.15, sd: 0.03, min: 0.10, max: 0.20}
      body_radius: {dist: fixed, value: 0.22}
    trial_variation:         # relative trial-to-trial variation (coefficient of variation)
      default: 0.03          # for fields not listed
      reaction_delay: 0.10
    behaviours:              # instructed behaviours (Behaviour fields); merged over the built-ins
      quickly: {speed_factor: 1.25, accel_factor: 1.3}
    individuals:             # optional explicit persons; missing fields drawn from `population`
      - {person_id: alice, preferred_speed: 0.9}
    pairs:                   # optional explicit pairs of individuals
      - {pair_id: pairA, leader: alice, follower: bob}

Distributions: ``uniform`` (min, max), ``normal`` (mean, sd, min, max: truncated by redrawing),
``fixed`` (value). Bounds must lie in the parameter's domain
(`proact.sim.person_params.PARAM_SPECS`: no negative stiffness, mass, delay ...). Every validation
error names the file and the field,
e.g. ``my.yaml: population.arm_stiffness.min: must be > 0 (N/m), got -5``.

Per-trial variation: `Cohort.trial_variant` multiplies each parameter by ``exp(cv * z)``
(``z`` standard normal, truncated at +-2), symmetric around the individual's own value, so a
person varies a little from trial to trial but stays the same individual. The variant stays
inside the parameter's *variation range* (`Cohort.variation_range`): the population range,
widened to hold the individual, widened by the reach ``exp(+-2 cv)`` and cut to the parameter's
domain (`PARAM_SPECS`). Where that range leaves less room on one side than the reach, the
variation is shrunk on both sides alike, so an individual at the population's edge still varies
both ways by the same amount; only one at a hard domain bound (e.g. ``route_knowledge`` 1) does
not vary.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from proact.config_files import read_mapping_file
from proact.errors import ConfigError, InputError
from proact.sim.person_params import BEHAVIOURS, PARAM_SPECS, ROLES, Behaviour, PersonParams

__all__ = [
    "STUDY_COHORT_PATH",
    "Cohort",
    "Pair",
    "ParamDist",
    "default_cohort",
    "load_cohort",
    "parse_cohort",
    "study_cohort",
]

_TOP_KEYS = (
    "name",
    "description",
    "population",
    "trial_variation",
    "behaviours",
    "individuals",
    "pairs",
)
_DISTS = {"uniform": ("min", "max"), "normal": ("mean", "sd", "min", "max"), "fixed": ("value",)}
TRUNCATION = 2.0  # trial variation: z is clipped to +-2 standard deviations


@dataclass(frozen=True)
class ParamDist:
    """A population distribution of one parameter: ``kind`` in uniform | normal | fixed."""

    kind: str
    low: float
    high: float
    mean: float = 0.0
    sd: float = 0.0

    def sample(self, rng: np.random.Generator) -> float:
        if self.kind == "fixed" or self.low == self.high:
            return self.low
        if self.kind == "uniform":
            return float(rng.uniform(self.low, self.high))
        for _ in range(1000):  # truncated normal by redrawing
            x = float(rng.normal(self.mean, self.sd))
            if self.low <= x <= self.high:
                return x
        return float(min(max(self.mean, self.low), self.high))


@dataclass(frozen=True)
class Pair:
    """A dyad: ``pair_id`` and its two persons with roles set."""

    pair_id: str
    leader: PersonParams
    follower: PersonParams

    @property
    def person_ids(self) -> list[str]:
        return [self.leader.person_id, self.follower.person_id]


@dataclass(frozen=True)
class Cohort:
    """A population of simulated persons (see the module docstring)."""

    name: str
    distributions: Mapping[str, ParamDist]
    trial_variation: Mapping[str, float]
    behaviours: Mapping[str, Behaviour]
    individuals: tuple[PersonParams, ...] = ()
    pairs: tuple[tuple[str, str, str], ...] = ()
    description: str = ""
    source: str = ""

    # ----------------------------------------------------------------------------- drawing

    def draw_person(
        self, rng: np.random.Generator, person_id: str, role: str = "leader", **fixed: Any
    ) -> PersonParams:
        """A new individual from the population; `fixed` fields are taken as given."""
        values: dict[str, Any] = {}
        for name in PARAM_SPECS:
            if name in fixed:
                values[name] = fixed[name]
            elif name in self.distributions:
                values[name] = self.distributions[name].sample(rng)
        if "max_speed" not in fixed and "preferred_speed" in values and "max_speed" in values:
            values["max_speed"] = max(values["max_speed"], values["preferred_speed"])
        if (
            "follower_yield_time" not in fixed
            and "reaction_delay" in values
            and "follower_yield_time" in values
        ):
            values["follower_yield_time"] = max(
                values["follower_yield_time"], values["reaction_delay"]
            )
        # parameters without a population distribution keep the PersonParams defaults
        return PersonParams(person_id=person_id, role=role, **values)

    def draw_persons(
        self, n: int, rng: np.random.Generator, prefix: str = "p", first_index: int = 1
    ) -> list[PersonParams]:
        """`n` distinct individuals: the cohort's explicit individuals first, then new draws.

        New persons are named ``f"{prefix}{k:02d}"`` from ``k = first_index`` on, skipping ids
        already used by explicit individuals.
        """
        if int(n) != n or n < 0:
            raise InputError(f"n: must be a non-negative integer, got {n!r}")
        out = list(self.individuals[: int(n)])
        used = {p.person_id for p in self.individuals}
        k = first_index
        while len(out) < n:
            pid = f"{prefix}{k:02d}"
            k += 1
            if pid in used:
                continue
            used.add(pid)
            out.append(self.draw_person(rng, pid))
        return out

    def draw_pairs(self, n: int, rng: np.random.Generator, first_index: int = 1) -> list[Pair]:
        """`n` pairs of distinct persons: the cohort's explicit pairs first, then new pairs.

        New pair ``k`` (from `first_index`) is ``pair{k:02d}`` with new persons ``p{2k-1:02d}``
        (leader) and ``p{2k:02d}`` (follower); no person is in two drawn pairs, except where
        the cohort file's explicit pairs share individuals.
        """
        if int(n) != n or n < 0:
            raise InputError(f"n: must be a non-negative integer, got {n!r}")
        by_id = {p.person_id: p for p in self.individuals}
        out: list[Pair] = []
        for pair_id, lead, follow in self.pairs[: int(n)]:
            out.append(
                Pair(
                    pair_id,
                    by_id[lead].replace(role="leader"),
                    by_id[follow].replace(role="follower"),
                )
            )
        used_ids = set(by_id) | {p.pair_id for p in out}
        k = first_index
        while len(out) < n:
            pair_id, a_id, b_id = f"pair{k:02d}", f"p{2 * k - 1:02d}", f"p{2 * k:02d}"
            k += 1
            if {pair_id, a_id, b_id} & used_ids:
                continue
            used_ids |= {pair_id, a_id, b_id}
            out.append(
                Pair(
                    pair_id,
                    self.draw_person(rng, a_id, "leader"),
                    self.draw_person(rng, b_id, "follower"),
                )
            )
        return out

    def variation_range(self, name: str, base: float) -> tuple[float, float]:
        """The range a trial variant of parameter `name` around an individual's `base` stays in.

        The population range (widened to hold `base`: an explicit individual may sit outside the
        population), widened by the variation's reach ``exp(+-cv * TRUNCATION)`` so an individual at
        the population's edge varies both ways, and cut to the parameter's domain (`PARAM_SPECS`).
        """
        cv = self.trial_variation.get(name, self.trial_variation.get("default", 0.0))
        reach = math.exp(cv * TRUNCATION)
        dist = self.distributions.get(name)
        lo, hi = (dist.low, dist.high) if dist is not None else (base, base)
        lo, hi = min(lo, base) / reach, max(hi, base) * reach
        _, spec_lo, spec_hi, _, _ = PARAM_SPECS[name]
        lo = max(lo, spec_lo)
        if spec_hi is not None:
            hi = min(hi, spec_hi)
        return lo, hi

    def trial_variant(self, params: PersonParams, rng: np.random.Generator) -> PersonParams:
        """The person as it is in one trial: each parameter times ``exp(cv z)``, symmetric around
        it.

        ``z`` is standard normal truncated at +-`TRUNCATION`. Where `variation_range` leaves less
        room on one side than the reach ``cv * TRUNCATION`` (in log space), the variation is shrunk
        by the same factor on both sides, so the variant's distribution stays symmetric (in log
        space) around the individual and inside the range; nothing is clipped. One standard normal
        is drawn per parameter with ``cv > 0`` and a non-zero value, in `PARAM_SPECS` order.
        """
        values: dict[str, float] = {}
        for name in PARAM_SPECS:
            cv = self.trial_variation.get(name, self.trial_variation.get("default", 0.0))
            base = float(getattr(params, name))
            if cv <= 0 or base == 0:
                continue
            z = float(np.clip(rng.standard_normal(), -TRUNCATION, TRUNCATION))
            reach = cv * TRUNCATION  # the largest |log(x / base)|
            lo, hi = self.variation_range(name, base)
            room = min(
                math.log(base / lo) if lo > 0 else math.inf,
                math.log(hi / base) if hi >= base else 0.0,
            )
            scale = min(1.0, max(room, 0.0) / reach)
            values[name] = base * math.exp(cv * z * scale)
        if values.get("preferred_speed", params.preferred_speed) > values.get(
            "max_speed", params.max_speed
        ):
            values["max_speed"] = values.get("preferred_speed", params.preferred_speed)
        delay = values.get("reaction_delay", params.reaction_delay)
        if values.get("follower_yield_time", params.follower_yield_time) < delay:
            values["follower_yield_time"] = (
                delay  # keep the follower's force loop stable (person.py)
            )
        return params.replace(**values)

    def behaviour(self, name: str) -> Behaviour:
        try:
            return self.behaviours[name]
        except KeyError:
            raise InputError(
                f"unknown behaviour {name!r}; the cohort defines: "
                f"{', '.join(sorted(self.behaviours))}"
            ) from None


# --------------------------------------------------------------------------- parsing


def _err(source: str, fieldname: str, message: str) -> ConfigError:
    return ConfigError(f"{source}: {fieldname}: {message}")


def _num(source: str, fieldname: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise _err(source, fieldname, f"expected a finite number, got {value!r}")
    return float(value)


def _mapping(source: str, fieldname: str, value: Any) -> Mapping[str, Any]:
    if not isinstance(value, Mapping):
        raise _err(source, fieldname, f"expected a mapping, got {type(value).__name__}")
    return value


def _check_domain(source: str, fieldname: str, param: str, value: float) -> None:
    unit, lo, hi, lo_inclusive, _ = PARAM_SPECS[param]
    below = value < lo if lo_inclusive else value <= lo
    if below or (hi is not None and value > hi):
        bound = f"{'>=' if lo_inclusive else '>'} {lo:g}" + (
            f" and <= {hi:g}" if hi is not None else ""
        )
        raise _err(source, fieldname, f"must be {bound} ({unit}), got {value!r}")


def _dist(source: str, param: str, value: Any) -> ParamDist:
    where = f"population.{param}"
    spec = _mapping(source, where, value)
    kind = spec.get("dist")
    if kind is None:
        raise _err(source, f"{where}.dist", f"missing field (one of {sorted(_DISTS)})")
    if kind not in _DISTS:
        raise _err(
            source, f"{where}.dist", f"unknown distribution {kind!r}; valid: {sorted(_DISTS)}"
        )
    allowed = ("dist",) + _DISTS[kind]
    unknown = [k for k in spec if k not in allowed]
    if unknown:
        raise _err(
            source, where, f"unknown field(s) {unknown} for dist {kind!r}; allowed {list(allowed)}"
        )
    for key in _DISTS[kind]:
        if key not in spec:
            raise _err(
                source,
                f"{where}.{key}",
                f"missing field (dist {kind!r} needs {list(_DISTS[kind])})",
            )
    vals = {k: _num(source, f"{where}.{k}", spec[k]) for k in _DISTS[kind]}
    if kind == "fixed":
        _check_domain(source, f"{where}.value", param, vals["value"])
        return ParamDist("fixed", vals["value"], vals["value"])
    lo, hi = vals["min"], vals["max"]
    _check_domain(source, f"{where}.min", param, lo)
    _check_domain(source, f"{where}.max", param, hi)
    if lo > hi:
        raise _err(source, where, f"min ({lo:g}) > max ({hi:g})")
    if kind == "uniform":
        return ParamDist("uniform", lo, hi)
    if vals["sd"] < 0:
        raise _err(source, f"{where}.sd", f"must be >= 0, got {vals['sd']!r}")
    if not lo <= vals["mean"] <= hi:
        raise _err(
            source, f"{where}.mean", f"{vals['mean']:g} lies outside [min, max] = [{lo:g}, {hi:g}]"
        )
    return ParamDist("normal", lo, hi, vals["mean"], vals["sd"])


def _person(
    source: str, i: int, value: Any, cohort: Cohort, rng: np.random.Generator
) -> PersonParams:
    where = f"individuals[{i}]"
    spec = _mapping(source, where, value)
    allowed = {"person_id", "role"} | set(PARAM_SPECS)
    unknown = sorted(set(spec) - allowed)
    if unknown:
        raise _err(
            source,
            where,
            f"unknown field(s) {unknown}; valid fields are person_id, role and "
            f"{sorted(PARAM_SPECS)}",
        )
    if "person_id" not in spec:
        raise _err(source, f"{where}.person_id", "missing field")
    pid = spec["person_id"]
    if not isinstance(pid, str) or not pid or ";" in pid:
        raise _err(
            source, f"{where}.person_id", f"expected a non-empty string without ';', got {pid!r}"
        )
    role = spec.get("role", "leader")
    if role not in ROLES:
        raise _err(source, f"{where}.role", f"unknown role {role!r}; valid roles: {list(ROLES)}")
    fixed = {}
    for k in PARAM_SPECS:
        if k in spec:
            fixed[k] = _num(source, f"{where}.{k}", spec[k])
            _check_domain(source, f"{where}.{k}", k, fixed[k])
    try:
        return cohort.draw_person(rng, pid, role, **fixed)
    except ValueError as exc:
        raise _err(source, where, str(exc).split(": ", 1)[-1]) from None


def parse_cohort(data: Any, source: str = "cohort") -> Cohort:
    """A `Cohort` from parsed YAML/JSON `data`; errors name `source` (the file) and the field.

    Explicit individuals' unspecified fields are drawn from the population with a generator seeded
    from the person id, so a cohort file always gives the same persons.
    """
    top = _mapping(source, "(top level)", data)
    unknown = [k for k in top if k not in _TOP_KEYS]
    if unknown:
        raise _err(
            source, "(top level)", f"unknown key(s) {unknown}; allowed keys are {list(_TOP_KEYS)}"
        )
    if "population" not in top:
        raise _err(source, "population", "missing field")
    name = top.get("name", Path(source).stem)
    if not isinstance(name, str) or not name:
        raise _err(source, "name", f"expected a non-empty string, got {name!r}")
    description = top.get("description", "")
    if not isinstance(description, str):
        raise _err(source, "description", f"expected a string, got {description!r}")

    pop = _mapping(source, "population", top["population"])
    dists: dict[str, ParamDist] = {}
    for param, spec in pop.items():
        if param not in PARAM_SPECS:
            raise _err(
                source,
                f"population.{param}",
                f"unknown parameter; valid parameters: {sorted(PARAM_SPECS)}",
            )
        dists[param] = _dist(source, param, spec)
    if (
        "preferred_speed" in dists
        and "max_speed" in dists
        and dists["preferred_speed"].low > dists["max_speed"].high
    ):
        raise _err(source, "population.preferred_speed", "min exceeds population.max_speed.max")

    variation: dict[str, float] = {}
    for param, cv in _mapping(source, "trial_variation", top.get("trial_variation", {})).items():
        if param != "default" and param not in PARAM_SPECS:
            raise _err(
                source,
                f"trial_variation.{param}",
                f"unknown parameter; valid: default, {sorted(PARAM_SPECS)}",
            )
        v = _num(source, f"trial_variation.{param}", cv)
        if not 0 <= v <= 1:
            raise _err(
                source,
                f"trial_variation.{param}",
                f"must be a coefficient of variation in [0, 1], got {v!r}",
            )
        variation[param] = v

    behaviours = dict(BEHAVIOURS)
    for bname, spec in _mapping(source, "behaviours", top.get("behaviours", {})).items():
        where = f"behaviours.{bname}"
        fields = {f.name for f in dataclasses.fields(Behaviour)} - {"name"}
        spec = _mapping(source, where, spec if spec is not None else {})
        bad = sorted(set(spec) - fields)
        if bad:
            raise _err(source, where, f"unknown field(s) {bad}; valid fields: {sorted(fields)}")
        base = behaviours.get(bname, Behaviour(str(bname)))
        try:
            # the keys are Behaviour's numeric fields (checked above), never its name
            factors: dict[str, Any] = {k: _num(source, f"{where}.{k}", v) for k, v in spec.items()}
            behaviours[bname] = dataclasses.replace(base, **factors)
        except ValueError as exc:
            raise _err(source, where, str(exc).split(": ", 1)[-1]) from None

    cohort = Cohort(name, dists, variation, behaviours, description=description, source=source)
    individuals = []
    raw_individuals = top.get("individuals", []) or []
    if not isinstance(raw_individuals, list):
        raise _err(source, "individuals", f"expected a list, got {type(raw_individuals).__name__}")
    for i, spec in enumerate(raw_individuals):
        pid = spec.get("person_id", "") if isinstance(spec, Mapping) else ""
        seed = int.from_bytes(str(pid).encode()[:16].ljust(16, b"\0"), "little") % (2**63)
        individuals.append(_person(source, i, spec, cohort, np.random.default_rng(seed)))
    ids = [p.person_id for p in individuals]
    dupes = sorted({x for x in ids if ids.count(x) > 1})
    if dupes:
        raise _err(source, "individuals", f"duplicate person_id(s) {dupes}")

    pairs = []
    raw_pairs = top.get("pairs", []) or []
    if not isinstance(raw_pairs, list):
        raise _err(source, "pairs", f"expected a list, got {type(raw_pairs).__name__}")
    for i, spec in enumerate(raw_pairs):
        where = f"pairs[{i}]"
        spec = _mapping(source, where, spec)
        bad = sorted(set(spec) - {"pair_id", "leader", "follower"})
        if bad:
            raise _err(
                source, where, f"unknown field(s) {bad}; valid fields: pair_id, leader, follower"
            )
        for key in ("pair_id", "leader", "follower"):
            if key not in spec:
                raise _err(source, f"{where}.{key}", "missing field")
            if not isinstance(spec[key], str) or not spec[key]:
                raise _err(
                    source, f"{where}.{key}", f"expected a non-empty string, got {spec[key]!r}"
                )
        for key in ("leader", "follower"):
            if spec[key] not in ids:
                raise _err(
                    source, f"{where}.{key}", f"unknown person {spec[key]!r}; individuals are {ids}"
                )
        if spec["leader"] == spec["follower"]:
            raise _err(source, where, f"leader and follower are the same person {spec['leader']!r}")
        pairs.append((spec["pair_id"], spec["leader"], spec["follower"]))
    pair_ids = [p[0] for p in pairs]
    if len(set(pair_ids)) != len(pair_ids):
        raise _err(
            source,
            "pairs",
            f"duplicate pair_id(s) {sorted({x for x in pair_ids if pair_ids.count(x) > 1})}",
        )
    return dataclasses.replace(cohort, individuals=tuple(individuals), pairs=tuple(pairs))


def load_cohort(path: str | Path) -> Cohort:
    """Read and validate a cohort file (YAML or JSON)."""
    return parse_cohort(read_mapping_file(path, "cohort file"), str(path))


#: The shipped pilot-study cohort file (frozen with its calibration record beside it,
#: ``study.calibration.json``; `proact.study.calibration`).
STUDY_COHORT_PATH = Path(__file__).resolve().parent / "cohorts" / "study.yaml"


def _builtin_cohort(name: str) -> Cohort:
    ref = resources.files("proact.sim").joinpath(f"cohorts/{name}.yaml")
    data = yaml.safe_load(ref.read_text(encoding="utf-8"))
    return parse_cohort(data, f"builtin:cohorts/{name}.yaml")


def default_cohort() -> Cohort:
    """The shipped cohort ``proact/sim/cohorts/default.yaml`` (ranges from docs/person_model.md):
    the demonstrators of the training data."""
    return _builtin_cohort("default")


def study_cohort() -> Cohort:
    """The shipped pilot-study cohort ``proact/sim/cohorts/study.yaml`` (`STUDY_COHORT_PATH`): the
    default ranges with the sub-ranges calibrated on the Compliance-only and MPC baselines
    (docs/study.md, "Calibration")."""
    return _builtin_cohort("study")
