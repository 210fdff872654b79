"""Objects for the simulated hand: a sphere or a cuboid, and the catalogue of the paper's objects.

The paper (method.md section 8) gives no sizes or masses; these are plausible values for the real
things, chosen and documented here (the planner may use the same numbers):

| name     | shape  | size                          | mass    | friction | why |
|----------|--------|-------------------------------|---------|----------|-----|
| apple    | sphere | radius 0.039 m (78 mm across) | 0.150 kg| 0.8      | medium apple 75-80 mm, 150-200 g |
| orange   | sphere | radius 0.035 m (70 mm across) | 0.140 kg| 0.9      | small orange ~70 mm, 130-150 g; peel grips well |
| cube     | cuboid | 0.060 m edge                  | 0.080 kg| 0.6      | 60 mm foam/plastic toy cube (a solid wood one, ~130 g, exceeds the fingertip friction budget) |
| crackers | cuboid | 0.120 x 0.060 x 0.030 m       | 0.100 kg| 0.5      | a flat crackers pack (cardboard/plastic wrap), thin side gripped |

Sizes are full lengths here; the MuJoCo geometry uses half-extents (`half_extents_m`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

SHAPES = ("sphere", "box")


@dataclass(frozen=True)
class ObjectSpec:
    """A rigid object: `shape` "sphere" (size_m = (radius,)) or "box" (size_m = half-extents x, y, z).

    `friction` is MuJoCo's sliding coefficient (dimensionless) used for every contact with the object
    (the object's geom has priority); `torsional_friction_m` resists spinning about the normal.
    """

    name: str
    shape: str
    size_m: tuple[float, ...]
    mass_kg: float
    friction: float = 0.8
    torsional_friction_m: float = 0.002

    def __post_init__(self) -> None:
        if self.shape not in SHAPES:
            raise ValueError(f"object {self.name!r}: shape must be one of {SHAPES}, got {self.shape!r}")
        want = 1 if self.shape == "sphere" else 3
        if len(self.size_m) != want:
            raise ValueError(f"object {self.name!r}: a {self.shape} needs {want} size value(s), got {len(self.size_m)}")
        if not all(math.isfinite(s) and s > 0 for s in self.size_m):
            raise ValueError(f"object {self.name!r}: sizes must be finite and > 0, got {self.size_m}")
        if not (math.isfinite(self.mass_kg) and self.mass_kg > 0):
            raise ValueError(f"object {self.name!r}: mass_kg must be finite and > 0, got {self.mass_kg}")
        if not (math.isfinite(self.friction) and self.friction > 0):
            raise ValueError(f"object {self.name!r}: friction must be finite and > 0, got {self.friction}")

    @property
    def bounding_radius_m(self) -> float:
        return self.size_m[0] if self.shape == "sphere" else math.sqrt(sum(s * s for s in self.size_m))

    def with_(self, **changes) -> "ObjectSpec":
        return replace(self, **changes)


CATALOGUE: dict[str, ObjectSpec] = {
    "apple": ObjectSpec("apple", "sphere", (0.039,), 0.150, friction=0.8),
    "orange": ObjectSpec("orange", "sphere", (0.035,), 0.140, friction=0.9),
    "cube": ObjectSpec("cube", "box", (0.030, 0.030, 0.030), 0.080, friction=0.6),
    "crackers": ObjectSpec("crackers", "box", (0.015, 0.060, 0.030), 0.100, friction=0.5),
}


def object_from_args(name: str | None, shape: str | None = None, size_m: tuple[float, ...] | None = None,
                     mass_kg: float | None = None, friction: float | None = None) -> ObjectSpec | None:
    """Catalogue object `name` with optional overrides, or a custom one when `name` is "custom"."""
    if name is None or name == "none":
        return None
    if name == "custom":
        if shape is None or size_m is None or mass_kg is None:
            raise ValueError("a custom object needs --object-shape, --object-size and --object-mass")
        return ObjectSpec("custom", shape, tuple(size_m), mass_kg, friction if friction is not None else 0.8)
    if name not in CATALOGUE:
        raise ValueError(f"unknown object {name!r}; catalogue: {sorted(CATALOGUE)} or 'custom'")
    obj = CATALOGUE[name]
    changes = {}
    if shape is not None:
        changes["shape"] = shape
    if size_m is not None:
        changes["size_m"] = tuple(size_m)
    if mass_kg is not None:
        changes["mass_kg"] = mass_kg
    if friction is not None:
        changes["friction"] = friction
    return obj.with_(**changes) if changes else obj
