"""SimHand end to end in process: lockstep determinism, a held vs a dropped object, start-up hold,
PWM scaling, torque-timeout behaviour, fault injection on the output, ground truth."""

from __future__ import annotations

import numpy as np
import pytest
from allegro_protocol import codec
from allegro_tools.sim.device import DeviceConfig
from allegro_tools.sim.faults import FaultState
from allegro_tools.sim.physics import GRAVITY_PRESETS, PhysicsConfig
from allegro_tools.sim.scene import CATALOGUE
from allegro_tools.sim.simulator import OBJECT_RELEASE, Control, SimConfig, SimHand

MS = 1_000_000
GRASP_JOINTS = [1, 2, 3, 5, 6, 7, 13, 14, 15]   # flexion joints of index, middle, thumb


def run_grasp(fw_host, squeeze_rad, cycles, seed=0, noise=0.0, palm="palm-down", obj="apple"):
    sim = SimHand(SimConfig(object=CATALOGUE[obj], seed=seed, encoder_noise_counts=noise,
                            physics=PhysicsConfig(gravity_palm_m_per_s2=GRAVITY_PRESETS[palm])))
    host = fw_host(sim)
    host.cycle()
    host.q_d[GRASP_JOINTS] += squeeze_rad       # reference inside the object: squeeze (or open if < 0)
    q = host.run(cycles)
    return sim, q


def test_lockstep_runs_are_bitwise_repeatable(fw_host):
    a, qa = run_grasp(fw_host, 0.15, 200, seed=3, noise=2.0)
    b, qb = run_grasp(fw_host, 0.15, 200, seed=3, noise=2.0)
    np.testing.assert_array_equal(qa, qb)
    np.testing.assert_array_equal(a.physics.data.qpos, b.physics.data.qpos)
    _, qc = run_grasp(fw_host, 0.15, 200, seed=4, noise=2.0)
    assert np.any(qa != qc)                    # the seed drives the noise


@pytest.mark.parametrize("obj", ["apple", "orange", "cube", "crackers"])
def test_a_squeezed_object_is_held_under_gravity(fw_host, obj):
    sim, _ = run_grasp(fw_host, 0.15, 700, obj=obj)   # 2.1 s, 1.6 s of it after the start-up hold
    gt = sim.ground_truth()
    assert not gt.object_held and not gt.dropped
    assert gt.object_distance_m < 0.02 and gt.object_slip_m < 0.02
    fingers = {c.finger for c in gt.contacts}
    assert {0, 1, 3} <= fingers


def test_an_opened_grasp_drops_the_object(fw_host):
    sim, _ = run_grasp(fw_host, -0.3, 700)
    gt = sim.ground_truth()
    assert gt.dropped and gt.object_distance_m > 0.1 and gt.object_slip_m > 0.1
    assert {c.finger for c in gt.contacts} == {-2}   # resting on the floor


def test_held_grasp_contact_forces_balance_the_weight(fw_host):
    sim, _ = run_grasp(fw_host, 0.15, 700)
    gt = sim.ground_truth()
    total = sum(c.force_n for c in gt.contacts)
    weight = 0.150 * np.array(GRAVITY_PRESETS["palm-down"])
    np.testing.assert_allclose(total + weight, 0.0, atol=0.05)   # quasi-static
    for c in gt.contacts:
        assert np.dot(c.force_n, c.normal) > 0    # fingers push, never pull


def test_start_up_pins_the_hand_until_servo_on_and_the_object_until_the_hold_ends():
    sim = SimHand(SimConfig(object=CATALOGUE["orange"], object_hold_ms=100))
    q0 = sim.physics.q_rad()
    sim.advance_to(200 * MS)
    np.testing.assert_array_equal(sim.physics.q_rad(), q0)
    assert sim.ground_truth().object_held
    sim.handle_frame(codec.encode_servo_on())
    sim.advance_to(299 * MS)
    assert sim.ground_truth().object_held and np.any(sim.physics.q_rad() != q0)   # zero torque: sags
    sim.advance_to(300 * MS)
    assert not sim.ground_truth().object_held


def test_object_hold_until_released_by_control():
    sim = SimHand(SimConfig(object=CATALOGUE["apple"], object_hold_ms=-1))
    sim.handle_frame(codec.encode_servo_on())
    sim.advance_to(2000 * MS)
    assert sim.ground_truth().object_held
    sim.apply_control(Control(object_command=OBJECT_RELEASE))
    sim.advance_to(2001 * MS)
    assert not sim.ground_truth().object_held


