import numpy as np
import pytest
from cdscms import transforms as tf
from cdscms._validate import GraspInputError
from cdscms.allegro import allegro_v4_right
from cdscms.contacts import fingertip_contacts
from cdscms.experiment import load_experiment
from cdscms.initial import (TIP_OVERLAP_M, close_fingers, frictionless_unbalance, initial_errors, squeeze_wrench_matrix,
                            synthesise_grasp)
from cdscms.kinematics import contact_points, forward_kinematics
from cdscms.link_geometry import allegro_link_geometry
from cdscms.objects import Cuboid, Sphere
from cdscms.testing import posture_clearances


@pytest.fixture(scope="module")
def setup():
    h = allegro_v4_right()
    return h, fingertip_contacts(h)


def _gaps(h, cs, obj, q):
    c = contact_points(forward_kinematics(h, q), cs)
    return obj.signed_distance(c) - 0.012


def test_synthesise_and_close(setup):
    h, cs = setup
    shape = np.zeros(16)
    shape[0:4] = [0.2, 0.3, 0.3, 0.3]
    shape[4:8] = [-0.2, 0.3, 0.3, 0.3]
    shape[12:16] = [1.3, 0.3, 0.3, 0.3]
    q, centre = synthesise_grasp(h, cs, Sphere([0.08, 0.02, 0.08], 0.039), shape)
    obj = Sphere(centre, 0.039)
    np.testing.assert_allclose(_gaps(h, cs, obj, q), 0, atol=1e-4)
    # open the flexion joints, then close along the path back past the touching posture
    q_pre, q_closed = q.copy(), q.copy()
    flex = [1, 2, 3, 5, 6, 7, 13, 14, 15]
    q_pre[flex] -= 0.25
    q_closed[flex] += 0.25
    qc = close_fingers(h, cs, obj, q_pre, q_closed)
    np.testing.assert_allclose(_gaps(h, cs, obj, qc), 0, atol=2e-5)
    np.testing.assert_array_equal(qc[8:12], q_pre[8:12])


def test_close_errors(setup):
    h, cs = setup
    far = Sphere([0.5, 0.0, 0.0], 0.03)
    with pytest.raises(GraspInputError, match="never touches"):
        close_fingers(h, cs, far, np.zeros(16) + 0.3 * (h.lower_rad > 0), np.clip(np.ones(16), h.lower_rad, h.upper_rad))
    inside = Sphere([0.0, 0.0, 0.13], 0.2)
    with pytest.raises(GraspInputError, match="already penetrates"):
        close_fingers(h, cs, inside, np.clip(np.zeros(16), h.lower_rad, h.upper_rad), np.clip(np.ones(16), h.lower_rad, h.upper_rad))


def test_synthesise_to_the_papers_initial_errors(setup):
    """A touching posture whose initial axis errors are given ones: the paper publishes its
    initial errors, not its postures; one posture can serve two targets (apple1 and apple2)."""
    h, cs = setup
    shape = np.zeros(16)
    shape[0:4] = [0.2, 0.6, 0.5, 0.4]
    shape[4:8] = [-0.2, 0.6, 0.5, 0.4]
    shape[12:16] = [1.3, 0.3, 0.6, 0.4]
    ry, rz = ("rotate", tf.rot_y(np.pi / 4)), ("rotate", tf.rot_z(np.pi / 4))
    q0, _ = synthesise_grasp(h, cs, Sphere([0.09, 0.03, 0.04], 0.039), shape)
    before = initial_errors(h, cs, q0, rz)[:2]
    want = [(ry, 44.81, 44.94), (rz, 38.25, 23.16)]
    q, centre = synthesise_grasp(h, cs, Sphere([0.09, 0.03, 0.04], 0.039), shape, errors=want)
    np.testing.assert_allclose(_gaps(h, cs, Sphere(centre, 0.039), q), 0, atol=1e-4)
    for t, th1, th2 in want:
        e = initial_errors(h, cs, q, t)
        assert abs(e[0] - th1) < 0.5 and abs(e[1] - th2) < 0.5, (e, th1, th2)
    assert max(abs(before[0] - 38.25), abs(before[1] - 23.16)) > 1.0     # the fit moved it there
    assert h.within_limits(q).all()


