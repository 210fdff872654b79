"""Poses the real hand can take: measured with MuJoCo's own collision geometry of the in-tree
MJCF (not the planner's model), no planned pose of the constrained optimisation has a link
further inside the object than at the initial grasp by more than 1 mm - for every built-in
experiment, for five of our own (other sizes, postures and targets) and for three that
`cdscms experiment new` writes (a four-finger grasp among them)."""
import dataclasses

import numpy as np
import pytest
from cdscms.allegro import allegro_v4_right
from cdscms.contacts import make_contacts
from cdscms.experiment import load_experiment
from cdscms.experiment_new import NewExperiment, new_experiment
from cdscms.initial import synthesise_grasp
from cdscms.kinematics import contact_points, forward_kinematics
from cdscms.objects import Cuboid, Sphere

BUILTIN = ["apple1", "apple2", "apple3", "cube", "orange", "crackers"]
LIMIT_M = 1e-3          # the criterion
TOL_M = 5e-5            # floating point and MuJoCo's box-box solver

# our own: (name, object, posture of the built-in file it starts near + offset on j1..j3, target)
OWN = {
    "plum_folded": (("sphere", [0.030]), "apple3", 0.10, 'rotate = { axis = "Y", angle_deg = -30.0 }'),
    "melon_middle": (("sphere", [0.045]), "crackers", -0.15, 'rotate = { axis = "Z", angle_deg = -45.0 }'),
    "box_middle": (("cuboid", [0.025, 0.04, 0.02]), "crackers", 0.0, "diag_n_per_m = [2000.0, 200.0, 100.0]"),
    "apple_extended_diag": (("sphere", [0.039]), "apple1", 0.05, "diag_n_per_m = [100.0, 2000.0, 200.0]"),
    "cube52_folded": (("cuboid", [0.026, 0.026, 0.026]), "cube", 0.05, 'rotate = { axis = "Y", angle_deg = 30.0 }'),
}


def _own_experiment(tmp_path, name):
    (shape, size), base, offset, target = OWN[name]
    b = load_experiment(base)
    hand = allegro_v4_right()
    contacts = make_contacts(hand, [{"finger": f} for f in ("thumb", "index", "middle")])
    shape_q = b.q0.copy()
    for f in (0, 1):                     # index, middle: j1..j3 bent further (or less)
        shape_q[4 * f + 1:4 * f + 4] += offset
    shape_q = np.clip(shape_q, hand.lower_rad, hand.upper_rad)
    centre = b.obj.center
    # the box in the palm axes, as the file written below states it (no rpy_rad), started between
    # the tips (as `cdscms experiment new` starts one): the base file's own box may be turned
    box_pose = np.eye(4)
    box_pose[:3, 3] = contact_points(forward_kinematics(hand, shape_q), contacts).mean(axis=0)
    obj = Sphere(centre, size[0], 0.1) if shape == "sphere" else Cuboid(box_pose, size, 0.1)
    q, c = synthesise_grasp(hand, contacts, obj, shape_q)
    geom = f"radius_m = {size[0]}" if shape == "sphere" else f"half_extents_m = {list(size)}"
    text = f"""name = "{name}"
title = "{name}"
gravity_palm_m_s2 = [-9.81, 0.0, 0.0]
[hand]
model = "allegro_v4_right"
contacts = ["thumb", "index", "middle"]
[object]
shape = "{shape}"
center_m = {list(map(float, c))}
{geom}
mass_kg = 0.1
[initial]
q_rad = {list(map(float, q))}
[target]
{target}
[optimisation]
seed = 0
iterations = 25
"""
    p = tmp_path / f"{name}.toml"
    p.write_text(text)
    return load_experiment(p)


def _deepest_beyond_initial(exp, run, scene):
    """Per step: the deepest (MuJoCo) penetration of any link except the contacting fingertips
    beyond its own penetration at the initial grasp (m), and that link."""
    tips = {f"{p}_tip" for p, f in zip(("ff", "mf", "rf", "th"), range(4)) if f in set(exp.contacts.finger)}
    keep = np.array([n not in tips for n in scene.names])
    names = np.array(scene.names)[keep]
    d0 = scene.object_distances(run.initial.q, run.initial.object_pose)[keep]
    depth0 = np.maximum(-d0, 0.0)
    out = []
    for s in run.steps[1:]:
        excess = np.maximum(-scene.object_distances(s.q, s.object_pose)[keep], 0.0) - depth0
        out.append((float(excess.max()), str(names[excess.argmax()]), s.iteration))
    return out


def _check(exp, mujoco_hand_scene):
    run = exp.run()
    assert len(run.steps) > 5, run.stop_reason          # the run does move
    res = _deepest_beyond_initial(exp, run, mujoco_hand_scene(exp.obj))
    worst = max(res)
    assert worst[0] <= LIMIT_M + TOL_M, f"{exp.name}: {worst[1]} {worst[0] * 1e3:.2f} mm at iteration {worst[2]}"
    # the error still falls (the constraints do not freeze the optimisation)
    assert run.final.Ke < run.initial.Ke


@pytest.mark.slow
@pytest.mark.parametrize("name", BUILTIN)
def test_builtin_planned_poses_stay_out_of_the_object(name, mujoco_hand_scene):
    _check(load_experiment(name), mujoco_hand_scene)


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(OWN))
def test_own_planned_poses_stay_out_of_the_object(name, tmp_path, mujoco_hand_scene):
    _check(_own_experiment(tmp_path, name), mujoco_hand_scene)


@pytest.mark.slow
def test_unconstrained_steps_do_enter_the_object(mujoco_hand_scene):
    """The measurement can fail: the same steps without the clearance constraints and check (apple1)
    put a link far into the apple (the thumb's distal link 11 mm; apple2's earlier posture put the
    index's in too)."""
    e = load_experiment("apple1")
    run = e.run(dataclasses.replace(e.config, clearance=False))
    worst = max(_deepest_beyond_initial(e, run, mujoco_hand_scene(e.obj)))
    assert worst[0] > 5e-3, worst


# written by `cdscms experiment new` (experiment_new.py): other objects, postures, fingers, targets
NEW = {
    "plum_folded_new": NewExperiment("plum_folded_new", "sphere", (0.03,), 0.1, posture="folded", rotate=("Y", -30.0)),
    "box_middle_new": NewExperiment("box_middle_new", "cuboid", (0.02, 0.035, 0.025), 0.12, posture="middle",
                                    kt_diag_n_per_m=(2000.0, 200.0, 100.0)),
    "four_fingers_new": NewExperiment("four_fingers_new", "sphere", (0.04,), 0.15, posture="folded",
                                      fingers=("thumb", "index", "middle", "ring"), rotate=("Z", 45.0)),
}


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(NEW))
def test_written_experiments_planned_poses_stay_out_of_the_object(name, tmp_path, mujoco_hand_scene):
    p = tmp_path / f"{name}.toml"
    p.write_text(new_experiment(NEW[name]))
    _check(load_experiment(p), mujoco_hand_scene)
