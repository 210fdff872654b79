"""Grasp stiffness (method.md sections 2-3): grasp matrix G, equivalent contact stiffness Kc
(paper eq. 1), grasp stiffness K = G Kc G^T, its translational part Kt, principal axes, the
axis/ratio errors of eq. (3), and analytic derivatives of K with respect to kq and q.

Conventions: palm frame, SI units; lambda_i is the force of finger i on the object; the wrench
is [force; moment about the object centre o]; K rows/cols are [translation; rotation]."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ._validate import GraspInputError, array, scalar, spd


def grasp_matrix(points, center) -> np.ndarray:
    """G (6 x 3nc): block i = [I3; S(c_i - o)], so G lambda = total wrench about o."""
    c = array("points", points, (None, 3))
    o = array("center", center, (3,))
    nc = c.shape[0]
    if nc == 0:
        raise GraspInputError("points: need at least one contact")
    r = c - o
    G = np.zeros((6, 3 * nc))
    idx = 3 * np.arange(nc)
    for a in range(3):
        G[a, idx + a] = 1.0
    # S(r) = [[0, -z, y], [z, 0, -x], [-y, x, 0]]
    G[3, idx + 1], G[3, idx + 2] = -r[:, 2], r[:, 1]
    G[4, idx + 0], G[4, idx + 2] = r[:, 2], -r[:, 0]
    G[5, idx + 0], G[5, idx + 1] = -r[:, 1], r[:, 0]
    return G


def compliance_matrix(Cs, nc: int) -> np.ndarray:
    """Structural compliance Cs (m/N) as a 3nc x 3nc matrix from a number (times I), a list of
    nc numbers (per contact, times I3) or a full symmetric positive definite 3nc x 3nc matrix."""
    n = 3 * nc
    a = np.asarray(Cs, dtype=float) if not isinstance(Cs, np.ndarray) else Cs
    if a.ndim == 0:
        return scalar("Cs", a, positive=True) * np.eye(n)
    if a.ndim == 1:
        v = array("Cs", a, (nc,))
        if np.any(v <= 0):
            raise GraspInputError("Cs: per-contact compliances must be > 0")
        return np.kron(np.diag(v), np.eye(3))
    return spd("Cs", a, n)


def check_kq(kq, nq: int) -> np.ndarray:
    k = array("kq", kq, (nq,))
    if np.any(k <= 0):
        raise GraspInputError(f"kq: joint stiffnesses must be > 0 (Nm/rad), got min {k.min():g}")
    return k


def contact_stiffness(J, kq, Cs) -> np.ndarray:
    """Kc = (Cs + J Kq^-1 J^T)^-1 (N/m), paper eq. (1). J: 3nc x nq, kq: nq (Nm/rad)."""
    J = array("J", J, (None, None))
    if J.shape[0] % 3:
        raise GraspInputError(f"J: row count must be 3 * contacts, got {J.shape[0]}")
    k = check_kq(kq, J.shape[1])
    C = compliance_matrix(Cs, J.shape[0] // 3)
    return _sym_inv(C + (J / k) @ J.T)


def _sym_inv(M: np.ndarray) -> np.ndarray:
    Mi = np.linalg.inv(M)
    return 0.5 * (Mi + Mi.T)


def grasp_stiffness(G, Kc) -> np.ndarray:
    """K = G Kc G^T (6x6)."""
    G = array("G", G, (6, None))
    Kc = array("Kc", Kc, (G.shape[1], G.shape[1]))
    K = G @ Kc @ G.T
    return 0.5 * (K + K.T)


@dataclass(frozen=True)
class StiffnessAxes:
    values: np.ndarray   # 3, descending (N/m)
    axes: np.ndarray     # 3x3, columns = unit axes in the same order (signs arbitrary)


def stiffness_axes(Kt) -> StiffnessAxes:
    """Principal values (descending) and axes of the symmetric 3x3 Kt. Kt is SPD for a grasp, so
    its SVD is its eigen-decomposition; eigh is used for accuracy."""
    Kt = array("Kt", Kt, (3, 3))
    if not np.allclose(Kt, Kt.T, rtol=1e-8, atol=1e-9 * max(1.0, float(np.abs(Kt).max()))):
        raise GraspInputError("Kt: not symmetric")
    w, V = np.linalg.eigh(Kt)
    return StiffnessAxes(values=w[::-1].copy(), axes=V[:, ::-1].copy())


def axis_angle_deg(u_d, u_i) -> float:
    """min(acos(u_d.u_i), acos(-u_d.u_i)) in degrees (axis sign is arbitrary)."""
    c = abs(float(np.dot(u_d, u_i)))
    return float(np.degrees(np.arccos(min(c, 1.0))))


@dataclass(frozen=True)
class StiffnessError:
    theta1_deg: float
    theta2_deg: float
    beta: float
    Ke: float


def stiffness_error(Kt, Kt_d) -> StiffnessError:
    """Errors of paper eq. (3) between the actual Kt and the desired Kt_d."""
    a = stiffness_axes(Kt)
    d = stiffness_axes(array("Kt_d", Kt_d, (3, 3)))
    if d.values[1] <= 0 or a.values[1] <= 0:
        raise GraspInputError("Kt, Kt_d: the two largest principal values must be > 0")
    t1 = axis_angle_deg(d.axes[:, 0], a.axes[:, 0])
    t2 = axis_angle_deg(d.axes[:, 1], a.axes[:, 1])
    beta = abs(d.values[0] / d.values[1] - a.values[0] / a.values[1])
    return StiffnessError(t1, t2, float(beta), t1 + 0.5 * t2 + 0.01 * float(beta))


def rotated_target(Kt0, R) -> np.ndarray:
    """Kt_d = R Kt0 R^T (method.md section 3)."""
    R = array("R", R, (3, 3))
    if not np.allclose(R @ R.T, np.eye(3), atol=1e-9) or np.linalg.det(R) < 0:
        raise GraspInputError("R: not a rotation matrix")
    K = R @ array("Kt0", Kt0, (3, 3)) @ R.T
    return 0.5 * (K + K.T)


def dK_dkq(G, Kc, J, kq) -> np.ndarray:
    """dK/dkq_j = G Kc J e_j e_j^T J^T Kc G^T / kq_j^2, as an nq x 6 x 6 array."""
    G = array("G", G, (6, None))
    J = array("J", J, (G.shape[1], None))
    k = check_kq(kq, J.shape[1])
    B = G @ array("Kc", Kc, (G.shape[1], G.shape[1])) @ J      # 6 x nq
    return np.einsum("aj,bj->jab", B, B) / (k * k)[:, None, None]


def dK_dq(G, Kc, J, dJ, kq) -> np.ndarray:
    """dK/dq_s (nq x 6 x 6) with the object centre fixed and contacts moving with the fingers:
    dG/dq_s has rotation blocks S(dc_i/dq_s) = S(J_i e_s); dKc = -Kc (dJ Kq^-1 J^T + J Kq^-1 dJ^T) Kc.
    dJ: nq x 3nc x nq from kinematics.hand_jacobian_derivative."""
    G = array("G", G, (6, None))
    n = G.shape[1]
    J = array("J", J, (n, None))
    nq = J.shape[1]
    k = check_kq(kq, nq)
    Kc = array("Kc", Kc, (n, n))
    dJ = array("dJ", dJ, (nq, n, nq))
    nc = n // 3
    JKi = J / k
    KcG = Kc @ G.T                       # 3nc x 6
    out = np.empty((nq, 6, 6))
    for s in range(nq):
        dc = J[:, s].reshape(nc, 3)
        dG = np.zeros((6, n))
        dG[3:] = grasp_matrix(dc, np.zeros(3))[3:]
        M = dJ[s] @ JKi.T
        dKc = -Kc @ (M + M.T) @ Kc
        A = dG @ KcG
        out[s] = A + A.T + G @ dKc @ G.T
    return out


def _top2_axes(Kt):
    """Largest two eigenpairs of a symmetric 3x3 matrix in closed form (Smith 1961; scalar
    Python, several times faster than a LAPACK call at this size). Falls back to eigh when the
    two values are too close for the closed form to resolve the axes."""
    (a, b, c), (_, d, e), (_, _, f) = Kt.tolist()
    p1 = b * b + c * c + e * e
    qm = (a + d + f) / 3.0
    a0, d0, f0 = a - qm, d - qm, f - qm
    p = math.sqrt((a0 * a0 + d0 * d0 + f0 * f0 + 2.0 * p1) / 6.0)
    if p == 0.0:
        return None
    # det((A - q I) / p) / 2
    r = (a0 * (d0 * f0 - e * e) - b * (b * f0 - e * c) + c * (b * e - d0 * c)) / (2.0 * p ** 3)
    r = -1.0 if r < -1.0 else (1.0 if r > 1.0 else r)
    phi = math.acos(r) / 3.0
    l1 = qm + 2.0 * p * math.cos(phi)
    l3 = qm + 2.0 * p * math.cos(phi + 2.0 * math.pi / 3.0)
    l2 = 3.0 * qm - l1 - l3
    scale = max(abs(l1), abs(l3), 1e-300)
    if (l1 - l2) < 1e-6 * scale or (l2 - l3) < 1e-6 * scale:
        return None
    out = []
    for lam in (l1, l2):
        r0 = (a - lam, b, c)
        r1 = (b, d - lam, e)
        r2 = (c, e, f - lam)
        best, bn = None, -1.0
        for u, v in ((r0, r1), (r0, r2), (r1, r2)):
            w = (u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0])
            n2 = w[0] * w[0] + w[1] * w[1] + w[2] * w[2]
            if n2 > bn:
                best, bn = w, n2
        inv = 1.0 / math.sqrt(bn)
        out.append((best[0] * inv, best[1] * inv, best[2] * inv))
    return l1, l2, out[0], out[1]


class StiffnessTarget:
    """A desired Kt_d with its axes precomputed, for repeated eq. (3) errors in the loop."""

    def __init__(self, Kt_d):
        self.Kt_d = array("Kt_d", Kt_d, (3, 3))
        ax = stiffness_axes(self.Kt_d)
        if ax.values[1] <= 0:
            raise GraspInputError("Kt_d: the two largest principal values must be > 0")
        if ax.values[0] - ax.values[1] < 1e-9 * abs(ax.values[0]):
            raise GraspInputError("Kt_d: main axis undefined (two equal largest principal values)")
        self.u1 = ax.axes[:, 0].tolist()
        self.u2 = ax.axes[:, 1].tolist()
        self.ratio = float(ax.values[0] / ax.values[1])

    def error(self, Kt) -> StiffnessError:
        """theta1, theta2 (deg), beta and Ke (eq. 3) of the actual Kt against this target."""
        top = _top2_axes(Kt)
        if top is None:
            return stiffness_error(Kt, self.Kt_d)
        l1, l2, v1, v2 = top
        if l2 <= 0:
            raise GraspInputError("Kt: the two largest principal values must be > 0")
        u1, u2 = self.u1, self.u2
        c1 = abs(u1[0] * v1[0] + u1[1] * v1[1] + u1[2] * v1[2])
        c2 = abs(u2[0] * v2[0] + u2[1] * v2[1] + u2[2] * v2[2])
        t1 = math.degrees(math.acos(c1 if c1 < 1.0 else 1.0))
        t2 = math.degrees(math.acos(c2 if c2 < 1.0 else 1.0))
        beta = abs(self.ratio - l1 / l2)
        return StiffnessError(t1, t2, beta, t1 + 0.5 * t2 + 0.01 * beta)
