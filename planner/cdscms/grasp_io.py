"""The grasp description (`cdscms analyze GRASP.json`): parsing with field-named errors, and the
analysis that turns one description into one JSON-ready result. The keys are a public contract
(see planner/README.md); new keys may be added, existing ones never change meaning."""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import transforms as tf
from ._validate import GraspInputError, array, scalar, spd, transform, unit_vectors
from .allegro import builtin_hand
from .contacts import ContactSet, make_contacts
from .forces import ForceParams, internal_force_basis, optimise_forces, particular_forces, stable_contacts
from .grasp import StiffnessError, compliance_matrix, rotated_target, stiffness_axes, stiffness_error
from .hand import Finger, Hand
from .mjcf import load_mjcf
from .objects import CenterOnly, Cuboid, Sphere
from .stabilise import stabilise
from .state import GraspModel, GraspState

STABILITY_MARGIN = -0.01
INPUT_KEYS = {"hand", "q", "contacts", "object", "normals", "Cs", "kq", "w", "mu", "f_min",
              "f_max", "k", "Kt_d", "stabilise", "stabilise_f_min", "stabilise_f_max"}


@dataclass(frozen=True, eq=False)
class GraspSpec:
    hand: Hand
    q: np.ndarray
    contacts: ContactSet
    obj: object
    normals: np.ndarray | None
    Cs: np.ndarray
    kq: np.ndarray
    w: np.ndarray
    params: ForceParams
    Kt_d: object          # None, a 3x3 array, or ("rotate", R)
    stabilise: bool
    stab_params: ForceParams


def _get(doc, key, where=""):
    if key not in doc:
        raise GraspInputError(f"{where}{key}: required field missing")
    return doc[key]


def parse_hand(spec, base_dir: Path = Path(".")) -> Hand:
    if not isinstance(spec, dict) or len(spec) != 1 or next(iter(spec)) not in ("model", "mjcf", "fingers"):
        raise GraspInputError('hand: expected {"model": name}, {"mjcf": path} or {"fingers": [...]}')
    if "model" in spec:
        if not isinstance(spec["model"], str):
            raise GraspInputError("hand.model: expected a string")
        return builtin_hand(spec["model"])
    if "mjcf" in spec:
        if not isinstance(spec["mjcf"], str):
            raise GraspInputError("hand.mjcf: expected a path string")
        p = Path(spec["mjcf"])
        return load_mjcf(p if p.is_absolute() else base_dir / p)
    fingers = spec["fingers"]
    if not isinstance(fingers, list) or not fingers:
        raise GraspInputError("hand.fingers: expected a non-empty list")
    out = []
    for i, f in enumerate(fingers):
        where = f"hand.fingers[{i}]"
        if not isinstance(f, dict):
            raise GraspInputError(f"{where}: expected an object")
        unknown = set(f) - {"name", "base", "dh", "joints", "tip", "lower", "upper", "gamma", "tip_radius"}
        if unknown:
            raise GraspInputError(f"{where}: unknown keys {sorted(unknown)}")
        name = f.get("name", f"finger{i}")
        if not isinstance(name, str) or not name:
            raise GraspInputError(f"{where}.name: expected a non-empty string")
        if ("dh" in f) == ("joints" in f):
            raise GraspInputError(f"{where}: give exactly one of 'dh' or 'joints'")
        common = dict(lower_rad=f.get("lower"), upper_rad=f.get("upper"), gamma=f.get("gamma"),
                      tip_radius_m=f.get("tip_radius", 0.012))
        base = None if "base" not in f else transform(f"{where}.base", f["base"], allow_reflection=True)
        tip = None if "tip" not in f else _pose(f"{where}.tip", f["tip"])
        try:
            if "dh" in f:
                out.append(Finger.from_dh(name, array(f"{where}.dh", f["dh"], (None, 4)), base, tip=tip, **common))
            else:
                js = f["joints"]
                if not isinstance(js, list) or not js:
                    raise GraspInputError(f"{where}.joints: expected a non-empty list")
                origins, axes, lo, up = [], [], [], []
                for j, jd in enumerate(js):
                    wj = f"{where}.joints[{j}]"
                    if not isinstance(jd, dict) or "axis" not in jd:
                        raise GraspInputError(f"{wj}: expected an object with 'axis' and 'origin' or 'xyz'/'rpy'")
                    origins.append(_pose(wj, jd))
                    axes.append(array(f"{wj}.axis", jd["axis"], (3,)))
                    lo.append(jd.get("lower", -np.inf)); up.append(jd.get("upper", np.inf))
                if common["lower_rad"] is None:
                    common["lower_rad"], common["upper_rad"] = lo, up
                out.append(Finger.from_joints(name, origins, axes, np.eye(4) if tip is None else tip,
                                              base, **common))
        except GraspInputError as exc:
            msg = str(exc)
            raise GraspInputError(msg if msg.startswith(where) else f"{where}: {msg}") from None
    return Hand("custom", tuple(out))


