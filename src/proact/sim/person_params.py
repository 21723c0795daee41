"""The simulated person's parameters and the instructed behaviours (`proact.sim.person`).

`PARAM_SPECS` names every parameter with its unit, domain and meaning; `PersonParams` is one
person (validated against the domains; the defaults are mid-range values of the published ranges
in ``docs/person_model.md``); `Behaviour` is an instruction given to both carriers ("carry it
quickly", ...) as factors on intent parameters, `BEHAVIOURS` the four of the training data.
`proact.sim.person` re-exports all of them.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from proact.errors import ConfigError, InputError

__all__ = [
    "BEHAVIOURS",
    "PARAM_SPECS",
    "ROLES",
    "Behaviour",
    "PersonParams",
    "apply_behaviour",
    "behaviour_by_name",
]

ROLES = ("leader", "follower")


# name -> (unit, lower bound, upper bound (None: unbounded), lower bound inclusive, meaning)
PARAM_SPECS: dict[str, tuple[str, float, float | None, bool, str]] = {
    "preferred_speed": ("m/s", 0.0, None, False, "walking speed while carrying on a straight path"),
    "max_speed": ("m/s", 0.0, None, False, "speed limit of the intent"),
    "max_accel": ("m/s^2", 0.0, None, False, "acceleration limit along the route"),
    "max_decel": ("m/s^2", 0.0, None, False, "deceleration limit (before turns and at the goal)"),
    "max_jerk": ("m/s^3", 0.0, None, False, "jerk limit of the intent speed"),
    "lateral_accel": (
        "m/s^2",
        0.0,
        None,
        False,
        "lateral-acceleration limit in turns, v <= sqrt(a_lat/|kappa|)",
    ),
    "lookahead": ("m", 0.0, None, False, "preview distance for slowing before turns"),
    "arm_stiffness": ("N/m", 0.0, None, False, "translational arm endpoint stiffness K"),
    "arm_damping": ("N s/m", 0.0, None, True, "translational arm endpoint damping D"),
    "rot_stiffness": (
        "N m/rad",
        0.0,
        None,
        True,
        "rotational stiffness K_r of the two-handed grip",
    ),
    "rot_damping": ("N m s/rad", 0.0, None, True, "rotational damping D_r of the grip"),
    "max_force": (
        "N",
        0.0,
        None,
        False,
        "force limit (horizontal norm; vertical beyond the weight share)",
    ),
    "max_torque": ("N m", 0.0, None, True, "torque limit of the hands"),
    "reaction_delay": (
        "s",
        0.0,
        1.0,
        True,
        "delay of voluntary reactions to haptic/visual observations",
    ),
    "start_delay": ("s", 0.0, None, True, "time from the trial start to the first step"),
    "sway_amplitude": (
        "m",
        0.0,
        None,
        True,
        "lateral hand sway at stride frequency (at preferred speed)",
    ),
    "bob_amplitude": (
        "m",
        0.0,
        None,
        True,
        "vertical hand bob at step frequency (at preferred speed)",
    ),
    "stride_frequency": ("Hz", 0.0, None, False, "stride frequency (one left + one right step)"),
    "noise_std": ("m", 0.0, None, True, "standard deviation of the hand-target noise"),
    "speed_noise": (
        "1",
        0.0,
        1.0,
        True,
        "relative standard deviation of the preferred-speed fluctuation",
    ),
    "route_knowledge": ("1", 0.0, 1.0, True, "follower: weight w on its own route intent"),
    "follower_mass": ("kg", 0.0, None, False, "follower admittance mass M_f"),
    "follower_yield_time": (
        "s",
        0.0,
        None,
        False,
        "follower: time constant T_y of yielding to an arm stretch, D_f = K T_y",
    ),
    "route_gain": (
        "1/s",
        0.0,
        None,
        True,
        "follower: rate k_r of steering its end back onto the route",
    ),
    "arm_reach": (
        "m",
        0.0,
        None,
        True,
        "grip to body centre, grip in front of the body (rear carrier)",
    ),
    "body_radius": (
        "m",
        0.0,
        None,
        False,
        "radius of the body circle (collision checks with walls)",
    ),
    "wall_clearance": (
        "m",
        0.0,
        None,
        True,
        "clearance the person keeps between a wall and its body or its end of the object",
    ),
    "adapt_gain": (
        "1/s",
        0.0,
        None,
        True,
        "leader: rate of taking over a partner's tempo that agrees with its path",
    ),
    "agree_tolerance": (
        "m",
        0.0,
        None,
        False,
        "leader: lateral distance from its path within which a partner's motion agrees",
    ),
    "steer_lead": (
        "m",
        0.0,
        None,
        False,
        "rear leader steering a robot: aim point beyond the partner's intended grip",
    ),
}


@dataclass(frozen=True)
class PersonParams:
    """The named parameters of one simulated person (units in `PARAM_SPECS`).

    Defaults are mid-range values of the published ranges in ``docs/person_model.md``; cohorts draw
    individuals from those ranges (`proact.sim.cohort`). ``role`` is ``'leader'`` (follows its own
    route intent) or ``'follower'`` (yields to the felt force, weight ``route_knowledge`` on its
    own intent).
    """

    person_id: str = "person"
    role: str = "leader"
    preferred_speed: float = 0.8
    max_speed: float = 1.3
    max_accel: float = 0.5
    max_decel: float = 0.6
    max_jerk: float = 2.0
    lateral_accel: float = 0.5
    lookahead: float = 2.5
    arm_stiffness: float = 400.0
    arm_damping: float = 40.0
    rot_stiffness: float = 25.0
    rot_damping: float = 2.5
    max_force: float = 90.0
    max_torque: float = 8.0
    reaction_delay: float = 0.15
    start_delay: float = 0.5
    sway_amplitude: float = 0.01
    bob_amplitude: float = 0.008
    stride_frequency: float = 0.9
    noise_std: float = 0.003
    speed_noise: float = 0.03
    route_knowledge: float = 0.6
    follower_mass: float = 3.0
    follower_yield_time: float = 0.5
    route_gain: float = 1.0
    arm_reach: float = 0.35
    body_radius: float = 0.22
    wall_clearance: float = 0.1
    adapt_gain: float = 1.0
    agree_tolerance: float = 0.2
    steer_lead: float = 0.5

    def __post_init__(self) -> None:
        self.validate(f"person {self.person_id!r}")

    def validate(self, where: str) -> None:
        """Raise ValueError naming `where` and the field unless every parameter is in its domain."""
        if not isinstance(self.person_id, str) or not self.person_id or ";" in self.person_id:
            raise ConfigError(
                f"{where}: field 'person_id' must be a non-empty string without ';', "
                f"got {self.person_id!r}"
            )
        if self.role not in ROLES:
            raise ConfigError(f"{where}: field 'role' must be one of {ROLES}, got {self.role!r}")
        for name, (unit, lo, hi, lo_inclusive, _) in PARAM_SPECS.items():
            value = getattr(self, name)
            if (
                isinstance(value, bool)
                or not isinstance(value, (int, float))
                or not math.isfinite(value)
            ):
                raise ConfigError(
                    f"{where}: field {name!r} must be a finite number ({unit}), got {value!r}"
                )
            below = value < lo if lo_inclusive else value <= lo
            if below or (hi is not None and value > hi):
                bound = f"{'>=' if lo_inclusive else '>'} {lo:g}" + (
                    f" and <= {hi:g}" if hi is not None else ""
                )
                raise ConfigError(
                    f"{where}: field {name!r} must be {bound} ({unit}), got {value!r}"
                )
        if self.follower_yield_time < self.reaction_delay:
            # the delayed force loop of a follower oscillates below ~0.6 tau (measured, K = 800 N/m)
            raise ConfigError(
                f"{where}: field 'follower_yield_time' ({self.follower_yield_time:g} s) must be >= "
                f"'reaction_delay' ({self.reaction_delay:g} s): a faster yield with that delay "
                "oscillates"
            )
        if self.preferred_speed > self.max_speed:
            raise ConfigError(
                f"{where}: field 'preferred_speed' ({self.preferred_speed:g} m/s) exceeds "
                f"'max_speed' ({self.max_speed:g} m/s)"
            )

    def replace(self, **changes: Any) -> PersonParams:
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


# --------------------------------------------------------------------------- instructed behaviours


@dataclass(frozen=True)
class Behaviour:
    """An instruction given to both carriers ("carry it quickly", ...) as changes of intent
    parameters.

    Factors multiply person parameters: ``speed_factor`` -> preferred_speed and max_speed,
    ``accel_factor`` -> max_accel and max_decel, ``jerk_factor`` -> max_jerk,
    ``lateral_accel_factor`` -> lateral_accel, ``lookahead_factor`` -> lookahead,
    ``noise_factor`` -> noise_std, speed_noise and sway/bob amplitudes. ``clearance_margin`` (m) is
    added to the clearance the route is planned with (wider berth around obstacles).
    """

    name: str
    speed_factor: float = 1.0
    accel_factor: float = 1.0
    jerk_factor: float = 1.0
    lateral_accel_factor: float = 1.0
    lookahead_factor: float = 1.0
    noise_factor: float = 1.0
    clearance_margin: float = 0.0

    def __post_init__(self) -> None:
        where = f"behaviour {self.name!r}"
        if not isinstance(self.name, str) or not self.name:
            raise ConfigError(f"{where}: field 'name' must be a non-empty string")
        for f in dataclasses.fields(self):
            if f.name == "name":
                continue
            v = getattr(self, f.name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ConfigError(f"{where}: field {f.name!r} must be a finite number, got {v!r}")
            if f.name == "clearance_margin":
                if v < 0:
                    raise ConfigError(
                        f"{where}: field 'clearance_margin' must be >= 0 m, got {v!r}"
                    )
            elif v <= 0:
                raise ConfigError(f"{where}: field {f.name!r} must be > 0, got {v!r}")


#: The four instructions of the training data (Freeman et al. 2024), values in docs/person_model.md.
BEHAVIOURS: dict[str, Behaviour] = {
    "normal": Behaviour("normal"),
    "quickly": Behaviour(
        "quickly", speed_factor=1.25, accel_factor=1.3, jerk_factor=1.3, lateral_accel_factor=1.3
    ),
    "smoothly": Behaviour(
        "smoothly",
        speed_factor=0.9,
        accel_factor=0.6,
        jerk_factor=0.5,
        lateral_accel_factor=0.8,
        noise_factor=0.7,
    ),
    "avoiding_obstacles": Behaviour(
        "avoiding_obstacles",
        speed_factor=0.9,
        lateral_accel_factor=0.8,
        lookahead_factor=1.5,
        clearance_margin=0.15,
    ),
}


def behaviour_by_name(name: str, behaviours: Mapping[str, Behaviour] | None = None) -> Behaviour:
    table = BEHAVIOURS if behaviours is None else behaviours
    try:
        return table[name]
    except KeyError:
        raise InputError(
            f"unknown behaviour {name!r}; valid behaviours: {', '.join(sorted(table))}"
        ) from None


def apply_behaviour(params: PersonParams, behaviour: Behaviour) -> PersonParams:
    """`params` with the intent parameters changed by the instruction `behaviour`."""
    b = behaviour
    return params.replace(
        preferred_speed=params.preferred_speed * b.speed_factor,
        max_speed=params.max_speed * b.speed_factor,
        max_accel=params.max_accel * b.accel_factor,
        max_decel=params.max_decel * b.accel_factor,
        max_jerk=params.max_jerk * b.jerk_factor,
        lateral_accel=params.lateral_accel * b.lateral_accel_factor,
        lookahead=params.lookahead * b.lookahead_factor,
        noise_std=params.noise_std * b.noise_factor,
        speed_noise=min(1.0, params.speed_noise * b.noise_factor),
        sway_amplitude=params.sway_amplitude * b.noise_factor,
        bob_amplitude=params.bob_amplitude * b.noise_factor,
    )
