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
from allegro_tools.sim.physics import HandPhysics, PhysicsConfig
from allegro_tools.sim.scene import CATALOGUE, ObjectSpec, object_from_args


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
