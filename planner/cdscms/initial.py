"""Initial grasps (method.md 5.1): automated closing of the chosen fingers from a pre-grasp
posture until their fingertip spheres touch the object, and the synthesis of a touching posture
near a named pre-shape (used to write the experiment files' initial joint angles), optionally one
whose initial stiffness errors are the paper's (the paper does not publish its initial postures,
only the errors they gave: Tables I and II)."""
from __future__ import annotations

import numpy as np
from scipy.optimize import least_squares, lsq_linear

from ._validate import GraspInputError, array
from .contacts import ContactSet
from .grasp import StiffnessTarget, rotated_target
from .hand import Hand
from .clearance import LinkClearance
from .kinematics import contact_points, forward_kinematics
from .objects import CUBOID_FACE_AXES, Cuboid, Sphere, face_contact_residuals
from .state import GraspModel

_TOL_M = 1e-4            # a synthesised grasp's constraints hold to 0.1 mm ...
_TOL_RAD = 1e-4          # ... and 0.1 mrad
_BALANCE_TOL = 1e-3      # wrench left over per unit normal force
TIP_OVERLAP_M = 0.0025   # a contacting tip's own collision geom at most this far inside the object
# synthesise_grasp's balance_weight for the files' fits (experiment_fit, experiment new): the
# weight of a unit force left unbalanced, so that a fit ends balanced without friction
BALANCE_WEIGHT = 10.0


def _penetration(hand, contacts, obj, q):
    c = contact_points(forward_kinematics(hand, q), contacts)
    radii = np.array([hand.fingers[f].tip_radius_m for f in contacts.finger])
    return radii - obj.signed_distance(c)


def close_fingers(hand: Hand, contacts: ContactSet, obj, q_pre, q_closed, *, tol_m: float = 1e-5) -> np.ndarray:
    """Move each contacting finger along the straight joint-space path q_pre -> q_closed and stop
    it where its fingertip sphere first touches the object (bisection on the first sign change of
    the penetration depth, sampled every 1/200 of the path). Fingers without a contact keep q_pre.
    Raises if a finger's path never reaches the object."""
    q_pre = hand.check_q(q_pre, "q_pre")
    q_closed = hand.check_q(q_closed, "q_closed")
    q = q_pre.copy()
    for i, f in enumerate(contacts.finger):
        sl = slice(hand.q_offsets[f], hand.q_offsets[f + 1])

        def pen(t):
            qq = q.copy()
            qq[sl] = q_pre[sl] + t * (q_closed[sl] - q_pre[sl])
            return _penetration(hand, contacts, obj, qq)[i]

        if pen(0.0) > 0:
            raise GraspInputError(f"q_pre: fingertip {contacts.labels[i]} already penetrates the object")
        ts = np.linspace(0.0, 1.0, 201)
        hit = next((t for t in ts[1:] if pen(t) > 0), None)
        if hit is None:
            raise GraspInputError(f"close_fingers: fingertip {contacts.labels[i]} never touches the object "
                                  "between q_pre and q_closed")
        lo, hi = hit - ts[1], hit
        while hi - lo > 1e-9:
            mid = 0.5 * (lo + hi)
            lo, hi = (lo, mid) if pen(mid) > 0 else (mid, hi)
            if abs(pen(hi)) < tol_m:
                break
        q[sl] = q_pre[sl] + hi * (q_closed[sl] - q_pre[sl])
    return q


_FACES = CUBOID_FACE_AXES
CUBOID_FACES = tuple(_FACES)        # the face names synthesise_grasp's `faces` takes


def initial_errors(hand: Hand, contacts: ContactSet, q, target, alpha: float = 4.0, Cs: float = 1e-4):
    """(theta1, theta2, beta) of the grasp stiffness at q (joint stiffness alpha Gamma) against
    `target`: ('rotate', R) = R Kt0 R^T of its own Kt0, or an explicit 3x3 Kt_d (palm frame)."""
    Kt = GraspModel(hand, contacts, Cs).kt_and_contacts(hand.check_q(q, "q"), alpha * hand.gamma)[0]
    Kt_d = rotated_target(Kt, target[1]) if isinstance(target, tuple) else array("Kt_d", target, (3, 3))
    e = StiffnessTarget(Kt_d).error(Kt)
    return e.theta1_deg, e.theta2_deg, e.beta


def frictionless_unbalance(points_m, inward_normals, center_m, scale_m: float) -> np.ndarray:
    """The wrench left over by the best frictionless squeeze: A lam for the lam >= 1 (normal
    forces) minimising |A lam|, A = [n_i; (p_i - c) x n_i / scale_m] (6 x nc: force and moment per
    unit normal force, the moment over a length of the object's size). Zero: equal-ish normal
    forces alone hold the object in equilibrium (the simulated hand's balanced grasp)."""
    A = squeeze_wrench_matrix(points_m, inward_normals, center_m, scale_m)
    lam = lsq_linear(A, np.zeros(6), bounds=(1.0, np.inf)).x
    return A @ lam


