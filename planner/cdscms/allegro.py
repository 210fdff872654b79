"""The Allegro Hand V4 (right) as data: the ROS1 URDF chain (identical to the MuJoCo Menagerie MJCF
in tools/allegro_tools/sim/models/wonik_allegro/right_hand.xml), joint limits, fingertip spheres and the paper's
stiffness synergy Gamma. Fingers in bus order (index, middle, ring, thumb), so q is the flat
16-joint vector of the CAN protocol (4 * finger + joint)."""
from __future__ import annotations

from functools import lru_cache

import numpy as np

from . import transforms as tf
from ._validate import GraspInputError
from .hand import Finger, Hand

TIP_RADIUS_M = 0.012
# Paper IV-A: Gamma_f = [0.7, 0.95, 1, 0.8] (index, middle, ring), [1, 0.95, 1, 0.95] (thumb).
GAMMA_FINGER = (0.7, 0.95, 1.0, 0.8)
GAMMA_THUMB = (1.0, 0.95, 1.0, 0.95)
# Paper's default contact set: thumb, index, middle fingertips.
DEFAULT_CONTACTS = ("thumb", "index", "middle")

_FINGER_LOWER = (-0.47, -0.196, -0.174, -0.227)
_FINGER_UPPER = (0.47, 1.61, 1.709, 1.618)
_THUMB_LOWER = (0.263, -0.105, -0.189, -0.162)
_THUMB_UPPER = (1.396, 1.163, 1.644, 1.719)

_X, _Y, _Z = (1.0, 0, 0), (0, 1.0, 0), (0, 0, 1.0)


def _T(xyz, rpy=(0.0, 0.0, 0.0)) -> np.ndarray:
    return tf.make_transform(tf.rpy_to_matrix(rpy), xyz)


def _finger(name, base_xyz, base_rpy, offset, joint_prefix):
    # joint origins (rows of the V4 URDF, allegro_hand_description_right.urdf): j0 at the base, then 16.4 / 54.0 / 38.4 mm
    origins = [_T(base_xyz, base_rpy), _T((0, 0, 0.0164)), _T((0, 0, 0.0540)), _T((0, 0, 0.0384))]
    return Finger.from_joints(
        name, origins, axes=[_Z, _Y, _Y, _Y], tip=_T((0, 0, 0.0267)),
        lower_rad=_FINGER_LOWER, upper_rad=_FINGER_UPPER, gamma=GAMMA_FINGER,
        tip_radius_m=TIP_RADIUS_M,
        joint_names=tuple(f"{joint_prefix}{j}" for j in range(4)) if joint_prefix else
        tuple(f"joint_{offset + j}.0" for j in range(4)))


@lru_cache(maxsize=None)
def allegro_v4_right() -> Hand:
    """Allegro V4 right hand (palm frame: +z along the extended fingers, +x palmar, +y to the index)."""
    fingers = (
        _finger("index", (0, 0.0435, -0.001542), (-0.0872665, 0, 0), 0, None),
        _finger("middle", (0, 0, 0.0007), (0, 0, 0), 4, None),
        _finger("ring", (0, -0.0435, -0.001542), (0.0872665, 0, 0), 8, None),
        Finger.from_joints(
            "thumb",
            [_T((-0.0182, 0.019333, -0.045987), (0, -1.65806, -1.5707963)),
             _T((-0.027, 0.005, 0.0399)), _T((0, 0, 0.0177)), _T((0, 0, 0.0514))],
            axes=[(-1.0, 0, 0), _Z, _Y, _Y], tip=_T((0, 0, 0.0423)),
            lower_rad=_THUMB_LOWER, upper_rad=_THUMB_UPPER, gamma=GAMMA_THUMB,
            tip_radius_m=TIP_RADIUS_M, joint_names=tuple(f"joint_{12 + j}.0" for j in range(4))),
    )
    return Hand("allegro_v4_right", fingers, default_contacts=DEFAULT_CONTACTS)


BUILTIN_HANDS = {"allegro_v4_right": allegro_v4_right}


def builtin_hand(name: str) -> Hand:
    if name not in BUILTIN_HANDS:
        raise GraspInputError(f"hand.model: unknown model {name!r}; known: {sorted(BUILTIN_HANDS)}")
    return BUILTIN_HANDS[name]()
