"""Conversions between the simulator's values and its LCM messages (protocol/lcm/lcmt_sim_*.lcm).

Pure functions; the LCM classes are lcm-gen's (package allegro_lcm, protocol/python/allegro_lcm).
"""

from __future__ import annotations

from allegro_lcm.lcmt_sim_control import lcmt_sim_control
from allegro_lcm.lcmt_sim_ground_truth import lcmt_sim_ground_truth
from allegro_lcm.lcmt_sim_status import lcmt_sim_status
from allegro_protocol import channels
from allegro_protocol.errors import CODES

from .device import IGNORED_OTHER_DEVICE
from .faults import FaultState
from .physics import LINKS, NUM_JOINTS
from .simulator import Control, GroundTruth, SimHand

CHANNEL_TRUTH = channels.SIM_TRUTH
CHANNEL_STATUS = channels.SIM_STATUS
CHANNEL_CONTROL = channels.SIM_CONTROL
UNKNOWN_CODES = ("unknown_id", "unsupported_msg")
MALFORMED_CODES = tuple(c for c in CODES if c not in UNKNOWN_CODES)


def link_code(link: str) -> int:
    """lcmt_sim_ground_truth.LINK_* of a physics.LINKS name."""
    return int(getattr(lcmt_sim_ground_truth, "LINK_" + link.upper()))


def link_name(code: int) -> str:
    """The physics.LINKS name of a LINK_* code; ValueError for another number."""
    for link in LINKS:
        if link_code(link) == code:
            return link
    raise ValueError(f"contact_link {code} is not one of lcmt_sim_ground_truth.LINK_*")


def ground_truth_message(gt: GroundTruth, sequence: int, utime: int) -> lcmt_sim_ground_truth:
    m = lcmt_sim_ground_truth()
    m.utime, m.sequence, m.sim_time_ns = utime, sequence, gt.sim_time_ns
    m.servo_on, m.status_bits = gt.servo_on, gt.status_bits
    m.num_joints = NUM_JOINTS
    m.q_rad = gt.q_rad.tolist()
    m.qdot_rad_per_s = gt.qdot_rad_per_s.tolist()
    m.pwm_applied = list(gt.pwm_applied)
    m.tau_applied_nm = gt.tau_applied_nm.tolist()
    m.tau_external_nm = gt.tau_external_nm.tolist()
    m.tau_gravity_nm = gt.tau_gravity_nm.tolist()
    m.has_object, m.object_name, m.object_held, m.dropped = gt.has_object, gt.object_name, gt.object_held, gt.dropped
    m.object_distance_m = gt.object_distance_m
    m.object_slip_m = gt.object_slip_m
    m.object_position_m = gt.object_position_m.tolist()
    m.object_quat_wxyz = gt.object_quat_wxyz.tolist()
    m.object_velocity_m_per_s = gt.object_velocity_m_per_s.tolist()
    m.object_angular_velocity_rad_per_s = gt.object_angular_velocity_rad_per_s.tolist()
    m.num_contacts = len(gt.contacts)
    m.contact_finger = [c.finger for c in gt.contacts]
    m.contact_link = [link_code(c.link) for c in gt.contacts]
    m.contact_position_m = [c.pos_m.tolist() for c in gt.contacts]
    m.contact_normal = [c.normal.tolist() for c in gt.contacts]
    m.contact_force_n = [c.force_n.tolist() for c in gt.contacts]
    return m


def control_from_message(m: lcmt_sim_control) -> Control:
    """The validated Control of a control message; ValueError naming the bad field."""
    if m.num_joints not in (0, NUM_JOINTS):
        raise ValueError(f"num_joints must be 0 (no disturbance) or {NUM_JOINTS}, got {m.num_joints}")
    faults = FaultState(stop_streaming=bool(m.stop_streaming), drop_fraction=float(m.drop_fraction),
                        delay_ms=int(m.delay_ms), malformed_per_cycle=int(m.malformed_per_cycle),
                        flood_frames_per_ms=int(m.flood_frames_per_ms), status_bits=int(m.status_bits) & 0xFF)
    tau = tuple(float(x) for x in m.tau_external_nm) if m.num_joints else (0.0,) * NUM_JOINTS
    return Control(faults=faults, object_command=int(m.object_command), tau_external_nm=tau)


def control_message(control: Control, sequence: int, utime: int = 0, sender: str = "") -> lcmt_sim_control:
    """The control message of `control` (for clients and tests)."""
    m = lcmt_sim_control()
    m.utime, m.sequence, m.sender = utime, sequence, sender
    f = control.faults
    m.stop_streaming, m.drop_fraction, m.delay_ms = f.stop_streaming, f.drop_fraction, f.delay_ms
    m.malformed_per_cycle, m.flood_frames_per_ms, m.status_bits = f.malformed_per_cycle, f.flood_frames_per_ms, f.status_bits
    m.object_command = control.object_command
    external = any(control.tau_external_nm)
    m.num_joints = NUM_JOINTS if external else 0
    m.tau_external_nm = list(control.tau_external_nm) if external else []
    return m


def status_message(sim: SimHand, stats: dict[str, int], sequence: int, utime: int, lockstep: bool,
                   last_control_error: str) -> lcmt_sim_status:
    dev, c = sim.device, sim.device.counters
    m = lcmt_sim_status()
    m.utime, m.sequence, m.sim_time_ns = utime, sequence, sim.time_ns
    m.timing_mode = lcmt_sim_status.TIMING_LOCKSTEP if lockstep else lcmt_sim_status.TIMING_REALTIME
    m.device_id, m.servo_on, m.status_bits = dev.device_id, dev.servo_on, dev.status_bits
    m.period_position_ms = dev.periods_ms["position"]
    m.period_imu_ms = dev.periods_ms["imu"]
    m.period_temperature_ms = dev.periods_ms["temperature"]
    m.period_status_ms = dev.periods_ms["status"]
    m.frames_rx, m.frames_tx, m.torque_frames, m.requests = c.frames_rx, c.frames_tx, c.torque_frames, c.requests
    m.ignored = c.ignored_total
    m.malformed = sum(c.ignored.get(k, 0) for k in MALFORMED_CODES)
    m.unknown = sum(c.ignored.get(k, 0) for k in UNKNOWN_CODES)
    m.other_device = c.ignored.get(IGNORED_OTHER_DEVICE, 0)
    m.torque_timeouts = c.torque_timeouts
    m.tx_errors = stats["tx_errors"]
    m.cycles = sim.position_cycles
    m.lockstep_waits_expired = stats["lockstep_waits_expired"]
    m.realtime_overruns = stats["realtime_overruns"]
    f = sim.faults.counters
    m.faults_dropped, m.faults_malformed_sent, m.faults_flood_sent = f.dropped, f.malformed_sent, f.flood_sent
    m.control_accepted, m.control_rejected = stats["control_accepted"], stats["control_rejected"]
    m.last_control_error = last_control_error
    return m
