"""The hand in Foxglove's 3D panel, from the simulator's MuJoCo model of the V4 right hand.

One source: the in-tree MJCF (`allegro_tools/sim/models/wonik_allegro/right_hand.xml`, the
menagerie's model the simulator runs). For measured joint angles q, MuJoCo's forward kinematics
(mj_kinematics) gives every body's pose; each body becomes a frame named as in the model (`palm`,
`ff_base` .. `ff_tip`, `mf_*`, `rf_*`, `th_*`), published as a foxglove.FrameTransform from its
parent body. The palm body is the root: the frame `palm` the stiffness ellipsoids, the object
estimate and the simulator's true object are drawn in (the simulator's palm is its world frame).

The geometry is the model's visual meshes as compiled by MuJoCo, one foxglove.SceneEntity per body
(frame-locked to the body's frame) with a ModelPrimitive per mesh geom that embeds the mesh as
binary glTF - so a recording shows the hand on any machine, without the model files.
"""
from __future__ import annotations

import functools

import foxglove.messages as fm
import mujoco
import numpy as np

from ..sim.physics import FINGER_PREFIXES, default_model_path
from . import glb

ROOT_BODY = "palm"
VISUAL_GROUP = 2           # the menagerie's visual geoms (class "visual"); group 3 is collision


def _quat_xyzw(wxyz) -> tuple[float, float, float, float]:
    w, x, y, z = (float(c) for c in wxyz)
    return x, y, z, w


class HandScene:
    """The MJCF compiled once; poses for any q, meshes as GLB."""

    def __init__(self, model_path=None):
        self.model = m = mujoco.MjModel.from_xml_path(str(model_path or default_model_path()))
        self.data = mujoco.MjData(m)
        root = m.body(ROOT_BODY).id
        # bodies of the hand in tree order (a parent before its children), the root first
        self.bodies = [b for b in range(m.nbody) if b == root or self._below(b, root)]
        self.names = [m.body(b).name for b in self.bodies]
        self.parents = {m.body(b).name: m.body(m.body_parentid[b]).name for b in self.bodies if b != root}
        # bus joint order (4 * finger + joint) -> qpos address, by the model's joint names
        self.qpos_adr = np.array([m.jnt_qposadr[m.joint(f"{f}j{j}").id] for f in FINGER_PREFIXES for j in range(4)])
        self.n_joints = len(self.qpos_adr)

    def _below(self, b: int, root: int) -> bool:
        while b > 0:
            b = self.model.body_parentid[b]
            if b == root:
                return True
        return False

    def poses(self, q_rad) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """Body name -> (position [m], quaternion w x y z) in the palm frame, by mj_kinematics at q."""
        m, d = self.model, self.data
        d.qpos[:] = m.qpos0
        d.qpos[self.qpos_adr] = q_rad
        mujoco.mj_kinematics(m, d)
        root = self.bodies[0]
        r0 = d.xmat[root].reshape(3, 3)
        q0_inv = np.empty(4)
        mujoco.mju_negQuat(q0_inv, d.xquat[root])
        out = {}
        for b, name in zip(self.bodies, self.names):
            qr = np.empty(4)
            mujoco.mju_mulQuat(qr, q0_inv, d.xquat[b])
            out[name] = (r0.T @ (d.xpos[b] - d.xpos[root]), qr)
        return out

    def relative_poses(self, q_rad) -> list[tuple[str, str, np.ndarray, np.ndarray]]:
        """(parent, child, position [m], quaternion w x y z of the child in the parent) of every body below the palm."""
        world = self.poses(q_rad)
        out = []
        for name in self.names[1:]:
            parent = self.parents[name]
            (pp, pq), (cp, cq) = world[parent], world[name]
            pq_inv, qr = np.empty(4), np.empty(4)
            mujoco.mju_negQuat(pq_inv, pq)
            mujoco.mju_mulQuat(qr, pq_inv, cq)
            rp = np.empty(9)
            mujoco.mju_quat2Mat(rp, pq)
            out.append((parent, name, rp.reshape(3, 3).T @ (cp - pp), qr))
        return out

    @functools.cached_property
    def visuals(self) -> list[tuple[str, np.ndarray, np.ndarray, tuple, bytes]]:
        """(body, geom position in the body [m], geom quaternion w x y z, rgba, GLB of its mesh) of
        every visual mesh geom; the mesh's vertices are in the geom's frame, as MuJoCo compiled them."""
        m = self.model
        cache: dict[tuple[int, tuple], bytes] = {}
        out = []
        for g in range(m.ngeom):
            body = m.geom_bodyid[g]
            if m.geom_type[g] != mujoco.mjtGeom.mjGEOM_MESH or m.geom_group[g] != VISUAL_GROUP or body not in self.bodies:
                continue
            rgba = tuple(float(c) for c in (m.mat_rgba[m.geom_matid[g]] if m.geom_matid[g] >= 0 else m.geom_rgba[g]))
            mesh = m.geom_dataid[g]
            key = (mesh, rgba)
            if key not in cache:
                v0, nv = m.mesh_vertadr[mesh], m.mesh_vertnum[mesh]
                f0, nf = m.mesh_faceadr[mesh], m.mesh_facenum[mesh]
                cache[key] = glb.mesh_glb(m.mesh_vert[v0:v0 + nv], m.mesh_face[f0:f0 + nf], rgba)
            out.append((m.body(body).name, m.geom_pos[g].copy(), m.geom_quat[g].copy(), rgba, cache[key]))
        return out


