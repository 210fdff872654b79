"""One evaluation of the grasp model for a joint configuration: FK -> contact points and inward
normals -> G, J -> Kc, K, Kt. `GraspModel` holds everything fixed for a grasp (hand, contact set,
compliance, padded per-contact chains, scatter indices) so that re-evaluating for a new q does no
set-up work; the benchmark (planner/bench/bench_grasp.py) times exactly `GraspModel.evaluate`.

Only the chains that carry a contact are evaluated, each padded to the longest one with identity
joints, so FK is one small batched matmul per joint level; the result is checked against the
general `kinematics.forward_kinematics` in the tests."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg.lapack import dgetrf as _getrf
from scipy.linalg.lapack import dgetri as _getri

from ._validate import GraspInputError, unit_vectors
from .contacts import ContactSet
from .grasp import check_kq, compliance_matrix
from .hand import Hand
from .kinematics import Frames, forward_kinematics


@dataclass(eq=False, slots=True)
class GraspState:
    """Grasp quantities at one configuration (treat as read-only)."""
    q: np.ndarray
    kq: np.ndarray
    points: np.ndarray     # nc x 3 contact points (m, palm frame)
    normals: np.ndarray    # nc x 3 unit inward normals
    center: np.ndarray     # 3 object centre (moments are about it)
    G: np.ndarray          # 6 x 3nc
    J: np.ndarray          # 3nc x nq
    Kc: np.ndarray         # 3nc x 3nc (N/m)
    K: np.ndarray          # 6 x 6
    link_R: np.ndarray     # nc x 3 x 3 rotation of the frame after each contact's last joint
    post_R: np.ndarray     # nc x 3 x 3 fixed rotation to the contact frame (tip frame for tips)

    @property
    def Kt(self) -> np.ndarray:
        return self.K[:3, :3]

    @property
    def nc(self) -> int:
        return self.points.shape[0]

    @property
    def contact_R(self) -> np.ndarray:
        """Rotation of each contact frame (the fingertip frame for tip contacts)."""
        return self.link_R @ self.post_R

    def contact_transforms(self) -> np.ndarray:
        """wT_ft per contact (nc x 4 x 4)."""
        T = np.tile(np.eye(4), (self.nc, 1, 1))
        T[:, :3, :3] = self.contact_R
        T[:, :3, 3] = self.points
        return T


class GraspModel:
    """Fixed part of a grasp: hand, contacts, structural compliance Cs (m/N)."""

    def __init__(self, hand: Hand, contacts: ContactSet, Cs=1e-4):
        if not isinstance(hand, Hand):
            raise GraspInputError("hand: expected a cdscms.hand.Hand")
        if not isinstance(contacts, ContactSet):
            raise GraspInputError("contacts: expected a cdscms.contacts.ContactSet")
        if contacts.nc == 0 or contacts.finger.max() >= len(hand.fingers):
            raise GraspInputError("contacts: do not belong to this hand")
        self.hand = hand
        self.contacts = contacts
        self.Cs = compliance_matrix(Cs, contacts.nc)
        nc, nq = contacts.nc, hand.nq
        ch = hand.compiled
        L = int(contacts.link.max())                    # chain length (joints) after padding
        f, k = contacts.finger, contacts.link
        self.L = L
        live = np.arange(L)[None, :] < k[:, None]       # nc x L: joint j moves contact i
        self._live = live
        self.q_index = np.where(live, ch.q_index[f][:, :L], nq)
        eye = np.eye(3)
        self.MR = np.where(live[..., None, None], ch.MR[f][:, :L], eye)
        self.MRK = np.where(live[..., None, None], ch.MRK[f][:, :L], 0.0)
        self.MRK2 = np.where(live[..., None, None], ch.MRK2[f][:, :L], 0.0)
        # Homogeneous joint blocks B_j = [[MR_j Rot(a_j, q_j), Mp_j], [0, 1]] (4x4) are linear in
        # [1, sin q, 1 - cos q]: B = coef @ M with M stacking the constant, MRK and MRK2 parts.
        M = np.zeros((nc, L, 3, 4, 4))
        M[:, :, 0, :3, :3] = self.MR
        M[:, :, 0, :3, 3] = np.where(live[..., None], ch.Mp[f][:, :L], 0.0)
        M[:, :, 0, 3, 3] = 1.0
        M[:, :, 1, :3, :3] = self.MRK
        M[:, :, 2, :3, :3] = self.MRK2
        self._M = M.reshape(nc, L, 3, 16)
        self._coef = np.zeros((nc, L, 1, 3))
        self._coef[..., 0] = 1.0
        self._sin = self._coef[..., 0, 1]
        self._cos = self._coef[..., 0, 2]
        self._B = np.empty((nc, L, 1, 16))
        B44 = self._B.reshape(nc, L, 4, 4)
        # Chain T_j = T_{j-1} B_j with T_0 = base; rows kept doubled ([R p; R p], 6 x 4) so every
        # product yields doubled vectors [v; v], whose shifted slices give cross products.
        self.base_R = ch.base_R[f]
        self.base_p = ch.base_p[f]
        T0 = np.concatenate((self.base_R, self.base_p[:, :, None]), axis=2)
        self._T = np.empty((nc, L + 1, 6, 4))
        self._T[:, 0] = np.concatenate((T0, T0), axis=1)
        self._chain = [(self._T[:, j], B44[:, j], self._T[:, j + 1]) for j in range(L)]
        # read-out Q_j (4 x 3): [local axis a_j, 0 | origin | contact point (last level only)]
        # so T_{j} @ Q_j gives [z_j | o_j | c]: z_j = R_j a_j (Rot(a_j) leaves a_j fixed)
        Q = np.zeros((nc, L, 4, 3))
        # the axis of the motion: negated for a mirrored finger (kinematics.Frames explains why)
        Q[:, :, :3, 0] = np.where(live[..., None], ch.axes_local[f][:, :L], 0.0) * ch.base_det[f][:, None, None]
        Q[:, :, 3, 1] = 1.0
        Q[:, L - 1, :3, 2] = contacts.local
        Q[:, L - 1, 3, 2] = 1.0
        self._Q = Q
        # tips also carry the fixed tip rotation
        self.post_R = np.where(contacts.is_tip[:, None, None], ch.tip_R[f], eye)
        self._qext = np.zeros(nq + 1)
        # J scatter: (contact i, joint level j, axis a) -> J[3i + a, q_index[i, j]]
        ii, jj = np.nonzero(live)
        cols = self.q_index[ii, jj]
        self._J_dst = np.concatenate([(3 * ii + a) * nq + cols for a in range(3)])
        self._J_src = np.concatenate([(ii * L + jj) * 3 + a for a in range(3)])
        self._J_shape = (3 * nc, nq)
        # G: identity blocks fixed; S(r) entries filled per evaluation
        G0 = np.zeros((6, 3 * nc))
        idx = 3 * np.arange(nc)
        for a in range(3):
            G0[a, idx + a] = 1.0
        self._G0 = G0
        rows = np.array([3, 3, 4, 4, 5, 5])
        colo = np.array([1, 2, 0, 2, 0, 1])
        self._G_dst = (rows[None, :] * 3 * nc + idx[:, None] + colo[None, :]).ravel()
        self._G_comp = np.array([2, 1, 2, 0, 1, 0])       # S(r) entries: -z, y, z, -x, -y, x
        self._G_src = (3 * np.arange(nc)[:, None] + self._G_comp[None, :]).ravel()   # into r.ravel()
        self._G_sign = np.tile([-1.0, 1.0, 1.0, -1.0, -1.0, 1.0], nc)

    def _fk(self, q):
        """Batched FK of the contact chains, vectors doubled ([v; v]): joint origins o6
        (nc x L x 6), axes z6, contact points c6 (nc x 6); rotation after the last joint."""
        qe = self._qext
        qe[:-1] = q
        qp = qe[self.q_index]
        np.sin(qp, out=self._sin)
        np.cos(qp, out=self._cos)
        np.subtract(1.0, self._cos, out=self._cos)
        np.matmul(self._coef, self._M, out=self._B)
        for T_prev, B_j, T_next in self._chain:
            np.matmul(T_prev, B_j, out=T_next)
        P = self._T[:, 1:] @ self._Q             # nc x L x 6 x 3: [z | o | c] doubled
        return P[..., 1], P[..., 0], P[:, -1, :, 2], self._T[:, -1, :3, :3]

    def contact_frames(self, q):
        """Contact points (nc x 3) and contact-frame rotations (nc x 3 x 3) at q."""
        q = self.hand.check_q(q)
        _, _, c6, WL = self._fk(q)
        return c6[:, :3].copy(), WL @ self.post_R

    def evaluate(self, q, kq, obj, normals=None) -> GraspState:
        """Grasp quantities at joint angles q (rad) with joint stiffness kq (Nm/rad) for object
        `obj` (anything with .center and .inward_normals(points)); `normals` (nc x 3) override
        the object's normals."""
        q = np.asarray(q, dtype=float)
        kq = np.asarray(kq, dtype=float)
        nq = self.hand.nq
        # cheap checks first; the validators re-check and raise the descriptive error
        if q.shape != (nq,) or not np.isfinite(q).all():
            q = self.hand.check_q(q)
        if kq.shape != (nq,) or not 0.0 < kq.min() <= kq.max() < np.inf:
            kq = check_kq(kq, nq)
        Kc, J, o6, z6, c6, WL = self._kc_core(q, kq)
        c = c6[:, :3]
        center = obj.center
        n = obj.inward_normals_fast(c) if normals is None else unit_vectors("normals", normals, c.shape[0])
        G = self._G0.copy()
        G.put(self._G_dst, (c - center).take(self._G_src) * self._G_sign)
        GKc = G @ Kc
        K = GKc @ G.T
        return GraspState(q, kq, c, n, center, G, J, Kc, K, WL.copy(), self.post_R)

    def _kc_core(self, q, kq):
        """The one FK -> J -> Kc path (evaluate, kt_and_contacts, kt_pieces): Kc, J and the FK
        pieces o6, z6, c6, WL (see _fk)."""
        o6, z6, c6, WL = self._fk(q)
        # J columns z_r x (c_i - o_r); doubled vectors make every shifted view a slice
        r6 = c6[:, None, :] - o6
        cols = z6[..., 1:4] * r6[..., 2:5]
        cols -= z6[..., 2:5] * r6[..., 1:4]
        J = np.zeros(self._J_shape)
        J.put(self._J_dst, cols.take(self._J_src))
        M = (J / kq) @ J.T
        M += self.Cs
        lu, piv, info = _getrf(M)
        if info == 0:
            Kc, info = _getri(lu, piv)
        if info != 0:
            raise GraspInputError("Kc: Cs + J Kq^-1 J^T is singular (check Cs)")
        return Kc, J, o6, z6, c6, WL

    def _kt_core(self, q, kq):
        """_kc_core and Kt = T Kc T^T (shared by kt_and_contacts and kt_pieces)."""
        Kc, J, o6, z6, c6, WL = self._kc_core(q, kq)
        nc = c6.shape[0]
        Kt = Kc.reshape(nc, 3, nc, 3).sum(axis=(0, 2))
        return Kt, Kc, J, o6, z6, c6, WL

    def kt_and_contacts(self, q, kq):
        """Kt = T Kc T^T (T = [I3 ... I3]: the translational rows of G do not depend on the
        object centre), contact points (nc x 3) and contact-frame rotations, from one FK pass;
        q and kq are trusted (the optimisation loop's inner evaluation)."""
        Kt, Kc, J, o6, z6, c6, WL = self._kt_core(q, kq)
        return Kt, c6[:, :3], WL @ self.post_R

    def kt_pieces(self, q, kq):
        """Everything the optimiser's analytic gradient needs, from one FK pass (trusted input):
        Kt, Kc, J, per chain level the world joint axes z and origins o (nc x L x 3), the
        contact points c (nc x 3) and contact-frame rotations R (nc x 3 x 3)."""
        Kt, Kc, J, o6, z6, c6, WL = self._kt_core(q, kq)
        return Kt, Kc, J, z6[..., :3], o6[..., :3], c6[:, :3], WL @ self.post_R

    def frames(self, q) -> Frames:
        """Full FK of every finger (general path, for drawing and checks)."""
        return forward_kinematics(self.hand, q)