def _box_and_start():
    """A 60 mm cube in front of the palm and a posture near which the three tips can touch it."""
    shape = np.zeros(16)
    shape[0:4] = [0.1, 0.5, 0.6, 0.7]
    shape[4:8] = [-0.1, 0.5, 0.6, 0.7]
    shape[12:16] = [1.3, 0.2, 0.9, 0.6]
    return shape, Cuboid(tf.make_transform(np.eye(3), [0.08, 0.02, 0.04]), [0.03, 0.03, 0.03])


def test_synthesise_on_named_cuboid_faces(setup):
    """`faces` puts each fingertip on the named face of a cuboid (here the thumb under it,
    index and middle on top); a bad face name is refused."""
    h, cs = setup
    shape, box = _box_and_start()
    q, centre = synthesise_grasp(h, cs, box, shape, faces=["-z", "+z", "+z"])
    moved = box.moved(tf.make_transform(np.eye(3), centre))
    tips = contact_points(forward_kinematics(h, q), cs)
    local = tips - centre
    np.testing.assert_allclose(moved.signed_distance(tips) - 0.012, 0, atol=1e-4)
    assert local[0, 2] < -0.03 and (local[1:, 2] > 0.03).all()
    assert (np.abs(local[:, :2]) <= 0.03 - 0.005 + 1e-4).all()
    with pytest.raises(GraspInputError, match="faces"):
        synthesise_grasp(h, cs, box, shape, faces=["-z", "+z", "top"])
    with pytest.raises(GraspInputError, match="cuboid"):
        synthesise_grasp(h, cs, Sphere([0.08, 0.02, 0.08], 0.039), shape, faces=["-z", "+z", "+z"])


def test_a_touching_posture_that_misses_its_constraints_is_refused_naming_them(setup):
    """The solve may end touching but with a soft constraint unmet (tips off their faces, a
    squeeze that needs friction): that posture is refused, each unmet constraint named, instead of
    returned as if it met them (a file written from it would not be the grasp it says)."""
    h, cs = setup
    shape, box = _box_and_start()
    # the thumb under the box, index and middle on its side +x: the thumb cannot reach the bottom
    # face's inner area while the others touch theirs (the solve weighs both and ends between)
    with pytest.raises(GraspInputError, match=r"does not meet its constraints: the thumb tip [\d.]+ mm outside face -z's inner area \(5 mm in from its edges\)"):
        synthesise_grasp(h, cs, box, shape, faces=["-z", "+x", "+x"])
    # the thumb under the box, index and middle on its sides: nothing opposes the thumb's push
    # (weighed little, so that the solve ends touching)
    with pytest.raises(GraspInputError, match="no squeeze of normal forces alone balances it"):
        synthesise_grasp(h, cs, box, shape, faces=["-z", "+y", "-y"], balance_weight=0.01)
    # a margin not smaller than a face's half-size leaves no inner area: refused before the solve
    for margin_m in (0.03, 0.035, float("nan"), -0.001):
        with pytest.raises(GraspInputError, match=r"face_margin_m: must be in \[0, 30 mm\), the half-size of face -z"):
            synthesise_grasp(h, cs, box, shape, faces=["-z", "+z", "+z"], face_margin_m=margin_m)
    # a tip depth the tip's own bound forbids (or without the links that define it): refused before the solve
    for kw in ({"tip_depth_m": 0.003, "link_geometry": allegro_link_geometry()}, {"tip_depth_m": 0.001}):
        with pytest.raises(GraspInputError, match="tip_depth_m: needs link_geometry and must be in"):
            synthesise_grasp(h, cs, box, shape, faces=["-z", "+z", "+z"], **kw)


