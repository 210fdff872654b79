import numpy as np
import pytest

from cdscms import transforms as tf
from cdscms._validate import GraspInputError
from cdscms.objects import CenterOnly, Cuboid, Sphere, face_contact_residuals, gravity_wrench, in_contact, penetration_depth


def test_sphere():
    s = Sphere([0.1, 0, 0], 0.04, 0.2)
    p = np.array([[0.1, 0, 0.05], [0.1, 0.03, 0]])
    np.testing.assert_allclose(s.signed_distance(p), [0.01, -0.01])
    np.testing.assert_allclose(s.inward_normals(p), [[0, 0, -1], [0, -1, 0]])
    np.testing.assert_allclose(penetration_depth(s, p, 0.012), [0.002, 0.022])
    assert in_contact(s, p, 0.012).tolist() == [True, True]
    assert in_contact(s, p, 0.009).tolist() == [False, True]


def test_cuboid_rotated():
    R = tf.rot_z(np.pi / 2)
    c = Cuboid(tf.make_transform(R, [0, 0, 0.1]), [0.03, 0.01, 0.02])
    # local x is world y: a point 4 cm along world y is 1 cm outside the +x face
    p = np.array([[0, 0.04, 0.1], [0.0, 0.0, 0.1 + 0.019], [0.02, 0.04, 0.1]])
    d = c.signed_distance(p)
    np.testing.assert_allclose(d[:2], [0.01, -0.001], atol=1e-15)
    np.testing.assert_allclose(d[2], np.hypot(0.01, 0.01), atol=1e-15)
    n = c.inward_normals(p[:2])
    np.testing.assert_allclose(n, [[0, -1, 0], [0, 0, -1]], atol=1e-15)
    np.testing.assert_allclose(c.closest_surface_points(p[:1]), [[0, 0.03, 0.1]], atol=1e-15)


def test_bad_objects():
    with pytest.raises(GraspInputError, match="sphere.radius: must be > 0"):
        Sphere([0, 0, 0], 0.0)
    with pytest.raises(GraspInputError, match="half_extents: must all be > 0"):
        Cuboid(np.eye(4), [0.1, 0, 0.1])
    with pytest.raises(GraspInputError, match="cuboid.pose"):
        Cuboid(np.ones((4, 4)), [0.1, 0.1, 0.1])
    with pytest.raises(GraspInputError, match="mass: must be >= 0"):
        Sphere([0, 0, 0], 0.1, -1)
    with pytest.raises(GraspInputError, match="coincides with the object centre"):
        CenterOnly([0, 0, 0]).inward_normals([[0, 0, 0]])
    with pytest.raises(GraspInputError, match="no surface"):
        CenterOnly([0, 0, 0]).signed_distance([[0, 0, 1]])


def test_gravity_wrench():
    np.testing.assert_allclose(gravity_wrench(0.2), [0, 0, -1.962, 0, 0, 0])


@pytest.mark.parametrize("obj", [Sphere(np.array([0.1, 0.0, 0.02]), 0.03, 0.2),
                                 Cuboid(np.eye(4), np.array([0.03, 0.02, 0.01]), 0.1),
                                 CenterOnly(np.array([0.0, 0.1, 0.0]), 0.05)])
def test_moved_fast_is_moved(obj):
    """The optimiser's unchecked move gives the same object as the checked one, and does not
    share the caller's pose array."""
    T = np.eye(4)
    T[:3, :3] = tf.rot_axis([1.0, -2.0, 0.5], 0.7)
    T[:3, 3] = [0.01, -0.02, 0.03]
    a, b = obj.moved(T), obj.moved_fast(T)
    assert type(a) is type(b)
    np.testing.assert_array_equal(a.pose, b.pose)
    np.testing.assert_array_equal(a.center, b.center)
    assert a.mass_kg == b.mass_kg
    T[0, 3] = 9.0
    assert b.center[0] != 9.0


def test_face_contact_residuals():
    """The shared cuboid face model: the height over the named face less the offset, and how far
    the point lies beyond the face's edges less the margin."""
    h = np.array([0.015, 0.06, 0.03])
    pts = np.array([[-0.027, 0.01, 0.0],        # 12 mm below face -x: on it for a 12 mm sphere
                    [0.030, 0.058, -0.03],      # 15 mm over +x, 2 mm inside the y edge, on the z edge
                    [0.0, 0.0, 0.040]])         # 10 mm over +z
    gap, outside = face_contact_residuals(pts, ["-x", "+x", "+z"], h, [0.012, 0.012, 0.012], 0.004)
    np.testing.assert_allclose(gap, [0.0, 0.003, -0.002], atol=1e-12)
    np.testing.assert_allclose(outside, [[0.0, 0.0], [0.002, 0.004], [0.0, 0.0]], atol=1e-12)
    # unclipped: the signed excess (< 0 inside the margin), whose positive part is the clipped one
    gap_s, signed = face_contact_residuals(pts, ["-x", "+x", "+z"], h, [0.012, 0.012, 0.012], 0.004, clip=False)
    np.testing.assert_array_equal(gap_s, gap)
    np.testing.assert_allclose(signed, [[-0.046, -0.026], [0.002, 0.004], [-0.011, -0.056]], atol=1e-12)
    np.testing.assert_array_equal(np.maximum(signed, 0.0), outside)
