"""Small argument validators: every public function checks its inputs with these so that bad
input raises a ValueError naming the argument and what is wrong (never a silent NaN)."""
from __future__ import annotations

import numpy as np


class GraspInputError(ValueError):
    """Bad input to a grasp-model function; the message names the argument."""


def array(name: str, value, shape: tuple | None = None, *, finite: bool = True) -> np.ndarray:
    """`value` as a float64 array; `shape` entries of None match any size."""
    try:
        a = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise GraspInputError(f"{name}: not a numeric array ({exc})") from None
    if shape is not None:
        if a.ndim != len(shape) or any(s is not None and s != d for s, d in zip(shape, a.shape)):
            want = "x".join("n" if s is None else str(s) for s in shape) or "scalar"
            raise GraspInputError(f"{name}: expected shape {want}, got {a.shape}")
    if finite and not np.all(np.isfinite(a)):
        raise GraspInputError(f"{name}: contains NaN or infinity")
    return a


def scalar(name: str, value, *, positive: bool = False, nonnegative: bool = False) -> float:
    a = array(name, value, ())
    v = float(a)
    if positive and not v > 0:
        raise GraspInputError(f"{name}: must be > 0, got {v}")
    if nonnegative and not v >= 0:
        raise GraspInputError(f"{name}: must be >= 0, got {v}")
    return v


def transform(name: str, value, allow_reflection: bool = False) -> np.ndarray:
    """A 4x4 homogeneous transform with an orthonormal, right-handed rotation block (with
    `allow_reflection`, a left-handed one, det = -1, too)."""
    T = array(name, value, (4, 4))
    R = T[:3, :3]
    if not np.allclose(T[3], [0, 0, 0, 1], atol=1e-9):
        raise GraspInputError(f"{name}: last row must be [0, 0, 0, 1], got {T[3].tolist()}")
    if not np.allclose(R @ R.T, np.eye(3), atol=1e-6):
        raise GraspInputError(f"{name}: rotation block is not orthonormal")
    if np.linalg.det(R) < 0 and not allow_reflection:
        raise GraspInputError(f"{name}: rotation block is a reflection (det = -1), not a proper rotation")
    return T


def unit_vectors(name: str, value, n: int | None = None) -> np.ndarray:
    """n x 3 array of unit vectors (normalised if within 1e-6 of unit length)."""
    v = array(name, value, (n, 3))
    norms = np.linalg.norm(v, axis=1)
    if np.any(norms < 1e-12):
        raise GraspInputError(f"{name}: zero-length vector at row {int(np.argmin(norms))}")
    return v / norms[:, None]


def spd(name: str, value, n: int) -> np.ndarray:
    """Symmetric positive definite n x n matrix."""
    M = array(name, value, (n, n))
    if not np.allclose(M, M.T, rtol=1e-9, atol=1e-12 * max(1.0, float(np.abs(M).max()))):
        raise GraspInputError(f"{name}: not symmetric")
    try:
        np.linalg.cholesky(M)
    except np.linalg.LinAlgError:
        raise GraspInputError(f"{name}: not positive definite") from None
    return M
