"""Initial grasp placement (grasp.py): every catalogue object, the cache, and bad objects.

A solve on another machine (other CPU, BLAS kernels or library versions) ends at slightly other
digits, so the cache is checked for what makes it right - the same grasp within the accuracy the
solver promises (MAX_RESIDUAL_M) - never for equality with a result computed elsewhere."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import mujoco
import numpy as np
import pytest

from allegro_tools.sim import grasp
from allegro_tools.sim.experiment_scene import experiment_scene
from allegro_tools.sim.perturbation import REALISTIC
from allegro_tools.sim.physics import HandPhysics, PhysicsConfig
from allegro_tools.sim.scene import CATALOGUE, ObjectSpec, object_from_args
from allegro_tools.sim.simulator import SimConfig, SimHand
from cdscms.initial import TIP_OVERLAP_M, frictionless_unbalance
from cdscms.objects import CUBOID_FACE_AXES, face_contact_residuals


REPO = Path(__file__).resolve().parents[2]


def _tips_and_object(phys: HandPhysics, q_rad, object_pos_m) -> np.ndarray:
    """Fingertip positions (palm frame) and object centre of a placement, one row each [m]."""
    d = mujoco.MjData(phys.model)
    d.qpos[phys.qpos_adr] = q_rad
    mujoco.mj_kinematics(phys.model, d)
    return np.vstack([d.site_xpos[phys.tip_site_ids], np.asarray(object_pos_m)[None]])


def assert_same_grasp(phys: HandPhysics, cached: dict, fresh: grasp.GraspPlacement, stated_pose=None) -> None:
    """The cached entry is the fresh solve's grasp: every fingertip and the object centre within the
    solver's contact accuracy, and it passes the same contact check."""
    g = grasp.GraspPlacement(np.array(cached["q_rad"]), np.array(cached["object_pos_m"]),
                             np.array(cached["object_quat_wxyz"]), fresh.penetration_m, cached["max_residual_m"])
    assert grasp._verify(phys, g, stated_pose) < grasp.MAX_RESIDUAL_M
    gap_m = np.linalg.norm(_tips_and_object(phys, g.q_rad, g.object_pos_m)
                           - _tips_and_object(phys, fresh.q_rad, fresh.object_pos_m), axis=1)
    assert gap_m.max() < grasp.MAX_RESIDUAL_M, f"cache and fresh solve differ by {gap_m.max() * 1e3:.3f} mm"


@pytest.mark.parametrize("name", sorted(CATALOGUE))
def test_fresh_placement_touches_with_the_three_tips_only_and_is_the_cached_grasp(name):
    phys = HandPhysics(PhysicsConfig(), CATALOGUE[name])
    fresh = grasp.place_object(phys)
    assert fresh.max_residual_m < grasp.MAX_RESIDUAL_M
    assert grasp._verify(phys, fresh) < grasp.MAX_RESIDUAL_M
    _, grasps = grasp.read_cache()
    assert_same_grasp(phys, grasps[grasp.cache_key(phys, 0.001)], fresh)


def _locked_versions() -> dict[str, str]:
    spec = importlib.util.spec_from_file_location("allegro_lock", REPO / "tools" / "setup" / "lock.py")
    lock = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(lock)
    return lock.read_pins()


def test_cache_was_computed_with_the_locked_versions():
    """`make lock` regenerates the cache; a lock changed without it would ship a stale cache that
    every machine then re-solves (minutes in the rig's guest)."""
    versions, grasps = grasp.read_cache()
    assert grasps, "grasps.json holds no placements"
    locked = _locked_versions()
    assert versions == {name: locked[name] for name in grasp.SOLVER_PACKAGES}, (
        f"grasps.json was computed with {versions}, the lock pins "
        f"{ {name: locked.get(name) for name in grasp.SOLVER_PACKAGES} }: run `make lock`")


def _write_cache(path: Path, versions: dict, grasps: dict) -> None:
    path.write_text(json.dumps({"computed_with": versions, "grasps": grasps}))


def test_cache_is_used_only_for_a_matching_key(monkeypatch, tmp_path):
    phys = HandPhysics(PhysicsConfig(), CATALOGUE["orange"])
    bad = tmp_path / "grasps.json"
    key = grasp.cache_key(phys, 0.001)
    _write_cache(bad, grasp.solver_versions(), {key: {"q_rad": [0.0] * 16, "object_pos_m": [0.1, 0, 0],
                                                      "object_quat_wxyz": [1, 0, 0, 0], "max_residual_m": 0.0}})
    monkeypatch.setattr(grasp, "CACHE_PATH", bad)
    g = grasp.placement(phys)              # the cached entry fails the contact check -> solved
    assert grasp._verify(phys, g) < grasp.MAX_RESIDUAL_M
    bad.write_text("{ not json")
    assert grasp._verify(phys, grasp.placement(phys)) < grasp.MAX_RESIDUAL_M
    bad.write_text(json.dumps({key: {}}))  # the format before versions were recorded
    assert grasp._verify(phys, grasp.placement(phys)) < grasp.MAX_RESIDUAL_M


