"""Realistic project messages for the tests and the benchmark (hand state, setpoint, step report)."""
from __future__ import annotations

import numpy as np
import allegro_lcm


def make_state(seq: int, n: int = 16, utime: int | None = None):
    m = allegro_lcm.lcmt_allegro_state()
    m.utime = utime if utime is not None else 1_700_000_000_000_000 + seq * 3000
    m.sequence = seq
    m.cycle_mono_utime = seq * 3000
    m.device_id, m.fw_state, m.status_bits = 0, 3, 0
    m.num_joints = n
    rng = np.random.default_rng(seq)
    for f in ("q_rad", "qdot_rad_per_s", "q_ref_rad", "k_q_nm_per_rad", "k_d_nm_s_per_rad",
              "tau_g_nm", "tau_cmd_nm"):
        setattr(m, f, rng.normal(size=n).tolist())
    m.pwm_cmd = rng.integers(-1000, 1000, n).tolist()
    m.temperature_c = [25] * n
    m.setpoint_sequence = seq // 10
    return m


def make_setpoint(seq: int, sender: str = "test", mode: int = 0):
    m = allegro_lcm.lcmt_allegro_setpoint()
    m.utime, m.sequence, m.sender, m.num_joints = 1_700_000_000_000_000 + seq, seq, sender, 16
    m.q_d_rad = [0.01 * seq] * 16
    m.stiffness_mode = mode
    m.k_q_nm_per_rad = [1.0] * 16
    m.alpha_nm_per_rad = 2.0
    m.gamma = [0.5] * 16
    m.has_k_d = False
    m.k_d_nm_s_per_rad = [0.0] * 16
    m.interpolation_cycles = 1
    return m


def make_step(iteration: int, experiment: str = "apple1"):
    m = allegro_lcm.lcmt_cdscms_step_report()
    m.utime = 1_700_000_000_000_000 + iteration * 1_000_000
    m.experiment, m.iteration, m.accepted, m.stop_reason = experiment, iteration, True, ""
    m.theta1_deg, m.theta2_deg, m.beta = 40.0 / (1 + iteration), 30.0 / (1 + iteration), 0.5
    m.ke = m.theta1_deg + 0.5 * m.theta2_deg + 0.01 * m.beta
    m.alpha_nm_per_rad = m.alpha_commanded_nm_per_rad = 1.0 + 0.1 * iteration
    m.pcr, m.cost = 2.0 + iteration, 10.0 / (1 + iteration)
    m.kt_n_per_m = np.diag([2000.0 - 100 * iteration, 300.0, 100.0]).tolist()
    m.kt_d_n_per_m = np.diag([100.0, 2000.0, 200.0]).tolist()
    m.kt_0_n_per_m = np.diag([2000.0, 300.0, 100.0]).tolist()
    m.object_position_m = [0.0, 0.01 * iteration, 0.1]
    m.object_quat_wxyz = [1.0, 0.0, 0.0, 0.0]
    m.num_joints = 16
    m.q_r_rad = [0.1] * 16
    return m


def make_status(seq: int, state: int = 3, fault_flags: int = 0):
    m = allegro_lcm.lcmt_allegro_status()
    m.utime, m.sequence, m.state, m.fault_flags = 1_700_000_000_000_000 + seq * 100_000, seq, state, fault_flags
    m.fault_reason = "encoder timeout" if fault_flags else ""
    m.status_bits, m.cycles, m.missed_cycles = 0, seq * 33, seq // 10
    m.state_publishes_skipped = seq // 20
    return m


def make_truth(seq: int, n_contacts: int = 4):
    m = allegro_lcm.lcmt_sim_ground_truth()
    m.utime, m.sequence, m.sim_time_ns = 1_700_000_000_000_000 + seq * 3000, seq, seq * 3_000_000
    m.servo_on, m.num_joints = True, 16
    for f in ("q_rad", "qdot_rad_per_s", "tau_applied_nm", "tau_external_nm", "tau_gravity_nm"):
        setattr(m, f, [0.0] * 16)
    m.pwm_applied = [0] * 16
    m.has_object, m.object_name = True, "apple"
    m.object_distance_m = 1e-5 * seq
    m.object_slip_m = 1e-6 * seq
    m.object_position_m, m.object_quat_wxyz = [0.0, 0.0, 0.1], [1.0, 0.0, 0.0, 0.0]
    m.num_contacts = n_contacts
    m.contact_finger = [k % 4 for k in range(n_contacts)]
    m.contact_link = [m.LINK_TIP] * n_contacts
    m.contact_position_m = [[0.0, 0.0, 0.1]] * n_contacts
    m.contact_normal = [[0.0, 0.0, 1.0]] * n_contacts
    m.contact_force_n = [[0.0, 0.0, 1.0 + k] for k in range(n_contacts)]
    return m
