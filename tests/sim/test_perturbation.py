"""perturbation.py: a run's own object, encoder offsets and initial posture, seeded, bounded, off by default."""
import numpy as np
import pytest
from allegro_protocol.scaling import RAD_PER_COUNT
from allegro_tools.sim.grasp import MAX_RESIDUAL_M, Q_NOMINAL
from allegro_tools.sim.perturbation import (FACTOR_RANGE, NUM_JOINTS, REALISTIC, Perturbation, encoder_offsets_rad,
                                            perturbed_object, perturbed_posture_rad)
from allegro_tools.sim.scene import CATALOGUE
from allegro_tools.sim.simulator import HOME_RAD, SimConfig, SimHand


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


def test_the_initial_posture_varies_and_the_grasp_closes_from_it():
    """The posture the grasp is solved near moves by the run's draw; the non-grasping ring finger
    starts there, the grasping fingers close on the object from there (the grasp still holds)."""

    p = Perturbation(initial_posture_rad=0.05)
    a = SimHand(SimConfig(object=CATALOGUE["apple"], seed=2, perturbation=p))
    b = SimHand(SimConfig(object=CATALOGUE["apple"], seed=2, perturbation=p))
    c = SimHand(SimConfig(object=CATALOGUE["apple"], seed=3, perturbation=p))
    nominal = SimHand(SimConfig(object=CATALOGUE["apple"], seed=2))
    np.testing.assert_array_equal(a.posture_shift_rad, b.posture_shift_rad)
    assert not np.array_equal(a.posture_shift_rad, c.posture_shift_rad)
    assert 0.01 < np.max(np.abs(a.posture_shift_rad)) < 0.3 and not np.any(nominal.posture_shift_rad)
    ring = slice(8, 12)
    np.testing.assert_allclose(a.physics.q_rad()[ring], (Q_NOMINAL + a.posture_shift_rad)[ring], atol=1e-9)
    assert not np.allclose(a.physics.q_rad(), nominal.physics.q_rad(), atol=1e-3)
    assert a.placement.max_residual_m <= MAX_RESIDUAL_M


def test_the_posture_stays_in_the_joint_range():
    q = np.zeros(NUM_JOINTS)
    lo, hi = -0.01 * np.ones(NUM_JOINTS), 0.02 * np.ones(NUM_JOINTS)
    out = perturbed_posture_rad(q, Perturbation(initial_posture_rad=0.2), np.random.default_rng(0), lo, hi)
    assert np.all(out >= lo) and np.all(out <= hi) and np.any(out == lo) and np.any(out == hi)
    np.testing.assert_array_equal(perturbed_posture_rad(q, Perturbation(), np.random.default_rng(0), lo, hi), q)


def test_without_an_object_the_start_posture_varies():
    sim = SimHand(SimConfig(perturbation=Perturbation(initial_posture_rad=0.02), seed=1))
    np.testing.assert_allclose(sim.physics.q_rad(), np.array(HOME_RAD) + sim.posture_shift_rad, atol=1e-9)
    assert np.any(sim.posture_shift_rad)


def test_a_perturbation_seed_of_its_own():
    """allegro-sim --perturb-seed: the hand's draws from their own seed, the noise seed unchanged."""
    a = SimHand(SimConfig(object=CATALOGUE["cube"], seed=0, perturbation=REALISTIC, perturbation_seed=9))
    b = SimHand(SimConfig(object=CATALOGUE["cube"], seed=9, perturbation=REALISTIC))
    assert a.object == b.object and a.cfg.seed == 0
    np.testing.assert_array_equal(a.encoder_offset_rad, b.encoder_offset_rad)
    with pytest.raises(ValueError, match="perturbation_seed"):
        SimConfig(perturbation_seed=-1)
