"""Signed distances between the hand's links and the object, and between links of different
fingers, with their derivatives (vectorised over all geom pairs).

Each geom and the object is a convex body with a signed distance function (box, capsule,
sphere) and a set of segments swept by a radius: a box its 12 edges (radius 0), a capsule its
axis, a sphere its centre (a segment of length 0). The distance of a pair is the smaller of
(the minimum of B's distance function along A's segments, less A's radius) and the reverse. The
distance function of a convex body is convex along a segment, and its minimum there is found
exactly among closed-form candidates (for a box: the ends, where a coordinate crosses a face
plane or zero, where two face distances are equal, and the stationary points of each smooth
piece; for a capsule or sphere core: the segment-segment closest points). So a separation is
exact, and so is a penetration of a sphere or capsule (the depth of its deepest core point).
Two overlapping boxes (a link and a cuboid object, or two links) take the minimum translation
depth of the separating-axis test instead (15 axes), which is what MuJoCo reports for them.

Derivatives: the witness (point p on A's segment, unit gradient n of B's distance function
there; for separating axes the support vertex, or the closest points of the two supporting
edges) gives d' = n . (v_A(p_A) - v_B(p_B)), the motion of the witness on each body;
link points move with their finger's joints (z_j x (p - o_j)), the object's with its estimate's
velocity (linear v_o, angular w_o): d' = grad_q . qdot + obj_lin . v_o + obj_ang . w_o."""
from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from .kinematics import Frames, _cross
from .link_geometry import BOX, CAPSULE, PALM, SPHERE, LinkGeometry
from .objects import Cuboid, Sphere

NEAR_M = 0.015      # pairs further apart than this by a cheap lower bound: the bound only, no witness
_FAR = Sphere(np.array([1e3, 0.0, 0.0]), 1e-3)    # the placeholder object of link-only distances


def _box_edges(h):
    """The 12 edges of a box of half-extents h (local frame), E x 2 x 3."""
    out = []
    for ax in range(3):
        o1, o2 = [a for a in range(3) if a != ax]
        for s1 in (-1, 1):
            for s2 in (-1, 1):
                e = np.zeros((2, 3))
                e[:, ax] = (-h[ax], h[ax])
                e[:, o1], e[:, o2] = s1 * h[o1], s2 * h[o2]
                out.append(e)
    return np.array(out)


def _local_segments(kind, size):
    """Segments (12 x 2 x 3, padded by repetition) and radius of a body."""
    if kind == BOX:
        return _box_edges(size), 0.0
    seg = np.zeros((2, 3))
    if kind == CAPSULE:
        seg[:, 2] = (-size[1], size[1])
    return np.repeat(seg[None], 12, axis=0), size[0]


# candidate parameters of the minimum of a box's distance function along a segment
_PAIRS = [(i, j, si, sj) for i, j in ((0, 1), (0, 2), (1, 2)) for si in (-1, 1) for sj in (-1, 1)]


def _subset_signs():
    """Rows (26 x 3): for every non-empty set of axes outside the box, and every side of each,
    the sign of that axis (0 = not outside)."""
    rows = []
    for S in ((0,), (1,), (2,), (0, 1), (0, 2), (1, 2), (0, 1, 2)):
        for signs in itertools.product((-1.0, 1.0), repeat=len(S)):
            r = [0.0, 0.0, 0.0]
            for k, sg in zip(S, signs):
                r[k] = sg
            rows.append(r)
    return np.array(rows)


_SUBSETS = _subset_signs()
_SAMPLES = np.linspace(0.0, 1.0, 5)     # along a segment, for the bound that prunes segments


def _div(n, d):
    with np.errstate(divide="ignore", invalid="ignore"):
        t = n / d
    return np.where(np.isfinite(t), t, 0.0)


_PI, _PJ, _PSI, _PSJ = (np.array(v) for v in zip(*_PAIRS))