@functools.lru_cache(maxsize=1)
def hand_scene() -> HandScene:
    return HandScene()


def _time(t_ns: int):
    return fm.Timestamp(sec=int(t_ns) // 1_000_000_000, nsec=int(t_ns) % 1_000_000_000)


def frame_transforms(q_rad, t_ns: int, scene: HandScene | None = None) -> fm.FrameTransforms | None:
    """Every body's frame from its parent at the measured angles (bus order); None unless q is 16 finite angles."""
    s = scene or hand_scene()
    q = np.asarray(q_rad, float)
    if q.shape != (s.n_joints,) or not np.all(np.isfinite(q)):
        return None
    ts = _time(t_ns)
    return fm.FrameTransforms(transforms=[
        fm.FrameTransform(timestamp=ts, parent_frame_id=parent, child_frame_id=child,
                          translation=fm.Vector3(**dict(zip("xyz", map(float, p)))),
                          rotation=fm.Quaternion(**dict(zip("xyzw", _quat_xyzw(qw)))))
        for parent, child, p, qw in s.relative_poses(q)])


def hand_model(t_ns: int, scene: HandScene | None = None) -> fm.SceneUpdate:
    """The hand's meshes: one entity per body (`hand/<body>`), locked to the body's frame, lasting until replaced."""
    s = scene or hand_scene()
    ts = _time(t_ns)
    per_body: dict[str, list] = {}
    for body, pos, quat, rgba, data in s.visuals:
        per_body.setdefault(body, []).append(fm.ModelPrimitive(
            pose=fm.Pose(position=fm.Vector3(**dict(zip("xyz", map(float, pos)))),
                         orientation=fm.Quaternion(**dict(zip("xyzw", _quat_xyzw(quat))))),
            scale=fm.Vector3(x=1.0, y=1.0, z=1.0), color=fm.Color(**dict(zip("rgba", rgba))),
            override_color=False, url="", media_type=glb.MEDIA_TYPE, data=data))
    return fm.SceneUpdate(entities=[
        fm.SceneEntity(timestamp=ts, frame_id=body, id=f"hand/{body}", lifetime=fm.Duration(sec=0, nsec=0),
                       frame_locked=True, models=models)
        for body, models in per_body.items()])
