"""The simulated hand's scene from an experiment file (allegro_tools.sim.experiment_scene): the
built-in files give the catalogue objects, a file `cdscms experiment new` writes gives its own
object, posture and gravity, and the simulated hand holds that object at the start of a closed
loop (native hand: allegro-sim's physics driven by allegro-fw's control core)."""
from __future__ import annotations

import mujoco
import numpy as np
import pytest
from allegro_tools.sim.ablation import run_once
from allegro_tools.sim.experiment_scene import StatedPose, experiment_scene
from allegro_tools.sim.physics import PhysicsConfig
from allegro_tools.sim.scene import CATALOGUE
from allegro_tools.sim.simulator import SimConfig, SimHand
from cdscms.experiment import load_experiment
from cdscms.experiment_file import ALL_EXPERIMENTS, experiment_setup
from cdscms.experiment_new import NewExperiment, new_experiment


@pytest.mark.parametrize("name", ALL_EXPERIMENTS)
def test_builtin_files_give_the_catalogue_objects(name):
    scene, setup = experiment_scene(name), experiment_setup(name)
    assert scene.object == CATALOGUE[setup.object_name]
    assert scene.posture_rad == setup.grasp_posture_rad
    assert scene.gravity_palm_m_per_s2 == setup.gravity_palm_m_per_s2


@pytest.fixture(scope="module")
def new_cuboid(tmp_path_factory):
    path = tmp_path_factory.mktemp("exp") / "brick"         # a file is a file, suffix or not
    path.write_text(new_experiment(NewExperiment("brick", "cuboid", (0.02, 0.04, 0.025), 0.08, posture="middle",
                                                 kt_diag_n_per_m=(300.0, 100.0, 1500.0))))
    return path


def test_a_new_file_gives_its_own_object_posture_and_gravity(new_cuboid):
    scene = experiment_scene(new_cuboid)
    assert scene.name == "brick"
    assert (scene.object.name, scene.object.shape, scene.object.size_m) == ("brick", "box", (0.02, 0.04, 0.025))
    assert scene.object.mass_kg == 0.08 and scene.object.friction == 0.8     # no catalogue object named
    assert scene.gravity_palm_m_per_s2 == (0.0, 0.0, -9.81)
    assert len(scene.posture_rad) == 16 and any(scene.posture_rad)
    # the simulator places this object (not a catalogue one) near that posture, touched by the tips only
    hand = SimHand(SimConfig(physics=PhysicsConfig(gravity_palm_m_per_s2=scene.gravity_palm_m_per_s2),
                             object=scene.object, grasp_posture_rad=scene.posture_rad))
    m = hand.physics.model
    np.testing.assert_allclose(m.geom_size[hand.physics.object_geom_id], scene.object.size_m)
    assert hand.placement.max_residual_m < 5e-4


def test_a_named_catalogue_object_lends_its_friction_only(tmp_path):
    text = new_experiment(NewExperiment("tangerine", "sphere", (0.03,), 0.09, posture="folded", rotate=("Y", -30.0)))
    path = tmp_path / "tangerine.toml"
    path.write_text(text.replace('shape = "sphere"', 'shape = "sphere"\nsim_object = "orange"'))
    obj = experiment_scene(path).object
    assert (obj.name, obj.size_m, obj.mass_kg, obj.friction) == ("orange", (0.03,), 0.09, CATALOGUE["orange"].friction)


def test_a_bad_file_is_named(tmp_path):
    path = tmp_path / "typo.toml"
    path.write_text((experiment_setup("apple1").path).read_text().replace("mass_kg", "mass"))
    with pytest.raises(ValueError, match=r"typo\.toml.*unknown keys \['mass'\]"):
        experiment_scene(path)


def test_the_simulated_hand_holds_a_new_experiments_object_at_start(new_cuboid):
    """The closed loop's start on the file (stabilised initial grasp from the measured angles, the
    object released, then held for 200 cycles = 0.6 s): the physics keeps the object in the hand."""
    pytest.importorskip("allegro_core_py", reason="allegro_core_py not built (make build with pybind11-dev)")

    r = run_once(str(new_cuboid), "full", 0, iterations=0, final_hold_cycles=200)
    assert r.error == "" and r.stop_reason == "iteration limit (0)"
    assert r.held and not r.dropped
    assert r.max_object_slip_mm < 5.0