def _box_candidates(a, u, h):
    """t in [0, 1] (.. x K) among which the minimum over t of the box distance at a + t u lies:
    the ends; where a coordinate reaches +-h (a face plane) or 0; where two face distances are
    equal (s_i L_i - h_i = s_j L_j - h_j, the kinks inside); and outside, with the axes of M
    outside on M's sides, the stationary point of d^2 = sum (M_i L_i - h_i)^2,
    t = sum (M_i h_i - M_i^2 a_i) u_i / sum M_i^2 u_i^2."""
    M, M2 = _SUBSETS, _SUBSETS ** 2
    num = np.concatenate([h - a, -h - a, -a,
                          h[..., _PI] - h[..., _PJ] - _PSI * a[..., _PI] + _PSJ * a[..., _PJ],
                          (h * u) @ M.T - (a * u) @ M2.T], axis=-1)
    den = np.concatenate([u, u, u, _PSI * u[..., _PI] - _PSJ * u[..., _PJ], (u * u) @ M2.T], axis=-1)
    t = _div(num, den)
    ends = np.zeros(a.shape[:-1] + (2,))
    ends[..., 1] = 1.0
    return np.clip(np.concatenate([ends, t], axis=-1), 0.0, 1.0)


def _core_candidates(a, u, hl):
    """t candidates for the distance from a + t u to the segment (0, 0, +-hl) (capsule core; hl = 0
    for a sphere): ends, the projections of the core's ends, the xy-stationary point, the
    points where the z coordinate reaches +-hl."""
    uu = (u * u).sum(axis=-1)
    c = [np.zeros_like(uu), np.ones_like(uu)]
    for z in (-hl, hl):
        e = np.zeros(a.shape)
        e[..., 2] = z
        c.append(_div(((e - a) * u).sum(axis=-1), uu))
        c.append(_div(z - a[..., 2], u[..., 2]))
    c.append(_div(-(a[..., 0] * u[..., 0] + a[..., 1] * u[..., 1]), u[..., 0] ** 2 + u[..., 1] ** 2))
    return np.clip(np.stack(c, axis=-1), 0.0, 1.0)


def _bounding_radius(kind, size):
    return np.where(kind == BOX, np.linalg.norm(size, axis=-1),
                    np.where(kind == CAPSULE, size[..., 0] + size[..., 1], size[..., 0]))


def _sdf_value(kind, size, L):
    """The value of _sdf_local alone (the same numbers, no gradient: where only the minimum
    is wanted, the gradient is taken at it afterwards)."""
    if (kind == BOX).all():
        return _box_sdf_value(L, size[:, None, :])
    d = np.empty(L.shape[:2])
    m = kind == BOX
    if m.any():
        d[m] = _box_sdf_value(L[m], size[m][:, None, :])
    m = ~m
    if m.any():
        hl = size[m, 1][:, None]
        v = L[m].copy()
        v[..., 2] -= np.clip(v[..., 2], -hl, hl)
        v *= v
        d[m] = np.sqrt(v[..., 0] + v[..., 1] + v[..., 2]) - size[m, 0][:, None]
    return d


def _sdf_local(kind, size, L):
    """Signed distance and unit local gradient of P bodies (kind P, size P x 3) at their local
    points L (P x N x 3)."""
    if (kind == BOX).all():
        return _box_sdf(L, size[:, None, :])
    d = np.empty(L.shape[:2])
    g = np.empty(L.shape)
    m = kind == BOX
    if m.any():
        d[m], g[m] = _box_sdf(L[m], size[m][:, None, :])
    m = ~m
    if m.any():
        hl = size[m, 1][:, None]                  # 0 for a sphere
        v = L[m].copy()
        v[..., 2] -= np.clip(v[..., 2], -hl, hl)
        n = np.sqrt((v * v).sum(axis=-1))
        d[m] = n - size[m, 0][:, None]
        g[m] = v / np.maximum(n, 1e-12)[..., None]
    return d, g


