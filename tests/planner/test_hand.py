import numpy as np
import pytest

from cdscms import transforms as tf
from cdscms._validate import GraspInputError
from cdscms.hand import Finger, Hand


def _finger(name="f", n=2, **kw):
    return Finger.from_dh(name, np.tile([0.0, 0.03, 0.0, 0.0], (n, 1)), **kw)


def test_offsets_and_kq():
    h = Hand("h", (_finger("a", 2, gamma=[1, 0.5]), _finger("b", 3, gamma=[1, 1, 1])))
    assert h.nq == 5 and h.q_offsets.tolist() == [0, 2, 5]
    np.testing.assert_allclose(h.kq(2.0), [2, 1, 2, 2, 2])
    assert h.finger_index("b") == 1 and h.finger_index(0) == 0
    assert h.within_limits(np.zeros(5)).all()


@pytest.mark.parametrize("make, msg", [
    (lambda: Hand("h", ()), "at least one finger"),
    (lambda: Hand("h", (_finger("a"), _finger("a"))), "duplicate finger names"),
    (lambda: Hand("h", (_finger("a"),), default_contacts=("b",)), "default contact finger 'b'"),
    (lambda: _finger(lower_rad=[1, 1], upper_rad=[0, 0]), "lower <= upper"),
    (lambda: _finger(gamma=[1, -1]), "gamma entries must be > 0"),
    (lambda: _finger(gamma=[1]), "gamma: expected shape 2"),
    (lambda: Finger.from_dh("f", [[0, 1, 0]]), r"dh: expected shape nx4"),
    (lambda: Finger.from_dh("f", [[0, np.nan, 0, 0]]), "NaN"),
    (lambda: Finger.from_dh("f", np.zeros((1, 4)), base=np.diag([1, 1, 2, 1.0])), "not orthonormal"),
    (lambda: Finger.from_dh("f", np.zeros((1, 4)), tip=np.diag([1, 1, -1, 1.0])), "reflection"),
    (lambda: Finger.from_joints("f", [np.eye(4)], [[0, 0, 0]], np.eye(4)), "zero joint axis"),
    (lambda: _finger(name=""), "non-empty string"),
])
def test_bad_models(make, msg):
    with pytest.raises(GraspInputError, match=msg):
        make()


def test_kq_needs_gamma():
    h = Hand("h", (_finger("a"),))
    with pytest.raises(GraspInputError, match="no stiffness synergy"):
        h.kq(4.0)
    with pytest.raises(GraspInputError, match="alpha: must be > 0"):
        Hand("h", (_finger("a", gamma=[1, 1]),)).kq(0.0)


def test_rpy_roundtrip():
    rng = np.random.default_rng(3)
    for _ in range(20):
        rpy = rng.uniform([-3, -1.5, -3], [3, 1.5, 3])
        np.testing.assert_allclose(tf.matrix_to_rpy(tf.rpy_to_matrix(rpy)), rpy, atol=1e-12)
