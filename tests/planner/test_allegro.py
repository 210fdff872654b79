"""Allegro V4 model against zero-pose check values: joint origins, axes and fingertips at q = 0, worked
out by hand from the vendor's V4 description URDF (allegro_hand_description_right.urdf: palm frame
+z along the extended fingers, +x palmar, +y towards the index)."""
import numpy as np
import pytest

from cdscms.allegro import GAMMA_FINGER, GAMMA_THUMB, allegro_v4_right, builtin_hand
from cdscms._validate import GraspInputError
from cdscms.kinematics import forward_kinematics

MM = 1e-3


@pytest.fixture(scope="module")
def fk0():
    return forward_kinematics(allegro_v4_right(), np.zeros(16))


def test_zero_pose_fingertips(fk0):
    expect = np.array([[0, 55.3, 133.4], [0, 0, 136.2], [0, -55.3, 133.4], [-13.2, 167.7, -86.1]]) * MM
    np.testing.assert_allclose(fk0.tip_p, expect, atol=0.06 * MM)


def test_zero_pose_joint_origins(fk0):
    np.testing.assert_allclose(fk0.o[0, 1:], np.array([[0, 44.93, 14.80], [0, 49.64, 68.59],
                                                       [0, 52.98, 106.84]]) * MM, atol=0.006 * MM)
    np.testing.assert_allclose(fk0.o[1, 1:], np.array([[0, 0, 17.1], [0, 0, 71.1], [0, 0, 109.5]]) * MM,
                               atol=0.006 * MM)
    np.testing.assert_allclose(fk0.o[3], np.array([[-18.2, 19.33, -45.99], [-13.2, 56.73, -76.36],
                                                   [-13.2, 74.36, -77.90], [-13.2, 125.57, -82.38]]) * MM,
                               atol=0.006 * MM)


def test_zero_pose_axes(fk0):
    np.testing.assert_allclose(fk0.z[0, 0], [0, 0.0872, 0.9962], atol=1e-4)
    for j in (1, 2, 3):
        np.testing.assert_allclose(fk0.z[0, j], [0, 0.9962, -0.0872], atol=1e-4)
    np.testing.assert_allclose(fk0.z[3, 0], [0, -0.0872, -0.9962], atol=1e-4)
    np.testing.assert_allclose(fk0.z[3, 1], [0, 0.9962, -0.0872], atol=1e-4)
    np.testing.assert_allclose(fk0.z[3, 2], [1, 0, 0], atol=1e-4)
    np.testing.assert_allclose(fk0.z[3, 3], [1, 0, 0], atol=1e-4)


def test_limits_gamma_and_order():
    h = allegro_v4_right()
    assert h.finger_names == ["index", "middle", "ring", "thumb"]
    assert h.nq == 16
    np.testing.assert_allclose(h.lower_rad[12:], [0.263, -0.105, -0.189, -0.162])
    np.testing.assert_allclose(h.upper_rad[:4], [0.47, 1.61, 1.709, 1.618])
    np.testing.assert_allclose(h.gamma, GAMMA_FINGER * 3 + GAMMA_THUMB)
    np.testing.assert_allclose(h.kq(4.0)[12:], 4.0 * np.array(GAMMA_THUMB))
    assert h.default_contacts == ("thumb", "index", "middle")
    assert all(f.tip_radius_m == 0.012 for f in h.fingers)


def test_unknown_builtin():
    with pytest.raises(GraspInputError, match="hand.model"):
        builtin_hand("shadow")