def segment_distance(seg_w, radius, kind, size, R, p, valid=None):
    """Minimum over P sets of world segments (P x E x 2 x 3, swept by radius P; `valid` P x E:
    the segments that count, default all - padding repeats a segment) of the signed distance of
    P bodies (kind, size, pose R, p): value (P), witness point on the segments (P x 3, world)
    and the body's unit gradient there (P x 3, world)."""
    a = (seg_w[:, :, 0] - p[:, None, :]) @ R
    u = (seg_w[:, :, 1] - seg_w[:, :, 0]) @ R
    pts = ~u.any(axis=(1, 2))
    if pts.any():
        # points (sphere centres): the distance function at the point itself
        d, g = _sdf_local(kind[pts], size[pts], a[pts, :1])
        out = (d[:, 0] - radius[pts], seg_w[pts, 0, 0], np.einsum("pab,pb->pa", R[pts], g[:, 0]))
        if pts.all():
            return out
        rest = segment_distance(seg_w[~pts], radius[~pts], kind[~pts], size[~pts], R[~pts], p[~pts],
                                None if valid is None else valid[~pts])
        return tuple(_merge(pts, x, y) for x, y in zip(out, rest))
    P, E = a.shape[:2]
    # only segments that can hold the minimum: the distance function is 1-Lipschitz, so along a
    # segment it is >= its least value at the samples less half their spacing
    f = _sdf_value(kind, size, (a[:, :, None, :] + _SAMPLES[:, None] * u[:, :, None, :])
                   .reshape(P, -1, 3)).reshape(P, E, len(_SAMPLES))
    lb = f.min(axis=2) - (0.5 / (len(_SAMPLES) - 1)) * np.sqrt((u * u).sum(axis=2))
    if valid is not None:
        lb = np.where(valid, lb, np.inf)
    keep = lb <= f.min(axis=(1, 2))[:, None]
    # the kept segments of each row in the order of their bound, packed (row, slot) -> entry
    order = np.argsort(lb, axis=1)
    cnt = keep.sum(axis=1)
    k = int(cnt.max())
    rows, slot = np.nonzero(np.arange(k)[None, :] < cnt[:, None])
    edge = order[rows, slot]
    ae, ue = a[rows, edge], u[rows, edge]
    de, Le, ge = np.empty(len(rows)), np.empty((len(rows), 3)), np.empty((len(rows), 3))
    box = kind[rows] == BOX
    # each entry's minimum among its closed-form candidates (the first one where tied)
    for m, cand in ((box, lambda am, um, sm: _box_candidates(am, um, sm)),
                    (~box, lambda am, um, sm: _core_candidates(am, um, sm[:, 1]))):
        if not m.any():
            continue
        am, um, sm = ae[m], ue[m], size[rows[m]]
        t = cand(am, um, sm)                                        # N x K
        L = am[:, None, :] + t[..., None] * um[:, None, :]
        d = _sdf_value(kind[rows[m]], sm, L)
        i = d.argmin(axis=1)
        r = np.arange(len(i))
        de[m], Le[m] = d[r, i], L[r, i]
        ge[m] = _sdf_local(kind[rows[m]], sm, Le[m][:, None, :])[1][:, 0]
    D = np.full((P, k), np.inf)
    D[rows, slot] = de
    j = D.argmin(axis=1)
    ent = np.full((P, k), -1)
    ent[rows, slot] = np.arange(len(rows))
    e = ent[np.arange(P), j]
    return D[np.arange(P), j] - radius, p + np.einsum("pab,pb->pa", R, Le[e]), np.einsum("pab,pb->pa", R, ge[e])


def _merge(m, x_m, x_rest):
    out = np.empty((len(m),) + x_m.shape[1:])
    out[m], out[~m] = x_m, x_rest
    return out