@pytest.mark.parametrize("pwm_per_nm", [1200.0, 600.0])
def test_applied_torque_is_duty_over_pwm_per_nm(pwm_per_nm):
    sim = SimHand(SimConfig(device=DeviceConfig(pwm_per_nm=pwm_per_nm),
                            physics=PhysicsConfig(gravity_palm_m_per_s2=(0.0, 0.0, 0.0))))
    sim.handle_frame(codec.encode_servo_on())
    sim.handle_frame(codec.encode_torque(1, [120, -60, 30, 0]))
    sim.advance_to(1 * MS)
    np.testing.assert_allclose(sim.ground_truth().tau_applied_nm[4:8], np.array([120, -60, 30, 0]) / pwm_per_nm)


@pytest.mark.parametrize("timeout_ms, expect_pwm", [(None, 100), (50, 0)])
def test_host_silence_keeps_or_zeroes_the_torque(timeout_ms, expect_pwm):
    sim = SimHand(SimConfig(device=DeviceConfig(torque_timeout_ms=timeout_ms)))
    sim.handle_frame(codec.encode_servo_on())
    sim.handle_frame(codec.encode_torque(0, [100, 0, 0, 0]))
    sim.advance_to(49 * MS)
    assert sim.ground_truth().pwm_applied[0] == 100
    sim.advance_to(500 * MS)
    gt = sim.ground_truth()
    assert gt.pwm_applied[0] == expect_pwm
    assert gt.tau_applied_nm[0] == pytest.approx(expect_pwm / 1200)


def _reports(sim, until_ms):
    out = []
    for t in range(sim.time_ns // MS + 1, until_ms + 1):
        sim.advance_to(t * MS)
        out += [(t, f) for f in sim.take_outgoing()]
    return out


def test_faults_on_the_transmit_side():
    sim = SimHand(SimConfig(seed=1))
    sim.handle_frame(codec.encode_set_period(3))
    assert len(_reports(sim, 30)) == 40
    sim.apply_control(Control(faults=FaultState(delay_ms=2)))
    delayed = _reports(sim, 60)
    assert {t % 3 for t, _ in delayed} == {2}            # every report 2 ms late
    sim.apply_control(Control(faults=FaultState(drop_fraction=0.5)))
    kept = len(_reports(sim, 360))
    assert 100 < kept < 300                               # 400 sent, about half lost
    sim.apply_control(Control(faults=FaultState(malformed_per_cycle=2)))
    frames = [f for _, f in _reports(sim, 390)]
    assert len(frames) == 10 * 6
    bad = [f for f in frames if f.can_id not in (0x80, 0x84, 0x88, 0x8C) or f.is_extended or f.dlc != 8]
    assert len(bad) == 20
    sim.apply_control(Control(faults=FaultState(flood_frames_per_ms=5)))
    frames = [f for _, f in _reports(sim, 393)]
    assert sum(f.can_id == 0 for f in frames) == 15
    sim.apply_control(Control(faults=FaultState(stop_streaming=True, status_bits=0x08)))
    assert _reports(sim, 450) == []
    sim.handle_frame(codec.encode_request_status())
    (status,) = sim.take_outgoing()
    assert codec.decode(status).status_bits == 0x08
    assert sim.faults.counters.flood_sent == 15 and sim.faults.counters.malformed_sent == 20


def test_external_torque_disturbs_the_joint():
    sim = SimHand(SimConfig(physics=PhysicsConfig(gravity_palm_m_per_s2=(0.0, 0.0, 0.0))))
    sim.handle_frame(codec.encode_servo_on())
    q0 = sim.physics.q_rad()
    tau = [0.0] * 16
    tau[6] = 0.1
    sim.apply_control(Control(tau_external_nm=tuple(tau)))
    sim.advance_to(50 * MS)
    dq = sim.physics.q_rad() - q0
    assert dq[6] > 0.01 and np.all(np.abs(np.delete(dq, 6)) < 1e-3)


@pytest.mark.parametrize("kwargs, match", [({"object_command": 7}, "object_command"),
                                           ({"tau_external_nm": (0.0,) * 15}, "tau_external"),
                                           ({"tau_external_nm": (float("nan"),) * 16}, "tau_external")])
def test_control_validated(kwargs, match):
    with pytest.raises(ValueError, match=match):
        Control(**kwargs)


def test_placement_jitter_is_seeded_bounded_and_off_by_default():
    exact = SimHand(SimConfig(object=CATALOGUE["apple"]))
    np.testing.assert_array_equal(exact.object_home_m, exact.placement.object_pos_m)
    a, b, c = (SimHand(SimConfig(object=CATALOGUE["apple"], seed=s, placement_jitter_m=3e-4)) for s in (4, 4, 5))
    np.testing.assert_array_equal(a.object_home_m, b.object_home_m)
    assert not np.array_equal(a.object_home_m, c.object_home_m)
    assert np.all(np.abs(a.object_home_m - exact.object_home_m) <= 3e-4)
    pos, _ = a.physics.object_pose()
    np.testing.assert_allclose(pos, a.object_home_m, atol=1e-12)        # the physics starts there
    with pytest.raises(ValueError, match="placement_jitter_m"):
        SimConfig(placement_jitter_m=-1e-3)
