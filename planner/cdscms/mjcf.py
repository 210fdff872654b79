"""Hand model from an MJCF file, compiled by MuJoCo itself (so default classes, quaternions,
euler angles and `childclass` resolve exactly as in the simulator).

Every body that is a direct child of the palm body starts a finger; the finger follows the single
chain of child bodies, one hinge joint per body, down to a leaf body (the fingertip). The
fingertip-sphere centre is the position of the leaf body's first visual mesh geom (Menagerie puts
the tip mesh at the URDF tip-link origin, 26.7 / 42.3 mm past j3), or the leaf body origin when it
has none; `tip_offsets_m` overrides it per finger."""
from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from . import transforms as tf
from ._validate import GraspInputError
from .hand import Finger, Hand

# Menagerie body prefixes -> the names used in this project (bus order index, middle, ring, thumb)
MENAGERIE_FINGER_NAMES = {"ff": "index", "mf": "middle", "rf": "ring", "th": "thumb"}
ALLEGRO_GAMMA = {"index": (0.7, 0.95, 1.0, 0.8), "middle": (0.7, 0.95, 1.0, 0.8),
                 "ring": (0.7, 0.95, 1.0, 0.8), "thumb": (1.0, 0.95, 1.0, 0.95)}


def _body_T(model, b) -> np.ndarray:
    return tf.make_transform(tf.quat_to_matrix(model.body_quat[b]), model.body_pos[b])


def load_mjcf(path, *, palm_body: str = "palm", gamma: dict | None = None,
              tip_radius_m: float | None = None, tip_offsets_m: dict | None = None,
              default_contacts=None, rename: dict | None = None) -> Hand:
    """Hand in the palm-body frame from an MJCF file.

    gamma: {finger name: [per-joint synergy]} (default: the paper's Gamma when the fingers are
    the Allegro's index/middle/ring/thumb with 4 joints each, else none); tip_radius_m: fingertip sphere radius
    (default: the radius of the leaf body's first sphere/capsule collision geom, else 0.012 m);
    rename: {body prefix or finger body name: finger name} (default: Menagerie Allegro names)."""
    try:
        import mujoco  # noqa: PLC0415 - only MJCF hand files need MuJoCo (the `sim` extra; the planner installs without it)
    except ImportError as e:
        raise GraspInputError(f"hand.mjcf: reading an MJCF file needs MuJoCo, which is not installed "
                              f"(pip install 'allegro-cdscms[sim]'): {e}") from e

    path = Path(path)
    if not path.is_file():
        raise GraspInputError(f"hand.mjcf: file not found: {path}")
    try:
        model = mujoco.MjModel.from_xml_path(str(path))
    except Exception as exc:  # mujoco raises ValueError with the parser message
        raise GraspInputError(f"hand.mjcf: MuJoCo cannot load {path}: {exc}") from None
    palm = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, palm_body)
    if palm < 0:
        raise GraspInputError(f"hand.mjcf: no body named {palm_body!r} in {path}")
    rename = MENAGERIE_FINGER_NAMES if rename is None else rename
    children = {b: [] for b in range(model.nbody)}
    for b in range(1, model.nbody):
        children[int(model.body_parentid[b])].append(b)
    fingers = []
    for root in children[palm]:
        root_name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, root) or f"body{root}"
        name = rename.get(root_name) or rename.get(root_name.split("_")[0]) or root_name
        origins, axes, lower, upper, jnames = [], [], [], [], []
        pending = np.eye(4)          # fixed transform accumulated since the last joint frame
        b = root
        while True:
            pending = pending @ _body_T(model, b)
            nj = int(model.body_jntnum[b])
            if nj > 1:
                raise GraspInputError(f"hand.mjcf: body {b} of finger {name} has {nj} joints; "
                                      "only one hinge per body is supported")
            if nj == 1:
                j = int(model.body_jntadr[b])
                if model.jnt_type[j] != mujoco.mjtJoint.mjJNT_HINGE:
                    raise GraspInputError(f"hand.mjcf: joint {j} of finger {name} is not a hinge")
                jpos = tf.make_transform(p=model.jnt_pos[j])
                origins.append(pending @ jpos)
                pending = tf.invert_transform(jpos)
                axes.append(model.jnt_axis[j].copy())
                if model.jnt_limited[j]:
                    lower.append(model.jnt_range[j, 0]); upper.append(model.jnt_range[j, 1])
                else:
                    lower.append(-np.inf); upper.append(np.inf)
                jnames.append(mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, j) or f"j{j}")
            if len(children[b]) > 1:
                raise GraspInputError(f"hand.mjcf: finger {name} branches at body {b}; "
                                      "fingers must be serial chains")
            if not children[b]:
                break
            b = children[b][0]
        if not origins:
            continue                  # a fixed attachment (camera, marker), not a finger
        tip_local = _tip_point(model, b, mujoco)
        if tip_offsets_m and name in tip_offsets_m:
            tip_local = np.asarray(tip_offsets_m[name], dtype=float)
        radius = tip_radius_m if tip_radius_m is not None else _tip_radius(model, b, mujoco)
        tip = pending @ tf.make_transform(p=tip_local)
        fingers.append(Finger.from_joints(
            name, origins, axes, tip, lower_rad=lower, upper_rad=upper,
            gamma=None if not gamma else gamma.get(name), tip_radius_m=radius,
            joint_names=tuple(jnames)))
    if not fingers:
        raise GraspInputError(f"hand.mjcf: body {palm_body!r} has no jointed child chains")
    names = [f.name for f in fingers]
    if gamma is None and all(n in ALLEGRO_GAMMA and f.n_joints == 4 for n, f in zip(names, fingers)):
        # the Allegro (Menagerie) hand: the paper's synergy, so kq = alpha * Gamma works directly
        fingers = [dataclasses.replace(f, gamma=np.array(ALLEGRO_GAMMA[f.name])) for f in fingers]
    if default_contacts is None:
        default_contacts = [n for n in ("thumb", "index", "middle") if n in names] or names
    return Hand(path.stem, tuple(fingers), default_contacts=tuple(default_contacts))


def _tip_point(model, body, mujoco) -> np.ndarray:
    for g in range(model.body_geomadr[body], model.body_geomadr[body] + model.body_geomnum[body]):
        if model.geom_type[g] == mujoco.mjtGeom.mjGEOM_MESH and model.geom_contype[g] == 0:
            # MuJoCo recentres meshes on their inertial frame; the authored position is what
            # marks the tip link origin, so read it back from the spec-compiled offset
            return _authored_geom_pos(model, g)
    return np.zeros(3)


def _authored_geom_pos(model, g) -> np.ndarray:
    # geom_pos includes the mesh's recentring (mesh_pos); undo it to recover the XML pos
    m = int(model.geom_dataid[g])
    R = tf.quat_to_matrix(model.geom_quat[g])
    mesh_R = tf.quat_to_matrix(model.mesh_quat[m])
    # compiled: pos_c = pos + R_xml mesh_pos, quat_c = quat_xml * mesh_quat
    R_xml = R @ mesh_R.T
    return model.geom_pos[g] - R_xml @ model.mesh_pos[m]


def _tip_radius(model, body, mujoco) -> float:
    for g in range(model.body_geomadr[body], model.body_geomadr[body] + model.body_geomnum[body]):
        if int(model.geom_type[g]) in (int(mujoco.mjtGeom.mjGEOM_SPHERE), int(mujoco.mjtGeom.mjGEOM_CAPSULE)):
            return float(model.geom_size[g, 0])
    return 0.012