def box_box_penetration(RA, cA, hA, RB, cB, hB):
    """Separating-axis test of P box pairs (rotations P x 3 x 3, centres, half-extents P x 3): the
    minimum translation depth (> 0 = overlap; MuJoCo's box-box contact depth) over the 15 axes,
    the unit axis from B towards A, and the witness points on the body that carries them (A for
    a face of B or an edge pair, B for a face of A): p_own on the moving side, p_other where the
    other body is, so that depth' = -n . (v_own(p_own) - v_other(p_other)); own_is_A per pair."""
    P = len(cA)
    ax = np.concatenate([RA.transpose(0, 2, 1), RB.transpose(0, 2, 1),
                         _cross(RA.transpose(0, 2, 1)[:, :, None, :], RB.transpose(0, 2, 1)[:, None, :, :]).reshape(P, 9, 3)],
                        axis=1)                                             # P x 15 x 3
    nrm = np.sqrt((ax * ax).sum(axis=2))
    ok = nrm > 1e-9
    ax = ax / np.where(ok, nrm, 1.0)[..., None]
    projA = np.abs(np.einsum("pka,pai->pki", ax, RA))                      # |n . RA_i|
    projB = np.abs(np.einsum("pka,pai->pki", ax, RB))
    sep = np.einsum("pka,pa->pk", ax, cA - cB)
    overlap = (projA * hA[:, None, :]).sum(axis=2) + (projB * hB[:, None, :]).sum(axis=2) - np.abs(sep)
    overlap = np.where(ok, overlap, np.inf)
    k = overlap.argmin(axis=1)
    r = np.arange(P)
    depth = overlap[r, k]
    n = ax[r, k] * np.where(sep[r, k] >= 0, 1.0, -1.0)[:, None]             # from B to A
    sA = np.where(np.einsum("pa,pai->pi", n, RA) >= 0, 1.0, -1.0)           # A's support along -n: -sA
    sB = np.where(np.einsum("pa,pai->pi", n, RB) >= 0, 1.0, -1.0)           # B's support along +n: +sB
    vA = cA - np.einsum("pai,pi->pa", RA, sA * hA)                          # vertex of A deepest into B
    vB = cB + np.einsum("pai,pi->pa", RB, sB * hB)
    p_own, p_other = vA.copy(), vA.copy()
    own_is_A = np.ones(P, dtype=bool)
    faceA = k < 3
    p_own[faceA], p_other[faceA], own_is_A[faceA] = vB[faceA], vB[faceA], False
    edge = np.nonzero(k >= 6)[0]
    if len(edge):
        i, j = (k[edge] - 6) // 3, (k[edge] - 6) % 3
        uA, uB = RA[edge, :, i], RB[edge, :, j]
        # the supporting edges: through the support vertices, free along their own axis
        eA = vA[edge] + uA * (sA[edge, i] * hA[edge, i])[:, None]
        eB = vB[edge] - uB * (sB[edge, j] * hB[edge, j])[:, None]
        w0 = eA - eB
        b = (uA * uB).sum(axis=1)
        dd, ee = (uA * w0).sum(axis=1), (uB * w0).sum(axis=1)
        den = np.maximum(1.0 - b * b, 1e-12)
        tA = np.clip((b * ee - dd) / den, -hA[edge, i], hA[edge, i])
        tB = np.clip((ee - b * dd) / den, -hB[edge, j], hB[edge, j])
        p_own[edge], p_other[edge] = eA + uA * tA[:, None], eB + uB * tB[:, None]
    n_own = np.where(own_is_A[:, None], n, -n)
    return depth, n_own, p_own, p_other, own_is_A


def _box_sdf_value(L, h):
    """The value of _box_sdf alone (the same numbers)."""
    qd = np.abs(L) - h
    o = np.maximum(qd, 0.0)
    o *= o
    q0, q1, q2 = qd[..., 0], qd[..., 1], qd[..., 2]
    # sums and maxima over the 3 coordinates written out (numpy's reduce over a short last axis
    # is several times slower), in the order of .sum()/.max()
    return np.sqrt(o[..., 0] + o[..., 1] + o[..., 2]) + np.minimum(np.maximum(np.maximum(q0, q1), q2), 0.0)