def squeeze_wrench_matrix(points_m, inward_normals, center_m, scale_m: float) -> np.ndarray:
    """A = [n_i; (p_i - c) x n_i / scale_m] (6 x nc): the force and the moment about c (over a
    length of the object's size) of a unit normal force at each contact; A lam is the wrench of
    the normal forces lam (frictionless_unbalance)."""
    p = np.asarray(points_m, float)
    n = np.asarray(inward_normals, float)
    return np.vstack([n.T, np.cross(p - np.asarray(center_m, float), n).T / scale_m])


def synthesise_grasp(hand: Hand, contacts: ContactSet, obj, q_shape, *, free_center: bool = True,
                     regularisation: float = 0.01, center_weight: float = 10.0, errors=(),
                     error_weight: float = 0.05, alpha: float = 4.0, faces=None,
                     face_margin_m: float = 0.005, link_geometry=None, clearance_m: float = 0.003,
                     tip_overlap_m: float = TIP_OVERLAP_M, min_axis_gap: float = 0.1, balance_weight: float = 0.0,
                     stop_margin_rad: float = 0.0, tip_depth_m: float | None = None):
    """A posture near the pre-shape q_shape whose fingertip spheres touch the object surface,
    with the object centre free (moved to centre the fingertips) or fixed. Returns (q, centre).

    `errors`: (target, theta1_deg, theta2_deg) triples (target as in `initial_errors`) that the
    posture's initial stiffness should give - several for one posture shared by several
    experiments (the paper's apple1 and apple2 start from one grasp). Each degree of error weighs
    `error_weight` (a 1 mm gap weighs 0.1). The errors are matched with well-defined axes: neighbouring
    eigenvalues of the initial Kt at least `min_axis_gap` of the largest apart (where two are
    nearly equal, their axes - and the errors - turn by tens of degrees for joint changes of a few
    mrad, so a grasp measured a hair away would start from another problem).

    `faces` (cuboids): the face each contact touches, one of "+x", "-x", "+y", "-y", "+z", "-z"
    in the cuboid's axes, the tip inside the face by `face_margin_m` (without it a tip may touch
    any face, e.g. index and middle pinching a cube from two sides); a margin not smaller than a
    named face's half-sizes leaves it nothing to touch and is refused before the solve.

    `link_geometry` (link_geometry.LinkGeometry, the hand's collision geoms: the simulated hand's
    MJCF): the posture must be one the hand's real links can take - every link geom other than
    the contacting fingertips at least `clearance_m` from the object, no two fingers (or a
    finger and the palm) overlapping, and each contacting fingertip's own collision geom (the
    simulated hand's capsule, which contains the model's tip sphere) at most `tip_overlap_m`
    inside the object, so that it touches where the tip sphere does; with `tip_depth_m` exactly
    that far inside (the simulated hand's grasp placement presses each tip capsule 1 mm into the
    object: a posture fitted so is one it keeps). Without it only the tip spheres are watched,
    and links may lie inside the object.

    `balance_weight` > 0: the grasp also holds without friction - normal forces of at least 1 at
    the contacts exist whose force and moment about the object centre sum to zero
    (`frictionless_unbalance`), weighed by this per unit of force left over. A grasp that needs
    friction to balance its own squeeze loses the object where friction is low.

    `stop_margin_rad` > 0: the contacting fingers' joints stay that far inside their range, so that
    the stabilisation's squeeze (a reference a few hundredths of a radian further in, method.md
    5.3) is not clamped at a joint stop.

    The constraints above are weighed terms of one least-squares solve, which can end touching
    with some unmet (tips beyond their faces' edges, an unbalanced squeeze, a link in the
    object): such a posture is refused (GraspInputError naming each unmet constraint), to 0.1 mm,
    0.1 mrad and 1e-3 of a unit force. The errors are matched as closely as the rest allows:
    the caller compares them."""
    q_shape = hand.check_q(q_shape, "q_shape")
    if not (np.isfinite(stop_margin_rad) and stop_margin_rad >= 0):
        raise GraspInputError(f"stop_margin_rad: must be finite and >= 0, got {stop_margin_rad!r}")
    if tip_depth_m is not None and (link_geometry is None or not 0 <= tip_depth_m <= tip_overlap_m):
        raise GraspInputError(f"tip_depth_m: needs link_geometry and must be in [0, tip_overlap_m = {tip_overlap_m} m], "
                              f"got {tip_depth_m!r}")
    errors = [(t, float(a), float(b)) for t, a, b in errors]
    if errors and hand.gamma is None:
        raise GraspInputError("synthesise_grasp: matching stiffness errors needs the hand's gamma")
    model = GraspModel(hand, contacts, 1e-4) if errors else None
    gap_weight = 1000.0 if (errors or faces is not None) else 100.0
    if faces is not None:
        if not isinstance(obj, Cuboid):
            raise GraspInputError("synthesise_grasp: faces are for a cuboid object")
        if len(faces) != contacts.nc or any(f not in _FACES for f in faces):
            raise GraspInputError(f"faces: expected {contacts.nc} of {sorted(_FACES)}, got {faces!r}")
        # the inner area of a face: its edges moved face_margin_m inwards; empty if the margin is
        # not smaller than the face's half-sizes, and no solve can then touch it
        for f in dict.fromkeys(faces):
            k = _FACES[f][0]
            half_m = min(obj.half_extents_m[j] for j in range(3) if j != k)
            if not (np.isfinite(face_margin_m) and 0 <= face_margin_m < half_m):
                raise GraspInputError(f"face_margin_m: must be in [0, {half_m * 1e3:g} mm), the half-size of face {f}, "
                                      f"so that the face keeps an inner area to touch; got {face_margin_m * 1e3:g} mm")
    idx = np.concatenate([np.arange(hand.q_offsets[f], hand.q_offsets[f + 1]) for f in contacts.finger])
    radii = np.array([hand.fingers[f].tip_radius_m for f in contacts.finger])
    pose0 = obj.pose.copy()
    scale_m = float(np.max(obj.half_extents_m)) if isinstance(obj, Cuboid) else float(getattr(obj, "radius_m", 0.03))
    clear = tip_geoms = None
    if link_geometry is not None:
        if not isinstance(obj, (Sphere, Cuboid)):
            raise GraspInputError("synthesise_grasp: link clearance needs a sphere or a cuboid object")
        g = link_geometry
        fingers = [int(f) for f in contacts.finger]
        tip_geoms = [i for i in range(g.n) if g.leaf[i] and g.finger[i] in fingers]
        # the tips are watched too (their own bound); every finger can move, the ring included
        clear = LinkClearance(g, hand, range(len(hand.fingers)), near_m=clearance_m + 0.01)
        is_tip = np.isin(clear.object_geoms, tip_geoms)
        n_obj = len(clear.object_geoms)

    def unpack(z):
        q = q_shape.copy()
        q[idx] = z[:len(idx)]
        T = pose0.copy()
        if free_center:
            T[:3, 3] = z[len(idx):]
        return q, obj.moved(T)

    def violations(q, o) -> dict:
        """How far (q, o) is from each constraint (0 where met; tips' plane gaps signed), computed
        once for both the solve's residual and the check of its result."""
        frames = forward_kinematics(hand, q)
        c = contact_points(frames, contacts)
        v = {"tips": c}
        if faces is not None:
            pl = (c - o.pose[:3, 3]) @ o.pose[:3, :3]          # tip centres in the cuboid's axes
            v["off_plane"], v["outside"] = face_contact_residuals(pl, faces, o.half_extents_m, radii, face_margin_m)
        if balance_weight > 0:
            v["unbalance"] = frictionless_unbalance(c, o.inward_normals(c), o.center, scale_m)
        if clear is not None:
            d = clear.distances(frames, o, derivatives=False).d
            v["link_d"] = d[:n_obj]
            v["link_short"] = np.maximum(np.where(is_tip, -tip_overlap_m, clearance_m) - v["link_d"], 0.0)
            v["overlap"] = np.maximum(-d[n_obj:], 0.0)
            if tip_depth_m is not None:
                # the deepest point of each contacting tip's geoms (the capsule, its sphere caps)
                v["tip_depth"] = np.array([v["link_d"][clear.object_geoms == g].min() + tip_depth_m for g in tip_geoms])
        if stop_margin_rad > 0:
            v["stop"] = (np.maximum(hand.lower_rad[idx] + stop_margin_rad - q[idx], 0.0)
                         + np.maximum(q[idx] - (hand.upper_rad[idx] - stop_margin_rad), 0.0))
        return v

    def res(z):
        q, o = unpack(z)
        v = violations(q, o)
        c = v["tips"]
        # touching outweighs everything else (1 mm = 1 with errors to match, 0.1 without)
        r = [gap_weight * (o.signed_distance(c) - radii), regularisation * (z[:len(idx)] - q_shape[idx])]
        if free_center and balance_weight <= 0:      # (the balance below holds a centred grasp too)
            r.append(center_weight * (c - o.center).sum(axis=0))
        if faces is not None:
            r += [100.0 * v["off_plane"], 100.0 * v["outside"].ravel()]
        if balance_weight > 0:
            r.append(balance_weight * v["unbalance"])
        if clear is not None:
            r.append(gap_weight * v["link_short"])
            if tip_depth_m is not None:
                r.append(gap_weight * v["tip_depth"])
            r.append(gap_weight * v["overlap"])
        if stop_margin_rad > 0:
            r.append(gap_weight * v["stop"])
        if errors:
            Kt = model.kt_and_contacts(q, alpha * hand.gamma)[0]
            w = np.linalg.eigvalsh(Kt)
            r.append(10.0 * np.maximum(min_axis_gap - np.diff(w) / w[-1], 0.0))
            for t, th1, th2 in errors:
                Kt_d = rotated_target(Kt, t[1]) if isinstance(t, tuple) else np.asarray(t, dtype=float)
                e = StiffnessTarget(Kt_d).error(Kt)
                r.append(error_weight * np.array([e.theta1_deg - th1, e.theta2_deg - th2]))
        return np.concatenate(r)

    lo = hand.lower_rad[idx]
    hi = hand.upper_rad[idx]
    z0 = np.clip(q_shape[idx], lo, hi)
    if free_center:
        z0 = np.concatenate([z0, pose0[:3, 3]])
        lo = np.concatenate([lo, pose0[:3, 3] - 0.2])
        hi = np.concatenate([hi, pose0[:3, 3] + 0.2])
    sol = least_squares(res, z0, bounds=(lo, hi), xtol=1e-12, ftol=1e-12, gtol=1e-12)
    q, o = unpack(sol.x)
    gap = _penetration(hand, contacts, o, q)
    unmet = []
    names = [hand.finger_names[f] for f in contacts.finger]
    v = violations(q, o)
    if faces is not None:
        unmet += [f"the {n} tip {d * 1e3:.2f} mm off face {f}'s plane"
                  for n, f, d in zip(names, faces, v["off_plane"]) if abs(d) > _TOL_M]
        unmet += [f"the {n} tip {d * 1e3:.2f} mm outside face {f}'s inner area ({face_margin_m * 1e3:g} mm in "
                  "from its edges)" for n, f, d in zip(names, faces, v["outside"].max(axis=1)) if d > _TOL_M]
    if balance_weight > 0 and np.linalg.norm(v["unbalance"]) > _BALANCE_TOL:
        unmet.append(f"no squeeze of normal forces alone balances it ({np.linalg.norm(v['unbalance']):.3g} of a "
                     "unit force left over)")
    if clear is not None:
        unmet += [f"link {link_geometry.names[g]} {-x * 1e3:.2f} mm inside the object (a tip at most "
                  f"{tip_overlap_m * 1e3:g} mm)" if t else
                  f"link {link_geometry.names[g]} {x * 1e3:.2f} mm from the object (wants {clearance_m * 1e3:g} mm)"
                  for g, x, t, short in zip(clear.object_geoms, v["link_d"], is_tip, v["link_short"]) if short > _TOL_M]
        unmet += [f"links {link_geometry.names[a]} and {link_geometry.names[b]} {x * 1e3:.2f} mm into each other"
                  for (a, b), x in zip(clear.pairs, v["overlap"]) if x > _TOL_M]
        if tip_depth_m is not None:
            unmet += [f"tip {link_geometry.names[g]} {(tip_depth_m - e) * 1e3:.2f} mm in (wants {tip_depth_m * 1e3:g} mm)"
                      for g, e in zip(tip_geoms, v["tip_depth"]) if abs(e) > _TOL_M]
    if stop_margin_rad > 0:
        room = np.minimum(q[idx] - hand.lower_rad[idx], hand.upper_rad[idx] - q[idx])
        unmet += [f"joint {hand.joint_names[j]} {r:.3f} rad from its stop (wants {stop_margin_rad:g} rad)"
                  for j, r, x in zip(idx, room, v["stop"]) if x > _TOL_RAD]
    if np.abs(gap).max() > _TOL_M:
        # the solve weighs touching against the rest: where they cannot all hold it ends between,
        # its tips a little off the surface - name what pulled them off too
        also = f"; where it ended, also unmet: {'; '.join(unmet)}" if unmet else ""
        raise GraspInputError(f"synthesise_grasp: no touching posture near the start posture (tip gaps "
                              f"{np.round(gap * 1e3, 2)} mm, wants 0 within {_TOL_M * 1e3:g}){also}")
    if unmet:
        raise GraspInputError("synthesise_grasp: the touching posture near the start posture does not meet its "
                              "constraints: " + "; ".join(unmet))
    return q, array("center", o.center, (3,))
