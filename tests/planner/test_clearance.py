"""Signed distances link-object and link-link (cdscms.clearance): against MuJoCo's own
geom distances of the same MJCF, and their derivatives against finite differences."""
import itertools

import numpy as np
import pytest

from cdscms import transforms as tf
from cdscms.allegro import allegro_v4_right
from cdscms.clearance import NEAR_M, LinkClearance
from cdscms.experiment import load_experiment
from cdscms.kinematics import forward_kinematics
from cdscms.link_geometry import BOX, CAPSULE, SPHERE, allegro_link_geometry
from cdscms.objects import Sphere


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


def _sdf_scalar(kind, size, x):
    """Signed distance of one body at one local point (the textbook formulas)."""
    if kind == BOX:
        q = np.abs(x) - size
        return float(np.linalg.norm(np.maximum(q, 0.0)) + min(q.max(), 0.0))
    hl = size[1] if kind == CAPSULE else 0.0
    return float(np.linalg.norm(x - np.array([0.0, 0.0, np.clip(x[2], -hl, hl)])) - size[0])


def _segments_scalar(kind, size):
    """A body's core: a box's 12 edges (radius 0), a capsule's axis, a sphere's centre."""
    if kind == BOX:
        corners = [np.array(c) * size for c in itertools.product((-1, 1), repeat=3)]
        segs = [(c, d) for c, d in itertools.combinations(corners, 2) if np.sum(c != d) == 1]
        return segs, 0.0
    hl = size[1] if kind == CAPSULE else 0.0
    return [(np.array([0.0, 0.0, -hl]), np.array([0.0, 0.0, hl]))], size[0]


def _min_along(f, n=80):
    """Minimum of a convex function on [0, 1] by golden-section search."""
    lo, hi = 0.0, 1.0
    g = (np.sqrt(5.0) - 1.0) / 2.0
    for _ in range(n):
        a, b = hi - g * (hi - lo), lo + g * (hi - lo)
        if f(a) <= f(b):
            hi = b
        else:
            lo = a
    return min(f(lo), f(hi), f(0.0), f(1.0))


def _pair_scalar(bodies, i, j):
    """The pair's distance one point at a time: the smaller over both directions of the least
    distance function of one body along the other's core segments, less that core's radius."""
    best = np.inf
    for s, t in ((i, j), (j, i)):
        ks, ss, Rs, ps = bodies[s]
        kt, st, Rt, pt = bodies[t]
        segs, r = _segments_scalar(ks, ss)
        for e0, e1 in segs:
            w0, w1 = Rs @ e0 + ps, Rs @ e1 + ps
            best = min(best, _min_along(lambda u: _sdf_scalar(kt, st, Rt.T @ (w0 + u * (w1 - w0) - pt))) - r)
    return best


@pytest.mark.parametrize("name", ["apple1", "cube", "crackers"])
def test_batched_distances_equal_the_scalar_reference(name):
    """Every pair computed in the one batch (pruned segments, packed candidates) has the distance
    a point-by-point minimisation gives, within 1e-9 m, at random joint angles and object poses
    (apart, or a capsule or sphere inside; two overlapping boxes take the separating-axis depth,
    compared with MuJoCo above)."""
    e = load_experiment(name)
    g = allegro_link_geometry()
    fingers = [int(f) for f in e.contacts.finger]
    lc = LinkClearance(g, e.hand, fingers)
    rng = np.random.default_rng(11)
    compared = 0
    for _ in range(6):
        q = np.clip(e.q0 + rng.uniform(-0.25, 0.25, 16), e.hand.lower_rad, e.hand.upper_rad)
        To = e.obj.pose.copy()
        To[:3, :3] = tf.rot_axis(rng.normal(size=3), rng.uniform(0, 0.5))
        To[:3, 3] += rng.uniform(-0.005, 0.005, 3)
        obj = e.obj.moved(To)
        fr = forward_kinematics(e.hand, q)
        dist = lc.distances(fr, obj)
        R, p = lc.geom_poses(fr)
        bodies = [(g.kind[k], g.size[k], R[k], p[k]) for k in range(g.n)]
        if isinstance(obj, Sphere):
            bodies.append((SPHERE, np.array([obj.radius_m, 0.0, 0.0]), np.eye(3), obj.center))
        else:
            bodies.append((BOX, obj.half_extents_m, obj.pose[:3, :3], obj.pose[:3, 3]))
        pairs = [(k, g.n) for k in lc.object_geoms] + [tuple(ab) for ab in lc.pairs]
        for row, (i, j) in enumerate(pairs):
            if dist.d[row] >= NEAR_M:
                continue
            ref = _pair_scalar(bodies, i, j)
            if ref < 0 and bodies[i][0] == BOX and bodies[j][0] == BOX:
                continue
            assert abs(dist.d[row] - ref) < 1e-9, (row, dist.d[row], ref)
            compared += 1
    assert compared > 20


@pytest.mark.parametrize("name", ["apple1", "crackers"])
def test_deferred_derivatives_are_the_same_numbers(name):
    """distances(..., derivatives=False) gives the same distances at once and, after complete(),
    the same derivatives as computing them with the values (the SQP's line search asks for values
    alone and completes only the accepted points)."""
    e = load_experiment(name)
    lc = _clearance(e)
    rng = np.random.default_rng(11)
    for _ in range(5):
        q = np.clip(e.q0 + rng.uniform(-0.1, 0.1, 16), e.hand.lower_rad, e.hand.upper_rad)
        fr = forward_kinematics(e.hand, q)
        full = lc.distances(fr, e.obj)
        lazy = lc.distances(fr, e.obj, derivatives=False)
        np.testing.assert_array_equal(lazy.d, full.d)
        near = full.d < lc.near_m
        assert np.abs(full.grad_q[near]).max() > 0
        assert not lazy.grad_q.any()                   # deferred: nothing computed yet
        lazy.complete()
        for k in ("grad_q", "obj_lin", "obj_ang"):
            np.testing.assert_array_equal(getattr(lazy, k), getattr(full, k))