def _box_sdf(L, h):
    """Box distance function and its local gradient at local points L (.. x 3), half-extents h."""
    qd = np.abs(L) - h
    outside = np.maximum(qd, 0.0)
    no = np.sqrt((outside * outside).sum(axis=-1))
    ax = np.argmax(qd, axis=-1)
    inside = np.take_along_axis(qd, ax[..., None], axis=-1)[..., 0]
    d = no + np.minimum(inside, 0.0)
    sgn = np.sign(L)
    go = outside * sgn / np.maximum(no, 1e-15)[..., None]
    gi = (ax[..., None] == np.arange(3)) * sgn
    return d, np.where((no > 0)[..., None], go, gi)


@dataclass(eq=False)
class Distances:
    """Pair distances and the derivative pieces (P pairs)."""
    d: np.ndarray           # P signed distances (m), < 0 = overlap
    grad_q: np.ndarray      # P x nq: d' from the joints, the object held still
    obj_lin: np.ndarray     # P x 3: d' per unit object velocity (palm frame)
    obj_ang: np.ndarray     # P x 3: d' per unit object angular velocity, about the object centre
    _finish: object = None  # computes the three derivatives above when they were deferred

    def complete(self) -> "Distances":
        """The derivatives filled in (when `distances` was asked for the values alone)."""
        if self._finish is not None:
            self._finish()
            self._finish = None
        return self


