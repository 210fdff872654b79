"""How one simulated hand and its object differ from the nominal ones, as real runs do: the
object's size, mass and friction, each joint's encoder offset (calibration), and the initial
posture the hand closes on the object from, drawn once per run from the run's seed. Without them every simulated run is the same up to an encoder count, and the
ablation statistics have no spread (the paper's real runs do). Off by default: the rig's runs and
tests stay the nominal hand."""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from .scene import ObjectSpec

NUM_JOINTS = 16
FACTOR_RANGE = (0.5, 1.5)      # a drawn factor is clipped to this: no negative mass or size


@dataclass(frozen=True)
class Perturbation:
    """Standard deviations: relative for the object (0.1 = 10 %), absolute for the encoders."""
    object_size_rel: float = 0.0
    object_mass_rel: float = 0.0
    friction_rel: float = 0.0
    encoder_offset_rad: float = 0.0
    initial_posture_rad: float = 0.0   # every joint of the posture the grasp is solved near (grasp.py)

    LIMITS = {"object_size_rel": 0.2, "object_mass_rel": 0.5, "friction_rel": 0.5, "encoder_offset_rad": 0.05,
              "initial_posture_rad": 0.2}

    def __post_init__(self) -> None:
        for name, top in self.LIMITS.items():
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and 0.0 <= v <= top):
                raise ValueError(f"perturbation {name} must be within [0, {top}], got {v!r}")

    @property
    def any(self) -> bool:
        return any(getattr(self, n) > 0 for n in self.LIMITS)


# what `allegro-ablation --perturb` and `allegro-sim --perturb-seed` use: an object as a scale, a
# hand of the same type measures it (2 % size, 10 % mass, 15 % friction), encoders within ~5 mrad
# of their calibration, and a start posture placed by hand within a few degrees (0.03 rad = 1.7 deg
# per joint; the grasping fingers then close on the object, so their contacts stay on it)
REALISTIC = Perturbation(object_size_rel=0.02, object_mass_rel=0.10, friction_rel=0.15, encoder_offset_rad=0.005,
                         initial_posture_rad=0.03)


def _factor(rng: np.random.Generator, sd: float) -> float:
    return float(np.clip(1.0 + sd * rng.standard_normal(), *FACTOR_RANGE))


def perturbed_object(obj: ObjectSpec, p: Perturbation, rng: np.random.Generator) -> ObjectSpec:
    """The object of one run: its size (every dimension by one factor), mass and friction scaled."""
    size = _factor(rng, p.object_size_rel)
    mass = _factor(rng, p.object_mass_rel)
    friction = _factor(rng, p.friction_rel)
    return dataclasses.replace(obj, size_m=tuple(s * size for s in obj.size_m), mass_kg=obj.mass_kg * mass,
                               friction=obj.friction * friction)


def encoder_offsets_rad(p: Perturbation, rng: np.random.Generator) -> np.ndarray:
    """Each joint's constant encoder offset of one run [rad] (bus order)."""
    return p.encoder_offset_rad * rng.standard_normal(NUM_JOINTS)


def perturbed_posture_rad(q_rad, p: Perturbation, rng: np.random.Generator, lo_rad, hi_rad) -> np.ndarray:
    """The initial posture of one run: every joint moved by its own draw, kept within the joint's
    range [lo_rad, hi_rad] (bus order)."""
    q = np.asarray(q_rad, float) + p.initial_posture_rad * rng.standard_normal(NUM_JOINTS)
    return np.clip(q, lo_rad, hi_rad)


def describe(nominal: ObjectSpec | None, run: ObjectSpec | None, encoder_offset_rad, posture_shift_rad) -> str:
    """One line: what one run's hand draws differ by from the nominal one."""
    parts = []
    if nominal is not None and run is not None:
        parts.append(f"object size x{run.size_m[0] / nominal.size_m[0]:.3f}, mass x{run.mass_kg / nominal.mass_kg:.3f}, "
                     f"friction x{run.friction / nominal.friction:.3f}")
    parts.append(f"encoder offsets up to {np.max(np.abs(encoder_offset_rad)) * 1000:.1f} mrad")
    parts.append(f"initial posture moved up to {math.degrees(np.max(np.abs(posture_shift_rad))):.1f} deg")
    return "; ".join(parts)
