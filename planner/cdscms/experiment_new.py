"""A new experiment file from a few choices (`cdscms experiment new`): the object (sphere or
cuboid, its size and mass), the posture the grasp starts near (a named pre-shape of the built-in
files, or joint angles), the contacting fingers and the target (a rotation of the initial Kt, or
Kt_d's diagonal), with a synthesised initial grasp - the posture near the chosen one whose
fingertip spheres touch the object, with the object centre free, a squeeze that balances without
friction and, for a hand with collision geometry (the Allegro's MJCF), every other link clear of
the object and no two fingers overlapping (initial.synthesise_grasp, as experiment_fit fits the
built-in files). A cuboid's orientation (`rpy_rad`) and faces are stated in the file, so that the
simulated hand grips it as the planner does. The text is checked before it is returned: it loads
as an experiment file and its initial grasp is stabilised (the hand holds the object)."""
from __future__ import annotations

import json
import math
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ._validate import GraspInputError, array, scalar
from .allegro import builtin_hand
from .contacts import make_contacts
from .experiment import AXES, TARGET_FRAMES, builtin_experiments, load_experiment
from .experiment_file import read_experiment_file
from .initial import BALANCE_WEIGHT, CUBOID_FACES, synthesise_grasp
from .kinematics import contact_points, forward_kinematics
from .link_geometry import builtin_link_geometry
from .objects import Cuboid, Sphere
from .transforms import rpy_to_matrix

SHAPES = ("sphere", "cuboid")
FINGERS_UP_M_S2 = (0.0, 0.0, -9.81)      # the built-in files' (the paper's vertical mount)
# a cuboid's default orientation, the built-in crackers pack's: turned 45 deg about the palm's y,
# so that the thumb (face -x) and index and middle (face +x) reach parallel faces with every
# other link clear - with the box's axes the palm's, the fingers cannot reach around it
BOX_RPY_RAD = (0.0, -math.pi / 4, 0.0)


class SynthesisError(RuntimeError):
    """Valid choices for which no touching, held initial grasp was found."""


def named_postures() -> dict[str, tuple[str, np.ndarray]]:
    """Each posture name of the built-in files -> (the first file with it, its initial q_rad):
    the pre-shapes a new grasp can start near (extended, middle, folded)."""
    out = {}
    for p in builtin_experiments():
        ini = read_experiment_file(p)[1].get("initial", {})
        if "posture" in ini and "q_rad" in ini and ini["posture"] not in out:
            out[ini["posture"]] = (p.stem, np.array(ini["q_rad"], dtype=float))
    return out


@dataclass(frozen=True)
class NewExperiment:
    """The choices of a new experiment (SI units, palm frame; the target in `frame`)."""
    name: str
    shape: str                       # "sphere" or "cuboid"
    size_m: tuple                    # sphere: (radius,); cuboid: half extents (hx, hy, hz)
    mass_kg: float
    posture: str | None = None       # a named posture (named_postures) ...
    q_rad: tuple | None = None       # ... or the joint angles to start near
    fingers: tuple | None = None     # contacting fingers (default: the hand's default set)
    rotate: tuple | None = None      # (axis "X"/"Y"/"Z", angle_deg): Kt_d = R Kt0 R^T ...
    kt_diag_n_per_m: tuple | None = None   # ... or Kt_d = diag(...)
    frame: str = "paper"
    title: str | None = None
    faces: tuple | None = None       # cuboid: the face each contact touches ("+x", "-x", ...)
    center_m: tuple | None = None    # where the object centre starts (default: among the fingertips)
    rpy_rad: tuple | None = None     # cuboid: its orientation in the palm frame (default BOX_RPY_RAD)
    gravity_palm_m_s2: tuple = FINGERS_UP_M_S2
    seed: int = 0
    iterations: int = 25
    hand_model: str = "allegro_v4_right"