class LinkClearance:
    """The pairs to watch for a grasp: every link geom against the object except `exempt` geoms
    (the contacting fingertips), and every geom pair on different fingers or finger/palm that at
    least one `moving` finger can change (not parent-child, not excluded in the file).

    All pairs are computed in one batch (`distances`): the object is body G after the G link
    geoms, the object pairs come first (in `object_geoms` order), then the link pairs; each pair
    is bounded cheaply, and only the near ones get exact distances, both directions (A's segments
    in B's distance function and the reverse) in a single call of segment_distance."""

    def __init__(self, geom: LinkGeometry, hand, moving_fingers, exempt_geoms=(), near_m: float = NEAR_M):
        """near_m: pairs whose cheap bound is at least this far apart are not computed exactly
        (a user that only needs the pairs closer than a distance passes that distance)."""
        self.geom, self.hand = geom, hand
        self.near_m = float(near_m)
        G = geom.n
        segs, radii = zip(*(_local_segments(k, s) for k, s in zip(geom.kind, geom.size)))
        self._segments = np.array(segs)            # G x 12 x 2 x 3 local
        self._radius = np.array(radii)
        self._bound = _bounding_radius(geom.kind, geom.size)
        moving = np.isin(geom.finger, list(moving_fingers))
        self.object_geoms = np.array([g for g in range(G) if g not in set(exempt_geoms)], dtype=int)
        pairs = [(a, b) for a in range(G) for b in range(a + 1, G)
                 if geom.finger[a] != geom.finger[b] and (moving[a] or moving[b]) and not geom.skipped(a, b)]
        self.pairs = np.array(pairs, dtype=int).reshape(-1, 2)
        self.nq = hand.nq
        ch = hand.compiled
        self._qi = ch.q_index                      # finger x level -> q index (nq = padding)
        self._obj_cache = None
        # every pair as bodies (A, B); body G is the object
        No = len(self.object_geoms)
        self._n_obj = No
        self._pa = np.concatenate([self.object_geoms, self.pairs[:, 0]])
        self._pb = np.concatenate([np.full(No, G), self.pairs[:, 1]])
        self._finger_all = np.append(geom.finger, PALM)     # the object moves with no joint
        self._level_all = np.append(geom.level, -1)
        self._valid = np.zeros((G + 1, 12), dtype=bool)     # a capsule or sphere: one segment
        self._valid[:G] = np.where((geom.kind == BOX)[:, None], True, np.arange(12) == 0)

    def pair_names(self):
        n = self.geom.body
        return [f"{n[a]} - {n[b]}" for a, b in self.pairs]

    def object_names(self):
        return [self.geom.body[g] for g in self.object_geoms]

    # --- geometry at a configuration ---
    def geom_poses(self, fr: Frames):
        """World rotation and position of every geom."""
        geom = self.geom
        G = geom.n
        R = np.empty((G, 3, 3))
        p = np.empty((G, 3))
        palm = geom.finger == PALM
        R[palm], p[palm] = geom.local[palm, :3, :3], geom.local[palm, :3, 3]
        f, k = geom.finger[~palm], geom.level[~palm]
        W = fr.W[f, k + 1]
        R[~palm] = W @ geom.local[~palm, :3, :3]
        p[~palm] = fr.o[f, k] + np.einsum("gab,gb->ga", W, geom.local[~palm, :3, 3])
        return R, p

    def _object_body(self, obj):
        """kind, size, rotation, centre, local segments, radius of the object."""
        if isinstance(obj, Sphere):
            return (SPHERE, np.array([obj.radius_m, 0.0, 0.0]), np.eye(3), obj.center,
                    _local_segments(SPHERE, np.array([obj.radius_m, 0.0, 0.0]))[0], obj.radius_m)
        if isinstance(obj, Cuboid):
            key = tuple(obj.half_extents_m)
            if self._obj_cache is None or self._obj_cache[0] != key:
                self._obj_cache = (key, _box_edges(obj.half_extents_m))
            return BOX, obj.half_extents_m, obj.pose[:3, :3], obj.pose[:3, 3], self._obj_cache[1], 0.0
        raise TypeError("link clearance: the object needs a surface (sphere or cuboid)")

    @staticmethod
    def _lower_bound(ka, sa, Ra, pa, ba, kb, sb, Rb, pb, bb):
        """A lower bound of the distance of bodies A and B (P pairs): each one's distance function
        at the other's centre less the other's bounding radius (distance functions are
        1-Lipschitz), the larger of the two."""
        da = _sdf_value(ka, sa, ((pb - pa)[:, None, :] @ Ra))[:, 0] - bb
        db = _sdf_value(kb, sb, ((pa - pb)[:, None, :] @ Rb))[:, 0] - ba
        return np.maximum(da, db)

    def _point_grad_q(self, fr: Frames, g, pts):
        """P x 3 x nq velocity Jacobian of world points rigidly on bodies g (palm, object: 0)."""
        P = len(g)
        Jp = np.zeros((P, 3, self.nq + 1))
        f, lev = self._finger_all[g], self._level_all[g]
        nl = self._qi.shape[1]
        for s in range(nl):
            m = (f != PALM) & (lev >= s)
            if not m.any():
                continue
            z, o = fr.z[f[m], s], fr.o[f[m], s]
            col = _cross(z, pts[m] - o)
            Jp[np.nonzero(m)[0], :, self._qi[f[m], s]] = col
        return Jp[:, :, :self.nq]

    def distances(self, fr: Frames, obj, poses=None, derivatives: bool = True) -> Distances:
        """Every watched pair: the object pairs (`object_geoms` order), then the link pairs
        (`pairs` order). Pairs further apart than `near_m` by the cheap bound: the bound itself, no
        derivative. Exact: the smaller of the two directions (A's segments in B's distance
        function, ties to it, and the reverse; a sphere object only its centre in each link's,
        which is exact); overlapping boxes the separating-axis depth, as MuJoCo measures.
        obj None: the link pairs only (the object rows are +inf). derivatives False: the
        derivative rows stay zero until `complete()` (the same numbers, computed only if asked)."""
        R, p = poses if poses is not None else self.geom_poses(fr)
        geom, G, No = self.geom, self.geom.n, self._n_obj
        ok, osz, oR, op, osamp, orad = self._object_body(_FAR if obj is None else obj)
        kind = np.append(geom.kind, ok)
        size = np.vstack([geom.size, osz])
        Rall = np.concatenate([R, oR[None]])
        pall = np.vstack([p, op])
        radius = np.append(self._radius, orad)
        bound = np.append(self._bound, _bounding_radius(ok, osz))
        A, B = self._pa, self._pb
        Pall = len(A)
        out = Distances(self._lower_bound(kind[A], size[A], Rall[A], pall[A], bound[A],
                                          kind[B], size[B], Rall[B], pall[B], bound[B]),
                        np.zeros((Pall, self.nq)), np.zeros((Pall, 3)), np.zeros((Pall, 3)))
        if obj is None:
            out.d[:No] = np.inf
        near = np.nonzero(out.d < self.near_m)[0]
        if len(near) == 0:
            return out
        a, b = A[near], B[near]
        P = len(near)
        segs = np.concatenate([self._segments, osamp[None]])
        seg_w = np.einsum("gab,gesb->gesa", Rall, segs) + pall[:, None, None, :]
        valid = self._valid.copy()
        valid[G] = True if ok == BOX else (np.arange(12) == 0)
        # direction 1 (A's segments in B's function) and 2 (the reverse), in one batch; a sphere
        # object has no direction 1 (its centre in each link's function is the exact distance)
        d1rows = np.nonzero(~((b == G) & (ok == SPHERE)))[0]
        own = np.concatenate([a[d1rows], b])
        other = np.concatenate([b[d1rows], a])
        dd, ww, nn = segment_distance(seg_w[own], radius[own], kind[other], size[other], Rall[other], pall[other],
                                      valid[own])
        n1 = len(d1rows)
        d1 = np.full(P, np.inf)
        d1[d1rows] = dd[:n1]
        d2 = dd[n1:]
        use1 = d1 <= d2
        i_dir = np.where(use1, np.searchsorted(d1rows, np.arange(P)), n1 + np.arange(P))
        d = dd[i_dir]
        w_own = ww[i_dir]
        w_other = w_own.copy()
        n = nn[i_dir]
        own_b, other_b = own[i_dir], other[i_dir]
        bb = np.nonzero((kind[a] == BOX) & (kind[b] == BOX) & (d < 0))[0]
        if len(bb):
            # overlapping boxes: the minimum translation (separating axes), as MuJoCo measures
            ab, bb_ = a[bb], b[bb]
            dep, n2, po_, pt_, own_a = box_box_penetration(Rall[ab], pall[ab], size[ab], Rall[bb_], pall[bb_], size[bb_])
            d[bb], n[bb], w_own[bb], w_other[bb] = -dep, n2, po_, pt_
            own_b[bb] = np.where(own_a, ab, bb_)
            other_b[bb] = np.where(own_a, bb_, ab)
        out.d[near] = d

        def finish():
            # d' = n . (v_own(w_own) - v_other(w_other)); the object's points move with (v_o, w_o)
            Jp = self._point_grad_q(fr, np.concatenate([own_b, other_b]), np.concatenate([w_own, w_other]))
            out.grad_q[near] = np.einsum("pa,pak->pk", n, Jp[:P] - Jp[P:])
            so = (own_b == G).astype(float) - (other_b == G)
            out.obj_lin[near] = so[:, None] * n
            w_obj = np.where((own_b == G)[:, None], w_own, w_other)
            out.obj_ang[near] = _cross(w_obj - op, out.obj_lin[near])

        if derivatives:
            finish()
        else:
            out._finish = finish
        return out

    def object_distances(self, fr: Frames, obj, poses=None) -> Distances:
        """Every watched link geom against the object (the first rows of `distances`)."""
        return self._rows(self.distances(fr, obj, poses), slice(0, self._n_obj))

    def link_distances(self, fr: Frames, poses=None) -> Distances:
        """Every watched pair of geoms on different fingers (or finger and palm): the last rows
        of `distances`, computed with no object."""
        return self._rows(self.distances(fr, None, poses), slice(self._n_obj, None))

    @staticmethod
    def _rows(dist: Distances, rows) -> Distances:
        return Distances(dist.d[rows], dist.grad_q[rows], dist.obj_lin[rows], dist.obj_ang[rows])
