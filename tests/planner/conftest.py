"""MuJoCo's own view of the in-tree hand model (tests are the top layer and may use it): the
collision geoms of the simulated hand's MJCF and an object geom, with MuJoCo's signed distances."""
import mujoco
import numpy as np
import pytest

from cdscms.link_geometry import allegro_mjcf_path
from cdscms.objects import Cuboid, Sphere


class MujocoHandScene:
    """The hand MJCF plus one static object geom (sphere or box) placed in the palm frame."""

    def __init__(self, obj):
        spec = mujoco.MjSpec.from_file(str(allegro_mjcf_path()))
        g = spec.worldbody.add_geom()
        g.name = "test_object"
        if isinstance(obj, Sphere):
            g.type, g.size = mujoco.mjtGeom.mjGEOM_SPHERE, [obj.radius_m, 0, 0]
        elif isinstance(obj, Cuboid):
            g.type, g.size = mujoco.mjtGeom.mjGEOM_BOX, list(obj.half_extents_m)
        else:
            raise TypeError(obj)
        self.m = spec.compile()
        self.d = mujoco.MjData(self.m)
        self.obj_id = self.m.geom("test_object").id
        self.link_ids = [i for i in range(self.m.ngeom)
                         if (self.m.geom_contype[i] or self.m.geom_conaffinity[i]) and i != self.obj_id]
        self.names = [self.m.body(self.m.geom_bodyid[i]).name for i in self.link_ids]
        self.palm = self.m.body("palm").id

    def object_distances(self, q, object_pose):
        """MuJoCo's signed distance (m, < 0 = inside) of every link collision geom to the object
        at joint angles q and the object at object_pose (palm frame)."""
        m, d = self.m, self.d
        d.qpos[:16] = q
        mujoco.mj_kinematics(m, d)
        Rp, pp = d.xmat[self.palm].reshape(3, 3), d.xpos[self.palm]
        d.geom_xpos[self.obj_id] = pp + Rp @ object_pose[:3, 3]
        d.geom_xmat[self.obj_id] = (Rp @ object_pose[:3, :3]).ravel()
        return np.array([mujoco.mj_geomDistance(m, d, i, self.obj_id, 1.0, None) for i in self.link_ids])


@pytest.fixture
def mujoco_hand_scene():
    return MujocoHandScene
