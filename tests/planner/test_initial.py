import numpy as np
import pytest

from cdscms._validate import GraspInputError
from cdscms.allegro import allegro_v4_right
from cdscms.contacts import fingertip_contacts
from cdscms.initial import close_fingers, synthesise_grasp
from cdscms.kinematics import contact_points, forward_kinematics
from cdscms.objects import Sphere


@pytest.fixture(scope="module")
def setup():
    h = allegro_v4_right()
    return h, fingertip_contacts(h)


def _gaps(h, cs, obj, q):
    c = contact_points(forward_kinematics(h, q), cs)
    return obj.signed_distance(c) - 0.012


def test_synthesise_and_close(setup):
    h, cs = setup
    shape = np.zeros(16)
    shape[0:4] = [0.2, 0.3, 0.3, 0.3]
    shape[4:8] = [-0.2, 0.3, 0.3, 0.3]
    shape[12:16] = [1.3, 0.3, 0.3, 0.3]
    q, centre = synthesise_grasp(h, cs, Sphere([0.08, 0.02, 0.08], 0.039), shape)
    obj = Sphere(centre, 0.039)
    np.testing.assert_allclose(_gaps(h, cs, obj, q), 0, atol=1e-4)
    # open the flexion joints, then close along the path back past the touching posture
    q_pre, q_closed = q.copy(), q.copy()
    flex = [1, 2, 3, 5, 6, 7, 13, 14, 15]
    q_pre[flex] -= 0.25
    q_closed[flex] += 0.25
    qc = close_fingers(h, cs, obj, q_pre, q_closed)
    np.testing.assert_allclose(_gaps(h, cs, obj, qc), 0, atol=2e-5)
    np.testing.assert_array_equal(qc[8:12], q_pre[8:12])


def test_close_errors(setup):
    h, cs = setup
    far = Sphere([0.5, 0.0, 0.0], 0.03)
    with pytest.raises(GraspInputError, match="never touches"):
        close_fingers(h, cs, far, np.zeros(16) + 0.3 * (h.lower_rad > 0), np.clip(np.ones(16), h.lower_rad, h.upper_rad))
    inside = Sphere([0.0, 0.0, 0.13], 0.2)
    with pytest.raises(GraspInputError, match="already penetrates"):
        close_fingers(h, cs, inside, np.clip(np.zeros(16), h.lower_rad, h.upper_rad), np.clip(np.ones(16), h.lower_rad, h.upper_rad))
