"""Grasped objects: sphere and cuboid (the paper generalises real objects to these), plus a bare
centre (radial normals, no surface). Fingertips are spheres of radius r_s; a fingertip touches
the object when its centre is closer than r_s to the surface."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ._validate import GraspInputError, array, scalar, transform


def _unchecked(cls, **fields):
    """An instance of the frozen dataclass cls with fields already checked (no __post_init__)."""
    obj = object.__new__(cls)
    for k, v in fields.items():
        object.__setattr__(obj, k, v)
    return obj


# a cuboid's faces by name, in its own axes: "+x" -> (axis 0, outward sign +1), ... "-z" -> (2, -1)
CUBOID_FACE_AXES = {f"{s}{a}": (k, 1.0 if s == "+" else -1.0) for k, a in enumerate("xyz") for s in "+-"}


def face_contact_residuals(points_local, faces, half_extents_m, offset_m, margin_m: float, clip: bool = True):
    """The face contact model of a cuboid, shared by the planner's grasp synthesis and pose
    estimate and the simulated hand's grasp placement: contact i touches face `faces[i]` (a
    CUBOID_FACE_AXES name) at the point `points_local[i]` (in the cuboid's axes, from its centre).

    Returns (gap, outside): gap_i = the point's height above the face's plane minus `offset_m[i]`
    (0: the point lies offset_m outside the face, e.g. a fingertip sphere's centre at its radius);
    outside_i (2 values) = how far the point's projection lies beyond the face's edges moved
    `margin_m` inwards (0 inside; with clip=False the signed excess, < 0 inside: for a solve that
    bounds it by a slack instead of meeting the kink of max(0, .))."""
    p = np.atleast_2d(np.asarray(points_local, float))
    h = np.asarray(half_extents_m, float)
    off = np.broadcast_to(np.asarray(offset_m, float), (len(faces),))
    gap, outside = np.empty(len(faces)), np.empty((len(faces), 2))
    for i, f in enumerate(faces):
        k, sgn = CUBOID_FACE_AXES[f]
        others = [j for j in range(3) if j != k]
        gap[i] = sgn * p[i, k] - h[k] - off[i]
        excess = np.abs(p[i, others]) - (h[others] - margin_m)
        outside[i] = np.maximum(excess, 0.0) if clip else excess
    return gap, outside


@dataclass(frozen=True, eq=False)
class Sphere:
    center: np.ndarray        # 3, palm frame (m)
    radius_m: float
    mass_kg: float = 0.0

    def __post_init__(self):
        object.__setattr__(self, "center", array("sphere.center", self.center, (3,)))
        object.__setattr__(self, "radius_m", scalar("sphere.radius", self.radius_m, positive=True))
        object.__setattr__(self, "mass_kg", scalar("sphere.mass", self.mass_kg, nonnegative=True))

    @property
    def pose(self) -> np.ndarray:
        T = np.eye(4)
        T[:3, 3] = self.center
        return T

    def moved(self, pose) -> "Sphere":
        return Sphere(array("pose", pose, (4, 4))[:3, 3], self.radius_m, self.mass_kg)

    def moved_fast(self, pose: np.ndarray) -> "Sphere":
        """moved() without argument checks, for a pose the planner computed itself (the
        optimiser's inner loop, where the checks cost as much as a distance evaluation)."""
        return _unchecked(Sphere, center=np.array(pose[:3, 3], dtype=float), radius_m=self.radius_m,
                          mass_kg=self.mass_kg)

    def signed_distance(self, points) -> np.ndarray:
        p = array("points", points, (None, 3))
        return np.linalg.norm(p - self.center, axis=1) - self.radius_m

    def inward_normals(self, points) -> np.ndarray:
        return _radial(self.center, points)

    def inward_normals_fast(self, points: np.ndarray) -> np.ndarray:
        """inward_normals without argument checks (the model's evaluation loop)."""
        return _radial_fast(self.center, points)

    def closest_surface_points(self, points) -> np.ndarray:
        p = array("points", points, (None, 3))
        return self.center - self.radius_m * _radial(self.center, p)


@dataclass(frozen=True, eq=False)
class Cuboid:
    pose: np.ndarray          # 4x4 palm_T_object (centre and axes)
    half_extents_m: np.ndarray  # 3
    mass_kg: float = 0.0

    def __post_init__(self):
        object.__setattr__(self, "pose", transform("cuboid.pose", self.pose))
        h = array("cuboid.half_extents", self.half_extents_m, (3,))
        if np.any(h <= 0):
            raise GraspInputError(f"cuboid.half_extents: must all be > 0, got {h.tolist()}")
        object.__setattr__(self, "half_extents_m", h)
        object.__setattr__(self, "mass_kg", scalar("cuboid.mass", self.mass_kg, nonnegative=True))

    @property
    def center(self) -> np.ndarray:
        return self.pose[:3, 3]

    def moved(self, pose) -> "Cuboid":
        return Cuboid(pose, self.half_extents_m, self.mass_kg)

    def moved_fast(self, pose: np.ndarray) -> "Cuboid":
        """moved() without argument checks (see Sphere.moved_fast)."""
        return _unchecked(Cuboid, pose=np.array(pose, dtype=float), half_extents_m=self.half_extents_m,
                          mass_kg=self.mass_kg)

    def _local(self, points):
        p = array("points", points, (None, 3))
        return (p - self.pose[:3, 3]) @ self.pose[:3, :3]

    def signed_distance(self, points) -> np.ndarray:
        d = np.abs(self._local(points)) - self.half_extents_m
        outside = np.linalg.norm(np.maximum(d, 0.0), axis=1)
        return outside + np.minimum(d.max(axis=1), 0.0)

    def _nearest_face(self, pl):
        # face whose plane is nearest the point (inside or outside): largest |p_i| - h_i
        axis = np.argmax(np.abs(pl) - self.half_extents_m, axis=1)
        sign = np.where(pl[np.arange(len(pl)), axis] >= 0, 1.0, -1.0)
        return axis, sign

    def inward_normals(self, points) -> np.ndarray:
        """Minus the outward normal of the face nearest each point."""
        pl = self._local(points)
        axis, sign = self._nearest_face(pl)
        n_local = np.zeros_like(pl)
        n_local[np.arange(len(pl)), axis] = -sign
        return n_local @ self.pose[:3, :3].T

    def inward_normals_fast(self, points: np.ndarray) -> np.ndarray:
        return self.inward_normals(points)

    def closest_surface_points(self, points) -> np.ndarray:
        pl = self._local(points)
        h = self.half_extents_m
        inside = np.all(np.abs(pl) <= h, axis=1)
        cp = np.clip(pl, -h, h)
        axis, sign = self._nearest_face(pl)
        rows = np.nonzero(inside)[0]
        cp[rows, axis[rows]] = sign[rows] * h[axis[rows]]
        return cp @ self.pose[:3, :3].T + self.pose[:3, 3]


@dataclass(frozen=True, eq=False)
class CenterOnly:
    """Only the object centre is known: normals are radial (towards the centre); no surface."""
    center: np.ndarray
    mass_kg: float = 0.0

    def __post_init__(self):
        object.__setattr__(self, "center", array("object.center", self.center, (3,)))
        object.__setattr__(self, "mass_kg", scalar("object.mass", self.mass_kg, nonnegative=True))

    @property
    def pose(self) -> np.ndarray:
        T = np.eye(4)
        T[:3, 3] = self.center
        return T

    def moved(self, pose) -> "CenterOnly":
        return CenterOnly(array("pose", pose, (4, 4))[:3, 3], self.mass_kg)

    def moved_fast(self, pose: np.ndarray) -> "CenterOnly":
        """moved() without argument checks (see Sphere.moved_fast)."""
        return _unchecked(CenterOnly, center=np.array(pose[:3, 3], dtype=float), mass_kg=self.mass_kg)

    def inward_normals(self, points) -> np.ndarray:
        return _radial(self.center, points)

    def inward_normals_fast(self, points: np.ndarray) -> np.ndarray:
        return _radial_fast(self.center, points)

    def signed_distance(self, points):
        raise GraspInputError("object: a bare centre has no surface; give a sphere or cuboid")


def _radial(center, points) -> np.ndarray:
    p = array("points", points, (None, 3))
    v = center - p
    n = np.linalg.norm(v, axis=1)
    if np.any(n < 1e-12):
        raise GraspInputError("points: a contact point coincides with the object centre; "
                              "its radial normal is undefined")
    return v / n[:, None]


def _radial_fast(center, points):
    v = center - points
    n = np.sqrt((v * v).sum(axis=1))
    if not n.min() > 1e-12:
        return _radial(center, points)            # raises the descriptive error
    return v / n[:, None]


def penetration_depth(obj, tip_centers, tip_radius_m) -> np.ndarray:
    """Fingertip-sphere / object overlap (m): r_s - distance(centre, surface); > 0 = in contact."""
    r = np.broadcast_to(array("tip_radius_m", tip_radius_m), (len(np.atleast_2d(tip_centers)),))
    return r - obj.signed_distance(tip_centers)


def in_contact(obj, tip_centers, tip_radius_m) -> np.ndarray:
    """Analytic fingertip-sphere / object intersection test, per fingertip."""
    return penetration_depth(obj, tip_centers, tip_radius_m) > 0.0


def gravity_wrench(mass_kg: float, g_palm=(0.0, 0.0, -9.81)) -> np.ndarray:
    """External wrench [m g; 0] on the object (gravity through its centre), palm frame."""
    m = scalar("mass", mass_kg, nonnegative=True)
    w = np.zeros(6)
    w[:3] = m * array("g_palm", g_palm, (3,))
    return w
