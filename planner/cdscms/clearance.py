"""Signed distances between the hand's links and the object, and between links of different
fingers, with their derivatives (vectorised over all geom pairs).

Each geom and the object is a convex body with a signed distance function (box, capsule,
sphere) and a set of sample points swept by a radius (sphere: its centre and radius; capsule:
points along its segment and its radius; box: its corners and points along its edges, radius 0).
The distance of a pair is the smaller of (samples of A in the distance function of B) and the
reverse. For a sphere against anything this is exact; for boxes it is exact when a vertex or
edge point is the deepest point, and otherwise it under-estimates a penetration by at most the
sampling gap (edges sampled every <= 5 mm). It is an under-estimate of the separation of two
convex bodies in no case worse than that gap.

Derivatives: the witness (sample point p, unit gradient n of the other body's distance function
there) gives d' = n . (v_A(p) - v_B(p)), the motion of p on its own body relative to the other;
link points move with their finger's joints (z_j x (p - o_j)), the object's with its estimate's
velocity (linear v_o, angular w_o): d' = grad_q . qdot + obj_lin . v_o + obj_ang . w_o."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .kinematics import Frames, _cross
from .link_geometry import BOX, CAPSULE, PALM, SPHERE, LinkGeometry
from .objects import Cuboid, Sphere

EDGE_SPACING_M = 0.005
EDGE_POINTS_MAX = 9   # per edge (long edges, e.g. the palm's 113 mm: every 14 mm)
CAPSULE_SAMPLES = 5
NEAR_M = 0.02       # pairs whose bounding spheres are further apart than this: bound only, no witness


def _box_samples(h, spacing=EDGE_SPACING_M):
    """Corners and points along the 12 edges of a box of half-extents h (local frame)."""
    pts = []
    for ax in range(3):
        n = min(max(2, int(np.ceil(2 * h[ax] / spacing)) + 1), EDGE_POINTS_MAX)
        t = np.linspace(-h[ax], h[ax], n)
        o1, o2 = [a for a in range(3) if a != ax]
        for s1 in (-1, 1):
            for s2 in (-1, 1):
                p = np.zeros((n, 3))
                p[:, ax], p[:, o1], p[:, o2] = t, s1 * h[o1], s2 * h[o2]
                pts.append(p)
    return np.unique(np.round(np.concatenate(pts), 12), axis=0)


def _local_samples(kind, size):
    if kind == SPHERE:
        return np.zeros((1, 3)), size[0]
    if kind == CAPSULE:
        p = np.zeros((CAPSULE_SAMPLES, 3))
        p[:, 2] = np.linspace(-size[1], size[1], CAPSULE_SAMPLES)
        return p, size[0]
    return _box_samples(size), 0.0


def _padded(sets):
    """Pad point sets to one length by repeating their first point (the min is unchanged)."""
    S = max(len(p) for p in sets)
    out = np.empty((len(sets), S, 3))
    for i, p in enumerate(sets):
        out[i, :len(p)], out[i, len(p):] = p, p[0]
    return out


def _bounding_radius(kind, size):
    return np.where(kind == BOX, np.linalg.norm(size, axis=-1),
                    np.where(kind == CAPSULE, size[..., 0] + size[..., 1], size[..., 0]))


def sdf(kind, size, R, p, points):
    """Signed distance and unit world gradient of P bodies at their P x S points (world).
    kind, size (P x 3), R (P x 3 x 3), p (P x 3): the bodies' type and pose."""
    L = (points - p[:, None, :]) @ R                               # body-local
    if (kind == BOX).all():
        d, g = _box_sdf(L, size[:, None, :])
        return d, g @ R.transpose(0, 2, 1)
    d = np.empty(L.shape[:2])
    g = np.empty(L.shape)
    # sphere
    m = kind == SPHERE
    if m.any():
        n = np.linalg.norm(L[m], axis=2)
        d[m] = n - size[m, 0][:, None]
        g[m] = L[m] / np.maximum(n, 1e-12)[..., None]
    m = kind == CAPSULE
    if m.any():
        hl = size[m, 1][:, None]
        v = L[m].copy()
        v[..., 2] -= np.clip(v[..., 2], -hl, hl)
        n = np.linalg.norm(v, axis=2)
        d[m] = n - size[m, 0][:, None]
        g[m] = v / np.maximum(n, 1e-12)[..., None]
    m = kind == BOX
    if m.any():
        d[m], g[m] = _box_sdf(L[m], size[m][:, None, :])
    return d, g @ R.transpose(0, 2, 1)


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


