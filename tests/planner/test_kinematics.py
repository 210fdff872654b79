"""FK and the hand Jacobian: DH semantics, finite differences, property tests on random hands."""
import numpy as np
from cdscms import transforms as tf
from cdscms.allegro import allegro_v4_right
from cdscms.contacts import fingertip_contacts, make_contacts
from cdscms.hand import Finger, Hand
from cdscms.kinematics import contact_points, forward_kinematics, hand_jacobian, hand_jacobian_derivative
from cdscms.testing import random_hand
from hypothesis import given, settings
from hypothesis import strategies as st


def _dh_chain(dh, q, base=np.eye(4)):
    """Direct SynGrasp-style DH product T = base * prod Rz(theta+q) Tz(d) Tx(a) Rx(alpha)."""
    T = base.copy()
    frames = [T]
    for (alpha, a, theta, d), qj in zip(dh, q):
        T = T @ tf.dh_transform(alpha, a, theta + qj, d)
        frames.append(T)
    return frames


def test_dh_finger_matches_direct_product():
    rng = np.random.default_rng(0)
    dh = np.column_stack([rng.uniform(-3, 3, 4), rng.uniform(0.01, 0.05, 4), rng.uniform(-1, 1, 4),
                          rng.uniform(-0.02, 0.02, 4)])
    base = tf.make_transform(tf.rot_x(0.3) @ tf.rot_z(1.0), [0.01, 0.02, 0.03])
    hand = Hand("h", (Finger.from_dh("f", dh, base),))
    for _ in range(5):
        q = rng.uniform(-2, 2, 4)
        fr = forward_kinematics(hand, q)
        ref = _dh_chain(dh, q, base)
        np.testing.assert_allclose(fr.tip_p[0], ref[-1][:3, 3], atol=1e-14)
        np.testing.assert_allclose(fr.tip_R[0], ref[-1][:3, :3], atol=1e-14)
        # joint k rotates about the z axis of T_{k-1}, through its origin
        for k in range(4):
            np.testing.assert_allclose(fr.z[0, k], ref[k][:3, 2], atol=1e-14)
            np.testing.assert_allclose(fr.o[0, k], ref[k][:3, 3], atol=1e-14)


def test_syngrasp_link_contact_convention():
    # contact on link k at fraction s: the point of DH row k with a scaled by s
    dh = np.array([[0.3, 0.04, 0.1, 0.01], [-0.5, 0.03, 0.2, 0.0], [0.0, 0.02, 0.0, 0.005]])
    hand = Hand("h", (Finger.from_dh("f", dh),))
    q = np.array([0.4, -0.3, 0.8])
    cs = make_contacts(hand, [{"finger": "f", "link": 2, "along": 0.25}, {"finger": 0}])
    pts = contact_points(forward_kinematics(hand, q), cs)
    ref = _dh_chain(dh, q)
    row = dh[1].copy()
    row[1] *= 0.25
    expect = ref[1] @ tf.dh_transform(row[0], row[1], row[2] + q[1], row[3])
    np.testing.assert_allclose(pts[0], expect[:3, 3], atol=1e-15)
    np.testing.assert_allclose(pts[1], ref[-1][:3, 3], atol=1e-15)


def _fd_jacobian(hand, contacts, q, h=1e-6):
    J = np.zeros((3 * contacts.nc, hand.nq))
    for s in range(hand.nq):
        dq = np.zeros(hand.nq)
        dq[s] = h
        p = contact_points(forward_kinematics(hand, q + dq), contacts).ravel()
        m = contact_points(forward_kinematics(hand, q - dq), contacts).ravel()
        J[:, s] = (p - m) / (2 * h)
    return J


