"""The simulated hand's scene from a planner experiment file: the object the file describes
(sphere or cuboid, its size and mass), the initial posture its grasp is solved near and the
hand's orientation (gravity in the palm frame) - so that any experiment file, a built-in one or
one written by `cdscms experiment new`, runs on the simulated hand, not only the catalogue's.

The file is read by the planner's own loader (cdscms.experiment: every key validated, the
initial posture computed where the file gives a pre-grasp and a closed posture instead of
q_rad). Friction is not part of an experiment file: it is the catalogue object's the file names
(`[object] sim_object`, or the name without its digits: apple1 -> apple), else ObjectSpec's
default 0.8, the planner's own friction coefficient mu. The object's placement in the hand is
solved by the simulator near the file's posture (grasp.py: its tips are capsules, the planner's
12 mm spheres, so the file's centre is the planner's placement, not the simulator's); for the
built-in files the result is the catalogue object itself, and their cached grasps apply."""
from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np
from cdscms._validate import GraspInputError
from cdscms.experiment_file import experiment_setup, read_experiment_file
from cdscms.objects import CUBOID_FACE_AXES, Cuboid, Sphere

from .scene import CATALOGUE, ObjectSpec

GRASP_FINGER_NAMES = ("thumb", "index", "middle")   # the planner's names of grasp.py's th, ff, mf


@dataclass(frozen=True)
class StatedPose:
    """Where an experiment file puts a box (palm frame): its centre, its orientation (unit
    quaternion w, x, y, z: palm <- box axes) and the face each grasping tip (th, ff, mf) presses."""
    center_m: tuple
    quat_wxyz: tuple
    faces: tuple

    def __post_init__(self) -> None:
        c, q = tuple(self.center_m), tuple(self.quat_wxyz)
        if len(c) != 3 or not all(isinstance(x, (int, float)) and math.isfinite(x) for x in c):
            raise ValueError(f"stated pose: center_m must be 3 finite numbers [m], got {self.center_m!r}")
        if len(q) != 4 or not all(isinstance(x, (int, float)) and math.isfinite(x) for x in q) \
                or abs(math.hypot(*q) - 1.0) > 1e-6:
            raise ValueError(f"stated pose: quat_wxyz must be a unit quaternion (w, x, y, z), got {self.quat_wxyz!r}")
        if len(self.faces) != len(GRASP_FINGER_NAMES) or any(f not in CUBOID_FACE_AXES for f in self.faces):
            raise ValueError(f"stated pose: faces must be {len(GRASP_FINGER_NAMES)} of {sorted(CUBOID_FACE_AXES)} "
                             f"(th, ff, mf), got {self.faces!r}")
        object.__setattr__(self, "center_m", tuple(float(x) for x in c))
        object.__setattr__(self, "quat_wxyz", tuple(float(x) for x in q))
        object.__setattr__(self, "faces", tuple(self.faces))


@dataclass(frozen=True)
class ExperimentScene:
    name: str                        # the experiment's
    object: ObjectSpec
    posture_rad: tuple               # 16 joint angles, bus order: the initial grasp is solved near them
    gravity_palm_m_per_s2: tuple     # the hand's orientation
    object_pose: StatedPose | None = None  # a box whose file states rpy_rad and faces: where it puts it


def experiment_scene(name_or_path) -> ExperimentScene:
    """The scene of a built-in experiment (name) or an experiment file (path). ValueError naming
    what is wrong with the file."""
    # late: the planner's loader imports scipy and the optimiser (python -X importtime: 0.98 s natively
    # after numpy and MuJoCo; minutes in the emulated guest), which allegro-sim needs only with --experiment
    from cdscms.experiment import load_experiment  # noqa: PLC0415 - see above

    try:
        exp = load_experiment(name_or_path)
    except GraspInputError as exc:
        raise ValueError(f"experiment {name_or_path}: {exc}") from None
    setup = experiment_setup(str(exp.path))
    obj = exp.obj
    if isinstance(obj, Sphere):
        shape, size = "sphere", (float(obj.radius_m),)
    elif isinstance(obj, Cuboid):
        shape, size = "box", tuple(float(h) for h in obj.half_extents_m)
    else:                                       # the loader makes no other kind
        raise ValueError(f"experiment {exp.path}: the simulated hand needs a sphere or a cuboid")
    known = CATALOGUE.get(setup.object_name)
    spec = ObjectSpec(known.name if known else exp.name, shape, size, float(obj.mass_kg),
                      **({"friction": known.friction, "torsional_friction_m": known.torsional_friction_m}
                         if known else {}))
    pose = None
    if isinstance(obj, Cuboid) and exp.faces is not None and "rpy_rad" in read_experiment_file(exp.path)[1]["object"]:
        # the file states the box's orientation and how it is gripped: the simulated hand keeps
        # that pose and those faces (th, ff, mf). Without rpy_rad (older files, `cdscms experiment
        # new`'s, fitted with the tip spheres alone) the simulator solves the orientation.
        fingers = [exp.hand.fingers[f].name for f in exp.contacts.finger]
        if sorted(fingers) != sorted(GRASP_FINGER_NAMES):
            raise ValueError(f"experiment {exp.path}: the simulated hand grasps a box with {list(GRASP_FINGER_NAMES)}, "
                             f"the file's contacts are {fingers}")
        faces = tuple(exp.faces[fingers.index(n)] for n in GRASP_FINGER_NAMES)
        quat = np.zeros(4)
        mujoco.mju_mat2Quat(quat, np.ascontiguousarray(obj.pose[:3, :3]).reshape(-1))
        pose = StatedPose(tuple(obj.center.tolist()), tuple(quat.tolist()), faces)
    return ExperimentScene(exp.name, spec, tuple(float(x) for x in exp.q0),
                           tuple(float(x) for x in exp.gravity_palm), pose)
