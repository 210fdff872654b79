"""Initial-grasp stabilisation and virtual-object tracking (method.md section 5, paper III-A).

Stabilise: optimal contact forces lambda_opt (force bounds 2-5 N, mu 0.8), fingertip displacement
dx = Kc^-1 lambda_opt into the object, joint reference dq = J^T (J J^T)^-1 dx, q_r = q + dq; the
impedance law then squeezes the object with about lambda_opt. Accept only if every fingertip
sphere at q_r still intersects the object and every contact passes the stability check.

Virtual object: each contacting finger gets a spherical joint (URDF rpy angles phi_i) at its
fingertip and a rigid virtual link l_i to the object centre, fixed at the initial grasp from
ftT_o = (wT_ft)^-1 wT_o = Rot(phi_i0) Trans(l_i). The object estimate is the mean of the centres
reached through each finger's chain; its orientation is the chordal mean of the rotations."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import transforms as tf
from ._validate import GraspInputError, array
from .forces import (STABILISATION_PARAMS, ForceParams, ForceSolution, internal_force_basis, optimise_forces,
                     particular_forces, stable_contacts)
from .kinematics import contact_points, forward_kinematics
from .objects import CenterOnly, penetration_depth
from .state import GraspModel, GraspState

STABILITY_MARGIN = -0.01   # paper IV-A: security margin s


@dataclass(frozen=True, eq=False)
class Stabilisation:
    state: GraspState        # the grasp at q (unstabilised)
    forces: ForceSolution    # lambda_opt and its cost at the 2-5 N bounds
    E: np.ndarray
    dx: np.ndarray           # 3nc fingertip displacement (m), into the object
    dq: np.ndarray           # nq (rad)
    q_r: np.ndarray          # nq stabilised joint reference
    penetration_m: np.ndarray   # nc fingertip-sphere overlap with the object at q_r (> 0 = contact)
    in_contact: np.ndarray   # nc bool
    stable: np.ndarray       # nc bool
    within_limits: bool

    @property
    def ok(self) -> bool:
        return bool(self.in_contact.all() and self.stable.all())


def stabilise(model: GraspModel, q, kq, obj, w=None, params: ForceParams = STABILISATION_PARAMS,
              *, normals=None, margin: float = STABILITY_MARGIN, state: GraspState | None = None
              ) -> Stabilisation:
    """Stabilised reference q_r for the grasp at q (method.md 5.3-5.4)."""
    st = state if state is not None else model.evaluate(q, kq, obj, normals)
    w = np.zeros(6) if w is None else array("w", w, (6,))
    E = internal_force_basis(st.G, st.J, st.kq, model.Cs)
    lam_p = particular_forces(st.G, w)
    sol = optimise_forces(E, lam_p, st.normals, params)
    # dx = Kc^-1 lambda_opt: a solve, not an explicit inverse
    Cc = model.Cs + (st.J / st.kq) @ st.J.T           # = Kc^-1
    dx = Cc @ sol.lam
    J = st.J
    dq = J.T @ np.linalg.solve(J @ J.T, dx) if _full_row_rank(J) else np.linalg.pinv(J) @ dx
    q_r = st.q + dq
    hand = model.hand
    fr = forward_kinematics(hand, q_r)
    c_r = contact_points(fr, model.contacts)
    radii = np.array([hand.fingers[f].tip_radius_m for f in model.contacts.finger])
    if hasattr(obj, "signed_distance") and _has_surface(obj):
        pen = penetration_depth(obj, c_r, radii)
    else:
        # bare centre: no surface to intersect; report the inward motion along the normals
        pen = np.einsum("ij,ij->i", (c_r - st.points), st.normals)
    stable = stable_contacts(sol.lam, st.normals, params.mu, margin)
    return Stabilisation(state=st, forces=sol, E=E, dx=dx, dq=dq, q_r=q_r, penetration_m=pen,
                         in_contact=pen > 0, stable=stable,
                         within_limits=bool(hand.within_limits(q_r).all()))


def _full_row_rank(J) -> bool:
    s = np.linalg.svd(J, compute_uv=False)
    return s.size == J.shape[0] and s[-1] > 1e-9 * s[0]


def _has_surface(obj) -> bool:
    return not isinstance(obj, CenterOnly)


@dataclass(frozen=True, eq=False)
class VirtualObject:
    """Spherical joints + virtual links fixed at the initial grasp (paper III-A4)."""
    phi0: np.ndarray     # nc x 3 initial spherical-joint angles (URDF roll, pitch, yaw)
    links: np.ndarray    # nc x 3 virtual link vectors, in the frame after the spherical joint

    @classmethod
    def from_grasp(cls, tip_transforms, object_pose) -> "VirtualObject":
        Tt = array("tip_transforms", tip_transforms, (None, 4, 4))
        To = array("object_pose", object_pose, (4, 4))
        phi, links = [], []
        for T in Tt:
            ftTo = tf.invert_transform(T) @ To
            R0 = ftTo[:3, :3]
            phi.append(tf.matrix_to_rpy(R0))
            links.append(R0.T @ ftTo[:3, 3])
        return cls(np.array(phi), np.array(links))

    @property
    def nc(self) -> int:
        return self.phi0.shape[0]

    def finger_estimates(self, tip_transforms, phi=None):
        """Per-finger object poses (nc x 4 x 4) through each virtual chain."""
        Tt = array("tip_transforms", tip_transforms, (self.nc, 4, 4))
        phi = self.phi0 if phi is None else array("phi", phi, (self.nc, 3))
        out = np.empty((self.nc, 4, 4))
        for i in range(self.nc):
            R = Tt[i, :3, :3] @ tf.rpy_to_matrix(phi[i])
            out[i] = tf.make_transform(R, Tt[i, :3, 3] + R @ self.links[i])
        return out

    def object_pose_fast(self, tip_R, tip_p, phi) -> np.ndarray:
        """object_pose from rotations (nc x 3 x 3), points (nc x 3) and angles, vectorised and
        unchecked (the optimisation loop's inner evaluation)."""
        R = tip_R @ _rpy_batch(phi)
        centres = tip_p + (R @ self.links[:, :, None])[:, :, 0]
        T = np.eye(4)
        if len(R) > 1:
            U, _, Vt = np.linalg.svd(R.sum(axis=0))
            if np.linalg.det(U @ Vt) < 0:
                U[:, 2] = -U[:, 2]
            T[:3, :3] = U @ Vt
        else:
            T[:3, :3] = R[0]
        T[:3, 3] = centres.mean(axis=0)
        return T

    def object_pose(self, tip_transforms, phi=None) -> np.ndarray:
        """Object estimate: mean of the per-finger centres, chordal mean of their rotations."""
        est = self.finger_estimates(tip_transforms, phi)
        return tf.make_transform(tf.mean_rotation(est[:, :3, :3]), est[:, :3, 3].mean(axis=0))

    def spread_m(self, tip_transforms, phi=None) -> float:
        """Largest distance of a per-finger centre from their mean (model consistency)."""
        est = self.finger_estimates(tip_transforms, phi)[:, :3, 3]
        return float(np.linalg.norm(est - est.mean(axis=0), axis=1).max())


def _rpy_batch(phi: np.ndarray) -> np.ndarray:
    """URDF rpy -> rotation matrices Rz(y) Ry(p) Rx(r), for n x 3 angles."""
    cr, cp, cy = np.cos(phi).T
    sr, sp, sy = np.sin(phi).T
    R = np.empty((len(phi), 3, 3))
    R[:, 0, 0] = cy * cp
    R[:, 0, 1] = cy * sp * sr - sy * cr
    R[:, 0, 2] = cy * sp * cr + sy * sr
    R[:, 1, 0] = sy * cp
    R[:, 1, 1] = sy * sp * sr + cy * cr
    R[:, 1, 2] = sy * sp * cr - cy * sr
    R[:, 2, 0] = -sp
    R[:, 2, 1] = cp * sr
    R[:, 2, 2] = cp * cr
    return R


def tip_transforms(frames, contacts) -> np.ndarray:
    """wT_ft per contact: the frame of the contact's link, at the contact point."""
    f, k = contacts.finger, contacts.link
    T = np.tile(np.eye(4), (contacts.nc, 1, 1))
    T[:, :3, :3] = frames.W[f, k] if not contacts.is_tip.all() else frames.tip_R[f]
    T[:, :3, 3] = contact_points(frames, contacts)
    if contacts.is_tip.all():
        return T
    tipm = contacts.is_tip
    T[tipm, :3, :3] = frames.tip_R[f[tipm]]
    return T


def check_object(obj):
    if not hasattr(obj, "center") or not hasattr(obj, "inward_normals"):
        raise GraspInputError("object: expected a Sphere, Cuboid or CenterOnly")
    return obj


@dataclass(frozen=True, eq=False)
class CommandedReference:
    """The contact and stability checks on the reference actually sent (q_r clamped to the joint
    range): the squeeze the impedance law then applies is lambda = Kc J (q_r - q), the fingertip
    displacement that reference commands (= lambda_opt when nothing was clamped)."""
    q_r: np.ndarray
    clamped: np.ndarray          # nq bool: joints whose reference was moved to a joint stop
    penetration_m: np.ndarray    # nc fingertip-sphere overlap with the object at q_r
    in_contact: np.ndarray
    lam: np.ndarray              # 3nc commanded squeeze
    stable: np.ndarray


def commanded_reference(model: GraspModel, s: Stabilisation, obj, mu: float,
                        margin: float = STABILITY_MARGIN) -> CommandedReference:
    """Clamp s.q_r to the hand's joint range, then check contact and stability at what is sent."""
    hand = model.hand
    q_r = np.clip(s.q_r, hand.lower_rad, hand.upper_rad)
    clamped = q_r != s.q_r
    if not clamped.any():
        return CommandedReference(q_r, clamped, s.penetration_m, s.in_contact, s.forces.lam, s.stable)
    st = s.state
    c_r = contact_points(forward_kinematics(hand, q_r), model.contacts)
    radii = np.array([hand.fingers[f].tip_radius_m for f in model.contacts.finger])
    pen = penetration_depth(obj, c_r, radii) if _has_surface(obj) else \
        np.einsum("ij,ij->i", (c_r - st.points), st.normals)
    # lambda = Kc dx with dx = J dq: a solve with Kc^-1 = Cs + J Kq^-1 J^T
    Cc = model.Cs + (st.J / st.kq) @ st.J.T
    lam = np.linalg.solve(Cc, st.J @ (q_r - st.q))
    stable = stable_contacts(lam, st.normals, mu, margin)
    return CommandedReference(q_r, clamped, pen, pen > 0, lam, stable)