class LinkClearance:
    """The pairs to watch for a grasp: every link geom against the object except `exempt` geoms
    (the contacting fingertips), and every geom pair on different fingers or finger/palm that at
    least one `moving` finger can change (not parent-child, not excluded in the file)."""

    def __init__(self, geom: LinkGeometry, hand, moving_fingers, exempt_geoms=()):
        self.geom, self.hand = geom, hand
        G = geom.n
        samples, radii = zip(*(_local_samples(k, s) for k, s in zip(geom.kind, geom.size)))
        self._samples = _padded(samples)           # G x S x 3 local
        self._count = np.array([len(p) for p in samples])
        self._radius = np.array(radii)
        self._bound = _bounding_radius(geom.kind, geom.size)
        moving = np.isin(geom.finger, list(moving_fingers))
        self.object_geoms = np.array([g for g in range(G) if g not in set(exempt_geoms)])
        pairs = [(a, b) for a in range(G) for b in range(a + 1, G)
                 if geom.finger[a] != geom.finger[b] and (moving[a] or moving[b]) and not geom.skipped(a, b)]
        self.pairs = np.array(pairs, dtype=int).reshape(-1, 2)
        self.nq = hand.nq
        ch = hand.compiled
        self._qi = ch.q_index                      # finger x level -> q index (nq = padding)
        self._obj_cache = None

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
        if isinstance(obj, Sphere):
            return SPHERE, np.array([obj.radius_m, 0, 0]), np.eye(3), obj.center, np.zeros((1, 3)), obj.radius_m
        if isinstance(obj, Cuboid):
            key = tuple(obj.half_extents_m)
            if self._obj_cache is None or self._obj_cache[0] != key:
                self._obj_cache = (key, _box_samples(obj.half_extents_m))
            return BOX, obj.half_extents_m, obj.pose[:3, :3], obj.pose[:3, 3], self._obj_cache[1], 0.0
        raise TypeError("link clearance: the object needs a surface (sphere or cuboid)")

    def _point_grad_q(self, fr: Frames, g, pts):
        """P x 3 x nq velocity Jacobian of world points rigidly on geoms g (palm: 0)."""
        P = len(g)
        Jp = np.zeros((P, 3, self.nq + 1))
        f, lev = self.geom.finger[g], self.geom.level[g]
        nl = self._qi.shape[1]
        for s in range(nl):
            m = (f != PALM) & (lev >= s)
            if not m.any():
                continue
            z, o = fr.z[f[m], s], fr.o[f[m], s]
            col = _cross(z, pts[m] - o)
            Jp[np.nonzero(m)[0], :, self._qi[f[m], s]] = col
        return Jp[:, :, :self.nq]

    def object_distances(self, fr: Frames, obj, poses=None) -> Distances:
        """Every watched link geom against the object (pairs further apart than NEAR_M by their
        bounding spheres: the bound itself, no derivative)."""
        R, p = poses if poses is not None else self.geom_poses(fr)
        gall = self.object_geoms
        ok, osz, oR, op, osamp, orad = self._object_body(obj)
        Pall = len(gall)
        bound = np.linalg.norm(p[gall] - op, axis=1) - self._bound[gall] - _bounding_radius(ok, osz)
        out = Distances(bound.copy(), np.zeros((Pall, self.nq)), np.zeros((Pall, 3)), np.zeros((Pall, 3)))
        near = np.nonzero(bound < NEAR_M)[0]
        if len(near) == 0:
            return out
        g = gall[near]
        P = len(g)
        S = int(self._count[g].max())
        # A = link samples in the object's distance function
        pts_a = self._samples[g, :S] @ R[g].transpose(0, 2, 1) + p[g][:, None, :]
        da, na = sdf(np.full(P, ok), np.tile(osz, (P, 1)), np.tile(oR, (P, 1, 1)), np.tile(op, (P, 1)), pts_a)
        da -= self._radius[g][:, None]
        # B = object samples in each link's distance function
        pts_b = np.broadcast_to(osamp @ oR.T + op, (P,) + osamp.shape)
        db, nb = sdf(self.geom.kind[g], self.geom.size[g], R[g], p[g], pts_b)
        db -= orad
        ia, ib = da.argmin(axis=1), db.argmin(axis=1)
        r = np.arange(P)
        va, vb = da[r, ia], db[r, ib]
        use_a = va <= vb
        d = np.where(use_a, va, vb)
        w = np.where(use_a[:, None], pts_a[r, ia], pts_b[r, ib])
        n = np.where(use_a[:, None], na[r, ia], nb[r, ib])
        Jp = self._point_grad_q(fr, g, w)
        # link sample in object: d' = n.(v_link - v_obj); object sample in link: n.(v_obj - v_link)
        s = np.where(use_a, 1.0, -1.0)
        out.d[near] = d
        out.grad_q[near] = s[:, None] * np.einsum("pa,pak->pk", n, Jp)
        out.obj_lin[near] = -s[:, None] * n
        # v_obj(w) = v_o + w_o x (w - po): c . (w_o x r) = w_o . (r x c)
        out.obj_ang[near] = _cross(w - op, out.obj_lin[near])
        return out

    def link_distances(self, fr: Frames, poses=None) -> Distances:
        """Every watched pair of geoms on different fingers (or finger and palm); pairs further
        apart than NEAR_M by their bounding spheres: the bound, no derivative."""
        R, p = poses if poses is not None else self.geom_poses(fr)
        Pall = len(self.pairs)
        out = Distances(np.zeros(Pall), np.zeros((Pall, self.nq)), np.zeros((Pall, 3)), np.zeros((Pall, 3)))
        if Pall == 0:
            return out
        a, b = self.pairs[:, 0], self.pairs[:, 1]
        out.d[:] = np.linalg.norm(p[a] - p[b], axis=1) - self._bound[a] - self._bound[b]
        near = np.nonzero(out.d < NEAR_M)[0]
        if len(near) == 0:
            return out
        self._pairs_exact(fr, R, p, a[near], b[near], near, out)
        return out

    def _pairs_exact(self, fr, R, p, a, b, rows, out):
        P = len(a)
        Sa, Sb = int(self._count[a].max()), int(self._count[b].max())
        kind, size, smp = self.geom.kind, self.geom.size, self._samples
        wa = smp[a, :Sa] @ R[a].transpose(0, 2, 1) + p[a][:, None, :]
        wb = smp[b, :Sb] @ R[b].transpose(0, 2, 1) + p[b][:, None, :]
        dab, nab = sdf(kind[b], size[b], R[b], p[b], wa)       # a's samples in b
        dab -= self._radius[a][:, None]
        dba, nba = sdf(kind[a], size[a], R[a], p[a], wb)
        dba -= self._radius[b][:, None]
        i1, i2 = dab.argmin(axis=1), dba.argmin(axis=1)
        r = np.arange(P)
        v1, v2 = dab[r, i1], dba[r, i2]
        use1 = v1 <= v2
        w = np.where(use1[:, None], wa[r, i1], wb[r, i2])
        n = np.where(use1[:, None], nab[r, i1], nba[r, i2])
        own = np.where(use1, a, b)          # the body the sample point is on
        other = np.where(use1, b, a)
        out.d[rows] = np.where(use1, v1, v2)
        out.grad_q[rows] = np.einsum("pa,pak->pk", n, self._point_grad_q(fr, own, w) - self._point_grad_q(fr, other, w))