def test_cache_of_other_library_versions_is_solved_again(monkeypatch, tmp_path):
    phys = HandPhysics(PhysicsConfig(), CATALOGUE["orange"])
    good = grasp.place_object(phys)
    entry = {"q_rad": good.q_rad.tolist(), "object_pos_m": good.object_pos_m.tolist(),
             "object_quat_wxyz": good.object_quat_wxyz.tolist(), "max_residual_m": good.max_residual_m}
    path = tmp_path / "grasps.json"
    monkeypatch.setattr(grasp, "CACHE_PATH", path)
    solved = []
    monkeypatch.setattr(grasp, "place_object", lambda *a, **k: solved.append(1) or good)
    _write_cache(path, grasp.solver_versions(), {grasp.cache_key(phys, 0.001): entry})
    grasp.placement(phys)
    assert solved == []                    # same versions: the cache is used
    _write_cache(path, {**grasp.solver_versions(), "mujoco": "0.0.1"}, {grasp.cache_key(phys, 0.001): entry})
    grasp.placement(phys)
    assert solved == [1]                   # other versions: solved again, not trusted, not an error


def test_custom_sphere_is_placed():
    obj = object_from_args("custom", "sphere", (0.03,), 0.1, 0.7)
    phys = HandPhysics(PhysicsConfig(), obj)
    assert grasp.placement(phys).max_residual_m < grasp.MAX_RESIDUAL_M


def test_an_impossible_object_gets_a_clear_error():
    phys = HandPhysics(PhysicsConfig(), ObjectSpec("huge", "sphere", (0.2,), 1.0))
    with pytest.raises(ValueError, match="no initial grasp|touches"):
        grasp.place_object(phys)


@pytest.mark.parametrize("kwargs, match", [
    ({"shape": "cone", "size_m": (0.1,)}, "shape"), ({"shape": "box", "size_m": (0.1,)}, "3 size"),
    ({"shape": "sphere", "size_m": (-0.1,)}, "sizes"), ({"shape": "sphere", "size_m": (0.1,), "mass_kg": 0.0}, "mass"),
    ({"shape": "sphere", "size_m": (0.1,), "friction": float("nan")}, "friction")])
def test_object_spec_validated(kwargs, match):
    args = {"name": "x", "mass_kg": 0.1, **kwargs}
    with pytest.raises(ValueError, match=match):
        ObjectSpec(**args)


def test_object_from_args():
    assert object_from_args("none") is None
    assert object_from_args("apple").mass_kg == 0.150
    assert object_from_args("apple", mass_kg=0.2).mass_kg == 0.2
    with pytest.raises(ValueError, match="custom object needs"):
        object_from_args("custom", "sphere")
    with pytest.raises(ValueError, match="unknown object"):
        object_from_args("banana")


@pytest.mark.parametrize("scene", grasp.experiment_postures(), ids=lambda s: s.name)
def test_experiment_posture_grasp_is_cached_near_the_posture(scene):
    """allegro-demo starts the rig from each experiment's own initial posture (a box whose file
    names its faces: at the file's pose); the guest must find it in the cache (solving takes
    minutes there), touching with the three tips only."""
    posture, pose = np.array(scene.posture_rad), scene.object_pose
    phys = HandPhysics(PhysicsConfig(), scene.object)
    key = grasp.cache_key(phys, 0.001, posture, pose)
    assert key != grasp.cache_key(phys, 0.001)
    cached = grasp.read_cache()[1][key]
    fresh = grasp.place_object(phys, posture_rad=posture, stated_pose=pose)
    assert grasp._verify(phys, fresh, pose) < grasp.MAX_RESIDUAL_M
    assert_same_grasp(phys, cached, fresh, pose)
    # nearer the experiment's posture than the default grasp is
    default = grasp.placement(phys)
    assert np.abs(fresh.q_rad - posture).max() < np.abs(default.q_rad - posture).max()


def test_posture_validated():
    grasp.check_posture([0.1] * 16)
    for bad in ([0.1] * 15, [0.1] * 15 + [float("nan")], "x"):
        with pytest.raises(ValueError, match="16 finite joint angles"):
            grasp.check_posture(bad)


