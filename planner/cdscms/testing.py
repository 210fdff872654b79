"""Random hands and grasps for property-based tests and benchmarks (like numpy.testing): serial
revolute fingers defined by DH rows or by URDF-style fixed transforms + axes, arranged around a
palm so that their tips surround an object; a ring of point contacts on a sphere; and how
physically possible a grasp posture is (its links' clearance, its frictionless balance)."""
from __future__ import annotations

import numpy as np

from . import transforms as tf
from .clearance import LinkClearance
from .grasp import grasp_matrix
from .hand import Finger, Hand
from .initial import frictionless_unbalance
from .kinematics import contact_points, forward_kinematics
from .link_geometry import allegro_link_geometry
from .objects import Cuboid


def ring_grasp(latitude_deg: float, radius_m: float = 0.039):
    """Three point contacts 120 deg apart on the circle of a sphere (centre at the origin) at
    `latitude_deg` (0 = a great circle), normals into the object: G and the normals (nc x 3)."""
    lat, az = np.radians(latitude_deg), np.radians([0.0, 120.0, -120.0])
    P = radius_m * np.stack([np.cos(lat) * np.cos(az), np.cos(lat) * np.sin(az), np.full(3, np.sin(lat))], axis=1)
    return grasp_matrix(P, np.zeros(3)), -P / radius_m


def random_rotation(rng: np.random.Generator) -> np.ndarray:
    q = rng.normal(size=4)
    return tf.quat_to_matrix(q / np.linalg.norm(q))


def random_finger(rng: np.random.Generator, name: str, n_joints: int, style: str = "dh",
                  base=None) -> Finger:
    """A finger of n_joints revolute joints with 2-6 cm links, by DH rows or by joints."""
    base = np.eye(4) if base is None else base
    gamma = rng.uniform(0.5, 1.0, n_joints)
    if style == "dh":
        dh = np.column_stack([rng.uniform(-np.pi, np.pi, n_joints), rng.uniform(0.02, 0.06, n_joints),
                              rng.uniform(-0.5, 0.5, n_joints), rng.uniform(-0.02, 0.02, n_joints)])
        return Finger.from_dh(name, dh, base, gamma=gamma)
    origins = [tf.make_transform(random_rotation(rng), rng.uniform(-0.01, 0.01, 3) + [0, 0, 0.04])
               for _ in range(n_joints)]
    axes = rng.normal(size=(n_joints, 3))
    tip = tf.make_transform(p=[0, 0, rng.uniform(0.02, 0.04)])
    return Finger.from_joints(name, origins, axes, tip, base, gamma=gamma)


def random_hand(rng: np.random.Generator, n_fingers: int | None = None, max_joints: int = 5,
                style: str | None = None, reflect: bool = False) -> Hand:
    """A hand of 1-5 fingers (bases on a circle of 5 cm, pointing up), 1..max_joints joints each.
    With `reflect`, each finger's base is mirrored (det -1) with probability 1/2, and at least one."""
    n_fingers = int(rng.integers(1, 6)) if n_fingers is None else n_fingers
    mirrored = rng.random(n_fingers) < 0.5 if reflect else np.zeros(n_fingers, bool)
    if reflect and not mirrored.any():
        mirrored[int(rng.integers(n_fingers))] = True
    fingers = []
    for i in range(n_fingers):
        ang = 2 * np.pi * i / n_fingers
        R = tf.rot_z(ang) @ (np.diag([1.0, -1.0, 1.0]) if mirrored[i] else np.eye(3))
        base = tf.make_transform(R, [0.05 * np.cos(ang), 0.05 * np.sin(ang), 0.0])
        s = style or ("dh" if rng.random() < 0.5 else "joints")
        fingers.append(random_finger(rng, f"f{i}", int(rng.integers(1, max_joints + 1)), s, base))
    return Hand("random", tuple(fingers))


def random_spd(rng: np.random.Generator, n: int, cond: float = 100.0) -> np.ndarray:
    """Symmetric positive definite n x n with distinct eigenvalues in [1, cond]."""
    Q, _ = np.linalg.qr(rng.normal(size=(n, n)))
    w = np.sort(rng.uniform(1.0, cond, n))
    return (Q * w) @ Q.T


def posture_clearances(hand: Hand, contacts, obj, q) -> tuple[float, float, float, float]:
    """How physically possible a grasp posture is, with the Allegro's collision geometry: (nearest
    distance of a link other than the contacting tips to the object, deepest contacting tip geom
    inside it, deepest overlap of two links [m], the wrench a squeeze of normal forces >= 1 leaves
    unbalanced without friction, per unit force)."""
    g = allegro_link_geometry()
    cl = LinkClearance(g, hand, range(len(hand.fingers)))
    frames = forward_kinematics(hand, q)
    d = cl.distances(frames, obj).d
    n = len(cl.object_geoms)
    tips = np.isin(cl.object_geoms, [i for i in range(g.n) if g.leaf[i] and g.finger[i] in list(contacts.finger)])
    c = contact_points(frames, contacts)
    scale_m = float(np.max(obj.half_extents_m)) if isinstance(obj, Cuboid) else float(obj.radius_m)
    left = frictionless_unbalance(c, obj.inward_normals(c), obj.center, scale_m)
    overlap = float(max(0.0, -d[n:].min())) if len(d) > n else 0.0
    return float(d[:n][~tips].min()), float(-d[:n][tips].min()), overlap, float(np.linalg.norm(left))
