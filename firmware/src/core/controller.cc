#include "controller.h"

#include <cmath>

#include "impedance_law.h"

namespace allegro {

namespace {

void LatchFault(ControllerState& s, CycleOutput& out, std::int32_t flag, const FaultDetail& detail) {
  if (flag == 0) return;
  if (s.fault_flags == 0) {
    s.fault_detail = detail;
    s.fault_detail.flag = flag & -flag;  // lowest set bit: one reason, the first one
    s.fault_detail.cycle = s.cycles;
  }
  s.fault_flags |= flag;
  if (s.state != FwState::kFault) {
    out.fault_latched = true;
    out.servo_off = true;
    s.state = FwState::kFault;
    s.active_setpoint_sequence = -1;
    s.session = kNoSession;
  }
}

// a new arm session: setpoints of every earlier stream are refused from now on
void StartSession(ControllerState& s) {
  ++s.arm_epoch;
  s.session = s.session_base + s.arm_epoch;
  s.last_setpoint_sequence = kNoSequence;
}

// holds `q` with the configured safe gains
void HoldAt(const ControllerConfig& c, ControllerState& s, const JointVector& q_rad) {
  ImpedanceTarget hold;
  // a hold target outside the joint range would push against the stop: clamp it inside
  hold.q_rad = q_rad.cwiseMax(c.setpoint_limits.q_lower_rad).cwiseMin(c.setpoint_limits.q_upper_rad);
  hold.k_q_nm_per_rad = c.hold_k_q_nm_per_rad;
  hold.k_d_nm_s_per_rad = c.hold_k_d_nm_s_per_rad;
  SetImmediately(s.interpolator, hold);
  s.active_setpoint_sequence = -1;
}

void ApplyCommand(const ControllerConfig& c, ControllerState& s, const CycleInput& in, CycleOutput& out) {
  switch (in.command) {
    case Command::kNone: return;
    case Command::kArm:
      // arming needs a measured position to hold: every finger must have reported
      if (s.state != FwState::kIdle || !in.all_fingers_seen) break;
      HoldAt(c, s, s.q_rad);
      s.state = FwState::kArmed;
      s.tau_cmd_nm.setZero();  // the rate limit ramps the first torques in from zero
      StartSession(s);
      out.servo_on = true;
      return;
    case Command::kHold:
      // the operator's hold sticks: it ends the session, so a planner that keeps streaming is
      // refused (wrong session) until one starts a new stream for the new session
      if (!IsActive(s.state)) break;
      HoldAt(c, s, s.q_rad);
      s.state = FwState::kArmed;
      StartSession(s);
      return;
    case Command::kDisarm:
      if (!IsActive(s.state)) break;
      s.state = FwState::kIdle;
      s.active_setpoint_sequence = -1;
      s.session = kNoSession;
      out.servo_off = true;
      return;
    case Command::kClearFault:
      if (s.state != FwState::kFault) break;
      s.state = FwState::kIdle;
      s.fault_flags = 0;
      s.fault_detail = FaultDetail{};
      s.consecutive_missed = 0;
      s.consecutive_tx_failures = 0;
      return;
  }
  out.command_refused = true;
}

// Fingers whose fresh angles moved further since their last fresh angles than the fastest
// plausible joint could in the periods between them (a corrupted or injected position frame).
std::uint8_t ImplausibleFingers(const ControllerConfig& c, const ControllerState& s, const CycleInput& in) {
  std::uint8_t bad = 0;
  for (int f = 0; f < kNumFingers; ++f) {
    // a finger's first angle has nothing to be compared with
    if ((in.fresh_fingers & s.velocity.sampled_fingers & (1u << f)) == 0) continue;
    const double periods = s.velocity.periods_since_sample[static_cast<std::size_t>(f)];
    for (int j = kJointsPerFinger * f; j < kJointsPerFinger * (f + 1); ++j) {
      const double bound = c.max_joint_speed_rad_per_s(j) * c.velocity_filter.period_s * periods;
      // written so that a NaN angle counts as implausible too
      if (!(std::abs(in.q_rad(j) - s.velocity.q_prev_rad(j)) <= bound)) bad |= static_cast<std::uint8_t>(1u << f);
    }
  }
  return bad;
}

// the first implausible joint, its change and its bound, for the fault reason
void JumpDetail(const ControllerConfig& c, const ControllerState& s, const CycleInput& in, std::uint8_t fingers,
                FaultDetail& d) {
  for (int j = 0; j < kNumJoints; ++j) {
    const int f = j / kJointsPerFinger;
    if ((fingers & (1u << f)) == 0) continue;  // only fingers ImplausibleFingers named
    const double periods = s.velocity.periods_since_sample[static_cast<std::size_t>(f)];
    const double bound = c.max_joint_speed_rad_per_s(j) * c.velocity_filter.period_s * periods;
    const double change = in.q_rad(j) - s.velocity.q_prev_rad(j);
    if (!(std::abs(change) <= bound)) {
      d.joint = j;
      d.value = change;
      d.bound = bound;
      return;
    }
  }
}

void TakeSetpoint(ControllerState& s, const CycleInput& in, CycleOutput& out) {
  if (in.setpoint == nullptr) return;
  const Setpoint& sp = *in.setpoint;
  RejectReason reject = RejectReason::kNone;
  if (!IsActive(s.state)) {
    reject = RejectReason::kNotArmed;  // a planner left running must not move an idle hand
  } else if (sp.session != s.session) {
    reject = RejectReason::kWrongSession;  // admitted just before an arm / hold in this cycle
  } else if (s.last_setpoint_sequence != kNoSequence && sp.sequence <= s.last_setpoint_sequence) {
    reject = RejectReason::kStaleSequence;
  }
  if (reject != RejectReason::kNone) {
    out.setpoint_reject = reject;
    return;
  }
  const ImpedanceTarget& goal = s.interpolator.goal;
  const bool same_goal = s.state == FwState::kTracking && goal.q_rad == sp.target.q_rad &&
                         goal.k_q_nm_per_rad == sp.target.k_q_nm_per_rad &&
                         goal.k_d_nm_s_per_rad == sp.target.k_d_nm_s_per_rad;
  // a re-sent target only refreshes the watchdog; restarting the ramp would slow it down
  if (!same_goal) StartRamp(s.interpolator, sp.target, sp.interpolation_cycles);
  s.state = FwState::kTracking;
  s.last_setpoint_sequence = sp.sequence;
  s.active_setpoint_sequence = sp.sequence;
  s.last_setpoint_mono_ns = sp.receipt_mono_ns;
  ++s.setpoints_accepted;
  out.setpoint_accepted = true;
}

}  // namespace

void ResetController(ControllerState& state) { state = ControllerState{}; }

bool HoldGainsWithinLimits(const ControllerConfig& c) {
  const SetpointLimits& l = c.setpoint_limits;
  return c.hold_k_q_nm_per_rad.minCoeff() >= l.k_q_min_nm_per_rad &&
         c.hold_k_q_nm_per_rad.maxCoeff() <= l.k_q_max_nm_per_rad &&
         c.hold_k_d_nm_s_per_rad.minCoeff() >= l.k_d_min_nm_s_per_rad &&
         c.hold_k_d_nm_s_per_rad.maxCoeff() <= l.k_d_max_nm_s_per_rad;
}

CycleOutput Step(const ControllerConfig& c, ControllerState& s, const CycleInput& in) {
  CycleOutput out;

  // measurement: fingers without a fresh frame keep their last angle (and get zero duty below)
  const std::uint8_t jumped = ImplausibleFingers(c, s, in);
  FaultDetail jump;  // against the previous samples, before the filter takes the new ones
  if (jumped != 0) JumpDetail(c, s, in, jumped, jump);
  s.q_rad = in.q_rad;
  const JointVector& qdot = UpdateVelocityFilter(c.velocity_filter, s.velocity, s.q_rad, in.fresh_fingers);

  // watchdogs that latch a fault
  if (in.fresh_fingers == kAllFingersMask) {
    s.consecutive_missed = 0;
  } else {
    ++s.missed_cycles;
    // the encoder watchdog starts with the stream: before every finger has reported once there
    // is nothing to lose, and arming is refused until then
    if (in.all_fingers_seen) ++s.consecutive_missed;
  }
  s.consecutive_tx_failures = in.tx_failed ? s.consecutive_tx_failures + 1 : 0;
  if (s.state != FwState::kShutdown) {
    FaultDetail d;
    d.fresh_fingers = in.fresh_fingers;
    d.hand_status_bits = in.hand_status_bits;
    LatchFault(s, out, in.bus_faults & fault::kBusOff, d);
    if (s.consecutive_tx_failures >= c.tx_failure_cycles) LatchFault(s, out, fault::kTxFailure, d);
    if (s.consecutive_missed >= c.encoder_timeout_cycles) LatchFault(s, out, fault::kEncoderTimeout, d);
    LatchFault(s, out, FaultsFromHandStatus(in.hand_status_bits), d);
    if (in.all_fingers_seen) {
      const double m = c.joint_limit_fault_margin_rad;
      for (int i = 0; i < kNumJoints; ++i) {
        const double q = s.q_rad(i);
        if (!(q >= c.setpoint_limits.q_lower_rad(i) - m && q <= c.setpoint_limits.q_upper_rad(i) + m)) {
          d.joint = i;
          d.value = q;
          LatchFault(s, out, fault::kJointLimit, d);
          break;
        }
      }
    }
    if (jumped != 0) {
      jump.fresh_fingers = in.fresh_fingers;
      jump.hand_status_bits = in.hand_status_bits;
      LatchFault(s, out, fault::kEncoderJump, jump);
    }
  }

  ApplyCommand(c, s, in, out);
  TakeSetpoint(s, in, out);

  // setpoint watchdog: a silent planner gets the measured position held with safe gains
  if (s.state == FwState::kTracking && in.now_mono_ns - s.last_setpoint_mono_ns > c.setpoint_timeout_ns) {
    HoldAt(c, s, s.q_rad);
    s.state = FwState::kHold;
    ++s.setpoint_timeouts;
    out.entered_hold = true;
  }

  if (IsActive(s.state)) {
    const ImpedanceTarget& ref = StepRamp(s.interpolator);
    if (c.gravity_compensation) {
      s.tau_g_nm = GravityTorques(c.model, c.g_palm_m_per_s2, s.q_rad);
    } else {
      s.tau_g_nm.setZero();
    }
    const JointVector tau =
        ImpedanceTorque(ref.q_rad, ref.k_q_nm_per_rad, ref.k_d_nm_s_per_rad, s.q_rad, qdot, s.tau_g_nm);
    JointVector tau_cmd = LimitTorque(c.torque, tau, s.tau_cmd_nm, s.q_rad, s.pwm);
    // no torque from an angle older than one cycle: a finger without a fresh frame gets zero duty
    // (not its last torque: that pushed where the finger was, which is no longer known); when its
    // frames come back the rate limit ramps it in from zero again
    for (int f = 0; f < kNumFingers; ++f) {
      if ((in.fresh_fingers & (1u << f)) != 0) continue;
      tau_cmd.segment<kJointsPerFinger>(kJointsPerFinger * f).setZero();
      s.pwm.segment<kJointsPerFinger>(kJointsPerFinger * f).setZero();
      out.zeroed_fingers |= static_cast<std::uint8_t>(1u << f);
    }
    if (out.zeroed_fingers != 0) ++s.encoder_zeroed_cycles;
    if (!tau_cmd.allFinite()) {
      FaultDetail d;
      for (int i = 0; i < kNumJoints; ++i) {
        if (!std::isfinite(tau_cmd(i))) {
          d.joint = i;
          break;
        }
      }
      LatchFault(s, out, fault::kInternal, d);
    } else {
      s.tau_cmd_nm = tau_cmd;
    }
  }
  if (!IsActive(s.state)) {
    s.tau_cmd_nm.setZero();
    s.pwm.setZero();
    s.tau_g_nm.setZero();
  }
  // a Servo ON / OFF that did not go out is sent again, the one the state wants now (an arm
  // followed at once by a fault wants OFF), every cycle until one is sent; unless this cycle's
  // transition sends one anyway, or the shell owns the bus (shut-down)
  if (in.servo_failed && !out.servo_on && !out.servo_off && s.state != FwState::kShutdown &&
      s.state != FwState::kInit) {
    (IsActive(s.state) ? out.servo_on : out.servo_off) = true;
    ++s.servo_resends;
  }
  out.pwm = s.pwm;
  // zero-torque frames keep flowing while idle or faulted (the hand never keeps a stale torque);
  // nothing is sent once shutting down, the shell owns the bus then
  out.send_torque = s.state != FwState::kShutdown && s.state != FwState::kInit;

  CycleRecord& r = s.history[static_cast<std::size_t>(s.cycles % kHistoryLength)];
  r.cycle = s.cycles;
  r.mono_ns = in.now_mono_ns;
  r.fresh_fingers = in.fresh_fingers;
  r.state = s.state;
  r.q_rad = s.q_rad;
  r.tau_cmd_nm = s.tau_cmd_nm;
  ++s.cycles;
  return out;
}

}  // namespace allegro
