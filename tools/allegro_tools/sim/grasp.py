"""Initial grasp: place an object between three fingertips (thumb opposing index and middle).

Solved once at start-up with a bounded least-squares problem over the 12 joints of the grasping
fingers and the object pose, using MuJoCo forward kinematics of the simulated hand itself and the
fingertips' real collision geometry (capsules, radius 12 mm):

* sphere: the distance from the object centre to each grasping tip capsule's axis segment is
  `R + r_tip - penetration`, and the unit contact normals sum to zero (equal normal forces are in
  equilibrium without friction - a balanced grasp);
* cuboid: the thumb presses on the box face -x, index and middle on the face +x (the box's x
  half-extent is the grip half-width), contacts inside the faces with a margin, the thumb's contact
  opposite the middle of the two finger contacts (no net moment from equal forces);
* cuboid with a stated pose (`StatedPose`: an experiment file's `[object]` centre, orientation and
  `[initial] faces`): the planner's contact model, so that both place the box alike - the box
  keeps the file's orientation, its centre starts at the file's and stays free, each tip sphere
  (the 12 mm sphere at the tip site, which the capsule contains) presses `penetration_m` into
  the face the file names (cdscms.objects.face_contact_residuals), normal forces of at least 1
  balance without friction (cdscms.initial.frictionless_unbalance), and the capsule itself lies
  at most the planner's bound (cdscms.initial.TIP_OVERLAP_M) plus the press inside the box. The
  normal forces and a slack for every inequality are variables of the solve (bounded >= 1 and
  <= 0), which makes its residual smooth: minimised over them, it is the max(0, .) penalties' and
  the inner force solve's - the same problem, without the kinks along which a penalty solve
  crawled to its evaluation cap.

Every other collision geom of the hand is kept `CLEARANCE_M` away from the object, so that only the
fingertips touch. Small regularisation keeps the joints near a natural grasp posture and the
object near the requested centre. The result is checked in MuJoCo's own collision detection: it
is rejected with a clear error if the object touches anything but the grasping fingertips, or if
a contact residual exceeds 0.5 mm.
"""

from __future__ import annotations

import hashlib
import importlib.metadata
import json
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np
from cdscms.experiment_file import ALL_EXPERIMENTS
from cdscms.objects import CUBOID_FACE_AXES, face_contact_residuals

from .experiment_scene import StatedPose, experiment_scene

from .physics import FINGER_PREFIXES, JOINT_NAMES, HandPhysics, PhysicsConfig, default_model_path
from .scene import CATALOGUE

GRASP_FINGERS = ("th", "ff", "mf")
# Start posture: fingers flexed toward the palmar side, thumb rotated in to oppose them.
Q_NOMINAL = np.array([0.0, 0.6, 0.6, 0.6, 0.0, 0.6, 0.6, 0.6, 0.0, 0.0, 0.0, 0.0, 1.2, 0.3, 0.4, 0.4])
CENTRE_GUESS_M = np.array([0.07, 0.02, 0.07])  # in front of the palm, between thumb and fingers
CLEARANCE_M = 0.002
MAX_RESIDUAL_M = 5e-4
STATED_FACE_MARGIN_M = 0.004
_FD_STEP = float(np.finfo(float).eps) ** 0.5   # least_squares' 2-point step


@dataclass(frozen=True)
class GraspPlacement:
    q_rad: np.ndarray            # 16 joint angles, bus order
    object_pos_m: np.ndarray     # object centre, palm frame
    object_quat_wxyz: np.ndarray
    penetration_m: float
    max_residual_m: float
    # how the final solve ended (least_squares' status: 0 at its evaluation cap, > 0 by its
    # convergence tests) and its evaluations; None: from the cache
    solver_status: int | None = None
    solver_evaluations: int | None = None


def check_posture(posture_rad) -> np.ndarray:
    """A grasp posture: 16 finite joint angles [rad], bus order. ValueError otherwise."""
    try:
        q = np.asarray(posture_rad, dtype=float)
    except (TypeError, ValueError):
        q = np.zeros(0)
    if q.shape != (16,) or not np.all(np.isfinite(q)):
        raise ValueError(f"grasp posture must be 16 finite joint angles [rad] in bus order, got {posture_rad!r}")
    return q