def _check(spec: NewExperiment):
    """The choices, checked (GraspInputError naming the one that is wrong): hand, contacts,
    object, start posture."""
    if not isinstance(spec.name, str) or not spec.name or any(c in spec.name for c in '"\\\n'):
        raise GraspInputError(f"name: expected a plain non-empty string, got {spec.name!r}")
    hand = builtin_hand(spec.hand_model)
    fingers = list(spec.fingers) if spec.fingers is not None else list(hand.default_contacts)
    if len(set(fingers)) != len(fingers):
        raise GraspInputError(f"fingers: each finger once, got {fingers}")
    contacts = make_contacts(hand, [{"finger": f} for f in fingers])
    mass = scalar("mass_kg", spec.mass_kg, nonnegative=True)
    if spec.shape not in SHAPES:
        raise GraspInputError(f"shape: expected one of {list(SHAPES)}, got {spec.shape!r}")
    if spec.shape == "sphere":
        size = array("radius_m", spec.size_m, (1,))
        if not size[0] > 0:
            raise GraspInputError(f"radius_m: must be > 0, got {size[0]}")
    else:
        size = array("half_extents_m", spec.size_m, (3,))
        if np.any(size <= 0):
            raise GraspInputError(f"half_extents_m: must all be > 0, got {size.tolist()}")
    if (spec.posture is None) == (spec.q_rad is None):
        raise GraspInputError("posture: give a named posture or q_rad (16 joint angles), one of them")
    if spec.posture is not None:
        postures = named_postures()
        if spec.posture not in postures:
            raise GraspInputError(f"posture: expected one of {sorted(postures)}, got {spec.posture!r}")
        q_shape = postures[spec.posture][1].copy()
        # a contacting finger the built-in posture leaves straight (the ring) starts as the middle
        names = hand.finger_names
        if "middle" in names:
            mid = slice(hand.q_offsets[names.index("middle")], hand.q_offsets[names.index("middle") + 1])
            for f in contacts.finger:
                sl = slice(hand.q_offsets[f], hand.q_offsets[f + 1])
                if not q_shape[sl].any() and sl.stop - sl.start == mid.stop - mid.start:
                    q_shape[sl] = q_shape[mid]
                    q_shape[sl.start] = 0.0
    else:
        q_shape = array("q_rad", spec.q_rad, (hand.nq,))
        if not hand.within_limits(q_shape).all():
            bad = [hand.joint_names[i] for i in np.nonzero(~hand.within_limits(q_shape))[0]]
            raise GraspInputError(f"q_rad: outside the joint limits at {bad}")
    if (spec.rotate is None) == (spec.kt_diag_n_per_m is None):
        raise GraspInputError("target: give a rotation (axis, angle_deg) or kt_diag_n_per_m, one of them")
    if spec.rotate is not None:
        if len(spec.rotate) != 2 or spec.rotate[0] not in AXES:
            raise GraspInputError(f"rotate: expected (axis X, Y or Z, angle_deg), got {spec.rotate!r}")
        scalar("rotate angle_deg", spec.rotate[1])
    else:
        d = array("kt_diag_n_per_m", spec.kt_diag_n_per_m, (3,))
        if np.any(d <= 0):
            raise GraspInputError(f"kt_diag_n_per_m: must all be > 0, got {d.tolist()}")
    if spec.frame not in TARGET_FRAMES:
        raise GraspInputError(f"frame: expected one of {sorted(TARGET_FRAMES)}, got {spec.frame!r}")
    if spec.faces is not None:
        if spec.shape != "cuboid":
            raise GraspInputError("faces: only for a cuboid")
        if len(spec.faces) != contacts.nc or any(f not in CUBOID_FACES for f in spec.faces):
            raise GraspInputError(f"faces: expected {contacts.nc} of {list(CUBOID_FACES)} (one per finger), "
                                  f"got {list(spec.faces)}")
    if spec.rpy_rad is not None:
        if spec.shape != "cuboid":
            raise GraspInputError("rpy_rad: only for a cuboid (a sphere has no orientation)")
        array("rpy_rad", spec.rpy_rad, (3,))
    array("gravity_palm_m_s2", spec.gravity_palm_m_s2, (3,))
    if not (isinstance(spec.seed, int) and isinstance(spec.iterations, int) and spec.iterations >= 0):
        raise GraspInputError("seed, iterations: expected integers (iterations >= 0)")
    return hand, fingers, contacts, mass, size, q_shape


def box_rpy_rad(spec: NewExperiment) -> tuple:
    """A cuboid's orientation: the given one, else BOX_RPY_RAD."""
    return tuple(spec.rpy_rad) if spec.rpy_rad is not None else BOX_RPY_RAD


def _num(v) -> str:
    return repr(float(v))


def _list(v) -> str:
    return "[" + ", ".join(_num(x) for x in v) + "]"


def _default_faces(fingers):
    # the thumb on the face towards the palm, the fingers on the far one (as crackers)
    return ["-x" if f == "thumb" else "+x" for f in fingers]


