r"""Carried-object presets: size, mass, inertia and the two grips.

The object frame ``obj`` sits at the centre of mass with x along the long axis (conventions.md).
The two grips are the points where a carrier's hands hold the object (the midpoint between the two
hands of a person, or a robot's suction cup): end A at +x, end B at -x, both given in ``obj``
coordinates. ``grip_height`` is the height above the floor (m) at which the grips are carried,
i.e. the world z of the grip points when the object is held level.

Inertia is about the centre of mass in ``obj`` axes. Unless given, it is that of a solid box of
uniform density, :math:`I_{xx} = \tfrac{m}{12}(b^2 + c^2)`,
:math:`I_{yy} = \tfrac{m}{12}(a^2 + c^2)`, :math:`I_{zz} = \tfrac{m}{12}(a^2 + b^2)` for size
:math:`(a, b, c)`.

Presets (paper §IV-A and §V):

- ``stretcher``: the training object of Freeman et al. (2024), 27 kg, 1.220 x 0.602 x 0.167 m,
  held by its two ends (grips 0.05 m inside each end face, at mid height);
- ``container``: the evaluation object, a storage container of 3.75 kg, 0.678 x 0.388 x 0.464 m,
  held at the end faces just under the rim (0.16 m above the centre).

Both are carried at 0.75 m grip height (knuckle height of a standing adult with the arms hanging).
The solid-box inertia is an approximation for both (a stretcher's mass is in its frame, a
container's in its walls: their true inertia is larger, by up to ~2x for a thin-walled box).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from proact.errors import ConfigError, InputError

__all__ = [
    "END_NAMES",
    "ObjectPreset",
    "box_inertia",
    "list_object_presets",
    "object_preset",
    "preset_from_dict",
]

#: The two ends of the object: A at +x, B at -x.
END_NAMES = ("A", "B")

Vec3 = tuple[float, float, float]


def box_inertia(mass: float, size: Vec3) -> Vec3:
    """Principal moments (kg m^2) of a solid uniform box of `mass` (kg) and `size` (a, b, c) (m)."""
    a, b, c = size
    k = mass / 12.0
    return (k * (b * b + c * c), k * (a * a + c * c), k * (a * a + b * b))


@dataclass(frozen=True)
class ObjectPreset:
    """A carried object. Lengths in m, mass in kg, inertia in kg m^2 about the COM in ``obj`` axes.

    Attributes:
        name: preset name (used as ``meta['object']`` in trials).
        size: box extents (x, y, z) in m; x is the long axis.
        mass: kg.
        inertia: principal moments (Ixx, Iyy, Izz) about the COM.
        grip_offset_a: end A's grip point in ``obj`` coordinates (x > 0).
        grip_offset_b: end B's grip point in ``obj`` coordinates (x < 0).
        grip_height: world height (m) of the grip points while carried level.
    """

    name: str
    size: Vec3
    mass: float
    inertia: Vec3
    grip_offset_a: Vec3
    grip_offset_b: Vec3
    grip_height: float

    def __post_init__(self) -> None:
        _validate(self, f"object preset {self.name!r}")

    def grip_offset(self, end: str) -> Vec3:
        """The grip point (obj frame, m) of end ``'A'`` or ``'B'``."""
        if end == "A":
            return self.grip_offset_a
        if end == "B":
            return self.grip_offset_b
        raise ValueError(f"end: must be one of {END_NAMES}, got {end!r}")

    @property
    def grip_separation(self) -> float:
        """Horizontal distance (m) between the two grips."""
        a, b = self.grip_offset_a, self.grip_offset_b
        return math.hypot(a[0] - b[0], a[1] - b[1])

    def weight_share(self, end: str) -> float:
        r"""Fraction of the weight carried at `end` when both grips support it vertically.

        Moment balance about the COM along x: the share at A is :math:`-x_B / (x_A - x_B)`.
        """
        self.grip_offset(end)  # validates `end`
        xa, xb = self.grip_offset_a[0], self.grip_offset_b[0]
        share_a = -xb / (xa - xb)
        return share_a if end == "A" else 1.0 - share_a

    @property
    def com_height(self) -> float:
        """World height (m) of the COM when carried level: grip height minus the grips' z offset."""
        return self.grip_height - 0.5 * (self.grip_offset_a[2] + self.grip_offset_b[2])

    def to_dict(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "size": list(self.size),
            "mass": self.mass,
            "inertia": list(self.inertia),
            "grip_offset_a": list(self.grip_offset_a),
            "grip_offset_b": list(self.grip_offset_b),
            "grip_height": self.grip_height,
        }


