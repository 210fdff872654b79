"""The object of a grasp read from the encoders (method.md 5.1, "manual" initial grasp): the hand
measures joint angles, not where the object is, so its pose is estimated from the fingertips.

Sphere: the fingertip-sphere centres p_i touch the surface, so |p_i - c| = R + r_s. With three
tips that fixes c up to a mirror image across the plane of the tips (circumcentre +- h n); the
solution on the side of `hint` (the experiment's nominal centre, or the palmar side) is kept and,
with more than three tips, refined by Gauss-Newton least squares. Tips farther apart than the
sphere allows (no solution) put the centre on their plane: the grasp is then reported as is, and
the stabilisation's contact check decides."""
from __future__ import annotations

import numpy as np
from scipy.optimize import least_squares, lsq_linear
from scipy.spatial.transform import Rotation

from ._validate import GraspInputError, array, scalar
from .objects import CUBOID_FACE_AXES as _FACE_AXES
from .objects import face_contact_residuals


def sphere_center_from_tips(tip_centers_m, distance_m: float, hint_m) -> np.ndarray:
    """Centre c with |p_i - c| ~= distance_m (= R + r_s) for every tip centre p_i (nc >= 3)."""
    p = array("tip_centers_m", tip_centers_m, (None, 3))
    d = scalar("distance_m", distance_m, positive=True)
    hint = array("hint_m", hint_m, (3,))
    if p.shape[0] < 3:
        raise GraspInputError(f"tip_centers_m: need at least 3 fingertips, got {p.shape[0]}")
    a, b, c = p[0], p[1], p[2]
    ab, ac = b - a, c - a
    n = np.cross(ab, ac)
    nn = float(n @ n)
    if nn < 1e-16:
        raise GraspInputError("tip_centers_m: the first three fingertips are collinear")
    # circumcentre of the triangle abc
    cc = a + (np.cross(n, ab) * (ac @ ac) + np.cross(ac, n) * (ab @ ab)) / (2.0 * nn)
    rc2 = float((cc - a) @ (cc - a))
    h = np.sqrt(max(d * d - rc2, 0.0))
    nu = n / np.sqrt(nn)
    cands = (cc + h * nu, cc - h * nu)
    x = min(cands, key=lambda z: float(np.linalg.norm(z - hint)))
    if p.shape[0] > 3:
        x = _refine(p, d, x)
    return x


def _refine(p: np.ndarray, d: float, x: np.ndarray, iterations: int = 20) -> np.ndarray:
    for _ in range(iterations):
        v = x - p
        r = np.linalg.norm(v, axis=1)
        J = v / r[:, None]
        step, *_ = np.linalg.lstsq(J, -(r - d), rcond=None)
        x = x + step
        if float(np.linalg.norm(step)) < 1e-12:
            break
    return x


def sphere_fit_residual_m(tip_centers_m, distance_m: float, center_m) -> np.ndarray:
    """|p_i - c| - distance per tip: how well the estimate explains the measured tips."""
    p = array("tip_centers_m", tip_centers_m, (None, 3))
    return np.linalg.norm(p - array("center_m", center_m, (3,)), axis=1) - float(distance_m)