def _quat_from_rotvec(r: np.ndarray) -> np.ndarray:
    q = np.array([1.0, 0.0, 0.0, 0.0])
    angle = float(np.linalg.norm(r))
    if angle > 0:
        mujoco.mju_axisAngle2Quat(q, r / angle, angle)
    return q


def _segment_closest(a: np.ndarray, b: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Point of segment ab closest to p."""
    ab = b - a
    t = float(np.clip(np.dot(p - a, ab) / max(float(np.dot(ab, ab)), 1e-18), 0.0, 1.0))
    return a + t * ab


def place_object(phys: HandPhysics, penetration_m: float = 0.001,
                 centre_guess_m: np.ndarray | None = None, posture_rad=None,
                 stated_pose: StatedPose | None = None) -> GraspPlacement:
    """Solve the initial grasp for `phys.obj` and return it (does not change `phys`'s state).

    `posture_rad` (16, bus order): the posture the grasp should stay near (an experiment's initial
    posture: extended, folded, middle); the solver starts there and regularises towards it, and the
    object centre is then only a start value (the tips' centroid). Default: Q_NOMINAL with the
    object near CENTRE_GUESS_M. `stated_pose` (a box): its orientation and faces are kept, its
    centre is the start value (see the module docstring); ignored for a sphere."""
    # 0.5 s natively (python -X importtime), seconds in the rig's guest; only for a new grasp
    from cdscms.initial import TIP_OVERLAP_M, squeeze_wrench_matrix  # noqa: PLC0415 - imports scipy, see above
    from scipy.optimize import least_squares, nnls  # noqa: PLC0415 - see above
    if phys.obj is None:
        raise ValueError("place_object: the simulation has no object")
    if not (0.0 <= penetration_m < 0.005):
        raise ValueError(f"penetration_m must be in [0, 0.005), got {penetration_m}")
    obj = phys.obj
    m = phys.model
    d = mujoco.MjData(m)
    qadr = phys.qpos_adr
    oadr = phys.object_qpos_adr
    fidx = [FINGER_PREFIXES.index(f) for f in GRASP_FINGERS]
    jsel = np.concatenate([np.arange(4 * i, 4 * i + 4) for i in fidx])
    rng = m.jnt_range[[m.joint(JOINT_NAMES[i]).id for i in jsel]]
    tip_geom = {f: phys.tip_geom_ids[FINGER_PREFIXES.index(f)] for f in GRASP_FINGERS}
    others = [g for g in range(m.ngeom)
              if m.geom_contype[g] and g not in tip_geom.values() and g != phys.object_geom_id
              and g != phys.floor_geom_id]
    r_tip = float(m.geom_size[tip_geom["th"], 0])
    q_nom = Q_NOMINAL if posture_rad is None else check_posture(posture_rad)
    # with a posture, the joints say where the object is; without one, the centre guess does
    w_centre = 1.0 if posture_rad is None else 0.01
    if centre_guess_m is not None:
        c0 = np.asarray(centre_guess_m, float)
    elif posture_rad is None:
        c0 = CENTRE_GUESS_M
    else:
        d.qpos[qadr] = q_nom
        mujoco.mj_kinematics(m, d)
        c0 = d.site_xpos[phys.tip_site_ids[fidx]].mean(axis=0)
    fromto = np.zeros(6)

    def pose(x, quat):
        q = q_nom.copy()
        q[jsel] = x[:12]
        d.qpos[qadr] = q
        d.qpos[oadr:oadr + 3] = x[12:15]
        d.qpos[oadr + 3:oadr + 7] = quat
        mujoco.mj_kinematics(m, d)
        segs = {}
        for f, g in tip_geom.items():
            axis = d.geom_xmat[g].reshape(3, 3)[:, 2] * m.geom_size[g, 1]
            segs[f] = (d.geom_xpos[g] - axis, d.geom_xpos[g] + axis)
        # how far each other geom is inside the clearance (< 0: clear)
        excess = [CLEARANCE_M - mujoco.mj_geomDistance(m, d, g, phys.object_geom_id, 0.05, fromto) for g in others]
        return segs, excess

    def clip(excess):
        return [max(0.0, e) * 100.0 for e in excess]

    target = r_tip - penetration_m

    def sphere_residual(radius):
        def residual(x):
            segs, excess = pose(x, np.array([1.0, 0, 0, 0]))
            clear = clip(excess)
            c = x[12:15]
            r, us = [], []
            for f in GRASP_FINGERS:
                v = _segment_closest(*segs[f], c) - c
                n = float(np.linalg.norm(v))
                us.append(v / n)
                r.append((n - radius - target) * 100.0)
            return np.r_[r, np.sum(us, axis=0), clear, 0.05 * (x[:12] - q_nom[jsel]), w_centre * (x[12:15] - c0)]
        return residual

    x0 = np.r_[q_nom[jsel], c0]
    lo = np.r_[rng[:, 0], c0 - 0.05]
    hi = np.r_[rng[:, 1], c0 + 0.05]
    jac = "2-point"
    if obj.shape == "sphere":
        residual = sphere_residual(obj.size_m[0])
    elif stated_pose is not None:
        quat = np.asarray(stated_pose.quat_wxyz, float)
        rot = np.zeros(9)
        mujoco.mju_quat2Mat(rot, quat)
        rot = rot.reshape(3, 3)
        faces = stated_pose.faces
        normals_in = np.array([-sgn * rot[:, k] for k, sgn in (CUBOID_FACE_AXES[f] for f in faces)])
        scale_m = float(max(obj.size_m))
        c0 = np.asarray(stated_pose.center_m, float)
        sites = phys.tip_site_ids[fidx]
        r_sphere = float(m.site_size[sites[0], 0])

        n_out = 2 * len(GRASP_FINGERS)

        def terms(x):
            """The tip spheres, the gap of each to its face and the excess of every inequality
            (> 0: violated): tips beyond the face margins, capsules too deep, links too near."""
            segs, excess = pose(x, quat)
            tips = d.site_xpos[sites].copy()
            # the planner's contact: each tip sphere (the site) penetration_m into its face
            gap, outside = face_contact_residuals((tips - x[12:15]) @ rot, faces, obj.size_m, r_sphere - penetration_m,
                                                  STATED_FACE_MARGIN_M, clip=False)
            # the capsule (which holds the sphere) no deeper than the planner's bound plus the press
            deep = [-(TIP_OVERLAP_M + penetration_m) - mujoco.mj_geomDistance(m, d, tip_geom[f], phys.object_geom_id, 0.05, fromto)
                    for f in GRASP_FINGERS]
            return tips, gap, np.r_[outside.ravel(), deep, excess]

        def residual(x):
            c = x[12:15]
            tips, gap, ineq = terms(x)
            # the wrench of the normal forces x[15:18] (>= 1, bounds), minimised over them by the
            # same solve: frictionless_unbalance's, without the kinks of an inner solve
            unbalance = squeeze_wrench_matrix(tips, normals_in, c, scale_m) @ x[15:18]
            # each inequality as its excess less a slack <= 0 (x[18:]): minimised over the slack,
            # the max(0, excess) of a penalty - the same problem, smooth where an inequality is met
            # with equality (where the penalty's kink made the solve crawl to its evaluation cap)
            ineq = 100.0 * (ineq - x[18:])
            return np.r_[100.0 * gap, ineq[:n_out], 10.0 * unbalance, ineq[n_out:],
                         0.05 * (x[:12] - q_nom[jsel]), w_centre * (x[12:15] - c0)]

        rows_unbalance = slice(3 + n_out, 9 + n_out)
        rows_ineq = np.r_[3:3 + n_out, 9 + n_out:9 + n_out + len(GRASP_FINGERS) + len(others)]

        def jacobian(x):
            """Forward differences (least_squares' 2-point steps) over the joints and the centre;
            the residual is linear in the forces and the slacks, so their columns are exact."""
            f0 = residual(x)
            tips = d.site_xpos[sites].copy()
            J = np.zeros((len(f0), len(x)))
            for i in range(15):
                h = _FD_STEP * max(1.0, abs(x[i]))
                h = h if x[i] + h <= hi[i] else -h
                xh = x.copy()
                xh[i] += h
                J[:, i] = (residual(xh) - f0) / h
            J[rows_unbalance, 15:18] = 10.0 * squeeze_wrench_matrix(tips, normals_in, x[12:15], scale_m)
            J[rows_ineq, 18 + np.arange(len(rows_ineq))] = -100.0
            return J

        x0 = np.r_[q_nom[jsel], c0]
        tips0, _, ineq0 = terms(x0)
        A0 = squeeze_wrench_matrix(tips0, normals_in, c0, scale_m)
        lam0 = 1.0 + nnls(A0, -A0.sum(axis=1))[0]      # the best forces >= 1 at the start
        x0 = np.r_[x0, lam0, np.minimum(ineq0, 0.0)]   # the slacks: the start's residual is the penalty's
        lo = np.r_[rng[:, 0], c0 - 0.05, np.ones(3), np.full(len(ineq0), -np.inf)]
        hi = np.r_[rng[:, 1], c0 + 0.05, np.full(3, np.inf), np.zeros(len(ineq0))]
        jac = jacobian
    else:
        hx, hy, hz = obj.size_m
        margin = 0.004
        # Warm start: the sphere grasp of the grip half-width gives the posture; the box's +x axis
        # then points from the thumb to between index and middle.
        warm = least_squares(sphere_residual(hx), x0, bounds=(lo, hi), max_nfev=500).x
        segs, _ = pose(warm, np.array([1.0, 0, 0, 0]))
        tip = {f: 0.5 * (segs[f][0] + segs[f][1]) for f in GRASP_FINGERS}
        ex = 0.5 * (tip["ff"] + tip["mf"]) - tip["th"]
        ex /= np.linalg.norm(ex)
        ey = tip["ff"] - tip["mf"]
        ey -= np.dot(ey, ex) * ex
        ey /= np.linalg.norm(ey)
        rot0 = np.column_stack([ex, ey, np.cross(ex, ey)])
        quat0 = np.zeros(4)
        mujoco.mju_mat2Quat(quat0, rot0.reshape(-1))
        rv0 = np.zeros(3)
        mujoco.mju_quat2Vel(rv0, quat0, 1.0)

        def residual(x):
            quat = _quat_from_rotvec(x[15:18])
            segs, excess = pose(x, quat)
            clear = clip(excess)
            c = x[12:15]
            rot = np.zeros(9)
            mujoco.mju_quat2Mat(rot, quat)
            rot = rot.reshape(3, 3)
            r, pts = [], {}
            for f in GRASP_FINGERS:
                a, b = (rot.T @ (p - c) for p in segs[f])
                sign = -1.0 if f == "th" else 1.0   # thumb on face -x, fingers on face +x
                ea, eb = sign * a[0] - hx, sign * b[0] - hx
                pts[f] = a if ea < eb - 1e-4 else (b if eb < ea - 1e-4 else 0.5 * (a + b))
                r.append((min(ea, eb) - target) * 100.0)
            inside = []
            for f in GRASP_FINGERS:
                inside += [max(0.0, abs(pts[f][1]) - (hy - margin)) * 100.0,
                           max(0.0, abs(pts[f][2]) - (hz - margin)) * 100.0]
            mid = 0.5 * (pts["ff"][1:] + pts["mf"][1:])
            return np.r_[r, inside, 10.0 * (pts["th"][1:] - mid), clear, 0.05 * (x[:12] - q_nom[jsel]),
                         w_centre * (x[12:15] - c0)]

        x0 = np.r_[warm, rv0]
        lo = np.r_[lo, rv0 - np.pi]
        hi = np.r_[hi, rv0 + np.pi]

    sol = least_squares(residual, x0, jac=jac, bounds=(lo, hi), xtol=1e-12, ftol=1e-12, max_nfev=3000)
    max_res = float(np.max(np.abs(sol.fun[:3]))) / 100.0
    q = q_nom.copy()
    q[jsel] = sol.x[:12]
    pos = sol.x[12:15].copy()
    if obj.shape == "sphere":
        quat = np.array([1.0, 0, 0, 0])
    elif stated_pose is not None:
        quat = np.asarray(stated_pose.quat_wxyz, float)
    else:
        quat = _quat_from_rotvec(sol.x[15:18])
    if max_res > MAX_RESIDUAL_M:
        raise ValueError(f"place_object: no initial grasp for {obj.name} found (contact residual "
                         f"{max_res * 1e3:.2f} mm); the object is probably too large or too small")
    _check_only_tips_touch(phys, q, pos, quat)
    return GraspPlacement(q, pos, quat, penetration_m, max_res, int(sol.status), int(sol.nfev))


def _check_only_tips_touch(phys: HandPhysics, q, pos, quat) -> None:
    m = phys.model
    d = mujoco.MjData(m)
    d.qpos[phys.qpos_adr] = q
    a = phys.object_qpos_adr
    d.qpos[a:a + 3] = pos
    d.qpos[a + 3:a + 7] = quat
    mujoco.mj_forward(m, d)
    allowed = {int(m.geom_bodyid[phys.tip_geom_ids[FINGER_PREFIXES.index(f)]]) for f in GRASP_FINGERS}
    touching = set()
    for i in range(d.ncon):
        g1, g2 = int(d.contact[i].geom[0]), int(d.contact[i].geom[1])
        if phys.object_geom_id not in (g1, g2):
            continue
        body = int(m.geom_bodyid[g2 if g1 == phys.object_geom_id else g1])
        if body not in allowed:
            raise ValueError(f"place_object: in the initial grasp the object touches body "
                             f"{m.body(body).name!r} (only the grasping fingertips may)")
        touching.add(body)
    if touching != allowed:
        missing = sorted(m.body(b).name for b in allowed - touching)
        raise ValueError(f"place_object: in the initial grasp the fingertips {missing} do not touch the object")


# --- cache of solved placements -----------------------------------------------------------------
# Solving takes 0.1-5 s natively and ~100x longer in the rig's emulated guest, so the placements of
# the catalogue objects are stored beside this file (grasps.json, written by
# `python -m allegro_tools.sim.grasp`, which `make lock` runs). The solve's last digits depend on
# the numerical libraries (and on the CPU and BLAS kernels they pick), so the file records the
# versions it was computed with. A cached placement is used only if those are the installed ones,
# its key matches (shape, sizes, penetration, hash of the model file) and it passes the same
# contact check as a fresh one; otherwise the grasp is solved again.
CACHE_PATH = Path(__file__).with_name("grasps.json")
SOLVER_PACKAGES = ("mujoco", "numpy", "scipy")


def solver_versions() -> dict[str, str]:
    """Installed versions of the libraries a solved placement depends on."""
    return {name: importlib.metadata.version(name) for name in SOLVER_PACKAGES}


def read_cache(path: Path | None = None) -> tuple[dict[str, str], dict[str, dict]]:
    """(versions the cache was computed with, its placements by cache_key); ({}, {}) if the file is
    missing or not a cache. Raises nothing: a bad cache only means solving."""
    try:
        doc = json.loads((path or CACHE_PATH).read_text())
        versions, grasps = doc["computed_with"], doc["grasps"]
    except (OSError, ValueError, KeyError, TypeError):
        return {}, {}
    if not (isinstance(versions, dict) and isinstance(grasps, dict)):
        return {}, {}
    return versions, grasps


def cache_key(phys: HandPhysics, penetration_m: float, posture_rad=None, stated_pose: StatedPose | None = None) -> str:
    obj = phys.obj
    model_file = phys.cfg.model_path or default_model_path()
    digest = hashlib.sha256(Path(model_file).read_bytes()).hexdigest()[:16]
    sizes = ",".join(f"{s:.6g}" for s in obj.size_m)
    key = f"{obj.shape}:{sizes}:pen={penetration_m:.6g}:model={digest}"
    if posture_rad is not None:
        q = ",".join(f"{x:.6f}" for x in check_posture(posture_rad))
        key += ":posture=" + hashlib.sha256(q.encode()).hexdigest()[:16]
    if stated_pose is not None and obj.shape == "box":
        p = ",".join(f"{x:.6f}" for x in stated_pose.center_m + stated_pose.quat_wxyz) + "," + ",".join(stated_pose.faces)
        key += ":pose=" + hashlib.sha256(p.encode()).hexdigest()[:16]
    return key


def _verify(phys: HandPhysics, g: GraspPlacement, stated_pose: StatedPose | None = None) -> float:
    """Largest contact residual of a placement [m] (MuJoCo distance of each grasping tip geom to the
    object vs -penetration; a box at a stated pose: each tip sphere's height over its face vs its
    radius less the penetration); raises like place_object if anything else touches."""
    _check_only_tips_touch(phys, g.q_rad, g.object_pos_m, g.object_quat_wxyz)
    m = phys.model
    d = mujoco.MjData(m)
    d.qpos[phys.qpos_adr] = g.q_rad
    a = phys.object_qpos_adr
    d.qpos[a:a + 3] = g.object_pos_m
    d.qpos[a + 3:a + 7] = g.object_quat_wxyz
    mujoco.mj_kinematics(m, d)
    if stated_pose is not None and phys.obj.shape == "box":
        rot = np.zeros(9)
        mujoco.mju_quat2Mat(rot, g.object_quat_wxyz)
        sites = phys.tip_site_ids[[FINGER_PREFIXES.index(f) for f in GRASP_FINGERS]]
        gap, _ = face_contact_residuals((d.site_xpos[sites] - g.object_pos_m) @ rot.reshape(3, 3), stated_pose.faces,
                                        phys.obj.size_m, float(m.site_size[sites[0], 0]) - g.penetration_m, 0.0)
        return float(np.abs(gap).max())
    fromto = np.zeros(6)
    res = [abs(mujoco.mj_geomDistance(m, d, int(phys.tip_geom_ids[FINGER_PREFIXES.index(f)]), phys.object_geom_id,
                                      0.05, fromto) + g.penetration_m) for f in GRASP_FINGERS]
    return max(res)


def placement(phys: HandPhysics, penetration_m: float = 0.001, posture_rad=None,
              stated_pose: StatedPose | None = None) -> GraspPlacement:
    """The initial grasp of `phys.obj` (near `posture_rad` if given, a box at `stated_pose` if
    given, see place_object): from the cache if valid there, else solved."""
    if phys.obj is None:
        raise ValueError("placement: the simulation has no object")
    key = cache_key(phys, penetration_m, posture_rad, stated_pose)
    versions, grasps = read_cache()
    try:
        if versions != solver_versions():
            raise KeyError("cache computed with other library versions")
        entry = grasps[key]
        g = GraspPlacement(np.array(entry["q_rad"]), np.array(entry["object_pos_m"]),
                           np.array(entry["object_quat_wxyz"]), penetration_m, float(entry["max_residual_m"]))
        if _verify(phys, g, stated_pose) <= MAX_RESIDUAL_M:
            return g
    except (OSError, KeyError, ValueError, TypeError):
        pass
    return place_object(phys, penetration_m, posture_rad=posture_rad, stated_pose=stated_pose)


def experiment_postures() -> list:
    """The scenes (experiment_scene.ExperimentScene: object, initial posture, stated pose) of the
    planner's built-in experiments, whose grasps allegro-demo starts the rig from."""
    return [experiment_scene(name) for name in ALL_EXPERIMENTS]


def write_cache(penetration_m: float = 0.001) -> dict:
    """Solve and store the default grasp of every catalogue object and the grasp near every
    built-in experiment's initial posture (solving takes minutes in the emulated guest)."""

    jobs = [(obj.name, obj, None, None) for obj in CATALOGUE.values()]
    jobs += [(f"{s.object.name} ({s.name})", s.object, s.posture_rad, s.object_pose) for s in experiment_postures()]
    out = {}
    for label, obj, posture, pose in jobs:
        phys = HandPhysics(PhysicsConfig(), obj)
        key = cache_key(phys, penetration_m, posture, pose)
        if key in out:                         # experiments sharing a posture (apple1, apple2)
            out[key]["object"] = out[key]["object"][:-1] + ", " + label.split("(")[1]
            continue
        g = place_object(phys, penetration_m, posture_rad=posture, stated_pose=pose)
        out[key] = {
            "object": label, "q_rad": g.q_rad.tolist(), "object_pos_m": g.object_pos_m.tolist(),
            "object_quat_wxyz": g.object_quat_wxyz.tolist(), "max_residual_m": g.max_residual_m}
    doc = {"computed_with": solver_versions(), "grasps": out}
    CACHE_PATH.write_text(json.dumps(doc, indent=1, sort_keys=True) + "\n")
    return out


if __name__ == "__main__":
    for key, entry in write_cache().items():
        print(f"{entry['object']:10s} {key}  residual {entry['max_residual_m'] * 1e3:.4f} mm")
