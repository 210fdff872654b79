"""Object estimate from measured fingertips (planner/cdscms/measured_grasp.py)."""
import numpy as np
import pytest
from cdscms import transforms as tf
from cdscms._validate import GraspInputError
from cdscms.measured_grasp import _unbalance, cuboid_pose_from_tips, sphere_center_from_tips, sphere_fit_residual_m
from cdscms.objects import Cuboid


def tips_on_sphere(rng, center, dist, n):
    v = rng.normal(size=(n, 3))
    return center + dist * v / np.linalg.norm(v, axis=1)[:, None]


@pytest.mark.parametrize("n", [3, 4, 5])
def test_recovers_the_centre_on_the_hint_side(n):
    rng = np.random.default_rng(n)
    for _ in range(50):
        c = rng.uniform(-0.1, 0.1, 3)
        p = tips_on_sphere(rng, c, 0.051, n)
        # a hint nearer the true centre than its mirror image across the plane of the tips
        nrm = np.cross(p[1] - p[0], p[2] - p[0])
        nrm /= np.linalg.norm(nrm)
        hint = c + 0.4 * (c - p[0]) @ nrm * nrm
        est = sphere_center_from_tips(p, 0.051, hint)
        np.testing.assert_allclose(est, c, atol=1e-9)
        np.testing.assert_allclose(sphere_fit_residual_m(p, 0.051, est), 0, atol=1e-9)


def test_the_mirror_solution_is_chosen_by_the_hint():
    p = np.array([[0.0, 0.03, 0.0], [0.0, -0.03, 0.0], [0.0, 0.0, 0.03]])
    front = sphere_center_from_tips(p, 0.05, [0.1, 0, 0])
    back = sphere_center_from_tips(p, 0.05, [-0.1, 0, 0])
    assert front[0] > 0 > back[0]
    np.testing.assert_allclose(front[1:], back[1:], atol=1e-12)
    np.testing.assert_allclose(sphere_fit_residual_m(p, 0.05, front), 0, atol=1e-12)


def test_tips_too_far_apart_put_the_centre_on_their_plane():
    p = np.array([[0.0, 0.1, 0.0], [0.0, -0.1, 0.0], [0.0, 0.0, 0.1]])
    est = sphere_center_from_tips(p, 0.05, [0.1, 0, 0])
    assert est[0] == pytest.approx(0.0, abs=1e-12)


def test_bad_input():
    with pytest.raises(GraspInputError, match="at least 3"):
        sphere_center_from_tips(np.zeros((2, 3)), 0.05, np.zeros(3))
    with pytest.raises(GraspInputError, match="collinear"):
        sphere_center_from_tips([[0, 0, 0], [1, 0, 0], [2, 0, 0]], 0.05, np.zeros(3))
    with pytest.raises(GraspInputError, match="distance_m"):
        sphere_center_from_tips(np.eye(3), 0.0, np.zeros(3))


def test_cuboid_pose_from_tips_touches_every_tip_near_the_nominal_pose():
    nominal = Cuboid(tf.make_transform(np.eye(3), [0.08, 0.0, 0.10]), [0.03, 0.03, 0.03], 0.08)
    true = nominal.moved(tf.make_transform(tf.rot_z(0.05), [0.083, -0.002, 0.101]))
    r_tip = 0.012
    # tip centres one radius outside three faces of the true box
    local = np.array([[0.03 + r_tip, 0.005, 0.0], [-0.03 - r_tip, -0.004, 0.006], [0.002, 0.03 + r_tip, -0.003]])
    tips = local @ true.pose[:3, :3].T + true.pose[:3, 3]
    pose, worst = cuboid_pose_from_tips(tips, r_tip, nominal)
    assert worst < 1e-6
    np.testing.assert_allclose(nominal.moved(pose).signed_distance(tips), r_tip, atol=1e-6)
    assert np.linalg.norm(pose[:3, 3] - true.pose[:3, 3]) < 5e-3     # near the truth it came from
    # tips already touching the nominal box: the nominal pose is kept
    tips0 = local @ nominal.pose[:3, :3].T + nominal.pose[:3, 3]
    pose0, worst0 = cuboid_pose_from_tips(tips0, r_tip, nominal)
    assert worst0 < 1e-9
    np.testing.assert_allclose(pose0, nominal.pose, atol=1e-9)


def test_cuboid_pose_from_tips_prefers_a_balanced_explanation():
    """A box turned far from its nominal orientation (allegro-sim solves the box's orientation
    freely): the pose nearest the nominal one can put a finger on a side face, where no squeeze
    balances; the estimate is then the balanced explanation - thumb opposite index and middle."""

    nominal = Cuboid(tf.make_transform(np.eye(3), [0.07, 0.02, 0.05]), [0.03, 0.03, 0.03], 0.08)
    true = nominal.moved(tf.make_transform(tf.rot_axis([-0.368, 0.248, 0.896], np.radians(38.1)), [0.073, 0.018, 0.047]))
    r_tip, h = 0.012, 0.03
    local = np.array([[-h - r_tip, 0.004, -0.002], [h + r_tip, 0.012, 0.008], [h + r_tip, -0.011, -0.006]])
    tips = local @ true.pose[:3, :3].T + true.pose[:3, 3]
    pose, worst = cuboid_pose_from_tips(tips, r_tip, nominal)
    assert worst < 1e-5
    est = nominal.moved(pose)
    n = est.inward_normals(tips)
    assert _unbalance(est, tips) < 1e-9
    np.testing.assert_allclose(n[1], n[2], atol=1e-9)
    np.testing.assert_allclose(n[0], -n[1], atol=1e-9)
    # (the least-squares pose nearest the nominal one, the first candidate, is unbalanced here:
    # one finger on a side face; checked when this case was chosen)
    # near the truth's own grip line (three tips do not fix a box's pose: within 10 deg)
    nt = true.inward_normals(tips)
    assert abs(n[0] @ nt[0]) > np.cos(np.radians(10))


def test_cuboid_pose_from_tips_on_named_faces_finds_the_grip_axis():
    """The crackers pack turned 75 deg about y, as allegro-sim holds it, the tips on its -x / +x
    faces: told the faces ([initial] faces), the estimate presses them - its x axis is the real
    pack's - where three tips alone admit poses turned by tens of degrees (measured in a perturbed
    run: 58 deg off, the squeeze then along the wrong axis and the pack lost)."""
    nominal = Cuboid(tf.make_transform(np.eye(3), [0.073, 0.017, 0.028]), [0.015, 0.06, 0.03], 0.1)
    true = nominal.moved(tf.make_transform(tf.rot_axis([0.1, -1.0, 0.15], np.radians(75)), [0.1, 0.035, 0.025]))
    r_tip = 0.012
    local = np.array([[-0.015 - r_tip, 0.004, -0.002], [0.015 + r_tip, 0.022, 0.008], [0.015 + r_tip, -0.019, 0.004]])
    tips = local @ true.pose[:3, :3].T + true.pose[:3, 3]
    pose, worst = cuboid_pose_from_tips(tips, r_tip, nominal, faces=["-x", "+x", "+x"])
    assert worst < 1e-5
    assert abs(pose[:3, 0] @ true.pose[:3, 0]) > np.cos(np.radians(1.0))
    L = (tips - pose[:3, 3]) @ pose[:3, :3]
    np.testing.assert_allclose(np.abs(L[:, 0]), 0.015 + r_tip, atol=1e-5)
    with pytest.raises(GraspInputError, match="faces"):
        cuboid_pose_from_tips(tips, r_tip, nominal, faces=["-x", "+x"])
