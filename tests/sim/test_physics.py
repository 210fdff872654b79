"""MuJoCo physics of the simulated hand: torque actuators, joint dynamics, gravity, contacts."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from allegro_tools.sim.physics import LINKS, GRAVITY_PRESETS, JointDynamics, HandPhysics, PhysicsConfig, link_of_body
from allegro_tools.sim.scene import CATALOGUE


@pytest.fixture(scope="module")
def hand():
    return HandPhysics(PhysicsConfig())


def test_position_actuators_are_replaced_by_torque_motors(hand):
    m = hand.model
    assert m.nu == 16
    for a in range(m.nu):
        assert m.actuator_gaintype[a] == mujoco.mjtGain.mjGAIN_FIXED and m.actuator_gainprm[a, 0] == 1.0
        assert m.actuator_biastype[a] == mujoco.mjtBias.mjBIAS_NONE   # no position servo (kp) left
        assert m.actuator_trntype[a] == mujoco.mjtTrn.mjTRN_JOINT
        assert tuple(m.actuator_forcerange[a]) == (-1.0, 1.0)


def test_commanded_torque_is_the_actuator_torque_within_the_limit():
    p = HandPhysics(PhysicsConfig(gravity_palm_m_per_s2=(0.0, 0.0, 0.0)))
    p.reset(np.r_[[0.0] * 12, [0.8, 0, 0, 0]])
    tau = np.linspace(-0.3, 0.3, 16)
    tau[5] = 3.0    # beyond the drive's limit
    p.step(tau)
    expect = tau.copy()
    expect[5] = 1.0
    np.testing.assert_allclose(p.tau_actuator_nm(), expect, atol=1e-12)


def test_joint_dynamics_are_applied_to_every_hand_joint():
    jd = JointDynamics(armature_kg_m2=1e-3, damping_nm_s_per_rad=0.2, frictionloss_nm=0.02)
    p = HandPhysics(PhysicsConfig(joint=jd))
    dofs = p.dof_adr
    np.testing.assert_allclose(p.model.dof_armature[dofs], 1e-3)
    np.testing.assert_allclose(p.model.dof_damping[dofs], 0.2)
    np.testing.assert_allclose(p.model.dof_frictionloss[dofs], 0.02)
    with pytest.raises(ValueError, match="damping"):
        JointDynamics(damping_nm_s_per_rad=-1.0)


def _drift(jd, tau_nm, steps):
    p = HandPhysics(PhysicsConfig(gravity_palm_m_per_s2=(0.0, 0.0, 0.0), joint=jd))
    q0 = np.r_[[0.0, 0.5, 0.5, 0.5] * 3, [0.8, 0.3, 0.3, 0.3]]
    p.reset(q0)
    tau = np.zeros(16)
    tau[2] = tau_nm
    for _ in range(steps):
        p.step(tau)
    return p.q_rad()[2] - q0[2], p.qdot_rad_per_s()[2]


def test_coulomb_friction_resists_a_torque_below_it():
    with_friction, _ = _drift(JointDynamics(), 0.005, 200)          # half the 0.01 Nm friction
    without, _ = _drift(JointDynamics(frictionloss_nm=0.0), 0.005, 200)
    assert without > 0.01                         # 0.1 rad/s through the damping alone
    assert 0 <= with_friction < 0.2 * without     # MuJoCo's friction is soft: a slow creep only


def test_damping_sets_the_free_running_speed():
    _, qdot = _drift(JointDynamics(), 0.11, 60)   # (0.11 - 0.01) / 0.05 = 2 rad/s
    assert qdot == pytest.approx(2.0, rel=0.1)


@pytest.mark.parametrize("preset", sorted(GRAVITY_PRESETS))
def test_gravity_points_where_the_palm_orientation_says(preset):
    p = HandPhysics(PhysicsConfig(gravity_palm_m_per_s2=GRAVITY_PRESETS[preset]))
    np.testing.assert_allclose(p.model.opt.gravity, GRAVITY_PRESETS[preset])


def test_palm_is_the_world_frame_and_tip_positions_match_the_reference(hand):
    hand.reset(np.zeros(16))
    tips_mm = hand.tip_positions_m() * 1000
    # FK check values of the V4 URDF's chain (palm frame, q = 0)
    np.testing.assert_allclose(tips_mm, [[0, 55.3, 133.4], [0, 0, 136.2], [0, -55.3, 133.4], [-13.2, 167.7, -86.1]], atol=0.15)


def test_a_dropped_object_comes_to_rest_on_the_floor():
    p = HandPhysics(PhysicsConfig(gravity_palm_m_per_s2=GRAVITY_PRESETS["palm-down"]), CATALOGUE["apple"])
    p.reset(np.zeros(16), object_pos_m=(0.1, 0.0, 0.0))
    for _ in range(1500):
        p.step(np.zeros(16))
    pos, _ = p.object_pose()
    assert pos[0] == pytest.approx(0.25 - 0.039, abs=2e-3)
    (c,) = p.object_contacts()
    assert c.finger == -2 and c.link == "floor"
    np.testing.assert_allclose(c.force_n, [-0.150 * 9.81, 0, 0], atol=0.02)   # the floor carries the weight


def test_pinned_joints_and_object_stay_put():
    p = HandPhysics(PhysicsConfig(), CATALOGUE["orange"])
    p.reset(np.full(16, 0.3), object_pos_m=(0.15, 0.0, 0.1))
    p.hold_joints(True)
    p.hold_object(True)
    for _ in range(100):
        p.step(np.full(16, 0.2))
    np.testing.assert_array_equal(p.q_rad(), np.full(16, 0.3))
    np.testing.assert_array_equal(p.object_pose()[0], [0.15, 0.0, 0.1])
    p.hold_object(False)
    p.step(np.zeros(16))
    p.step(np.zeros(16))
    assert p.object_pose()[0][0] < 0.15    # palm-up: falls toward the palm (-x)


@pytest.mark.parametrize("noslip_iterations", [0, 10])
@pytest.mark.parametrize("share_of_the_limit", [0.5, 0.8])
def test_a_box_pushed_below_its_friction_limit_creeps_without_the_noslip_solver(noslip_iterations, share_of_the_limit):
    """MuJoCo's soft friction carries a tangential load only while the contact slides: a box on the
    floor pushed sideways at half or 0.8 of mu m g creeps steadily (0.15 / 0.33 mm in 2 s); the
    noslip post-processor holds it, as Coulomb's static friction would."""
    box = CATALOGUE["cube"]
    p = HandPhysics(PhysicsConfig(gravity_palm_m_per_s2=GRAVITY_PRESETS["palm-down"],
                                  noslip_iterations=noslip_iterations), box)
    p.reset(np.zeros(16), object_pos_m=(0.25 - box.size_m[0], 0.0, 0.0))
    for _ in range(500):
        p.step(np.zeros(16))                                  # at rest on the floor
    p.data.xfrc_applied[p.object_body_id, :3] = [0.0, share_of_the_limit * box.friction * box.mass_kg * 9.81, 0.0]
    for _ in range(1000):
        p.step(np.zeros(16))                                  # the push's transient
    y0_m = p.object_pose()[0][1]
    for _ in range(2000):
        p.step(np.zeros(16))
    moved_m = p.object_pose()[0][1] - y0_m
    if noslip_iterations:
        assert abs(moved_m) < 5e-6
    else:
        assert moved_m > 5e-5


