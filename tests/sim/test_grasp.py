"""Initial grasp placement (grasp.py): every catalogue object, the cache, and bad objects."""

from __future__ import annotations

import json

import numpy as np
import pytest

from allegro_tools.sim import grasp
from allegro_tools.sim.physics import HandPhysics, PhysicsConfig
from allegro_tools.sim.scene import CATALOGUE, ObjectSpec, object_from_args


@pytest.mark.parametrize("name", sorted(CATALOGUE))
def test_fresh_placement_touches_with_the_three_tips_only_and_equals_the_cache(name):
    phys = HandPhysics(PhysicsConfig(), CATALOGUE[name])
    fresh = grasp.place_object(phys)
    assert fresh.max_residual_m < grasp.MAX_RESIDUAL_M
    assert grasp._verify(phys, fresh) < grasp.MAX_RESIDUAL_M
    cached = json.loads(grasp.CACHE_PATH.read_text())[grasp.cache_key(phys, 0.001)]
    # the cache is what the solver gives today (regenerate: python -m allegro_tools.sim.grasp)
    np.testing.assert_allclose(cached["q_rad"], fresh.q_rad, atol=1e-6)
    np.testing.assert_allclose(cached["object_pos_m"], fresh.object_pos_m, atol=1e-7)


def test_cache_is_used_only_for_a_matching_key(monkeypatch, tmp_path):
    phys = HandPhysics(PhysicsConfig(), CATALOGUE["orange"])
    bad = tmp_path / "grasps.json"
    key = grasp.cache_key(phys, 0.001)
    bad.write_text(json.dumps({key: {"q_rad": [0.0] * 16, "object_pos_m": [0.1, 0, 0],
                                     "object_quat_wxyz": [1, 0, 0, 0], "max_residual_m": 0.0}}))
    monkeypatch.setattr(grasp, "CACHE_PATH", bad)
    g = grasp.placement(phys)              # the cached entry fails the contact check -> solved
    assert grasp._verify(phys, g) < grasp.MAX_RESIDUAL_M
    bad.write_text("{ not json")
    assert grasp._verify(phys, grasp.placement(phys)) < grasp.MAX_RESIDUAL_M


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


@pytest.mark.parametrize("exp, name, posture", grasp.experiment_postures(), ids=lambda v: v if isinstance(v, str) else "")
def test_experiment_posture_grasp_is_cached_near_the_posture(exp, name, posture):
    """allegro-demo starts the rig from each experiment's own initial posture; the guest must find
    it in the cache (solving takes minutes there), touching with the three tips only."""
    phys = HandPhysics(PhysicsConfig(), CATALOGUE[name])
    key = grasp.cache_key(phys, 0.001, posture)
    assert key != grasp.cache_key(phys, 0.001)
    cached = json.loads(grasp.CACHE_PATH.read_text())[key]
    fresh = grasp.place_object(phys, posture_rad=posture)
    np.testing.assert_allclose(cached["q_rad"], fresh.q_rad, atol=1e-6)
    assert grasp._verify(phys, fresh) < grasp.MAX_RESIDUAL_M
    # nearer the experiment's posture than the default grasp is
    default = grasp.placement(phys)
    assert np.abs(fresh.q_rad - posture).max() < np.abs(default.q_rad - posture).max()


def test_posture_validated():
    grasp.check_posture([0.1] * 16)
    for bad in ([0.1] * 15, [0.1] * 15 + [float("nan")], "x"):
        with pytest.raises(ValueError, match="16 finite joint angles"):
            grasp.check_posture(bad)
