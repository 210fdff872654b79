"""Reference grasps of the Allegro V4 right hand (thumb, index, middle fingertips on a sphere), used
by the documentation, the benchmarks and the tests. The postures were found by placing the three
fingertip-sphere centres on a sphere of radius R + r_s around a free centre, within the joint
limits (so the fingertips touch the object surface)."""
from __future__ import annotations

import numpy as np

# Apple: 78 mm across (radius 39 mm), 0.2 kg.
APPLE_RADIUS_M = 0.039
APPLE_MASS_KG = 0.2
APPLE_EXTENDED_Q = np.array([0.215, 0.638, 0.507, 0.386, -0.192, 0.664, 0.522, 0.391,
                             0.0, 0.0, 0.0, 0.0, 1.367, 0.225, 0.714, 0.436])
APPLE_EXTENDED_CENTER_M = np.array([0.0943, 0.0258, 0.048])


def apple_grasp_json() -> dict:
    """The complete `cdscms analyze` input for the extended apple grasp."""
    return {
        "hand": {"model": "allegro_v4_right"},
        "q": APPLE_EXTENDED_Q.tolist(),
        "contacts": [{"finger": "thumb"}, {"finger": "index"}, {"finger": "middle"}],
        "object": {"sphere": {"center": APPLE_EXTENDED_CENTER_M.tolist(),
                              "radius": APPLE_RADIUS_M, "mass": APPLE_MASS_KG}},
        "Cs": 1e-4,
        "kq": {"alpha": 4.0},
        "w": [0.0, 0.0, -APPLE_MASS_KG * 9.81, 0.0, 0.0, 0.0],
        "mu": 0.8, "f_min": 1.0, "f_max": 30.0, "k": 0.001,
    }
