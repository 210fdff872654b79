"""Forward kinematics, contact points and the hand Jacobian, batched over fingers.

All quantities are in the palm frame. One FK step advances every finger by one joint (padded
joints are identities), so the cost is a handful of small batched numpy operations per joint
level, independent of the number of fingers."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .contacts import ContactSet
from .hand import Hand


@dataclass(frozen=True, eq=False)
class Frames:
    """FK result. Joint j (0-based) of finger f: origin o[f, j], axis z[f, j]; W[f, j+1] is the
    rotation of the frame after joint j's rotation (W[f, 0] = base rotation).

    z is the axis of the motion: every point p carried by joint j moves with dp/dq_j = z x (p - o).
    For a proper base it is the frame's joint axis; for a reflected base (det -1) it is that axis
    negated, because a reflection turns a rotation by q about +a into one by q about -a
    (M Rot(a, q) M^T = Rot(M a, -q) for det M = -1). SynGrasp's geometric Jacobian keeps the
    un-negated axis and so is -dFK/dq for such a finger; K = G Kc J Kq^-1 J^T Kc G^T is the same."""
    W: np.ndarray      # nf x (nmax+1) x 3 x 3
    o: np.ndarray      # nf x nmax x 3
    z: np.ndarray      # nf x nmax x 3
    tip_R: np.ndarray  # nf x 3 x 3 fingertip frame rotation (palm_R_tip)
    tip_p: np.ndarray  # nf x 3 fingertip sphere centre (m)

    def tip_transform(self, f: int) -> np.ndarray:
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = self.tip_R[f], self.tip_p[f]
        return T


def forward_kinematics(hand: Hand, q) -> Frames:
    """Frames of every joint and fingertip for joint angles q (rad, stacked by finger)."""
    q = hand.check_q(q)
    ch = hand.compiled
    qp = np.append(q, 0.0)[ch.q_index]
    s = np.sin(qp)[..., None, None]
    c1 = (1.0 - np.cos(qp))[..., None, None]
    A = ch.MR + s * ch.MRK + c1 * ch.MRK2            # origin rotation @ Rot(axis, q)
    nf, nmax = ch.n_fingers, ch.n_max
    W = np.empty((nf, nmax + 1, 3, 3))
    W[:, 0] = ch.base_R
    for j in range(nmax):
        np.matmul(W[:, j], A[:, j], out=W[:, j + 1])
    Wb = W[:, :nmax]
    d = np.einsum("fjab,fjb->fja", Wb, ch.Mp)
    o = ch.base_p[:, None, :] + np.cumsum(d, axis=1)
    z = np.einsum("fjab,fjb->fja", Wb, ch.MRa) * ch.base_det[:, None, None]
    Wn = W[:, nmax]
    tip_R = Wn @ ch.tip_R
    tip_p = o[:, -1] + np.einsum("fab,fb->fa", Wn, ch.tip_p)
    return Frames(W=W, o=o, z=z, tip_R=tip_R, tip_p=tip_p)


def contact_points(frames: Frames, contacts: ContactSet) -> np.ndarray:
    """nc x 3 contact points (palm frame, m)."""
    f, k = contacts.finger, contacts.link
    return frames.o[f, k - 1] + np.einsum("iab,ib->ia", frames.W[f, k], contacts.local)


def _cross(a, b):
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    out[..., 0] = a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1]
    out[..., 1] = a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2]
    out[..., 2] = a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]
    return out


class JacobianLayout:
    """Precomputed scatter indices from per-contact joint columns into J (3nc x nq)."""

    def __init__(self, hand: Hand, contacts: ContactSet):
        ch = hand.compiled
        nc, nmax = contacts.nc, ch.n_max
        self.mask = np.arange(nmax)[None, :] < contacts.link[:, None]      # nc x nmax
        ii, jj = np.nonzero(self.mask)
        cols = ch.q_index[contacts.finger[ii], jj]
        rows = 3 * ii
        self.dst = np.concatenate([(rows + a) * hand.nq + cols for a in range(3)])
        self.src = np.concatenate([(ii * nmax + jj) * 3 + a for a in range(3)])
        self.shape = (3 * nc, hand.nq)


def hand_jacobian(hand: Hand, frames: Frames, contacts: ContactSet, points=None,
                  layout: JacobianLayout | None = None) -> np.ndarray:
    """J (3nc x nq): d(contact point)/dq; column r of contact i is z_r x (c_i - o_r) for joints r
    of the contact's finger up to its link, else 0."""
    if points is None:
        points = contact_points(frames, contacts)
    layout = layout or JacobianLayout(hand, contacts)
    f = contacts.finger
    cols = _cross(frames.z[f], points[:, None, :] - frames.o[f])          # nc x nmax x 3
    J = np.zeros(layout.shape)
    J.ravel()[layout.dst] = cols.ravel()[layout.src]
    return J


def hand_jacobian_derivative(hand: Hand, frames: Frames, contacts: ContactSet, points=None):
    """dJ/dq as an nq x 3nc x nq array (dJ[s] = dJ/dq_s), closed form for revolute chains:
    d/dq_s [z_r x (c - o_r)] = (z_s x z_r) x (c - o_r) + z_r x (z_s x (c - o_r))  for s < r,
                               z_r x (z_s x (c - o_r))                           for s >= r (s <= k),
    using dz_r/dq_s = z_s x z_r, do_r/dq_s = z_s x (o_r - o_s) (s < r) and dc/dq_s = z_s x (c - o_s)."""
    if points is None:
        points = contact_points(frames, contacts)
    ch = hand.compiled
    nc, nq = contacts.nc, hand.nq
    dJ = np.zeros((nq, 3 * nc, nq))
    for i in range(nc):
        f, k = contacts.finger[i], contacts.link[i]
        z, o = frames.z[f, :k], frames.o[f, :k]
        r_c = points[i] - o                                         # k x 3 (c - o_r)
        idx = ch.q_index[f, :k]
        for s in range(k):
            zs = z[s]
            for r in range(k):
                # d(c - o_r)/dq_s = z_s x (c - o_s) - [s < r] z_s x (o_r - o_s) = z_s x (c - o_r) if s < r
                if s < r:
                    dz = np.cross(zs, z[r])
                    drc = np.cross(zs, r_c[r])
                    val = np.cross(dz, r_c[r]) + np.cross(z[r], drc)
                else:
                    val = np.cross(z[r], np.cross(zs, r_c[s]))
                dJ[idx[s], 3 * i:3 * i + 3, idx[r]] = val
    return dJ
