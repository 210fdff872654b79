"""The hand for Foxglove from the MuJoCo model: frames whose chain is MuJoCo's kinematics, meshes
where MuJoCo has them, both valid under the official Foxglove schemas."""
from __future__ import annotations

import base64

import jsonschema
import mujoco
import numpy as np
import pytest
from allegro_tools.log import foxglove_json, glb, hand_scene
from allegro_tools.sim.physics import default_model_path
from mcap.records import Schema
from scipy.spatial.transform import Rotation

BUS_JOINTS = [f"{f}j{j}" for f in ("ff", "mf", "rf", "th") for j in range(4)]


def _reference(q_bus):
    """MuJoCo's own world poses of the raw model (palm where the MJCF puts it) for q in bus order."""
    m = mujoco.MjModel.from_xml_path(str(default_model_path()))
    d = mujoco.MjData(m)
    for name, q in zip(BUS_JOINTS, q_bus):
        d.qpos[m.joint(name).qposadr[0]] = q
    mujoco.mj_kinematics(m, d)
    return m, d


def _sample_q(rng, m):
    return np.array([rng.uniform(*m.joint(n).range) for n in BUS_JOINTS])


def _as_json(msg):
    s = type(msg).get_schema()
    dec = foxglove_json.decoder(Schema(id=1, name=s.name, encoding=s.encoding, data=bytes(s.data)))
    return foxglove_json.to_foxglove_json(dec(msg.encode()))


def _chain(tfs: list[dict]) -> dict[str, tuple[np.ndarray, Rotation]]:
    """Compose the transforms from the root: frame -> (position, rotation) in palm."""
    by_child = {t["child_frame_id"]: t for t in tfs}
    out = {"palm": (np.zeros(3), Rotation.identity())}

    def pose(f):
        if f not in out:
            t = by_child[f]
            pp, pr = pose(t["parent_frame_id"])
            tr, rot = t["translation"], t["rotation"]
            out[f] = (pp + pr.apply([tr[k] for k in "xyz"]), pr * Rotation.from_quat([rot[k] for k in "xyzw"]))
        return out[f]
    for f in by_child:
        pose(f)
    return out


def _in_palm(m, d, body):
    palm = m.body("palm").id
    r0 = d.xmat[palm].reshape(3, 3)
    return r0.T @ (d.xpos[body] - d.xpos[palm]), Rotation.from_matrix(r0.T @ d.xmat[body].reshape(3, 3))


def test_composed_transforms_are_mujocos_body_poses():
    rng = np.random.default_rng(17)
    m, _ = _reference(np.zeros(16))
    for _ in range(5):
        q = _sample_q(rng, m)
        tfs = _as_json(hand_scene.frame_transforms(q, 1_000))["transforms"]
        assert len(tfs) == 20 and len({t["child_frame_id"] for t in tfs}) == 20
        chain = _chain(tfs)
        m, d = _reference(q)
        for b in range(m.nbody):
            name = m.body(b).name
            if name == "world":
                assert name not in chain
                continue
            p_ref, r_ref = _in_palm(m, d, b)
            p, r = chain[name]
            np.testing.assert_allclose(p, p_ref, atol=1e-12, err_msg=name)
            assert (r.inv() * r_ref).magnitude() < 1e-9, name
            # and MuJoCo's xquat (w x y z) says the same as its xmat
            wxyz = d.xquat[b]
            rq = Rotation.from_matrix(d.xmat[m.body("palm").id].reshape(3, 3)).inv() * \
                Rotation.from_quat([wxyz[1], wxyz[2], wxyz[3], wxyz[0]])
            assert (r.inv() * rq).magnitude() < 1e-9, name


def test_bus_order_moves_the_right_finger():
    q = np.zeros(16)
    base = _chain(_as_json(hand_scene.frame_transforms(q, 0))["transforms"])
    q[13] = 0.8                                       # thumb joint 1 (bus order 4 * finger + joint)
    moved = _chain(_as_json(hand_scene.frame_transforms(q, 0))["transforms"])
    changed = {f for f in base if np.linalg.norm(base[f][0] - moved[f][0]) > 1e-6
               or (base[f][1].inv() * moved[f][1]).magnitude() > 1e-6}
    assert changed == {"th_proximal", "th_medial", "th_distal", "th_tip"}   # the body after the joint and below


@pytest.mark.parametrize("q", [np.full(15, 0.1), np.full(16, np.nan), [0.0] * 15 + [np.inf]])
def test_bad_angles_give_no_frames(q):
    assert hand_scene.frame_transforms(q, 0) is None


def test_meshes_sit_where_mujoco_puts_the_geoms():
    """Every visual mesh of the model, its vertices carried from the GLB through the entity's frame
    and the primitive's pose, lands on MuJoCo's geom_xpos + geom_xmat @ mesh_vert."""
    rng = np.random.default_rng(5)
    m, _ = _reference(np.zeros(16))
    q = _sample_q(rng, m)
    m, d = _reference(q)
    chain = _chain(_as_json(hand_scene.frame_transforms(q, 0))["transforms"])
    update = hand_scene.hand_model(0)
    entities = _as_json(update)["entities"]
    visual = [g for g in range(m.ngeom) if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_MESH and m.geom_group[g] == 2]
    assert sum(len(e["models"]) for e in entities) == len(visual) == 21
    palm = m.body("palm").id
    r0 = d.xmat[palm].reshape(3, 3)
    by_body = {}
    for g in visual:
        by_body.setdefault(m.body(m.geom_bodyid[g]).name, []).append(g)
    for e in entities:
        assert e["frame_locked"] and e["lifetime"] == {"sec": 0, "nsec": 0}
        body = e["frame_id"]
        bp, br = chain[body]
        for prim, g in zip(e["models"], by_body[body]):
            assert prim["media_type"] == glb.MEDIA_TYPE and prim["url"] == ""
            v, _faces, _doc = glb.read_mesh_glb(base64.b64decode(prim["data"]))
            pp, pq = prim["pose"]["position"], prim["pose"]["orientation"]
            gp, gr = np.array([pp[k] for k in "xyz"]), Rotation.from_quat([pq[k] for k in "xyzw"])
            shown = bp + br.apply(gp + gr.apply(v))
            ref = (r0.T @ (d.geom_xpos[g][:, None] + d.geom_xmat[g].reshape(3, 3) @ v.T - d.xpos[palm][:, None])).T
            np.testing.assert_allclose(shown, ref, atol=1e-9)
            mesh = m.geom_dataid[g]
            assert len(v) == m.mesh_vertnum[mesh]


def test_frames_and_meshes_pass_the_official_schemas(official_foxglove_schemas):
    for msg in (hand_scene.frame_transforms(np.full(16, 0.2), 3), hand_scene.hand_model(3)):
        name = type(msg).get_schema().name
        jsonschema.validate(_as_json(msg), official_foxglove_schemas[name])