def _stated_penalty(phys: HandPhysics, pose, q_nom, penetration_m, x) -> np.ndarray:
    """The residual of a stated-pose placement as the module docstring states the problem, written
    with max(0, .) penalties and the inner force solve (cdscms.initial.frictionless_unbalance):
    x = the grasping fingers' 12 joints and the box centre."""
    m, d = phys.model, mujoco.MjData(phys.model)
    fidx = [grasp.FINGER_PREFIXES.index(f) for f in grasp.GRASP_FINGERS]
    jsel = np.concatenate([np.arange(4 * i, 4 * i + 4) for i in fidx])
    q = np.array(q_nom, float)
    q[jsel] = x[:12]
    d.qpos[phys.qpos_adr] = q
    a = phys.object_qpos_adr
    d.qpos[a:a + 3] = x[12:15]
    d.qpos[a + 3:a + 7] = pose.quat_wxyz
    mujoco.mj_kinematics(m, d)
    rot = np.zeros(9)
    mujoco.mju_quat2Mat(rot, np.array(pose.quat_wxyz))
    rot = rot.reshape(3, 3)
    sites = phys.tip_site_ids[fidx]
    tips = d.site_xpos[sites]
    gap, outside = face_contact_residuals((tips - x[12:15]) @ rot, pose.faces, phys.obj.size_m,
                                          float(m.site_size[sites[0], 0]) - penetration_m, grasp.STATED_FACE_MARGIN_M)
    normals = np.array([-s * rot[:, k] for k, s in (CUBOID_FACE_AXES[f] for f in pose.faces)])
    unbalance = frictionless_unbalance(tips, normals, x[12:15], float(max(phys.obj.size_m)))
    tip_geoms = [int(phys.tip_geom_ids[i]) for i in fidx]
    fromto = np.zeros(6)
    dist = lambda g: mujoco.mj_geomDistance(m, d, g, phys.object_geom_id, 0.05, fromto)
    others = [g for g in range(m.ngeom) if m.geom_contype[g] and g not in tip_geoms
              and g not in (phys.object_geom_id, phys.floor_geom_id)]
    deep = [max(0.0, -(TIP_OVERLAP_M + penetration_m) - dist(g)) for g in tip_geoms]
    clear = [max(0.0, grasp.CLEARANCE_M - dist(g)) for g in others]
    return np.r_[100 * gap, 100 * outside.ravel(), 10 * unbalance, 100 * np.array(deep), 100 * np.array(clear),
                 0.05 * (x[:12] - np.asarray(q_nom)[jsel]), 0.01 * (x[12:15] - np.asarray(pose.center_m))]


def test_a_perturbed_box_at_its_stated_pose_is_the_minimum_of_the_stated_problem():
    """A perturbed cube (allegro-ablation --perturb's hand: size, posture) is placed fresh at the
    file's pose. The solve states the inequalities with slacks and the normal forces as its own
    variables (no kinks); its result must meet every constraint and be a minimum of the problem
    as written with max(0, .) penalties and the inner force solve: no step of one coordinate
    (1e-4 to 1e-6 rad or m) lowers that objective by more than a millionth."""
    scene = experiment_scene("cube")
    hand = SimHand(SimConfig(physics=PhysicsConfig(gravity_palm_m_per_s2=scene.gravity_palm_m_per_s2),
                             object=scene.object, seed=2, grasp_posture_rad=scene.posture_rad,
                             grasp_object_pose=scene.object_pose, perturbation=REALISTIC))
    phys, g, pose = hand.physics, hand.placement, scene.object_pose
    assert phys.obj.size_m != scene.object.size_m              # a perturbed cube: solved, not cached
    # ended by its convergence test, not at the evaluation cap (the penalty form's solve of this
    # cube did: 3000 evaluations)
    assert g.solver_status > 0 and g.solver_evaluations < 3000
    q_nom = np.asarray(scene.posture_rad) + hand.posture_shift_rad
    assert grasp._verify(phys, g, pose) < grasp.MAX_RESIDUAL_M  # touching its faces, only the tips touch
    np.testing.assert_allclose(g.object_quat_wxyz, pose.quat_wxyz)
    fidx = [grasp.FINGER_PREFIXES.index(f) for f in grasp.GRASP_FINGERS]
    jsel = np.concatenate([np.arange(4 * i, 4 * i + 4) for i in fidx])
    x = np.r_[g.q_rad[jsel], g.object_pos_m]
    r = _stated_penalty(phys, pose, q_nom, g.penetration_m, x)
    # the constraints (penalties) met to 0.01 mm and 1e-4 of a unit force: faces' margins, capsule
    # depth, clearance of the other links, a squeeze balanced without friction
    n_ineq = len(r) - 3 - 15
    assert np.abs(r[3:3 + n_ineq]).max() < 1e-3
    cost = float(r @ r)
    for i in range(len(x)):
        for h in (1e-4, 1e-5, 1e-6):
            for step in (h, -h):
                y = x.copy()
                y[i] += step
                ry = _stated_penalty(phys, pose, q_nom, g.penetration_m, y)
                assert float(ry @ ry) > cost * (1 - 1e-6), f"coordinate {i} moved by {step}: the objective falls"
