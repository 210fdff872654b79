"""Experiment files (planner/experiments/*.toml): one of the paper's six cases (method.md
section 8) - object, initial grasp, target, optimisation settings - and the paper's numbers to
compare with. Loading validates every field and names the one that is wrong."""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import transforms as tf
from ._validate import GraspInputError, array, scalar
from .allegro import builtin_hand
from .contacts import ContactSet, make_contacts
from .experiment_file import EXPERIMENTS_DIR, read_experiment_file
from .hand import Hand
from .initial import CUBOID_FACES, close_fingers
from .objects import Cuboid, Sphere, gravity_wrench
from .optimise import CdsCmsOptimiser, OptimiseConfig, Run

AXES = {"X": (1.0, 0, 0), "Y": (0, 1.0, 0), "Z": (0, 0, 1.0)}

# Frames a target may be written in: each the rotation palm <- frame (columns = the frame's X, Y,
# Z in palm coordinates). method.md section 8 derives the paper's: Z along the extended fingers
# (vertical, up, in the paper's mount), Y across the fingers (towards the index), X the palm
# normal (palmar) - the palm frame's own axes. The SynGrasp Allegro example's world frame (its
# base Rz(pi/2) Rx(pi/2) Ry(pi/2)) also has Z along the fingers but X across them and Y the palm
# normal (dorsal); kept as a named alternative because the paper's initial errors rule it out for
# this hand (method.md section 8).
R_PALM_PAPER = np.eye(3)
R_PALM_SYNGRASP_EXAMPLE = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
TARGET_FRAMES = {"palm": np.eye(3), "paper": R_PALM_PAPER, "syngrasp-example": R_PALM_SYNGRASP_EXAMPLE}
# A target stated for a left hand acts on this right hand through the mirror across the
# sagittal plane (the paper frame's Y flips): M R M for rotations, M D M (= D) for diagonals.
MIRROR_LEFT = np.diag([1.0, -1.0, 1.0])
PAPER_HANDS = ("right", "left")
TABLE_KEYS = ("theta1", "theta2", "beta", "alpha", "pcr")


@dataclass(frozen=True, eq=False)
class Experiment:
    name: str
    title: str
    table: str                  # "I" or "II"
    hand: Hand
    contacts: ContactSet
    obj: object
    q0: np.ndarray
    posture: str
    target: object              # ("rotate", R) or a 3x3 Kt_d
    target_label: str
    gravity_palm: np.ndarray
    config: OptimiseConfig
    paper: dict                 # key -> (initial, final)
    path: Path
    faces: tuple | None = None  # cuboid: the face each contact touches ([initial] faces), else None

    @property
    def w(self) -> np.ndarray:
        return gravity_wrench(self.obj.mass_kg, self.gravity_palm)

    def optimiser(self, config: OptimiseConfig | None = None) -> CdsCmsOptimiser:
        return CdsCmsOptimiser(self.hand, self.contacts, self.obj, self.target, config or self.config, w=self.w)

    def run(self, config: OptimiseConfig | None = None, progress=None) -> Run:
        return self.optimiser(config).run(self.q0, progress=progress)


# every key a file may hold, per table ("" = top level); anything else is refused (a typo such
# as `mass = 0.18` would otherwise silently give a massless object). object.sim_object names the
# simulated hand's catalogue object (read by the rig through experiment_file.py).
KEYS = {
    "": {"name", "title", "table", "gravity_palm_m_s2", "hand", "object", "initial", "target", "optimisation", "paper"},
    "hand": {"model", "contacts"},
    "object": {"shape", "center_m", "mass_kg", "sim_object"},
    "object.sphere": {"radius_m"},
    "object.cuboid": {"half_extents_m", "rpy_rad"},
    "initial": {"posture", "q_rad", "pregrasp_rad", "closed_rad", "faces"},   # faces: how q_rad was fitted
    "target": {"rotate", "diag_n_per_m", "frame", "paper_hand"},
    "target.rotate": {"axis", "angle_deg"},
    "paper": set(TABLE_KEYS),
}


def _known(table: dict, where: str, allowed) -> None:
    unknown = sorted(set(table) - set(allowed))
    if unknown:
        label = f"[{where}]" if where else "top level"
        raise GraspInputError(f"{label}: unknown keys {unknown} (known: {sorted(allowed)})")


