"""The optimiser as the closed loop's step source (planner/cdscms/execute_source.py): the initial
grasp from measured angles, on the Allegro model."""
import numpy as np

from cdscms import transforms as tf
from cdscms.allegro import allegro_v4_right
from cdscms.contacts import fingertip_contacts
from cdscms.examples import APPLE_EXTENDED_CENTER_M, APPLE_EXTENDED_Q, APPLE_MASS_KG, APPLE_RADIUS_M
from cdscms.execute_source import OptimiserSource, measured_object_pose
from cdscms.objects import Cuboid, Sphere, gravity_wrench
from cdscms.optimise import CdsCmsOptimiser, OptimiseConfig


def optimiser(obj):
    hand = allegro_v4_right()
    return CdsCmsOptimiser(hand, fingertip_contacts(hand, ("thumb", "index", "middle")), obj,
                           ("rotate", tf.rot_y(np.pi / 4)), OptimiseConfig(),
                           w=gravity_wrench(APPLE_MASS_KG))


def test_the_sphere_is_found_where_the_measured_fingertips_touch_it():
    # the nominal centre is off by 2 cm; the fit uses only the fingertips and the radius
    opt = optimiser(Sphere(APPLE_EXTENDED_CENTER_M + [0.0, 0.02, 0.0], APPLE_RADIUS_M, APPLE_MASS_KG))
    pose, residual = measured_object_pose(opt, APPLE_EXTENDED_Q)
    np.testing.assert_allclose(pose[:3, 3], APPLE_EXTENDED_CENTER_M, atol=5e-4)
    np.testing.assert_allclose(pose[:3, :3], np.eye(3))
    assert residual < 1e-4      # the example angles are rounded to 1 mrad


def test_a_cuboid_is_moved_to_touch_the_measured_fingertips():
    # the apple grasp's fingertips around a cube near them: the cube moves (a little) until every
    # fingertip sphere touches a face, rather than keeping the file's pose
    T = tf.make_transform(tf.rot_z(0.3), [0.09, 0.02, 0.05])
    cube = Cuboid(T, [0.03, 0.03, 0.03], 0.1)
    opt = optimiser(cube)
    pose, residual = measured_object_pose(opt, APPLE_EXTENDED_Q)
    tips, _ = opt.model.contact_frames(APPLE_EXTENDED_Q)
    r_s = np.array([opt.hand.fingers[f].tip_radius_m for f in opt.contacts.finger])
    np.testing.assert_allclose(cube.moved(pose).signed_distance(tips), r_s, atol=1e-5)
    assert residual < 1e-5
    np.testing.assert_allclose(pose[3], [0, 0, 0, 1])


def test_initial_step_is_the_stabilised_measured_grasp():
    src = OptimiserSource(optimiser(Sphere(APPLE_EXTENDED_CENTER_M, APPLE_RADIUS_M, APPLE_MASS_KG)))
    q_meas = APPLE_EXTENDED_Q + 1e-4       # encoders are never exactly the plan
    s0 = src.initial(q_meas)
    assert s0.iteration == 0 and s0.q_r_rad.shape == (16,)
    dq = s0.q_r_rad - q_meas
    assert 0 < np.abs(dq).max() < 0.2          # squeezes into the object, a little
    np.testing.assert_array_equal(dq[8:12], 0)  # the ring finger does not touch it
    assert s0.alpha_commanded_nm_per_rad == 4.0
    assert 0 < s0.theta1_deg <= 90 and s0.pcr > 0
    np.testing.assert_allclose(src.targets.kt_0_n_per_m, s0.kt_n_per_m)
    R = tf.rot_y(np.pi / 4)
    np.testing.assert_allclose(src.targets.kt_d_n_per_m, R @ s0.kt_n_per_m @ R.T)
    assert src.targets.gamma.shape == (16,) and src.stop_reason == ""
