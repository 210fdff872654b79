"""When has the simulated object left the hand? One definition for allegro-sim and the native hand.

The CDS/CMS steps move a held object on purpose (the apple travels several centimetres in the palm
frame over 25 steps), so distance from the start position does not say "dropped". What does is the
object moving relative to the fingers that grasp it: the offset of the object centre from the
centroid of the grasping fingertip spheres (palm frame), compared with that offset at the start.
While the grasp holds, the tips only roll and slide on the surface by millimetres (the planner
allows 5 mm of fingertip drift in the object frame); a falling object leaves them at once.
"""
from __future__ import annotations

import math

import numpy as np

from .grasp import GRASP_FINGERS
from .physics import FINGER_PREFIXES

_GRASP_TIPS = [FINGER_PREFIXES.index(f) for f in GRASP_FINGERS]


def grasp_points_m(physics) -> tuple[np.ndarray, np.ndarray]:
    """(object centre, (3, 3) grasping fingertip-sphere centres) of a HandPhysics [m], palm frame:
    the arguments DropMonitor.reset / update take."""
    return physics.object_pose()[0], physics.tip_positions_m()[_GRASP_TIPS]


def grasp_offset_m(object_pos_m, tip_positions_m) -> np.ndarray:
    """Object centre minus the centroid of the grasping fingertip-sphere centres [m], palm frame.
    `tip_positions_m`: (n, 3) rows of the grasping fingers only."""
    tips = np.asarray(tip_positions_m, float)
    if tips.ndim != 2 or tips.shape[1] != 3 or len(tips) == 0:
        raise ValueError(f"tip_positions_m must be (n >= 1, 3), got shape {tips.shape}")
    return np.asarray(object_pos_m, float).reshape(3) - tips.mean(axis=0)


class DropMonitor:
    """Latched drop flag and the largest slip seen, from per-step object and tip positions.

    `reset(object_pos_m, tips)` takes the reference offset (the grasp as placed); `update(...)`
    returns the slip [m] = |offset - reference| and latches `dropped` once it exceeds
    `threshold_m`. `slip_vector_m` is offset - reference itself (palm frame): two of them say how
    far the object moved between them, which two slips do not (a motion at a constant slip).
    Updates are ignored while `active` is False (the object still pinned)."""

    def __init__(self, threshold_m: float) -> None:
        if not (isinstance(threshold_m, (int, float)) and math.isfinite(threshold_m) and threshold_m > 0):
            raise ValueError(f"drop threshold must be finite and > 0 [m], got {threshold_m!r}")
        self.threshold_m = float(threshold_m)
        self._offset0_m = np.zeros(3)
        self.slip_vector_m = np.zeros(3)
        self.slip_m = 0.0
        self.max_slip_m = 0.0
        self.dropped = False

    def reset(self, object_pos_m, tip_positions_m) -> None:
        self._offset0_m = grasp_offset_m(object_pos_m, tip_positions_m)
        self.slip_vector_m = np.zeros(3)
        self.slip_m = self.max_slip_m = 0.0
        self.dropped = False

    def update(self, object_pos_m, tip_positions_m) -> float:
        self.slip_vector_m = grasp_offset_m(object_pos_m, tip_positions_m) - self._offset0_m
        self.slip_m = float(np.linalg.norm(self.slip_vector_m))
        self.max_slip_m = max(self.max_slip_m, self.slip_m)
        self.dropped = self.dropped or self.slip_m > self.threshold_m
        return self.slip_m
