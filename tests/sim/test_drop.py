"""DropMonitor: hand-relative slip, latched flag, validation."""
import numpy as np
import pytest
from allegro_tools.sim.drop import DropMonitor, grasp_offset_m, grasp_points_m
from allegro_tools.sim.grasp import GRASP_FINGERS, placement
from allegro_tools.sim.physics import FINGER_PREFIXES, HandPhysics, PhysicsConfig
from allegro_tools.sim.scene import CATALOGUE

TIPS = np.array([[0.05, 0.0, 0.1], [0.09, 0.03, 0.1], [0.09, -0.03, 0.1]])
OBJ = np.array([0.08, 0.0, 0.1])


def test_offset_is_from_the_tip_centroid():
    np.testing.assert_allclose(grasp_offset_m(OBJ, TIPS), OBJ - TIPS.mean(axis=0))


def test_carrying_the_object_is_not_a_drop():
    m = DropMonitor(0.03)
    m.reset(OBJ, TIPS)
    move = np.array([0.0, 0.05, -0.04])            # hand and object move 64 mm together
    assert m.update(OBJ + move, TIPS + move) == pytest.approx(0.0, abs=1e-12)
    assert not m.dropped


def test_falling_out_of_the_fingers_latches():
    m = DropMonitor(0.03)
    m.reset(OBJ, TIPS)
    assert m.update(OBJ + [0, 0, -0.02], TIPS) == pytest.approx(0.02)
    assert not m.dropped
    m.update(OBJ + [0, 0, -0.031], TIPS)
    assert m.dropped
    m.update(OBJ, TIPS)                             # back in place: still latched
    assert m.dropped and m.slip_m == 0.0 and m.max_slip_m == pytest.approx(0.031)
    m.reset(OBJ, TIPS)
    assert not m.dropped and m.max_slip_m == 0.0


def test_the_slip_vector_says_how_far_the_object_moved_which_the_slip_does_not():
    """An object that turns about where it was gripped at a constant distance keeps its slip, while
    its slip vector - and so the motion between two readings - changes."""
    m = DropMonitor(0.03)
    m.reset(OBJ, TIPS)
    np.testing.assert_array_equal(m.slip_vector_m, np.zeros(3))
    m.update(OBJ + [0.01, 0.0, 0.0], TIPS)
    before = m.slip_vector_m
    m.update(OBJ + [0.0, 0.01, 0.0], TIPS)
    np.testing.assert_allclose(m.slip_vector_m, [0.0, 0.01, 0.0], atol=1e-15)
    assert m.slip_m == pytest.approx(0.01) and np.linalg.norm(m.slip_vector_m - before) == pytest.approx(0.01 * 2 ** 0.5)
    m.reset(OBJ, TIPS)
    np.testing.assert_array_equal(m.slip_vector_m, np.zeros(3))


@pytest.mark.parametrize("thr", [0.0, -1.0, float("nan"), float("inf"), "3"])
def test_bad_threshold(thr):
    with pytest.raises(ValueError, match="drop threshold"):
        DropMonitor(thr)


@pytest.mark.parametrize("tips", [np.zeros((0, 3)), np.zeros(3), np.zeros((2, 2))])
def test_bad_tips(tips):
    with pytest.raises(ValueError, match="tip_positions_m"):
        grasp_offset_m(OBJ, tips)


def test_grasp_points_are_the_object_and_the_three_grasping_tips():
    phys = HandPhysics(PhysicsConfig(), CATALOGUE["apple"])
    g = placement(phys)
    phys.reset(g.q_rad, g.object_pos_m, g.object_quat_wxyz)
    obj, tips = grasp_points_m(phys)
    np.testing.assert_allclose(obj, g.object_pos_m)
    np.testing.assert_array_equal(tips, phys.tip_positions_m()[[FINGER_PREFIXES.index(f) for f in GRASP_FINGERS]])