def _random_contacts(hand, rng):
    specs = []
    for i, f in enumerate(hand.fingers):
        if rng.random() < 0.5:
            specs.append({"finger": i})
        else:
            specs.append({"finger": f.name, "link": int(rng.integers(1, f.n_joints + 1)),
                          "along": float(rng.random())})
    return make_contacts(hand, specs)


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), reflect=st.booleans())
def test_jacobian_matches_finite_differences(seed, reflect):
    # reflect: mirrored finger bases (det -1), as SynGrasp's paradigmatic hands have
    rng = np.random.default_rng(seed)
    hand = random_hand(rng, reflect=reflect)
    contacts = _random_contacts(hand, rng)
    q = rng.uniform(-2, 2, hand.nq)
    fr = forward_kinematics(hand, q)
    J = hand_jacobian(hand, fr, contacts)
    np.testing.assert_allclose(J, _fd_jacobian(hand, contacts, q), atol=1e-8)


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), reflect=st.booleans())
def test_jacobian_derivative_matches_finite_differences(seed, reflect):
    rng = np.random.default_rng(seed)
    hand = random_hand(rng, max_joints=4, reflect=reflect)
    contacts = _random_contacts(hand, rng)
    q = rng.uniform(-2, 2, hand.nq)
    dJ = hand_jacobian_derivative(hand, forward_kinematics(hand, q), contacts)
    h = 1e-6
    for s in range(hand.nq):
        dq = np.zeros(hand.nq)
        dq[s] = h
        Jp = hand_jacobian(hand, forward_kinematics(hand, q + dq), contacts)
        Jm = hand_jacobian(hand, forward_kinematics(hand, q - dq), contacts)
        np.testing.assert_allclose(dJ[s], (Jp - Jm) / (2 * h), atol=1e-7)


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_joint_style_equals_dh_style(seed):
    # the same chain written as DH rows and as fixed transforms + z axes gives the same FK
    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 6))
    dh = np.column_stack([rng.uniform(-3, 3, n), rng.uniform(0.01, 0.05, n), rng.uniform(-1, 1, n),
                          rng.uniform(-0.02, 0.02, n)])
    a = Finger.from_dh("a", dh)
    origins, carry = [], np.eye(4)
    for alpha, ai, theta, d in dh:
        origins.append(carry @ tf.make_transform(tf.rot_z(theta)))
        carry = tf.dh_transform(alpha, ai, 0.0, d)
    b = Finger.from_joints("b", origins, np.tile([0, 0, 1.0], (n, 1)), carry)
    q = rng.uniform(-2, 2, n)
    fa = forward_kinematics(Hand("a", (a,)), q)
    fb = forward_kinematics(Hand("b", (b,)), q)
    np.testing.assert_allclose(fa.tip_p, fb.tip_p, atol=1e-14)
    np.testing.assert_allclose(fa.tip_R, fb.tip_R, atol=1e-14)


def test_fingertip_contacts_default_set():
    h = allegro_v4_right()
    cs = fingertip_contacts(h)
    assert cs.labels == ("thumb tip", "index tip", "middle tip")
    pts = contact_points(forward_kinematics(h, np.zeros(16)), cs)
    np.testing.assert_allclose(pts[1], [0, 0.0553, 0.1334], atol=6e-5)


def test_a_reflected_finger_has_syngrasps_geometric_jacobian_negated_and_the_same_k():
    """SynGrasp builds J from z x (c - o) with the frame's own z; for a mirrored base that is
    -dFK/dq. J here is dFK/dq (finite differences above); K = J Kq^-1 J^T does not see the sign."""
    rng = np.random.default_rng(7)
    hand = random_hand(rng, n_fingers=3, max_joints=3, style="dh", reflect=True)
    contacts = fingertip_contacts(hand)
    q = rng.uniform(-1, 1, hand.nq)
    fr = forward_kinematics(hand, q)
    J = hand_jacobian(hand, fr, contacts)
    # the geometric axis: the frame's z without the sign of the base's determinant
    ch = hand.compiled
    z_geom = np.einsum("fjab,fjb->fja", fr.W[:, :ch.n_max], ch.MRa)
    pts = contact_points(fr, contacts)
    for i, f in enumerate(hand.fingers):
        cols = np.cross(z_geom[i, :f.n_joints], pts[i] - fr.o[i, :f.n_joints]).T
        J_syn = cols
        J_here = J[3 * i:3 * i + 3, hand.q_offsets[i]:hand.q_offsets[i + 1]]
        np.testing.assert_allclose(J_syn, -J_here if f.reflected else J_here, atol=1e-12)
    kq_inv = np.diag(1.0 / rng.uniform(0.5, 2.0, hand.nq))
    sign = np.concatenate([np.full(f.n_joints, -1.0 if f.reflected else 1.0) for f in hand.fingers])
    J_syn = J * sign[None, :]                 # per-column sign: the fingers' own columns only
    np.testing.assert_allclose(J_syn @ kq_inv @ J_syn.T, J @ kq_inv @ J.T, atol=1e-12)
    assert any(f.reflected for f in hand.fingers)
