#include "lcm_convert.h"

#include <cstdio>

namespace allegro {

// The core's reasons are the protocol's numbers (lcmt_allegro_status.REJECT_*), which programs
// decide on; the core itself does not depend on the LCM types, so the binding is checked here.
using Status = allegro_lcm::lcmt_allegro_status;
static_assert(static_cast<int>(RejectReason::kNone) == Status::REJECT_NONE);
static_assert(static_cast<int>(RejectReason::kWrongSize) == Status::REJECT_WRONG_SIZE);
static_assert(static_cast<int>(RejectReason::kNonFinite) == Status::REJECT_NON_FINITE);
static_assert(static_cast<int>(RejectReason::kOutsideJointLimits) == Status::REJECT_OUTSIDE_JOINT_LIMITS);
static_assert(static_cast<int>(RejectReason::kStiffnessOutOfRange) == Status::REJECT_STIFFNESS_OUT_OF_RANGE);
static_assert(static_cast<int>(RejectReason::kDampingOutOfRange) == Status::REJECT_DAMPING_OUT_OF_RANGE);
static_assert(static_cast<int>(RejectReason::kBadStiffnessMode) == Status::REJECT_BAD_STIFFNESS_MODE);
static_assert(static_cast<int>(RejectReason::kBadInterpolation) == Status::REJECT_BAD_INTERPOLATION);
static_assert(static_cast<int>(RejectReason::kStaleSequence) == Status::REJECT_STALE_SEQUENCE);
static_assert(static_cast<int>(RejectReason::kNotArmed) == Status::REJECT_NOT_ARMED);
static_assert(static_cast<int>(RejectReason::kDecodeError) == Status::REJECT_DECODE_ERROR);
static_assert(static_cast<int>(RejectReason::kWrongSession) == Status::REJECT_WRONG_SESSION);

// The same for the states, the fault bits and the no-session value, which ToLcm puts on the wire
// as they are (the commands: lcm_command.h).
static_assert(static_cast<int>(FwState::kInit) == Status::STATE_INIT);
static_assert(static_cast<int>(FwState::kIdle) == Status::STATE_IDLE);
static_assert(static_cast<int>(FwState::kArmed) == Status::STATE_ARMED);
static_assert(static_cast<int>(FwState::kTracking) == Status::STATE_TRACKING);
static_assert(static_cast<int>(FwState::kHold) == Status::STATE_HOLD);
static_assert(static_cast<int>(FwState::kFault) == Status::STATE_FAULT);
static_assert(static_cast<int>(FwState::kShutdown) == Status::STATE_SHUTDOWN);
static_assert(fault::kEncoderTimeout == Status::FAULT_ENCODER_TIMEOUT);
static_assert(fault::kBusOff == Status::FAULT_BUS_OFF);
static_assert(fault::kTxFailure == Status::FAULT_TX_FAILURE);
static_assert(fault::kHandTemperature == Status::FAULT_HAND_TEMPERATURE);
static_assert(fault::kHandCommTimeout == Status::FAULT_HAND_COMM_TIMEOUT);
static_assert(fault::kJointLimit == Status::FAULT_JOINT_LIMIT);
static_assert(fault::kInternal == Status::FAULT_INTERNAL);
static_assert(fault::kEncoderJump == Status::FAULT_ENCODER_JUMP);
// kAll is the union of the bits above (lcm-gen makes each constant an enum of its own: no `|` of them)
static_assert(fault::kAll == (fault::kEncoderTimeout | fault::kBusOff | fault::kTxFailure | fault::kHandTemperature |
                              fault::kHandCommTimeout | fault::kJointLimit | fault::kInternal | fault::kEncoderJump));
static_assert(kNoSession == Status::SESSION_NONE);

namespace {

std::vector<double> ToStd(const JointVector& v) { return {v.data(), v.data() + kNumJoints}; }

}  // namespace

SetpointRequest RequestFromLcm(const allegro_lcm::lcmt_allegro_setpoint& m) {
  SetpointRequest r;
  r.session = m.session;
  r.sequence = m.sequence;
  r.sender_utime = m.utime;
  r.num_joints = m.num_joints;
  r.q_d_rad = m.q_d_rad;
  r.stiffness_mode = m.stiffness_mode;
  r.k_q_nm_per_rad = m.k_q_nm_per_rad;
  r.alpha_nm_per_rad = m.alpha_nm_per_rad;
  r.gamma = m.gamma;
  r.has_k_d = m.has_k_d != 0;
  r.k_d_nm_s_per_rad = m.k_d_nm_s_per_rad;
  r.interpolation_cycles = m.interpolation_cycles;
  return r;
}

void ToLcm(const StateSnapshot& s, std::int64_t utime, allegro_lcm::lcmt_allegro_state* m) {
  m->utime = utime;
  m->sequence = s.sequence;
  m->cycle_mono_utime = s.cycle_mono_ns / 1000;
  m->device_id = s.device_id;
  m->fw_state = static_cast<std::int8_t>(s.state);
  m->status_bits = s.status_bits;
  m->num_joints = kNumJoints;
  m->q_rad = ToStd(s.q_rad);
  m->qdot_rad_per_s = ToStd(s.qdot_rad_per_s);
  m->q_ref_rad = ToStd(s.q_ref_rad);
  m->k_q_nm_per_rad = ToStd(s.k_q_nm_per_rad);
  m->k_d_nm_s_per_rad = ToStd(s.k_d_nm_s_per_rad);
  m->tau_g_nm = ToStd(s.tau_g_nm);
  m->tau_cmd_nm = ToStd(s.tau_cmd_nm);
  m->pwm_cmd.assign(s.pwm.data(), s.pwm.data() + kNumJoints);
  m->temperature_c.assign(s.temperature_c.begin(), s.temperature_c.end());
  m->setpoint_sequence = s.setpoint_sequence;
}

void ToLcm(const StatusSnapshot& s, std::int64_t utime, std::int64_t sequence, std::int64_t setpoints_rejected,
           RejectReason last_reject, allegro_lcm::lcmt_allegro_status* m) {
  m->utime = utime;
  m->sequence = sequence;
  m->state = static_cast<std::int8_t>(s.state);
  m->session = s.session;
  m->fault_flags = s.fault_flags;
  m->fault_reason = FaultReason(s);
  m->status_bits = s.status_bits;
  m->cycles = s.cycles;
  m->missed_cycles = s.missed_cycles;
  m->frames_rx = s.frames_rx;
  m->frames_tx = s.frames_tx;
  m->frames_malformed = s.frames_malformed;
  m->rx_dropped = s.rx_dropped;
  m->tx_backpressure = s.tx_backpressure;
  m->tx_errors = s.tx_errors;
  m->error_frames = s.error_frames;
  m->error_frames_bus_error = s.error_frames_bus_error;
  m->error_frames_lost_arbitration = s.error_frames_lost_arbitration;
  m->error_frames_protocol = s.error_frames_protocol;
  m->rx_drain_limited = s.rx_drain_limited;
  m->encoder_zeroed_cycles = s.encoder_zeroed_cycles;
  m->setpoints_accepted = s.setpoints_accepted;
  m->setpoints_rejected = setpoints_rejected;
  m->last_reject_reason = RejectReasonName(last_reject);
  m->last_reject_code = static_cast<std::int8_t>(last_reject);
  m->setpoint_timeouts = s.setpoint_timeouts;
  m->cycle_compute_min_us = s.compute.min_us;
  m->cycle_compute_mean_us = s.compute.mean_us;
  m->cycle_compute_max_us = s.compute.max_us;
  m->cycle_compute_p99_us = s.compute.p99_us;
  m->cycle_period_mean_us = s.period.mean_us;
  m->cycle_period_max_us = s.period.max_us;
}

std::string FaultReason(const StatusSnapshot& s) {
  if (s.fault_flags == 0) return "";
  const FaultDetail& d = s.fault_detail;
  char buf[256];
  switch (d.flag) {
    case fault::kEncoderTimeout:
      std::snprintf(buf, sizeof(buf),
                    "encoder_timeout: position frames missing in consecutive cycles up to cycle %lld (last cycle had "
                    "fingers 0x%x of 0xf)",
                    static_cast<long long>(d.cycle), d.fresh_fingers);
      break;
    case fault::kBusOff:
      std::snprintf(
          buf, sizeof(buf),
          "bus_off: CAN controller bus-off or restarted at cycle %lld (frames queued before may still go out)",
          static_cast<long long>(d.cycle));
      break;
    case fault::kTxFailure:
      std::snprintf(buf, sizeof(buf),
                    "tx_failure: torque frames could not be sent in consecutive cycles up to cycle %lld (hand powered? "
                    "bus ACKed?)",
                    static_cast<long long>(d.cycle));
      break;
    case fault::kHandTemperature:
      std::snprintf(buf, sizeof(buf),
                    "hand_temperature: the hand reports a temperature fault (status 0x%02x) at cycle %lld",
                    d.hand_status_bits & 0xFF, static_cast<long long>(d.cycle));
      break;
    case fault::kHandCommTimeout:
      std::snprintf(buf, sizeof(buf),
                    "hand_comm_timeout: the hand reports a joint communication timeout (status 0x%02x) at cycle %lld",
                    d.hand_status_bits & 0xFF, static_cast<long long>(d.cycle));
      break;
    case fault::kJointLimit:
      std::snprintf(buf, sizeof(buf),
                    "joint_limit: joint %d measured %.4f rad, beyond its limit plus the margin, at cycle %lld", d.joint,
                    d.value, static_cast<long long>(d.cycle));
      break;
    case fault::kEncoderJump:
      std::snprintf(buf, sizeof(buf),
                    "encoder_jump: joint %d moved %.4f rad since its last report, more than the %.4f rad its maximum "
                    "speed allows, at cycle %lld",
                    d.joint, d.value, d.bound, static_cast<long long>(d.cycle));
      break;
    case fault::kInternal:
      std::snprintf(buf, sizeof(buf), "internal: non-finite torque on joint %d at cycle %lld", d.joint,
                    static_cast<long long>(d.cycle));
      break;
    default: std::snprintf(buf, sizeof(buf), "fault flags 0x%x", s.fault_flags);
  }
  std::string reason = buf;
  for (std::int32_t bit = 1; bit <= fault::kAll; bit <<= 1) {
    if ((s.fault_flags & bit) != 0 && bit != d.flag) reason += std::string("; also ") + FaultName(bit);
  }
  return reason;
}

void Capture(const ControllerState& c, StateSnapshot* s) {
  s->sequence = c.cycles - 1;
  s->state = c.state;
  s->q_rad = c.q_rad;
  s->qdot_rad_per_s = c.velocity.qdot_rad_per_s;
  if (IsActive(c.state)) {
    s->q_ref_rad = c.interpolator.current.q_rad;
    s->k_q_nm_per_rad = c.interpolator.current.k_q_nm_per_rad;
    s->k_d_nm_s_per_rad = c.interpolator.current.k_d_nm_s_per_rad;
  } else {
    s->q_ref_rad = c.q_rad;
    s->k_q_nm_per_rad.setZero();
    s->k_d_nm_s_per_rad.setZero();
  }
  s->tau_g_nm = c.tau_g_nm;
  s->tau_cmd_nm = c.tau_cmd_nm;
  s->pwm = c.pwm;
  s->setpoint_sequence = c.active_setpoint_sequence;
}

void Capture(const ControllerState& c, StatusSnapshot* s) {
  s->state = c.state;
  s->fault_flags = c.fault_flags;
  s->fault_detail = c.fault_detail;
  s->cycles = c.cycles;
  s->missed_cycles = c.missed_cycles;
  s->setpoints_accepted = c.setpoints_accepted;
  s->setpoint_timeouts = c.setpoint_timeouts;
  s->encoder_zeroed_cycles = c.encoder_zeroed_cycles;
  s->session = c.session;
  const std::int64_t n = c.cycles < kHistoryLength ? c.cycles : kHistoryLength;
  s->history_length = static_cast<int>(n);
  for (std::int64_t k = 0; k < n; ++k) {
    s->history[static_cast<std::size_t>(k)] = c.history[static_cast<std::size_t>((c.cycles - n + k) % kHistoryLength)];
  }
}

}  // namespace allegro
