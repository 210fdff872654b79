"""G, Kc, K, axes, eq. (3) errors and the analytic derivatives of K."""
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from cdscms import transforms as tf
from cdscms._validate import GraspInputError
from cdscms.contacts import make_contacts
from cdscms.grasp import (StiffnessTarget, compliance_matrix, contact_stiffness, dK_dkq, dK_dq,
                          grasp_matrix, grasp_stiffness, rotated_target, stiffness_axes, stiffness_error)
from cdscms.kinematics import contact_points, forward_kinematics, hand_jacobian, hand_jacobian_derivative
from cdscms.testing import random_hand, random_spd


def test_grasp_matrix_is_the_wrench_map():
    rng = np.random.default_rng(0)
    c, o = rng.normal(size=(4, 3)), rng.normal(size=3)
    lam = rng.normal(size=(4, 3))
    w = grasp_matrix(c, o) @ lam.ravel()
    np.testing.assert_allclose(w[:3], lam.sum(0))
    np.testing.assert_allclose(w[3:], np.cross(c - o, lam).sum(0))


def test_kc_formula_all_cs_forms():
    rng = np.random.default_rng(1)
    J = rng.normal(size=(6, 5)) * 0.05
    kq = rng.uniform(1, 5, 5)
    for Cs in (1e-4, [1e-4, 3e-4], random_spd(rng, 6) * 1e-5):
        C = compliance_matrix(Cs, 2)
        Kc = contact_stiffness(J, kq, Cs)
        np.testing.assert_allclose(Kc @ (C + J @ np.diag(1 / kq) @ J.T), np.eye(6), atol=1e-9)


def test_k_is_spd_for_a_force_closure_grasp():
    rng = np.random.default_rng(2)
    c = rng.normal(size=(3, 3)) * 0.04
    G = grasp_matrix(c, np.zeros(3))
    K = grasp_stiffness(G, random_spd(rng, 9) * 1e3)
    assert np.allclose(K, K.T) and np.linalg.eigvalsh(K).min() > 0


def test_axes_descending_and_eigen():
    rng = np.random.default_rng(3)
    Kt = random_spd(rng, 3, 10)
    ax = stiffness_axes(Kt)
    assert np.all(np.diff(ax.values) < 0)
    np.testing.assert_allclose(Kt @ ax.axes, ax.axes * ax.values, atol=1e-12)


def test_errors_known_rotation():
    Kt = np.diag([3000.0, 2000.0, 1000.0])
    e = stiffness_error(Kt, Kt)
    assert e.theta1_deg == 0 and e.theta2_deg == 0 and e.beta == 0 and e.Ke == 0
    Kd = rotated_target(Kt, tf.rot_z(np.radians(30)))
    e = stiffness_error(Kt, Kd)
    assert e.theta1_deg == pytest.approx(30) and e.theta2_deg == pytest.approx(30)
    assert e.beta == pytest.approx(0, abs=1e-12)
    assert e.Ke == pytest.approx(45)
    # the axis sign is arbitrary: a 150 degree rotation is a 30 degree axis error
    e = stiffness_error(Kt, rotated_target(Kt, tf.rot_z(np.radians(150))))
    assert e.theta1_deg == pytest.approx(30)
    e = stiffness_error(Kt, np.diag([2000.0, 100.0, 200.0]))
    assert e.theta1_deg == pytest.approx(0, abs=1e-6) and e.theta2_deg == pytest.approx(90)
    assert e.beta == pytest.approx(abs(2000 / 200 - 3000 / 2000))
    assert e.Ke == pytest.approx(45 + 0.01 * e.beta)