def render(spec: NewExperiment, q, center, fingers, faces) -> str:
    """The experiment file's text."""
    if spec.rotate is not None:
        target = f'rotate = {{ axis = "{spec.rotate[0]}", angle_deg = {_num(spec.rotate[1])} }}'
        label = f"Rot({spec.rotate[0]}, {float(spec.rotate[1]):g} deg) of the initial Kt"
    else:
        target = f"diag_n_per_m = {_list(spec.kt_diag_n_per_m)}"
        label = "Kt_d = diag(" + ", ".join(f"{float(v):g}" for v in spec.kt_diag_n_per_m) + ") N/m"
    if spec.shape == "sphere":
        size = f"radius_m = {_num(spec.size_m[0])}"
        what = f"sphere (radius {float(spec.size_m[0]) * 1e3:g} mm)"
    else:
        size = (f"rpy_rad = {_list(box_rpy_rad(spec))}   # its orientation in the palm frame, kept by the fit "
                "and the simulated hand\n" f"half_extents_m = {_list(spec.size_m)}")
        what = "cuboid (" + " x ".join(f"{2e3 * float(h):g}" for h in spec.size_m) + " mm)"
    start = f"posture {spec.posture!r}" if spec.posture is not None else "the given joint angles"
    title = spec.title or f"{what}, {start}, target {label}"
    lines = [
        f"# {title}",
        "# Written by `cdscms experiment new`: the initial joint angles are the touching posture near",
        f"# {start} (fingertip spheres on the object, the object centre free, a squeeze that",
        "# balances without friction, the other links clear of the object; initial.synthesise_grasp),",
        "# checked to load and to hold the object after stabilisation.",
        f"name = {json.dumps(spec.name)}",
        f"title = {json.dumps(title)}",
        f"gravity_palm_m_s2 = {_list(spec.gravity_palm_m_s2)}",
        "",
        "[hand]",
        f"model = {json.dumps(spec.hand_model)}",
        "contacts = [" + ", ".join(json.dumps(f) for f in fingers) + "]",
        "",
        "[object]",
        f'shape = "{spec.shape}"',
        f"center_m = {_list(center)}",
        size,
        f"mass_kg = {_num(spec.mass_kg)}",
        "",
        "[initial]",
        f"posture = {json.dumps(spec.posture or 'given')}",
    ]
    if faces is not None:
        lines.append("faces = [" + ", ".join(json.dumps(f) for f in faces) + "]   # the faces q_rad was fitted on")
    lines += [
        f"q_rad = {_list(q)}",
        "",
        f"[target]   # in the {spec.frame} frame",
        f'frame = "{spec.frame}"',
        target,
        "",
        "[optimisation]",
        f"seed = {int(spec.seed)}",
        f"iterations = {int(spec.iterations)}",
        "",
    ]
    return "\n".join(lines)


def new_experiment(spec: NewExperiment) -> str:
    """The text of a complete experiment file for `spec`, checked: it loads, and the stabilised
    initial grasp holds the object. GraspInputError for a bad choice (naming it), SynthesisError
    when no touching posture near the start is found or the hand would not hold the object."""
    hand, fingers, contacts, mass, size, q_shape = _check(spec)
    if spec.center_m is not None:
        c0 = array("center_m", spec.center_m, (3,))
    else:
        c0 = contact_points(forward_kinematics(hand, q_shape), contacts).mean(axis=0)
    T = np.eye(4)
    if spec.shape == "cuboid":
        T[:3, :3] = rpy_to_matrix(np.asarray(box_rpy_rad(spec), float))
    T[:3, 3] = c0
    obj = Sphere(c0, float(size[0]), mass) if spec.shape == "sphere" else Cuboid(T, size, mass)
    faces = None
    if spec.shape == "cuboid":
        faces = list(spec.faces) if spec.faces is not None else _default_faces(fingers)
    try:
        q, center = synthesise_grasp(hand, contacts, obj, q_shape, faces=faces, balance_weight=BALANCE_WEIGHT,
                                     link_geometry=builtin_link_geometry(hand))
    except GraspInputError as exc:
        hint = (" (a box: another orientation rpy_rad, other faces or another posture may grip it)"
                if spec.shape == "cuboid" else "")
        raise SynthesisError(f"no initial grasp: {exc}{hint}") from None
    if not all(math.isfinite(v) for v in (*q, *center)):
        raise SynthesisError("no initial grasp: the synthesis did not converge")
    text = render(spec, q, center, fingers, faces)
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / f"{spec.name}.toml"
        p.write_text(text)
        try:
            exp = load_experiment(p)
        except GraspInputError as exc:              # a bug here: the writer and the loader disagree
            raise RuntimeError(f"experiment new wrote a file its loader refuses: {exc}") from None
        try:
            exp.optimiser().initial(exp.q0)
        except GraspInputError as exc:
            raise SynthesisError(f"the synthesised grasp does not hold the object: {exc}") from None
    return text