def _pose(where, spec) -> np.ndarray:
    """A 4x4 from a matrix, {"origin": 4x4} or {"xyz": [...], "rpy": [...]} (URDF)."""
    if isinstance(spec, dict):
        if "origin" in spec:
            return transform(f"{where}.origin", spec["origin"])
        xyz = array(f"{where}.xyz", spec.get("xyz", [0, 0, 0]), (3,))
        rpy = array(f"{where}.rpy", spec.get("rpy", [0, 0, 0]), (3,))
        return tf.make_transform(tf.rpy_to_matrix(rpy), xyz)
    return transform(where, spec)


def parse_object(spec):
    if not isinstance(spec, dict):
        raise GraspInputError('object: expected {"center": ...}, {"sphere": {...}} or {"cuboid": {...}}')
    kinds = [k for k in ("center", "sphere", "cuboid") if k in spec]
    if len(kinds) != 1:
        raise GraspInputError("object: give exactly one of 'center', 'sphere', 'cuboid'")
    mass = spec.get("mass", 0.0)
    if kinds[0] == "center":
        return CenterOnly(array("object.center", spec["center"], (3,)), scalar("object.mass", mass, nonnegative=True))
    d = spec[kinds[0]]
    if not isinstance(d, dict):
        raise GraspInputError(f"object.{kinds[0]}: expected an object")
    mass = d.get("mass", mass)
    if kinds[0] == "sphere":
        return Sphere(array("object.sphere.center", _get(d, "center", "object.sphere."), (3,)),
                      scalar("object.sphere.radius", _get(d, "radius", "object.sphere."), positive=True),
                      scalar("object.sphere.mass", mass, nonnegative=True))
    return Cuboid(transform("object.cuboid.pose", _get(d, "pose", "object.cuboid.")),
                  array("object.cuboid.half_extents", _get(d, "half_extents", "object.cuboid."), (3,)),
                  scalar("object.cuboid.mass", mass, nonnegative=True))


def parse_grasp(doc, base_dir: Path = Path(".")) -> GraspSpec:
    if not isinstance(doc, dict):
        raise GraspInputError("grasp: the top level must be a JSON object")
    unknown = set(doc) - INPUT_KEYS
    if unknown:
        raise GraspInputError(f"grasp: unknown keys {sorted(unknown)} (known: {sorted(INPUT_KEYS)})")
    hand = parse_hand(_get(doc, "hand"), base_dir)
    q = array("q", _get(doc, "q"), (hand.nq,))
    contacts = make_contacts(hand, doc["contacts"]) if "contacts" in doc else \
        make_contacts(hand, [{"finger": f} for f in hand.default_contacts])
    obj = parse_object(_get(doc, "object"))
    normals = None
    if "normals" in doc:
        normals = unit_vectors("normals", doc["normals"], contacts.nc)
    Cs = compliance_matrix(doc.get("Cs", 1e-4), contacts.nc)
    kq = _parse_kq(doc.get("kq", {"alpha": 4.0}), hand)
    w = array("w", doc.get("w", [0.0] * 6), (6,))
    try:
        params = ForceParams(mu=doc.get("mu", 0.8), f_min=doc.get("f_min", 1.0),
                             f_max=doc.get("f_max", 30.0), k=doc.get("k", 1e-3))
        stab = ForceParams(mu=doc.get("mu", 0.8), f_min=doc.get("stabilise_f_min", 2.0),
                           f_max=doc.get("stabilise_f_max", 5.0), k=doc.get("k", 1e-3))
    except (TypeError, ValueError) as exc:
        raise GraspInputError(str(exc)) from None
    Kt_d = None
    if "Kt_d" in doc:
        v = doc["Kt_d"]
        if isinstance(v, dict):
            if set(v) != {"axis", "angle_deg"}:
                raise GraspInputError('Kt_d: expected a 3x3 matrix or {"axis": [x, y, z], "angle_deg": a} '
                                      "(a rotation of the grasp's own Kt)")
            R = tf.rot_axis(array("Kt_d.axis", v["axis"], (3,)), np.radians(scalar("Kt_d.angle_deg", v["angle_deg"])))
            Kt_d = ("rotate", R)
        else:
            Kt_d = spd("Kt_d", v, 3)
    stabilise = doc.get("stabilise", False)
    if not isinstance(stabilise, bool):
        raise GraspInputError("stabilise: expected true or false")
    return GraspSpec(hand, q, contacts, obj, normals, Cs, kq, w, params, Kt_d, stabilise, stab)