@settings(max_examples=200, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_closed_form_target_error_equals_eigh(seed):
    rng = np.random.default_rng(seed)
    Kt, Kd = random_spd(rng, 3, 1e3) * 100, random_spd(rng, 3, 1e3) * 100
    a, b = StiffnessTarget(Kd).error(Kt), stiffness_error(Kt, Kd)
    assert a.theta1_deg == pytest.approx(b.theta1_deg, abs=1e-5)
    assert a.theta2_deg == pytest.approx(b.theta2_deg, abs=1e-5)
    assert a.beta == pytest.approx(b.beta, rel=1e-8, abs=1e-9)


def test_target_degenerate_falls_back():
    Kt = np.diag([2.0, 2.0, 1.0])
    e = StiffnessTarget(np.diag([3.0, 2.0, 1.0])).error(Kt)
    assert np.isfinite(e.Ke)
    with pytest.raises(GraspInputError, match="main axis undefined"):
        StiffnessTarget(np.diag([2.0, 2.0, 1.0]))


def _grasp(seed):
    rng = np.random.default_rng(seed)
    hand = random_hand(rng, n_fingers=int(rng.integers(2, 5)), max_joints=4)
    contacts = make_contacts(hand, [{"finger": i} for i in range(len(hand.fingers))])
    q = rng.uniform(-1.5, 1.5, hand.nq)
    kq = rng.uniform(1, 5, hand.nq)
    return rng, hand, contacts, q, kq


def _K(hand, contacts, q, kq, o, Cs=1e-4):
    fr = forward_kinematics(hand, q)
    c = contact_points(fr, contacts)
    G, J = grasp_matrix(c, o), hand_jacobian(hand, fr, contacts, c)
    Kc = contact_stiffness(J, kq, Cs)
    return G, J, Kc, grasp_stiffness(G, Kc), fr


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_dK_dkq_matches_finite_differences(seed):
    rng, hand, contacts, q, kq = _grasp(seed)
    o = rng.normal(size=3) * 0.02
    G, J, Kc, K, _ = _K(hand, contacts, q, kq, o)
    D = dK_dkq(G, Kc, J, kq)
    for j in range(hand.nq):
        h = 1e-6 * kq[j]
        dk = np.zeros(hand.nq)
        dk[j] = h
        fd = (_K(hand, contacts, q, kq + dk, o)[3] - _K(hand, contacts, q, kq - dk, o)[3]) / (2 * h)
        np.testing.assert_allclose(D[j], fd, rtol=1e-5, atol=1e-6 * np.abs(K).max())


@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_dK_dq_matches_finite_differences(seed):
    rng, hand, contacts, q, kq = _grasp(seed)
    o = rng.normal(size=3) * 0.02
    G, J, Kc, K, fr = _K(hand, contacts, q, kq, o)
    D = dK_dq(G, Kc, J, hand_jacobian_derivative(hand, fr, contacts), kq)
    for s in range(hand.nq):
        dq = np.zeros(hand.nq)
        dq[s] = 1e-6
        fd = (_K(hand, contacts, q + dq, kq, o)[3] - _K(hand, contacts, q - dq, kq, o)[3]) / 2e-6
        np.testing.assert_allclose(D[s], fd, rtol=1e-4, atol=1e-5 * np.abs(K).max())


@pytest.mark.parametrize("call, msg", [
    (lambda: grasp_matrix(np.zeros((0, 3)), np.zeros(3)), "at least one contact"),
    (lambda: grasp_matrix(np.zeros((2, 2)), np.zeros(3)), r"points: expected shape nx3"),
    (lambda: contact_stiffness(np.zeros((4, 2)), [1, 1], 1e-4), "3 \\* contacts"),
    (lambda: contact_stiffness(np.zeros((3, 2)), [1, 0], 1e-4), "kq: joint stiffnesses must be > 0"),
    (lambda: contact_stiffness(np.zeros((3, 2)), [1, 1], np.ones((3, 3)) - 2 * np.eye(3)), "Cs: not positive definite"),
    (lambda: contact_stiffness(np.zeros((3, 2)), [1, 1], [1e-4, 1e-4]), "Cs: expected shape 1"),
    (lambda: stiffness_axes(np.array([[1, 2, 0], [0, 1, 0], [0, 0, 1.0]])), "Kt: not symmetric"),
    (lambda: rotated_target(np.eye(3), np.ones((3, 3))), "R: not a rotation"),
    (lambda: stiffness_error(np.eye(3), np.diag([1.0, 0, 0])), "must be > 0"),
])
def test_bad_inputs(call, msg):
    with pytest.raises(GraspInputError, match=msg):
        call()