def _clearances(h, cs, obj, q):
    """(nearest other link, deepest contacting tip geom, the frictionless squeeze's left-over) at q."""
    clear, tip_depth, _, left = posture_clearances(h, cs, obj, q)
    return clear, tip_depth, left


def test_the_unbalance_is_the_least_wrench_of_forces_of_at_least_one():
    """frictionless_unbalance = A lam (A: squeeze_wrench_matrix) for the best lam >= 1: no forces
    >= 1 leave less, and where forces balance it is zero (the simulated hand's placement minimises
    |A lam| over lam >= 1 itself, as variables of its solve)."""
    rng = np.random.default_rng(4)
    n = np.array([[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0], [-1.0, 0.0, 0.0]])
    c = np.zeros(3)
    off = np.array([[-0.03, 0.0, 0.0], [0.03, 0.012, 0.0], [0.03, -0.01, 0.0]])   # thumb a little off the middle
    for p in (off, off + rng.normal(0.0, 0.003, (3, 3))):
        A = squeeze_wrench_matrix(p, n, c, 0.03)
        assert A.shape == (6, 3)
        np.testing.assert_allclose(A[:3], n.T)
        np.testing.assert_allclose(A[3:], np.cross(p - c, n).T / 0.03)
        left = frictionless_unbalance(p, n, c, 0.03)
        for lam in 1.0 + rng.exponential(3.0, (200, 3)):
            assert np.linalg.norm(left) <= np.linalg.norm(A @ lam) + 1e-9
    # the thumb between the fingers' contacts: forces >= 1 balance (zero left over)
    p = np.array([[-0.03, 0.0, 0.0], [0.03, 0.01, 0.0], [0.03, -0.01, 0.0]])
    assert np.linalg.norm(frictionless_unbalance(p, n, c, 0.03)) < 1e-8


@pytest.mark.slow
def test_a_posture_the_hands_links_can_take(setup):
    """With the hand's collision geometry (the simulated hand's MJCF) the synthesised posture keeps
    every link but the contacting tips clear of the object, the tips' own geoms touch where the tip
    spheres do, and equal-ish normal forces alone balance the object; without it a link may lie in
    the object (this folded start puts the middle finger's links into it)."""
    h, cs = setup
    exp = load_experiment("orange")
    start = exp.q0.copy()
    start[4:8] = [-0.03, 0.96, 1.04, 0.87]                  # the orange file's earlier middle finger
    q, centre = synthesise_grasp(h, cs, exp.obj, start, link_geometry=allegro_link_geometry(), balance_weight=10.0)
    obj = Sphere(centre, exp.obj.radius_m)
    np.testing.assert_allclose(_gaps(h, cs, obj, q), 0, atol=1e-4)
    clear, overlap, left = _clearances(h, cs, obj, q)
    assert clear > 0.0025 and overlap < 0.0026 and left < 1e-3, (clear, overlap, left)


@pytest.mark.parametrize("name", ["apple1", "apple2", "apple3", "cube", "orange", "crackers"])
def test_the_files_postures_are_ones_the_hand_takes(setup, name):
    """Every built-in file's posture is fitted with the hand's links (experiment_fit), to the fit's
    own bounds and tolerances: at the file's object pose every other link 3 mm from the object, no
    contacting tip geom deeper than TIP_OVERLAP_M, no two links into each other, and the grasp
    balanced without friction (allegro-sim's grasp is). apple1/apple2's earlier posture had the
    index's distal link 4.4 mm in the apple."""
    h, cs = setup
    exp = load_experiment(name)
    clear, tip_depth, overlap, left = posture_clearances(h, cs, exp.obj, exp.q0)
    assert (clear > 0.003 - 1e-4 and tip_depth < TIP_OVERLAP_M + 1e-4 and overlap < 1e-4
            and left < 1e-3), (clear, tip_depth, overlap, left)
