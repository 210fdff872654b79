"""GraspModel.evaluate (the fast batched path) against the general functions."""
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from cdscms._validate import GraspInputError
from cdscms.allegro import allegro_v4_right
from cdscms.contacts import fingertip_contacts, make_contacts
from cdscms.grasp import contact_stiffness, grasp_matrix, grasp_stiffness
from cdscms.kinematics import contact_points, forward_kinematics, hand_jacobian
from cdscms.objects import CenterOnly, Sphere
from cdscms.state import GraspModel
from cdscms.testing import random_hand


def _reference(hand, contacts, q, kq, center, Cs):
    fr = forward_kinematics(hand, q)
    c = contact_points(fr, contacts)
    G = grasp_matrix(c, center)
    J = hand_jacobian(hand, fr, contacts, c)
    Kc = contact_stiffness(J, kq, Cs)
    return c, G, J, Kc, grasp_stiffness(G, Kc)


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), reflect=st.booleans())
def test_matches_general_path(seed, reflect):
    rng = np.random.default_rng(seed)
    hand = random_hand(rng, reflect=reflect)      # reflect: mirrored finger bases (det -1)
    specs = [{"finger": i} if rng.random() < 0.5 else
             {"finger": i, "link": int(rng.integers(1, f.n_joints + 1)), "along": float(rng.random())}
             for i, f in enumerate(hand.fingers)]
    contacts = make_contacts(hand, specs)
    q = rng.uniform(-2, 2, hand.nq)
    kq = rng.uniform(0.5, 5, hand.nq)
    Cs = [1e-4, rng.uniform(1e-5, 1e-3, contacts.nc)][int(rng.integers(0, 2))]
    obj = CenterOnly(rng.normal(size=3))
    m = GraspModel(hand, contacts, Cs)
    s = m.evaluate(q, kq, obj)
    c, G, J, Kc, K = _reference(hand, contacts, q, kq, obj.center, Cs)
    np.testing.assert_allclose(s.points, c, atol=1e-15)
    np.testing.assert_allclose(s.J, J, atol=1e-15)
    np.testing.assert_allclose(s.G, G, atol=1e-15)
    np.testing.assert_allclose(s.Kc, Kc, rtol=1e-9, atol=1e-9 * np.abs(Kc).max())
    np.testing.assert_allclose(s.K, K, rtol=1e-9, atol=1e-9 * np.abs(K).max())
    fr = forward_kinematics(hand, q)
    Rs = [fr.tip_R[f] if t else fr.W[f, k] for f, k, t in zip(contacts.finger, contacts.link, contacts.is_tip)]
    np.testing.assert_allclose(s.contact_R, np.array(Rs), atol=1e-14)
    # re-evaluation reuses buffers: the earlier state must not change
    K_before = s.K.copy()
    m.evaluate(q + 0.1, kq, obj)
    np.testing.assert_array_equal(s.K, K_before)


def test_bad_inputs():
    h = allegro_v4_right()
    m = GraspModel(h, fingertip_contacts(h))
    obj = Sphere([0.09, 0.02, 0.05], 0.04)
    q = np.zeros(16)
    with pytest.raises(GraspInputError, match=r"q: expected shape 16"):
        m.evaluate(np.zeros(15), h.kq(4), obj)
    with pytest.raises(GraspInputError, match="q: contains NaN"):
        m.evaluate(np.full(16, np.nan), h.kq(4), obj)
    with pytest.raises(GraspInputError, match="kq"):
        m.evaluate(q, -h.kq(4), obj)
    with pytest.raises(GraspInputError, match="kq"):
        m.evaluate(q, np.full(16, np.inf), obj)
    with pytest.raises(GraspInputError, match="normals"):
        m.evaluate(q, h.kq(4), obj, normals=np.zeros((3, 3)))
    with pytest.raises(GraspInputError, match="Cs"):
        GraspModel(h, fingertip_contacts(h), Cs=-1.0)
    with pytest.raises(GraspInputError, match="hand"):
        GraspModel("allegro", fingertip_contacts(h))