@pytest.mark.parametrize("name", ["crackers", "cube", "new"])
def test_a_box_whose_file_names_its_faces_is_placed_at_the_files_pose(name, new_cuboid):
    """crackers, cube and the boxes `cdscms experiment new` writes state their pose (centre,
    rpy_rad) and faces: the scene carries them, and the simulated hand's grasp keeps that
    orientation and the file's joints (within the 1 mm press)."""
    path = new_cuboid if name == "new" else name
    exp, scene = load_experiment(path), experiment_scene(path)
    pose = scene.object_pose
    assert pose.faces == exp.faces and pose.center_m == pytest.approx(exp.obj.center.tolist())
    rot = np.zeros(9)
    mujoco.mju_quat2Mat(rot, np.array(pose.quat_wxyz))
    np.testing.assert_allclose(rot.reshape(3, 3), exp.obj.pose[:3, :3], atol=1e-9)
    hand = SimHand(SimConfig(physics=PhysicsConfig(gravity_palm_m_per_s2=scene.gravity_palm_m_per_s2),
                             object=scene.object, grasp_posture_rad=scene.posture_rad, grasp_object_pose=pose))
    np.testing.assert_allclose(hand.placement.object_quat_wxyz, pose.quat_wxyz)
    assert np.abs(hand.placement.q_rad - exp.q0).max() < 0.03
    assert np.linalg.norm(hand.placement.object_pos_m - exp.obj.center) < 0.002


def test_a_box_whose_file_states_no_orientation_is_turned_by_the_simulator(new_cuboid, tmp_path):
    """Without rpy_rad (files written before the files stated it) the scene states no pose: the
    simulator solves the box's orientation itself."""
    path = tmp_path / "brick_no_rpy.toml"
    path.write_text("\n".join(line for line in new_cuboid.read_text().splitlines() if not line.startswith("rpy_rad")))
    assert experiment_scene(new_cuboid).object_pose is not None
    assert experiment_scene(path).object_pose is None


@pytest.mark.parametrize("change, match", [
    ({"center_m": (0.1, 0.0)}, "center_m must be 3 finite numbers"),
    ({"quat_wxyz": (1.0, 0.0, 0.0, 0.1)}, "unit quaternion"),
    ({"quat_wxyz": (float("nan"), 0.0, 0.0, 0.0)}, "unit quaternion"),
    ({"faces": ("-x", "+x")}, "faces must be 3 of"),
    ({"faces": ("-x", "+x", "+w")}, "faces must be 3 of"),
])
def test_a_bad_stated_pose_is_named(change, match):
    good = {"center_m": (0.1, 0.0, 0.05), "quat_wxyz": (1.0, 0.0, 0.0, 0.0), "faces": ("-x", "+x", "+x")}
    with pytest.raises(ValueError, match=match):
        StatedPose(**{**good, **change})


@pytest.mark.parametrize("name", ALL_EXPERIMENTS)
def test_the_simulated_hand_starts_from_the_papers_initial_errors(name):
    """The closed loop's initial grasp on the simulated hand - allegro-sim's grasp solved near the
    file's posture, read from the encoders, the object fitted to the measured tips, stabilised -
    has the paper's initial theta1 / theta2 within 5 deg (the file's posture is the paper's manual
    grasp: the simulated hand must hold that one, not another)."""
    pytest.importorskip("allegro_core_py", reason="allegro_core_py not built (make build with pybind11-dev)")
    paper = load_experiment(name).paper
    r = run_once(name, "full", 0, iterations=0, final_hold_cycles=30)
    assert r.started and r.error == "", r.error
    assert r.initial_theta1_deg == pytest.approx(paper["theta1"][0], abs=5.0)
    assert r.initial_theta2_deg == pytest.approx(paper["theta2"][0], abs=5.0)
