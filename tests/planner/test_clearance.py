"""Signed distances link-object and link-link (cdscms.clearance): against MuJoCo's own
geom distances of the same MJCF, and their derivatives against finite differences."""
import numpy as np
import pytest

from cdscms import transforms as tf
from cdscms.allegro import allegro_v4_right
from cdscms.clearance import NEAR_M, LinkClearance
from cdscms.experiment import load_experiment
from cdscms.kinematics import forward_kinematics
from cdscms.link_geometry import allegro_link_geometry


def _clearance(exp):
    g = allegro_link_geometry()
    fingers = [int(f) for f in exp.contacts.finger]
    return LinkClearance(g, exp.hand, fingers)


@pytest.mark.parametrize("name", ["apple1", "cube", "crackers"])
def test_object_distances_match_mujoco(name, mujoco_hand_scene):
    """The planner's distance of every link within 15 mm of the object equals MuJoCo's: to 1e-6 m
    for the sphere; for the boxes exactly when apart or less than 3 mm inside (segments and
    separating axes), 3-10 mm inside within 1 mm (MuJoCo's box-box depth is itself approximate
    there), deeper than that both deep (there it differs by millimetres: no check meets such
    depths, they are 10x the clearance check's 1 mm)."""
    e = load_experiment(name)
    lc = _clearance(e)
    scene = mujoco_hand_scene(e.obj)
    assert lc.object_names() == scene.names
    rng = np.random.default_rng(5)
    sphere = name.startswith("apple")
    tol = 1e-6 if sphere else 1e-5
    near = 0
    for _ in range(10):
        q = np.clip(e.q0 + rng.uniform(-0.15, 0.15, 16), e.hand.lower_rad, e.hand.upper_rad)
        To = e.obj.pose.copy()
        if not sphere:
            To[:3, :3] = tf.rot_axis(rng.normal(size=3), rng.uniform(0, 0.3))
        To[:3, 3] += rng.uniform(-0.003, 0.003, 3)
        mine = lc.object_distances(forward_kinematics(e.hand, q), e.obj.moved(To)).d
        ref = scene.object_distances(q, To)
        m = (ref > -0.003) & (ref < 0.015)
        near += int(m.sum())
        np.testing.assert_allclose(mine[m], ref[m], atol=tol)
        deep = (ref <= -0.003) & (sphere | (ref > -0.01))
        np.testing.assert_allclose(mine[deep], ref[deep], atol=tol if sphere else 1e-3)
        assert (mine[ref <= -0.01] < -0.003).all()
        # far away the planner reports a lower bound of the distance (bounding spheres)
        far = ref >= 0.015
        assert (mine[far] <= ref[far] + tol).all()
    assert near > 10


@pytest.mark.parametrize("name", ["apple1", "crackers"])
def test_derivatives_match_finite_differences(name):
    e = load_experiment(name)
    lc = _clearance(e)
    rng = np.random.default_rng(2)
    q = e.q0 + rng.uniform(-0.05, 0.05, 16)
    # a tilted object: no face of it parallel to a link's (ties of the nearest sample are kinks)
    T = e.obj.pose.copy()
    T[:3, :3] = tf.rot_axis([1.0, 2.0, 3.0], 0.2)
    obj = e.obj.moved(T)
    fr = forward_kinematics(e.hand, q)
    od, ld = lc.object_distances(fr, obj), lc.link_distances(fr)
    mo, ml = od.d < NEAR_M, ld.d < NEAR_M
    assert mo.any() and ml.any()
    h = 1e-6
    for j in range(16):
        qp, qm = q.copy(), q.copy()
        qp[j] += h
        qm[j] -= h
        fp, fm = forward_kinematics(e.hand, qp), forward_kinematics(e.hand, qm)
        fd_o = (lc.object_distances(fp, obj).d - lc.object_distances(fm, obj).d) / (2 * h)
        fd_l = (lc.link_distances(fp).d - lc.link_distances(fm).d) / (2 * h)
        np.testing.assert_allclose(od.grad_q[mo, j], fd_o[mo], atol=1e-7)
        np.testing.assert_allclose(ld.grad_q[ml, j], fd_l[ml], atol=1e-7)
    # object motion: translation and rotation about its centre
    for v, w in [(np.array([0.01, -0.02, 0.03]), np.zeros(3)), (np.zeros(3), np.array([0.3, -0.2, 0.5]))]:
        def moved(s):
            Ts = obj.pose.copy()
            Ts[:3, 3] += s * v
            if w.any():
                Ts[:3, :3] = tf.rot_axis(w / np.linalg.norm(w), s * np.linalg.norm(w)) @ Ts[:3, :3]
            return obj.moved(Ts)
        fd = (lc.object_distances(fr, moved(h)).d - lc.object_distances(fr, moved(-h)).d) / (2 * h)
        np.testing.assert_allclose((od.obj_lin @ v + od.obj_ang @ w)[mo], fd[mo], atol=1e-7)


def test_fingers_pressed_together_overlap():
    """Thumb curled onto the index: a link-link pair overlaps (d < 0); spread apart: all clear."""
    hand = allegro_v4_right()
    lc = LinkClearance(allegro_link_geometry(), hand, moving_fingers=[0, 3])
    q_open = np.zeros(16)
    q_open[12] = 0.3
    assert lc.link_distances(forward_kinematics(hand, q_open)).d.min() > 0
    q = np.zeros(16)
    q[12:16] = [1.396, 1.163, 1.644, 1.719]            # thumb fully opposed and curled
    q[0:4] = [0.0, 1.2, 1.0, 1.0]
    d = lc.link_distances(forward_kinematics(hand, q)).d
    assert d.min() < 0
