"""Joint encoders of the simulated hand: quantisation to the V4 position count, optional noise.

count = nearest(q / RAD_PER_COUNT) + round(N(0, noise_counts)), saturated to int16, with
RAD_PER_COUNT = 333.3 / 65536 * pi / 180 = 8.876e-5 rad per count (every V4 driver's scale; the
codec's constant, so the firmware decodes exactly what is simulated). The noise comes from the
simulator's seeded generator, so a run is repeatable.
"""

from __future__ import annotations

import math

import numpy as np
from allegro_protocol.scaling import INT16_MAX, INT16_MIN, RAD_PER_COUNT


def check_noise_counts(noise_counts: float) -> float:
    if not (isinstance(noise_counts, (int, float)) and math.isfinite(noise_counts) and noise_counts >= 0):
        raise ValueError(f"encoder noise must be a finite standard deviation >= 0 [counts], got {noise_counts!r}")
    return float(noise_counts)


def quantise(q_rad: np.ndarray, noise_counts: float = 0.0, rng: np.random.Generator | None = None) -> list[int]:
    """Encoder counts of the joint angles `q_rad` [rad] (ties away from zero, like the codec)."""
    q = np.asarray(q_rad, dtype=float)
    x = q / RAD_PER_COUNT
    counts = np.sign(x) * np.floor(np.abs(x) + 0.5)
    if noise_counts > 0:
        if rng is None:
            raise ValueError("quantise: noise needs the simulator's random generator")
        counts = counts + np.rint(rng.normal(0.0, noise_counts, size=q.shape))
    return [int(c) for c in np.clip(counts, INT16_MIN, INT16_MAX)]
