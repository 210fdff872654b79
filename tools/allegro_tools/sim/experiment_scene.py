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

from dataclasses import dataclass

from cdscms._validate import GraspInputError
from cdscms.experiment_file import experiment_setup
from cdscms.objects import Cuboid, Sphere

from .grasp import check_posture
from .scene import CATALOGUE, ObjectSpec


@dataclass(frozen=True)
class ExperimentScene:
    name: str                        # the experiment's
    object: ObjectSpec
    posture_rad: tuple               # 16 joint angles, bus order: the initial grasp is solved near them
    gravity_palm_m_per_s2: tuple     # the hand's orientation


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
    return ExperimentScene(exp.name, spec, tuple(float(x) for x in check_posture(exp.q0)),
                           tuple(float(x) for x in exp.gravity_palm))
