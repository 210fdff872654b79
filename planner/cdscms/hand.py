"""Hand models as data: a hand is a set of fingers, each a serial chain of revolute joints.

Every joint is stored in one uniform form, whatever it was defined with:
    T_j = T_{j-1} @ origins[j] @ Rot(axes[j], q_j),   T_0 = base (palm frame),
and the fingertip frame is T_n @ tip. A classical DH row [alpha, a, theta, d] (SynGrasp column
order, A = Rz(theta) Tz(d) Tx(a) Rx(alpha), theta = offset + q) becomes origins[j] =
C_{j-1} Rz(theta_j), axis z, with C = Tz(d) Tx(a) Rx(alpha) carried into the next joint (or the
tip). URDF/MJCF joints map directly (origin = the joint's fixed transform, axis in the child frame).
`link_starts/link_ends` (frame after joint j's rotation) span the link that follows joint j, so a
SynGrasp contact "link k, along s" is at link_starts[k-1] + s (link_ends[k-1] - link_starts[k-1]).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from . import transforms as tf
from ._validate import GraspInputError, array, scalar, transform


@dataclass(frozen=True, eq=False)
class Finger:
    name: str
    base: np.ndarray            # 4x4 palm_T_base
    origins: np.ndarray         # n x 4 x 4 fixed transform before each joint rotation
    axes: np.ndarray            # n x 3 unit joint axes in the joint frame
    tip: np.ndarray             # 4x4 fixed transform last joint frame -> fingertip frame
    link_starts: np.ndarray     # n x 3
    link_ends: np.ndarray       # n x 3
    lower_rad: np.ndarray       # n
    upper_rad: np.ndarray       # n
    gamma: np.ndarray | None = None   # n, CMS stiffness synergy (dimensionless)
    tip_radius_m: float = 0.012
    joint_names: tuple = ()
    dh: np.ndarray | None = field(default=None)  # the DH rows, if defined by DH

    def __post_init__(self):
        n = len(self.origins)
        if not self.name or not isinstance(self.name, str):
            raise GraspInputError("finger name: must be a non-empty string")
        if n < 1:
            raise GraspInputError(f"finger {self.name}: needs at least one joint")
        for attr, shape in (("origins", (n, 4, 4)), ("axes", (n, 3)), ("link_starts", (n, 3)),
                            ("link_ends", (n, 3)), ("lower_rad", (n,)), ("upper_rad", (n,)),
                            ("tip", (4, 4)), ("base", (4, 4))):
            a = array(f"finger {self.name}: {attr}", getattr(self, attr), shape,
                      finite=attr not in ("lower_rad", "upper_rad"))
            object.__setattr__(self, attr, a)
        # a base may be a reflection (SynGrasp's paradigmatic hands mirror a finger that way);
        # kinematics.py then takes the joint axes with the sign that makes J = dFK/dq
        transform(f"finger {self.name}: base", self.base, allow_reflection=True)
        transform(f"finger {self.name}: tip", self.tip)
        for j in range(n):
            transform(f"finger {self.name}: joint {j} origin", self.origins[j])
        norms = np.linalg.norm(self.axes, axis=1)
        if np.any(norms < 1e-9):
            raise GraspInputError(f"finger {self.name}: zero joint axis at joint {int(np.argmin(norms))}")
        object.__setattr__(self, "axes", self.axes / norms[:, None])
        if np.any(np.isnan(self.lower_rad)) or np.any(np.isnan(self.upper_rad)) or \
                np.any(self.lower_rad > self.upper_rad):
            raise GraspInputError(f"finger {self.name}: joint limits must satisfy lower <= upper")
        if self.gamma is not None:
            g = array(f"finger {self.name}: gamma", self.gamma, (n,))
            if np.any(g <= 0):
                raise GraspInputError(f"finger {self.name}: gamma entries must be > 0")
            object.__setattr__(self, "gamma", g)
        object.__setattr__(self, "tip_radius_m",
                           scalar(f"finger {self.name}: tip_radius_m", self.tip_radius_m, nonnegative=True))
        names = tuple(self.joint_names) or tuple(f"{self.name}_j{j}" for j in range(n))
        if len(names) != n:
            raise GraspInputError(f"finger {self.name}: {len(names)} joint names for {n} joints")
        object.__setattr__(self, "joint_names", names)

    @property
    def reflected(self) -> bool:
        """The base is a reflection (det -1): the finger is a mirror image."""
        return bool(np.linalg.det(self.base[:3, :3]) < 0)

    @property
    def n_joints(self) -> int:
        return len(self.origins)

    @classmethod
    def from_dh(cls, name: str, dh, base=None, *, tip=None, lower_rad=None, upper_rad=None,
                gamma=None, tip_radius_m: float = 0.012, joint_names=()) -> "Finger":
        """Finger from DH rows [alpha, a, theta, d] (SynGrasp order, radians/metres).

        The fingertip is the origin of the last DH frame, optionally followed by `tip` (4x4)."""
        rows = array(f"finger {name}: dh", dh, (None, 4))
        n = rows.shape[0]
        if n < 1:
            raise GraspInputError(f"finger {name}: dh needs at least one row")
        base = np.eye(4) if base is None else transform(f"finger {name}: base", base, allow_reflection=True)
        origins, starts, ends = np.empty((n, 4, 4)), np.empty((n, 3)), np.empty((n, 3))
        carry = np.eye(4)
        for j, (alpha, a, theta, d) in enumerate(rows):
            origins[j] = carry @ tf.make_transform(tf.rot_z(theta))
            carry = tf.dh_transform(alpha, a, 0.0, d)          # Tz(d) Tx(a) Rx(alpha)
            starts[j] = (0.0, 0.0, d)
            ends[j] = (a, 0.0, d)
        tip_T = carry @ (np.eye(4) if tip is None else transform(f"finger {name}: tip", tip))
        return cls(name=name, base=base, origins=origins, axes=np.tile([0.0, 0.0, 1.0], (n, 1)),
                   tip=tip_T, link_starts=starts, link_ends=ends,
                   lower_rad=np.full(n, -np.inf) if lower_rad is None else lower_rad,
                   upper_rad=np.full(n, np.inf) if upper_rad is None else upper_rad,
                   gamma=gamma, tip_radius_m=tip_radius_m, joint_names=joint_names, dh=rows)

    @classmethod
    def from_joints(cls, name: str, origins, axes, tip, base=None, *, lower_rad=None,
                    upper_rad=None, gamma=None, tip_radius_m: float = 0.012,
                    joint_names=()) -> "Finger":
        """Finger from URDF/MJCF-style joints: fixed transforms (n x 4 x 4, parent link frame ->
        joint frame), axes (n x 3, joint frame) and the fixed tip transform (4x4)."""
        origins = array(f"finger {name}: origins", origins, (None, 4, 4))
        n = origins.shape[0]
        tip = array(f"finger {name}: tip", tip, (4, 4))
        starts = np.zeros((n, 3))
        ends = np.array([origins[j + 1][:3, 3] for j in range(n - 1)] + [tip[:3, 3]]).reshape(n, 3)
        return cls(name=name, base=np.eye(4) if base is None else base, origins=origins,
                   axes=axes, tip=tip, link_starts=starts, link_ends=ends,
                   lower_rad=np.full(n, -np.inf) if lower_rad is None else lower_rad,
                   upper_rad=np.full(n, np.inf) if upper_rad is None else upper_rad,
                   gamma=gamma, tip_radius_m=tip_radius_m, joint_names=joint_names)


@dataclass(frozen=True)
class CompiledHand:
    """Padded per-finger arrays for batched FK (all fingers advance one joint per step)."""
    n_fingers: int
    n_max: int
    q_index: np.ndarray   # nf x nmax, index into [q, 0] (padding -> the trailing 0)
    valid: np.ndarray     # nf x nmax bool
    n_joints: np.ndarray  # nf
    base_R: np.ndarray    # nf x 3 x 3
    base_p: np.ndarray    # nf x 3
    base_det: np.ndarray  # nf: det(base_R), +1, or -1 for a reflected finger
    MR: np.ndarray        # nf x nmax x 3 x 3 origin rotation
    MRK: np.ndarray       # MR @ skew(axis)
    MRK2: np.ndarray      # MR @ skew(axis)^2
    Mp: np.ndarray        # nf x nmax x 3 origin translation
    MRa: np.ndarray       # nf x nmax x 3: MR @ axis (joint axis before its own rotation)
    axes_local: np.ndarray  # nf x nmax x 3: axis in the joint frame
    tip_R: np.ndarray     # nf x 3 x 3
    tip_p: np.ndarray     # nf x 3


@dataclass(frozen=True, eq=False)
class Hand:
    """A hand: fingers in joint-vector order (q is stacked finger by finger)."""
    name: str
    fingers: tuple
    default_contacts: tuple = ()     # finger names used when a grasp names no contacts

    def __post_init__(self):
        fingers = tuple(self.fingers)
        if not fingers:
            raise GraspInputError("hand: needs at least one finger")
        names = [f.name for f in fingers]
        if len(set(names)) != len(names):
            raise GraspInputError(f"hand: duplicate finger names {names}")
        object.__setattr__(self, "fingers", fingers)
        dc = tuple(self.default_contacts) or tuple(names)
        for n in dc:
            if n not in names:
                raise GraspInputError(f"hand: default contact finger {n!r} not in {names}")
        object.__setattr__(self, "default_contacts", dc)

    @property
    def finger_names(self) -> list:
        return [f.name for f in self.fingers]

    @cached_property
    def q_offsets(self) -> np.ndarray:
        return np.concatenate([[0], np.cumsum([f.n_joints for f in self.fingers])]).astype(int)

    @property
    def nq(self) -> int:
        return int(self.q_offsets[-1])

    def finger_index(self, finger) -> int:
        """Finger by name or 0-based index."""
        if isinstance(finger, (bool, np.bool_)):
            raise GraspInputError(f"finger: expected a name or 0-based index, got {finger!r}")
        if isinstance(finger, (int, np.integer)):
            if not 0 <= finger < len(self.fingers):
                raise GraspInputError(f"finger: index {finger} out of range 0..{len(self.fingers) - 1}")
            return int(finger)
        if isinstance(finger, str):
            names = self.finger_names
            if finger not in names:
                raise GraspInputError(f"finger: unknown name {finger!r}, hand has {names}")
            return names.index(finger)
        raise GraspInputError(f"finger: expected a name or 0-based index, got {finger!r}")

    @cached_property
    def lower_rad(self) -> np.ndarray:
        return np.concatenate([f.lower_rad for f in self.fingers])

    @cached_property
    def upper_rad(self) -> np.ndarray:
        return np.concatenate([f.upper_rad for f in self.fingers])

    @cached_property
    def joint_names(self) -> list:
        return [n for f in self.fingers for n in f.joint_names]

    @cached_property
    def gamma(self) -> np.ndarray | None:
        if any(f.gamma is None for f in self.fingers):
            return None
        return np.concatenate([f.gamma for f in self.fingers])

    def check_q(self, q, name: str = "q") -> np.ndarray:
        return array(name, q, (self.nq,))

    def kq(self, alpha_nm_per_rad: float, gamma=None) -> np.ndarray:
        """CMS joint stiffness kq = alpha * Gamma (Nm/rad), stacked like q."""
        alpha = scalar("alpha", alpha_nm_per_rad, positive=True)
        g = self.gamma if gamma is None else array("gamma", gamma, (self.nq,))
        if g is None:
            raise GraspInputError("gamma: this hand model has no stiffness synergy; give gamma")
        if np.any(g <= 0):
            raise GraspInputError("gamma: entries must be > 0")
        return alpha * g

    def within_limits(self, q, margin_rad: float = 0.0) -> np.ndarray:
        q = self.check_q(q)
        return (q >= self.lower_rad - margin_rad) & (q <= self.upper_rad + margin_rad)

    @cached_property
    def compiled(self) -> CompiledHand:
        nf = len(self.fingers)
        nmax = max(f.n_joints for f in self.fingers)
        q_index = np.full((nf, nmax), self.nq, dtype=int)
        valid = np.zeros((nf, nmax), dtype=bool)
        MR = np.tile(np.eye(3), (nf, nmax, 1, 1))
        MRK = np.zeros((nf, nmax, 3, 3))
        MRK2 = np.zeros((nf, nmax, 3, 3))
        Mp = np.zeros((nf, nmax, 3))
        MRa = np.zeros((nf, nmax, 3))
        axes_local = np.zeros((nf, nmax, 3))
        for i, f in enumerate(self.fingers):
            n = f.n_joints
            q_index[i, :n] = self.q_offsets[i] + np.arange(n)
            valid[i, :n] = True
            for j in range(n):
                K = tf.skew(f.axes[j])
                R0 = f.origins[j][:3, :3]
                MR[i, j], MRK[i, j], MRK2[i, j] = R0, R0 @ K, R0 @ K @ K
                Mp[i, j] = f.origins[j][:3, 3]
                MRa[i, j] = R0 @ f.axes[j]
                axes_local[i, j] = f.axes[j]
        return CompiledHand(
            n_fingers=nf, n_max=nmax, q_index=q_index, valid=valid,
            n_joints=np.array([f.n_joints for f in self.fingers]),
            base_R=np.array([f.base[:3, :3] for f in self.fingers]),
            base_p=np.array([f.base[:3, 3] for f in self.fingers]),
            base_det=np.array([-1.0 if f.reflected else 1.0 for f in self.fingers]),
            MR=MR, MRK=MRK, MRK2=MRK2, Mp=Mp, MRa=MRa, axes_local=axes_local,
            tip_R=np.array([f.tip[:3, :3] for f in self.fingers]),
            tip_p=np.array([f.tip[:3, 3] for f in self.fingers]))