def _validate(p: ObjectPreset, where: str) -> None:
    if not isinstance(p.name, str) or not p.name:
        raise ConfigError(f"{where}: field 'name' must be a non-empty string")
    for field in ("size", "inertia", "grip_offset_a", "grip_offset_b"):
        v = getattr(p, field)
        if len(v) != 3 or not all(isinstance(x, (int, float)) and math.isfinite(x) for x in v):
            raise ConfigError(f"{where}: field {field!r} must be 3 finite numbers, got {v!r}")
    if not all(x > 0 for x in p.size):
        raise ConfigError(f"{where}: field 'size' must be positive (m), got {list(p.size)}")
    if not (math.isfinite(p.mass) and p.mass > 0):
        raise ConfigError(f"{where}: field 'mass' must be positive (kg), got {p.mass!r}")
    if not all(x > 0 for x in p.inertia):
        raise ConfigError(
            f"{where}: field 'inertia' must be positive (kg m^2), got {list(p.inertia)}"
        )
    ixx, iyy, izz = p.inertia
    if ixx + iyy < izz or iyy + izz < ixx or ixx + izz < iyy:
        raise ConfigError(
            f"{where}: field 'inertia' {list(p.inertia)} violates the triangle inequality"
        )
    if not p.grip_offset_a[0] > 0:
        raise ConfigError(
            f"{where}: field 'grip_offset_a' must have x > 0 (end A is at +x), "
            f"got {list(p.grip_offset_a)}"
        )
    if not p.grip_offset_b[0] < 0:
        raise ConfigError(
            f"{where}: field 'grip_offset_b' must have x < 0 (end B is at -x), "
            f"got {list(p.grip_offset_b)}"
        )
    if not (math.isfinite(p.grip_height) and p.grip_height > 0):
        raise ConfigError(
            f"{where}: field 'grip_height' must be positive (m), got {p.grip_height!r}"
        )
    half = [0.5 * s for s in p.size]
    for field in ("grip_offset_a", "grip_offset_b"):
        v = getattr(p, field)
        if any(abs(x) > h + 1e-9 for x, h in zip(v, half, strict=True)):
            raise ConfigError(
                f"{where}: field {field!r} {list(v)} lies outside the box of size {list(p.size)}"
            )
    if p.com_height - half[2] <= 0:
        raise ConfigError(
            f"{where}: field 'grip_height' {p.grip_height} puts the object's bottom below the floor"
        )


_CARRY_HEIGHT = 0.75  # m, grip height for both presets (see module docstring)


def _preset(name: str, size: Vec3, mass: float, grip_a: Vec3, grip_b: Vec3) -> ObjectPreset:
    return ObjectPreset(name, size, mass, box_inertia(mass, size), grip_a, grip_b, _CARRY_HEIGHT)


_PRESETS: dict[str, ObjectPreset] = {
    "stretcher": _preset(
        "stretcher", (1.220, 0.602, 0.167), 27.0, (0.56, 0.0, 0.0), (-0.56, 0.0, 0.0)
    ),
    "container": _preset(
        "container", (0.678, 0.388, 0.464), 3.75, (0.339, 0.0, 0.16), (-0.339, 0.0, 0.16)
    ),
}


def list_object_presets() -> list[str]:
    """Names of the built-in presets."""
    return sorted(_PRESETS)


def object_preset(name: str) -> ObjectPreset:
    """The built-in preset `name` (``'stretcher'`` or ``'container'``)."""
    try:
        return _PRESETS[name]
    except KeyError:
        raise InputError(
            f"unknown object preset {name!r}; valid presets: {', '.join(list_object_presets())}"
        ) from None


def preset_from_dict(data: Mapping[str, Any], source: str = "object") -> ObjectPreset:
    """A custom preset from a mapping (e.g. a YAML block); errors name `source` and the field.

    Required: ``name``, ``size`` (3 numbers, m), ``mass`` (kg). Optional: ``inertia`` (default:
    solid box), ``grip_offset_a`` / ``grip_offset_b`` (default: the end faces' centres,
    ``(+-size_x/2, 0, 0)``), ``grip_height`` (default 0.75 m).
    """
    if not isinstance(data, Mapping):
        raise ConfigError(
            f"{source}: expected a mapping with fields name, size, mass, got {type(data).__name__}"
        )
    known = {"name", "size", "mass", "inertia", "grip_offset_a", "grip_offset_b", "grip_height"}
    unknown = sorted(set(data) - known)
    if unknown:
        raise ConfigError(f"{source}: unknown field(s) {unknown}; known fields: {sorted(known)}")
    for key in ("name", "size", "mass"):
        if key not in data:
            raise ConfigError(f"{source}: missing field {key!r}")

    def vec(key: str, default: Vec3 | None = None) -> Vec3:
        v = data.get(key, default)
        try:
            out = tuple(float(x) for x in v)
        except (TypeError, ValueError):
            raise ConfigError(
                f"{source}: field {key!r} must be a list of 3 numbers, got {v!r}"
            ) from None
        if len(out) != 3:
            raise ConfigError(f"{source}: field {key!r} must have 3 numbers, got {len(out)}")
        return (out[0], out[1], out[2])

    def num(key: str, default: float | None = None) -> float:
        v = data.get(key, default)
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise ConfigError(f"{source}: field {key!r} must be a number, got {v!r}")
        return float(v)

    size = vec("size")
    if not all(s > 0 for s in size):
        raise ConfigError(f"{source}: field 'size' must be positive (m), got {list(size)}")
    mass = num("mass")
    if not (math.isfinite(mass) and mass > 0):
        raise ConfigError(f"{source}: field 'mass' must be positive (kg), got {mass!r}")
    inertia = vec("inertia") if "inertia" in data else box_inertia(mass, size)
    grip_a = vec("grip_offset_a", (0.5 * size[0], 0.0, 0.0))
    grip_b = vec("grip_offset_b", (-0.5 * size[0], 0.0, 0.0))
    name = data["name"]
    if not isinstance(name, str):
        raise ConfigError(f"{source}: field 'name' must be a string, got {name!r}")
    try:
        return ObjectPreset(
            name, size, mass, inertia, grip_a, grip_b, num("grip_height", _CARRY_HEIGHT)
        )
    except ValueError as exc:
        # re-anchor the message on the caller's source (file and block), keeping the field name
        raise ConfigError(f"{source}: {str(exc).split(': ', 1)[1]}") from None
