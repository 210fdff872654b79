"""perturbation.py: a run's own object and encoder offsets, seeded, bounded, off by default."""
import numpy as np
import pytest
from allegro_protocol.scaling import RAD_PER_COUNT

from allegro_tools.sim.perturbation import FACTOR_RANGE, REALISTIC, Perturbation, encoder_offsets_rad, perturbed_object
from allegro_tools.sim.scene import CATALOGUE
from allegro_tools.sim.simulator import SimConfig, SimHand


def test_none_changes_nothing():
    rng = np.random.default_rng(0)
    assert perturbed_object(CATALOGUE["apple"], Perturbation(), rng) == CATALOGUE["apple"]
    assert not np.any(encoder_offsets_rad(Perturbation(), rng))
    assert not Perturbation().any and REALISTIC.any
    sim = SimHand(SimConfig(object=CATALOGUE["apple"]))
    assert sim.object == CATALOGUE["apple"] and not np.any(sim.encoder_offset_rad)


def test_seeded_and_bounded():
    big = Perturbation(object_size_rel=0.2, object_mass_rel=0.5, friction_rel=0.5, encoder_offset_rad=0.01)
    objs = [perturbed_object(CATALOGUE["cube"], big, np.random.default_rng([s, 3])) for s in range(200)]
    assert perturbed_object(CATALOGUE["cube"], big, np.random.default_rng([7, 3])) == objs[7]
    ratios = np.array([[o.size_m[0] / CATALOGUE["cube"].size_m[0], o.mass_kg / CATALOGUE["cube"].mass_kg,
                        o.friction / CATALOGUE["cube"].friction] for o in objs])
    assert np.all(ratios >= FACTOR_RANGE[0] - 1e-12) and np.all(ratios <= FACTOR_RANGE[1] + 1e-12)
    assert np.all(np.std(ratios, axis=0) > 0.05)                          # it does vary
    for o in objs[:5]:                                                    # one factor for every dimension
        np.testing.assert_allclose(np.array(o.size_m) / np.array(CATALOGUE["cube"].size_m), o.size_m[0] / CATALOGUE["cube"].size_m[0])


def test_the_simulated_hand_takes_them():
    cfg = SimConfig(object=CATALOGUE["apple"], seed=3, perturbation=Perturbation(object_mass_rel=0.3, encoder_offset_rad=0.01))
    sim = SimHand(cfg)
    m = sim.physics.model
    assert m.body_mass[m.body("object").id] == pytest.approx(sim.object.mass_kg)
    assert sim.object.mass_kg != CATALOGUE["apple"].mass_kg
    # the encoders read the true angle plus the run's offset (before servo on: no noise)
    counts = np.array(sim._counts(), float)
    np.testing.assert_allclose(counts * RAD_PER_COUNT, sim.physics.q_rad() + sim.encoder_offset_rad,
                               atol=RAD_PER_COUNT)
    assert sim.ground_truth().q_rad.tolist() == sim.physics.q_rad().tolist()   # the truth stays true


def test_limits_are_checked():
    with pytest.raises(ValueError, match="object_mass_rel"):
        Perturbation(object_mass_rel=0.9)
    with pytest.raises(ValueError, match="encoder_offset_rad"):
        Perturbation(encoder_offset_rad=float("nan"))