def _required(table: dict, key: str, where: str):
    if key not in table:
        raise GraspInputError(f"{where}.{key}: required key missing")
    return table[key]


def _section(doc, key, where=""):
    v = doc.get(key)
    if v is None:
        raise GraspInputError(f"{where}[{key}]: required table missing")
    if not isinstance(v, dict):
        raise GraspInputError(f"{where}[{key}]: expected a table, got {type(v).__name__}")
    if key in KEYS and key != "object":      # the object's keys depend on its shape
        _known(v, key, KEYS[key])
    return v


def load_experiment(path) -> Experiment:
    try:
        path, doc = read_experiment_file(path)
    except ValueError as exc:
        raise GraspInputError(str(exc)) from None
    where = f"{path.name}: "
    try:
        return _parse(doc, path)
    except GraspInputError as exc:
        raise GraspInputError(where + str(exc)) from None


def _text(doc, key, where, default):
    v = doc.get(key, default)
    if not isinstance(v, str):
        raise GraspInputError(f"{where}{key}: expected a string, got {v!r}")
    return v


def _parse(doc, path) -> Experiment:
    _known(doc, "", KEYS[""])
    name = _text(doc, "name", "", path.stem)
    title = _text(doc, "title", "", name)
    table = _text(doc, "table", "", "")
    hs = _section(doc, "hand")
    hand = builtin_hand(_text(hs, "model", "hand.", "allegro_v4_right"))
    fingers = hs.get("contacts", list(hand.default_contacts))
    if not (isinstance(fingers, list) and fingers and all(isinstance(f, str) for f in fingers)):
        raise GraspInputError(f"hand.contacts: expected a list of finger names, got {fingers!r}")
    contacts = make_contacts(hand, [{"finger": f} for f in fingers])
    o = _section(doc, "object")
    mass = scalar("object.mass_kg", o.get("mass_kg", 0.0), nonnegative=True)
    shape = _required(o, "shape", "object")
    if shape not in ("sphere", "cuboid"):
        raise GraspInputError(f"object.shape: expected 'sphere' or 'cuboid', got {shape!r}")
    _known(o, f"object ({shape})", KEYS["object"] | KEYS[f"object.{shape}"])
    center = array("object.center_m", _required(o, "center_m", "object"), (3,))
    if shape == "sphere":
        obj = Sphere(center, scalar("object.radius_m", _required(o, "radius_m", "object"), positive=True), mass)
    else:
        R = tf.rpy_to_matrix(array("object.rpy_rad", o.get("rpy_rad", [0, 0, 0]), (3,)))
        obj = Cuboid(tf.make_transform(R, center),
                     array("object.half_extents_m", _required(o, "half_extents_m", "object"), (3,)), mass)
    ini = _section(doc, "initial")
    posture = _text(ini, "posture", "initial.", "measured")
    faces = ini.get("faces")
    if faces is not None and not (isinstance(faces, list) and len(faces) == contacts.nc
                                  and all(f in CUBOID_FACES for f in faces)):
        raise GraspInputError(f"initial.faces: expected {contacts.nc} of {list(CUBOID_FACES)}, got {faces!r}")
    if "q_rad" in ini and ("pregrasp_rad" in ini or "closed_rad" in ini):
        raise GraspInputError("initial: give q_rad (measured angles) or pregrasp_rad + closed_rad (automated), not both")
    if "q_rad" in ini:
        q0 = array("initial.q_rad", ini.get("q_rad"), (hand.nq,))
    elif "pregrasp_rad" in ini and "closed_rad" in ini:
        # automated initial grasp (method.md 5.1): close each contacting finger from the pre-grasp
        # posture towards the closed one until its fingertip sphere touches the object
        q_pre = array("initial.pregrasp_rad", ini["pregrasp_rad"], (hand.nq,))
        q_cl = array("initial.closed_rad", ini["closed_rad"], (hand.nq,))
        q0 = close_fingers(hand, contacts, obj, q_pre, q_cl)
    else:
        raise GraspInputError("initial: give q_rad, or pregrasp_rad and closed_rad")
    if not hand.within_limits(q0).all():
        bad = [hand.joint_names[i] for i in np.nonzero(~hand.within_limits(q0))[0]]
        raise GraspInputError(f"initial.q_rad: outside the joint limits at {bad}")
    t = _section(doc, "target")
    frame = t.get("frame", "palm")
    if frame not in TARGET_FRAMES:
        raise GraspInputError(f"target.frame: expected one of {sorted(TARGET_FRAMES)}, got {frame!r}")
    side = t.get("paper_hand", "right")
    if side not in PAPER_HANDS:
        raise GraspInputError(f"target.paper_hand: expected 'right' or 'left', got {side!r}")
    # palm <- target frame, through the mirror when the target was stated for a left hand
    F = TARGET_FRAMES[frame] @ (MIRROR_LEFT if side == "left" else np.eye(3))
    if "rotate" in t and "diag_n_per_m" in t:
        raise GraspInputError("target: give 'rotate' or 'diag_n_per_m', not both")
    if "rotate" in t:
        r = t["rotate"]
        if not isinstance(r, dict):
            raise GraspInputError("target.rotate: expected a table {axis, angle_deg}")
        _known(r, "target.rotate", KEYS["target.rotate"])
        ax = _required(r, "axis", "target.rotate")
        axis = AXES.get(ax) if isinstance(ax, str) else array("target.rotate.axis", ax, (3,))
        if axis is None:
            raise GraspInputError(f"target.rotate.axis: expected X, Y, Z or a vector, got {ax!r}")
        ang = scalar("target.rotate.angle_deg", _required(r, "angle_deg", "target.rotate"))
        target = ("rotate", F @ tf.rot_axis(axis, np.radians(ang)) @ F.T)
        label = f"Rot({ax}, {ang:g} deg)"
    elif "diag_n_per_m" in t:
        d = array("target.diag_n_per_m", t["diag_n_per_m"], (3,))
        if np.any(d <= 0):
            raise GraspInputError("target.diag_n_per_m: must be > 0")
        target, label = F @ np.diag(d) @ F.T, "diag(" + ", ".join(f"{v:g}" for v in d) + ")"
    else:
        raise GraspInputError("target: give 'rotate' = {axis, angle_deg} or 'diag_n_per_m'")
    if frame != "palm" or side != "right":
        label += f" in the {frame} frame" + (" (left hand, mirrored)" if side == "left" else "")
    opt = doc.get("optimisation", {})
    if not isinstance(opt, dict):
        raise GraspInputError("[optimisation]: expected a table")
    fields = OptimiseConfig.__dataclass_fields__
    allowed = set(fields) - {"pcr", "pcr_report", "stab_params"}
    _known(opt, "optimisation", allowed)
    for k, v in opt.items():
        # TOML's types against the field's: a bool is no number here, an integer is a float
        want = {"float": (int, float), "int": (int,), "bool": (bool,), "str": (str,)}.get(str(fields[k].type))
        if want is not None and (not isinstance(v, want) or (isinstance(v, bool) and bool not in want)):
            raise GraspInputError(f"optimisation.{k}: expected {fields[k].type}, got {v!r}")
    config = OptimiseConfig(**opt)
    paper = {}
    pp = doc.get("paper", {})
    if not isinstance(pp, dict):
        raise GraspInputError("[paper]: expected a table")
    _known(pp, "paper", KEYS["paper"])
    for k, v in pp.items():
        paper[k] = tuple(array(f"paper.{k}", v, (2,)).tolist())
    return Experiment(name=name, title=title, table=table, hand=hand,
                      contacts=contacts, obj=obj, q0=q0, posture=posture,
                      target=target, target_label=label,
                      gravity_palm=array("gravity_palm_m_s2", doc.get("gravity_palm_m_s2", [-9.81, 0, 0]), (3,)),
                      config=config, paper=paper, path=path, faces=tuple(faces) if faces is not None else None)


def builtin_experiments() -> list[Path]:
    return sorted(EXPERIMENTS_DIR.glob("*.toml"))


def table_row(run: Run) -> dict:
    """The paper's table entries: theta1, theta2, beta, alpha (optimiser's), PCR (the objective's
    index; pcr_report: the PCR authors' beside it), initial/final."""
    a, b = run.initial, run.final
    return {"theta1": (a.theta1_deg, b.theta1_deg), "theta2": (a.theta2_deg, b.theta2_deg),
            "beta": (a.beta, b.beta), "alpha": (a.alpha, b.alpha), "pcr": (a.pcr, b.pcr),
            "pcr_report": (a.pcr_report, b.pcr_report),
            "iterations": b.iteration, "stop_reason": run.stop_reason}