def _parse_kq(v, hand: Hand) -> np.ndarray:
    if isinstance(v, dict):
        unknown = set(v) - {"alpha", "gamma"}
        if unknown or "alpha" not in v:
            raise GraspInputError('kq: expected a list of nq numbers or {"alpha": a, "gamma": [...]}')
        alpha = scalar("kq.alpha", v["alpha"], positive=True)
        gamma = None if "gamma" not in v else array("kq.gamma", v["gamma"], (hand.nq,))
        if gamma is None and hand.gamma is None:
            raise GraspInputError("kq.gamma: this hand has no stiffness synergy; give kq.gamma")
        return hand.kq(alpha, gamma)
    k = array("kq", v, (hand.nq,))
    if np.any(k <= 0):
        raise GraspInputError("kq: joint stiffnesses must be > 0 (Nm/rad)")
    return k


def _rows(a) -> list:
    return np.asarray(a, dtype=float).tolist()


def analyze(spec: GraspSpec) -> dict:
    """Every quantity of method.md sections 2-4 (and 5 with stabilise) for one grasp."""
    model = GraspModel(spec.hand, spec.contacts, spec.Cs)
    st: GraspState = model.evaluate(spec.q, spec.kq, spec.obj, spec.normals)
    E = internal_force_basis(st.G, st.J, st.kq, model.Cs)
    lam_p = particular_forces(st.G, spec.w)
    sol = optimise_forces(E, lam_p, st.normals, spec.params)
    ax = stiffness_axes(st.Kt)
    stable = stable_contacts(sol.lam, st.normals, spec.params.mu, STABILITY_MARGIN)
    out = {
        "hand": spec.hand.name, "nq": spec.hand.nq, "nc": st.nc,
        "contacts": list(spec.contacts.labels),
        "contact_points": _rows(st.points), "normals": _rows(st.normals),
        "G": _rows(st.G), "J": _rows(st.J), "Kc": _rows(st.Kc), "K": _rows(st.K), "Kt": _rows(st.Kt),
        "Kt_singular_values": _rows(ax.values), "Kt_axes": _rows(ax.axes),
        "E_projector": _rows(E @ E.T), "dim_E": int(E.shape[1]),
        "lambda": _rows(sol.lam), "cost": sol.cost, "pcr": sol.pcr, "sigma": _rows(sol.sigma),
        "stable": [bool(b) for b in stable], "stability_margin": STABILITY_MARGIN,
        "force_params": {"mu": spec.params.mu, "f_min": spec.params.f_min,
                         "f_max": spec.params.f_max, "k": spec.params.k},
        "newton_iterations": sol.iterations,
        "equilibrium_residual": float(np.abs(st.G @ sol.lam + spec.w).max()),
    }
    reflected = [f.name for f in spec.hand.fingers if f.reflected]
    if reflected:
        out["reflected_fingers"] = reflected
        out["jacobian_convention"] = (
            "J is dFK/dq. The fingers in reflected_fingers have a mirrored base (det -1); for them "
            "SynGrasp's geometric Jacobian z x (c - o) is -dFK/dq (its columns have the opposite "
            "sign). K, Kt and every force result are the same in both conventions.")
    if hasattr(spec.obj, "signed_distance") and not isinstance(spec.obj, CenterOnly):
        radii = np.array([spec.hand.fingers[f].tip_radius_m for f in spec.contacts.finger])
        pen = radii - spec.obj.signed_distance(st.points)
        out["penetration_m"] = _rows(pen)
        out["in_contact"] = [bool(p > 0) for p in pen]
    if spec.Kt_d is not None:
        Kt_d = rotated_target(st.Kt, spec.Kt_d[1]) if isinstance(spec.Kt_d, tuple) else spec.Kt_d
        e: StiffnessError = stiffness_error(st.Kt, Kt_d)
        out.update({"Kt_d": _rows(Kt_d), "theta1_deg": e.theta1_deg, "theta2_deg": e.theta2_deg,
                    "beta": e.beta, "Ke": e.Ke})
    if spec.stabilise:
        s = stabilise(model, spec.q, spec.kq, spec.obj, spec.w, spec.stab_params,
                      normals=spec.normals, state=st)
        out["stabilisation"] = {
            "q_r": _rows(s.q_r), "dq": _rows(s.dq), "dx": _rows(s.dx), "lambda_opt": _rows(s.forces.lam),
            "penetration_m": _rows(s.penetration_m), "in_contact": [bool(b) for b in s.in_contact],
            "stable": [bool(b) for b in s.stable], "within_limits": s.within_limits, "ok": s.ok,
            "force_params": {"mu": spec.stab_params.mu, "f_min": spec.stab_params.f_min,
                             "f_max": spec.stab_params.f_max, "k": spec.stab_params.k}}
    return out
