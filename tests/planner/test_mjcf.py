"""MJCF loader: the Menagerie Allegro file must give the same hand as the built-in table."""

import numpy as np
import pytest

from cdscms._validate import GraspInputError
from cdscms.allegro import allegro_v4_right
from cdscms.kinematics import forward_kinematics
from cdscms.mjcf import load_mjcf
from allegro_tools.sim.physics import default_model_path

# the in-tree copy of the Menagerie model that allegro-sim simulates (its LICENSE beside it)
MODEL = default_model_path()


@pytest.fixture(scope="module")
def mj_hand():
    return load_mjcf(MODEL)


def test_same_as_builtin(mj_hand):
    ref = allegro_v4_right()
    assert mj_hand.finger_names == ref.finger_names
    np.testing.assert_allclose(mj_hand.lower_rad, ref.lower_rad)
    np.testing.assert_allclose(mj_hand.upper_rad, ref.upper_rad)
    np.testing.assert_allclose(mj_hand.gamma, ref.gamma)
    assert [f.tip_radius_m for f in mj_hand.fingers] == [0.012] * 4
    rng = np.random.default_rng(1)
    for _ in range(5):
        q = rng.uniform(ref.lower_rad, ref.upper_rad)
        a, b = forward_kinematics(ref, q), forward_kinematics(mj_hand, q)
        # the MJCF quaternions carry 6 digits: agreement to ~1 um
        np.testing.assert_allclose(a.tip_p, b.tip_p, atol=2e-6)
        np.testing.assert_allclose(a.tip_R, b.tip_R, atol=2e-5)


def test_zero_pose_index_tip(mj_hand):
    fk = forward_kinematics(mj_hand, np.zeros(16))
    np.testing.assert_allclose(fk.tip_p[0], [0, 0.0553, 0.1334], atol=6e-5)


def test_missing_file(tmp_path):
    with pytest.raises(GraspInputError, match="not found"):
        load_mjcf(tmp_path / "nope.xml")


def test_bad_xml(tmp_path):
    p = tmp_path / "bad.xml"
    p.write_text("<mujoco><worldbody><body name='palm'></worldbody></mujoco>")
    with pytest.raises(GraspInputError, match="MuJoCo cannot load"):
        load_mjcf(p)


def test_no_palm(tmp_path):
    p = tmp_path / "h.xml"
    p.write_text("<mujoco><worldbody><body name='base'><joint/><geom size='0.01'/></body></worldbody></mujoco>")
    with pytest.raises(GraspInputError, match="no body named 'palm'"):
        load_mjcf(p)


def test_generic_two_finger_hand(tmp_path):
    p = tmp_path / "h.xml"
    p.write_text("""<mujoco><worldbody><body name="palm">
      <body name="a" pos="0 0.02 0"><joint name="a0" axis="1 0 0" range="-1 1"/><geom size="0.01"/>
        <body pos="0 0 0.05"><joint name="a1" axis="1 0 0"/><geom size="0.01"/>
          <body name="a_tip" pos="0 0 0.03"><geom type="sphere" size="0.008"/></body></body></body>
      <body name="b" pos="0 -0.02 0"><joint name="b0" axis="1 0 0"/><geom size="0.01"/>
        <body name="b_tip" pos="0 0 0.04"><geom type="sphere" size="0.009"/></body></body>
    </body></worldbody></mujoco>""")
    h = load_mjcf(p)
    assert h.finger_names == ["a", "b"] and h.nq == 3 and h.gamma is None
    fk = forward_kinematics(h, np.zeros(3))
    np.testing.assert_allclose(fk.tip_p, [[0, 0.02, 0.08], [0, -0.02, 0.04]], atol=1e-12)
    assert h.fingers[1].tip_radius_m == pytest.approx(0.009)
    fk = forward_kinematics(h, np.array([np.pi / 2, 0, 0]))
    np.testing.assert_allclose(fk.tip_p[0], [0, 0.02 - 0.08, 0], atol=1e-12)
