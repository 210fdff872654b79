import numpy as np
import pytest

from cdscms._validate import GraspInputError
from cdscms.allegro import allegro_v4_right
from cdscms.contacts import make_contacts


@pytest.fixture(scope="module")
def hand():
    return allegro_v4_right()


def test_by_name_and_index(hand):
    cs = make_contacts(hand, [{"finger": "thumb"}, {"finger": 0}, {"finger": 1, "link": 2, "along": 0.5}])
    assert cs.finger.tolist() == [3, 0, 1]
    assert cs.link.tolist() == [4, 4, 2]
    assert cs.is_tip.tolist() == [True, True, False]
    # the middle of the 54 mm link after joint 2 (URDF: from joint 2 to joint 3 origin)
    np.testing.assert_allclose(cs.local[2], [0, 0, 0.027])


@pytest.mark.parametrize("spec, msg", [
    ([], "non-empty list"),
    ("thumb", "non-empty list"),
    ([{"hand": 1}], r"contacts\[0\]: expected an object with a 'finger' key"),
    ([{"finger": "pinky"}], r"contacts\[0\].finger: unknown name 'pinky'"),
    ([{"finger": 7}], r"contacts\[0\].finger: index 7 out of range"),
    ([{"finger": True}], "name or 0-based index"),
    ([{"finger": 0, "link": 2}], "give both 'link' and 'along'"),
    ([{"finger": 0, "link": 5, "along": 0.5}], r"contacts\[0\].link: expected an integer 1..4"),
    ([{"finger": 0, "link": 1.5, "along": 0.5}], "link: expected an integer"),
    ([{"finger": 0, "link": 1, "along": 1.5}], r"along: expected a number in \[0, 1\]"),
    ([{"finger": 0, "link": 1, "along": 0.5, "x": 1}], "unknown keys"),
])
def test_bad_specs(hand, spec, msg):
    with pytest.raises(GraspInputError, match=msg):
        make_contacts(hand, spec)
