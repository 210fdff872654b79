"""The link collision geometry read from the in-tree MJCF: the same geoms, at the same places,
as MuJoCo compiles from the same file."""
import mujoco
import numpy as np
import pytest

from cdscms._validate import GraspInputError
from cdscms.allegro import allegro_v4_right
from cdscms.clearance import LinkClearance
from cdscms.kinematics import forward_kinematics
from cdscms.link_geometry import BOX, CAPSULE, allegro_link_geometry, allegro_mjcf_path, load_link_geometry

MJ_TYPES = {BOX: mujoco.mjtGeom.mjGEOM_BOX, CAPSULE: mujoco.mjtGeom.mjGEOM_CAPSULE}


@pytest.fixture(scope="module")
def mj():
    m = mujoco.MjModel.from_xml_path(str(allegro_mjcf_path()))
    return m, mujoco.MjData(m)


def _mj_collision_geoms(m):
    return [g for g in range(m.ngeom) if m.geom_contype[g] or m.geom_conaffinity[g]]


def test_same_geoms_as_mujoco(mj):
    m, _ = mj
    geom = allegro_link_geometry()
    ids = _mj_collision_geoms(m)
    assert geom.n == len(ids) == 21
    for g, i in enumerate(ids):
        assert geom.body[g] == m.body(m.geom_bodyid[i]).name
        assert int(MJ_TYPES[int(geom.kind[g])]) == int(m.geom_type[i])
        n = {BOX: 3, CAPSULE: 2}[int(geom.kind[g])]
        np.testing.assert_allclose(geom.size[g, :n], m.geom_size[i, :n])
    # the fingertips are the capsules on each finger's last body
    assert [geom.body[g] for g in np.nonzero(geom.leaf)[0]] == ["ff_tip", "mf_tip", "rf_tip", "th_tip"]
    assert (geom.kind[geom.leaf] == CAPSULE).all()


def test_geoms_move_with_the_planner_kinematics(mj):
    """At random joint angles every geom sits where MuJoCo puts it (palm frame = palm body)."""
    m, d = mj
    hand = allegro_v4_right()
    geom = allegro_link_geometry()
    lc = LinkClearance(geom, hand, moving_fingers=range(4))
    ids = _mj_collision_geoms(m)
    palm = m.body("palm").id
    rng = np.random.default_rng(3)
    for _ in range(5):
        q = rng.uniform(hand.lower_rad, hand.upper_rad)
        d.qpos[:16] = q
        mujoco.mj_kinematics(m, d)
        Rp, pp = d.xmat[palm].reshape(3, 3), d.xpos[palm]
        R, p = lc.geom_poses(forward_kinematics(hand, q))
        for g, i in enumerate(ids):
            np.testing.assert_allclose(p[g], Rp.T @ (d.geom_xpos[i] - pp), atol=5e-6)
            np.testing.assert_allclose(R[g], Rp.T @ d.geom_xmat[i].reshape(3, 3), atol=5e-5)


def test_pairs_skip_parent_child_and_excluded():
    geom = allegro_link_geometry()
    b = geom.body
    idx = {name: b.index(name) for name in b}
    assert geom.skipped(idx["ff_proximal"], idx["ff_medial"])       # parent-child
    assert geom.skipped(idx["palm"], idx["th_proximal"])            # <exclude> in the file
    assert not geom.skipped(idx["th_distal"], idx["ff_medial"])


@pytest.mark.parametrize("edit, msg", [
    (lambda s: s.replace('type="capsule" size="0.012 0.01"', 'type="cylinder" size="0.012 0.01"', 1),
     "collision type 'cylinder' is not supported"),
    (lambda s: s.replace('<geom class="palm_collision"/>', '<geom class="no_such_class"/>'), "unknown class 'no_such_class'"),
    (lambda s: s.replace('<geom class="palm_collision"/>', '<geom class="palm_collision" euler="0 0 1"/>'),
     "'euler' is not supported"),
    (lambda s: s.replace('<joint name="ffj3" class="distal"/>', ''), "has 3 joints, the hand's index 4"),
])
def test_bad_files_are_named(tmp_path, edit, msg):
    src = allegro_mjcf_path().read_text()
    p = tmp_path / "hand.xml"
    p.write_text(edit(src))
    with pytest.raises(GraspInputError, match=msg):
        load_link_geometry(p, allegro_v4_right())


def test_missing_file(tmp_path):
    with pytest.raises(GraspInputError, match="cannot read"):
        load_link_geometry(tmp_path / "none.xml", allegro_v4_right())