def test_config_validation():
    with pytest.raises(ValueError, match="steps_per_ms"):
        PhysicsConfig(steps_per_ms=0)
    with pytest.raises(ValueError, match="noslip_iterations"):
        PhysicsConfig(noslip_iterations=-1)
    with pytest.raises(ValueError, match="gravity"):
        PhysicsConfig(gravity_palm_m_per_s2=(0.0, float("nan"), 0.0))
    with pytest.raises(ValueError, match="16 values"):
        HandPhysics(PhysicsConfig()).reset(np.zeros(15))


def test_link_of_body_names_every_collision_body_of_the_hand(hand):
    m = hand.model
    bodies = {m.body(int(m.geom_bodyid[g])).name for g in range(m.ngeom) if m.geom_contype[g] or m.geom_conaffinity[g]}
    links = {b: link_of_body(b) for b in bodies if b not in ("world", "object")}
    assert set(links.values()) == set(LINKS) - {"floor"}
    assert links["th_tip"] == "tip" and links["ff_medial"] == "medial" and links["palm"] == "palm"
    assert link_of_body("floor") == "floor"
    for bad in ("object", "ff_knuckle", "xx_tip", ""):
        with pytest.raises(ValueError, match="not a hand link"):
            link_of_body(bad)


def test_a_link_pressed_into_the_object_is_named():
    # the object placed on the index finger's medial link: the contact says which link it is
    p = HandPhysics(PhysicsConfig(), CATALOGUE["apple"])
    p.reset(np.zeros(16))
    m, d = p.model, p.data
    medial = m.body("ff_medial").id
    p.reset(np.zeros(16), object_pos_m=d.xpos[medial] + np.array([0.039 + 0.005, 0.0, 0.0]))
    p.hold_object(True)
    p.step(np.zeros(16))
    touched = {(c.finger, c.link) for c in p.object_contacts()}
    assert touched and all(link != "tip" for _, link in touched)
    assert all(c.link == link_of_body(c.body) for c in p.object_contacts())
