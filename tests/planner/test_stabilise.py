"""Stabilisation (method.md 5.3-5.4) and the virtual-object tracking (5.5)."""
import dataclasses

import numpy as np
import pytest

from cdscms import transforms as tf
from cdscms.allegro import allegro_v4_right
from cdscms.contacts import fingertip_contacts
from cdscms.examples import APPLE_EXTENDED_CENTER_M, APPLE_EXTENDED_Q, APPLE_MASS_KG, APPLE_RADIUS_M
from cdscms.forces import STABILISATION_PARAMS
from cdscms.objects import Sphere, gravity_wrench, penetration_depth
from cdscms.kinematics import contact_points, forward_kinematics
from cdscms.stabilise import VirtualObject, commanded_reference, stabilise
from cdscms.state import GraspModel
from cdscms.testing import random_rotation


@pytest.fixture(scope="module")
def apple():
    h = allegro_v4_right()
    m = GraspModel(h, fingertip_contacts(h))
    obj = Sphere(APPLE_EXTENDED_CENTER_M, APPLE_RADIUS_M, APPLE_MASS_KG)
    return h, m, obj


def test_stabilised_apple_grasp(apple):
    h, m, obj = apple
    kq = h.kq(4.0)
    w = gravity_wrench(APPLE_MASS_KG)
    s = stabilise(m, APPLE_EXTENDED_Q, kq, obj, w)
    st = s.state
    # dx = Kc^-1 lambda_opt, J dq = dx (minimum-norm), q_r = q + dq
    np.testing.assert_allclose(st.Kc @ s.dx, s.forces.lam, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(st.J @ s.dq, s.dx, atol=1e-12)
    np.testing.assert_allclose(s.q_r, APPLE_EXTENDED_Q + s.dq)
    np.testing.assert_allclose(st.G @ s.forces.lam + w, 0, atol=1e-10)
    # the fingers are driven into the object and the forces respect the 2-5 N band
    assert s.in_contact.all() and (s.penetration_m > 0).all() and s.stable.all() and s.ok
    assert np.all(np.einsum("ij,ij->i", s.dx.reshape(3, 3), st.normals) > 0)
    ln = np.einsum("ij,ij->i", s.forces.lam.reshape(3, 3), st.normals)
    mag = np.linalg.norm(s.forces.lam.reshape(3, 3), axis=1)
    assert (ln > STABILISATION_PARAMS.f_min).all() and (mag < STABILISATION_PARAMS.f_max).all()
    assert s.within_limits


def test_lost_contact_detected(apple):
    h, m, _ = apple
    small = Sphere(APPLE_EXTENDED_CENTER_M, 0.02)       # fingertips far from a small sphere
    s = stabilise(m, APPLE_EXTENDED_Q, h.kq(4.0), small)
    assert not s.in_contact.any() and not s.ok


def test_virtual_object_reproduces_and_follows(apple):
    h, m, obj = apple
    st = m.evaluate(APPLE_EXTENDED_Q, h.kq(4.0), obj)
    Tt = st.contact_transforms()
    To = tf.make_transform(random_rotation(np.random.default_rng(0)), obj.center)
    vo = VirtualObject.from_grasp(Tt, To)
    np.testing.assert_allclose(vo.object_pose(Tt), To, atol=1e-12)
    assert vo.spread_m(Tt) < 1e-12
    # a rigid motion of all fingertips moves the estimate with them
    D = tf.make_transform(tf.rot_axis([1, 2, 3], 0.3), [0.01, -0.02, 0.005])
    np.testing.assert_allclose(vo.object_pose(D @ Tt), D @ To, atol=1e-12)
    # spherical-joint angles change the per-finger estimates
    phi = vo.phi0 + 0.05
    assert vo.spread_m(Tt, phi) > 1e-4


def test_commanded_reference_unclamped_is_the_stabilisation(apple):
    h, m, obj = apple
    s = stabilise(m, APPLE_EXTENDED_Q, h.kq(4.0), obj, gravity_wrench(APPLE_MASS_KG))
    cmd = commanded_reference(m, s, obj, STABILISATION_PARAMS.mu)
    assert not cmd.clamped.any()
    np.testing.assert_array_equal(cmd.q_r, s.q_r)
    np.testing.assert_array_equal(cmd.lam, s.forces.lam)
    np.testing.assert_array_equal(cmd.in_contact, s.in_contact)


def test_commanded_reference_checks_the_clamped_reference(apple):
    """A reference beyond a stop is clamped, and contact and squeeze are those of the clamped one:
    here the thumb's reference is pulled back to its joint range away from the apple."""
    h, m, obj = apple
    s = stabilise(m, APPLE_EXTENDED_Q, h.kq(4.0), obj, gravity_wrench(APPLE_MASS_KG))
    # pretend the stabilisation asked for the thumb's distal joints beyond their lower stops:
    # the clamped reference opens the thumb and loses its squeeze
    q_r = s.q_r.copy()
    q_r[13:16] = h.lower_rad[13:16] - 0.3
    s_bad = dataclasses.replace(s, q_r=q_r)
    cmd = commanded_reference(m, s_bad, obj, STABILISATION_PARAMS.mu)
    assert cmd.clamped[13:16].all() and h.within_limits(cmd.q_r).all()
    fr = forward_kinematics(h, cmd.q_r)
    c = contact_points(fr, m.contacts)
    np.testing.assert_allclose(cmd.penetration_m, penetration_depth(obj, c, 0.012))
    thumb = list(m.contacts.finger).index(3)
    assert not cmd.in_contact[thumb]
    st = s.state
    np.testing.assert_allclose(st.J @ (cmd.q_r - st.q), (m.Cs + (st.J / st.kq) @ st.J.T) @ cmd.lam, atol=1e-12)