def cuboid_pose_from_tips(tip_centers_m, tip_radius_m, cuboid, prior_weight: float = 1e-3, faces=None):
    """palm_T_object of `cuboid` (a Cuboid at its nominal pose) moved so that every fingertip
    sphere touches its surface: signed distance of each tip centre = tip radius.

    Three or four tip points do not fix a box's six pose parameters, so the answer is the pose
    nearest the nominal one that touches all tips (least squares, the nominal pose as a weak
    prior: `prior_weight` per metre of translation and per 10 cm-equivalent radian of rotation).
    If that pose puts the tips on faces no squeeze can balance (every normal force >= 1 in
    equilibrium without friction), the balanced pose nearest the nominal one is taken instead,
    found from turned starts, if one explains the tips within 1 mm.

    `faces` (one of "+x", "-x", "+y", "-y", "+z", "-z" per tip, in the cuboid's axes; an
    experiment's `[initial] faces`): the grasp is known to press those faces, so each tip sphere
    touches its own face's plane as well. Without them three tips admit box poses turned by tens of
    degrees (a balanced explanation with the tips on other faces), and the stabilisation then
    squeezes along an axis the real box does not have.
    Returns (pose 4x4, worst |residual| [m] of the tips)."""

    p = array("tip_centers_m", tip_centers_m, (None, 3))
    r = np.broadcast_to(np.asarray(tip_radius_m, float), (p.shape[0],))
    pose0 = np.asarray(cuboid.pose, float)
    R0, t0 = pose0[:3, :3], pose0[:3, 3]
    w = scalar("prior_weight", prior_weight, positive=True)

    def pose_of(x):
        T = np.eye(4)
        T[:3, :3] = Rotation.from_rotvec(x[:3]).as_matrix() @ R0
        T[:3, 3] = t0 + x[3:]
        return T

    if faces is not None:
        if len(faces) != p.shape[0] or any(f not in _FACE_AXES for f in faces):
            raise GraspInputError(f"faces: expected {p.shape[0]} of {sorted(_FACE_AXES)}, got {faces!r}")
    h = np.asarray(cuboid.half_extents_m, float)

    def residuals(x):
        T = pose_of(x)
        d = cuboid.moved(T).signed_distance(p) - r
        if faces is not None:
            L = (p - T[:3, 3]) @ T[:3, :3]                 # tip centres in the box's axes
            d = np.concatenate([d, face_contact_residuals(L, faces, h, r, 0.0)[0]])
        return np.concatenate([d, w * 0.1 * x[:3], w * x[3:]])

    def fit(x0):
        sol = least_squares(residuals, x0, xtol=1e-12, ftol=1e-12, gtol=1e-12, max_nfev=200)
        pose = pose_of(sol.x)
        return pose, float(np.abs(cuboid.moved(pose).signed_distance(p) - r).max()), sol.x

    pose, worst, x = fit(np.zeros(6))
    if faces is None and _unbalance(cuboid.moved(pose), p) > _BALANCED:
        # the pose nearest the nominal one explains the tips with faces no squeeze can balance
        # (e.g. a finger on a side face of a box turned far from the nominal orientation): the
        # balanced explanation nearest the nominal pose, if the tips admit one within 1 mm (the
        # simulated and the real fingertips are not the model's spheres; the stabilisation's
        # contact check decides), is the grasp
        found = []
        for rv in _START_ROTVECS:
            cand, w, xc = fit(np.concatenate([rv, np.zeros(3)]))
            if w <= max(worst, _BALANCED_FIT_M) and _unbalance(cuboid.moved(cand), p) <= _BALANCED:
                found.append((float(np.linalg.norm(xc[:3])), cand, w))
        if found:
            _, pose, worst = min(found, key=lambda f: f[0])
    return pose, worst


_BALANCED = 1e-9
_BALANCED_FIT_M = 1e-3
# start orientations for the search above: turns of 30-90 deg about the axes and the diagonals
_START_ROTVECS = [np.radians(a) * np.asarray(ax, float) / np.linalg.norm(ax)
                  for ax in ((1, 0, 0), (0, 1, 0), (0, 0, 1), (1, 1, 1), (1, 1, -1), (1, -1, 1), (-1, 1, 1))
                  for a in (30, -30, 60, -60, 90, -90)]


def _unbalance(box, tips) -> float:
    """How far the inward face normals at the tips are from balancing with every normal force
    >= 1 (0: a squeeze in equilibrium without friction exists): min |sum w_i n_i|^2, w_i >= 1."""
    N = box.inward_normals(tips)
    return float(2 * lsq_linear(N.T, np.zeros(3), bounds=(1.0, np.inf)).cost)
