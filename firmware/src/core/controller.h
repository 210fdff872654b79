// One control cycle of allegro-fw as a pure function: state machine, watchdogs, setpoint ramp,
// impedance law with gravity compensation and the torque limits. Pinocchio-style split: an
// immutable ControllerConfig and a preallocated ControllerState; Step() never allocates, locks,
// logs or throws. The I/O shell (control_loop.cc) feeds it closed position cycles and sends its output.
#pragma once

#include <array>
#include <cstdint>

#include "fw_state.h"
#include "gravity.h"
#include "hand_model.h"
#include "joint_vector.h"
#include "setpoint_interpolator.h"
#include "setpoint_validation.h"
#include "torque_limits.h"
#include "velocity_filter.h"

namespace allegro {

/// Everything the cycle needs to know, fixed at start-up.
struct ControllerConfig {
  HandModel model;                               ///< kinematics + masses (gravity), joint limits
  Eigen::Vector3d g_palm_m_per_s2{0, 0, -9.81};  ///< gravity in the palm frame (configured orientation)
  bool gravity_compensation{true};
  SetpointLimits setpoint_limits;  ///< what an accepted setpoint may contain
  TorqueLimitsConfig torque;       ///< PWM scale and limits, rate limit, joint limits
  VelocityFilterConfig velocity_filter;
  JointVector hold_k_q_nm_per_rad{JointVector::Constant(0.5)};  ///< stiffness while armed / hold
  JointVector hold_k_d_nm_s_per_rad{JointVector::Constant(0.03)};
  std::int64_t setpoint_timeout_ns{50'000'000};  ///< tracking without a fresh setpoint -> hold
  int encoder_timeout_cycles{10};                ///< consecutive incomplete cycles (once streaming) -> encoder fault
  /// fastest plausible joint motion: a fresh angle further than this times the periods since the
  /// finger's last fresh angle from it latches the encoder_jump fault [rad/s]
  JointVector max_joint_speed_rad_per_s{JointVector::Constant(20.0)};
  int tx_failure_cycles{10};                  ///< consecutive cycles whose torque frames failed -> fault
  double joint_limit_fault_margin_rad{0.35};  ///< measured angle this far outside a limit -> fault
};

/// What the shell hands to one cycle.
struct CycleInput {
  std::int64_t now_mono_ns{0};
  JointVector q_rad{JointVector::Zero()};  ///< angles of the closed cycle [rad]
  std::uint8_t fresh_fingers{0};           ///< bit f: finger f's frame arrived in this cycle
  bool all_fingers_seen{false};            ///< every finger has reported at least once
  const Setpoint* setpoint{nullptr};       ///< new validated setpoint from the LCM thread, if any
  Command command{Command::kNone};         ///< operator command, if any
  std::int32_t bus_faults{0};              ///< fault::kBusOff seen in error frames since last cycle
  bool tx_failed{false};                   ///< last cycle's torque frames could not all be sent
  /// last cycle's Servo ON / OFF could not be sent (back-pressure): this cycle sends the one that
  /// matches the state now, so an arm never leaves the drivers off, nor a fault leaves them on
  bool servo_failed{false};
  std::int32_t hand_status_bits{-1};  ///< last hand status byte, -1 unknown
};

/// What the shell does after the cycle.
struct CycleOutput {
  bool send_torque{false};  ///< send the four torque frames with `pwm`
  PwmVector pwm{PwmVector::Zero()};
  bool servo_on{false};                               ///< send Servo ON now (idle -> armed, or a resend)
  bool servo_off{false};                              ///< send Servo OFF now (-> idle, -> fault, or a resend)
  RejectReason setpoint_reject{RejectReason::kNone};  ///< refused input.setpoint (the shell counts it)
  bool setpoint_accepted{false};
  bool command_refused{false};     ///< input.command not valid in this state (e.g. arm while fault)
  bool fault_latched{false};       ///< a fault was latched in this cycle (log the history)
  bool entered_hold{false};        ///< the setpoint watchdog engaged in this cycle
  std::uint8_t zeroed_fingers{0};  ///< active, but no fresh angle: zero duty sent for these fingers
};

/// One cycle's record, kept in a ring for the fault report (libfranka attaches its last states).
struct CycleRecord {
  std::int64_t cycle{0};
  std::int64_t mono_ns{0};
  std::uint8_t fresh_fingers{0};
  FwState state{FwState::kInit};
  JointVector q_rad{JointVector::Zero()};
  JointVector tau_cmd_nm{JointVector::Zero()};
};

/// Where a latched fault came from (formatted by the non-real-time side).
struct FaultDetail {
  std::int32_t flag{0};           ///< first latched fault bit
  std::int64_t cycle{0};          ///< cycle at which it latched
  std::uint8_t fresh_fingers{0};  ///< encoder timeout: fingers that did arrive in the last cycle
  int joint{-1};                  ///< joint limit / encoder jump / internal: the joint concerned
  double value{0.0};              ///< joint limit: the measured angle; encoder jump: the change [rad]
  double bound{0.0};              ///< encoder jump: the largest plausible change [rad]
  std::int32_t hand_status_bits{-1};
};

inline constexpr int kHistoryLength = 16;

/// Preallocated loop state.
struct ControllerState {
  FwState state{FwState::kIdle};
  std::int32_t fault_flags{0};
  FaultDetail fault_detail;
  InterpolatorState interpolator;
  VelocityFilterState velocity;
  JointVector q_rad{JointVector::Zero()};
  JointVector tau_g_nm{JointVector::Zero()};
  JointVector tau_cmd_nm{JointVector::Zero()};
  PwmVector pwm{PwmVector::Zero()};
  std::int64_t last_setpoint_sequence{kNoSequence};  ///< last accepted in this arm session
  std::int64_t active_setpoint_sequence{-1};         ///< -1 = holding (no setpoint)
  std::int64_t last_setpoint_mono_ns{0};
  std::uint32_t arm_epoch{0};  ///< +1 per arm and per operator hold
  /// Set once by the shell before the first cycle: sessions are session_base + arm_epoch, so that
  /// a planner left running from an earlier allegro-fw process does not match a new session.
  std::int64_t session_base{0};
  /// The arm session whose setpoints are followed (kNoSession while idle / faulted). A new one
  /// starts with every arm and every operator hold: only a stream started after it can match.
  std::int64_t session{kNoSession};
  int consecutive_missed{0};
  int consecutive_tx_failures{0};
  // counters since start
  std::int64_t cycles{0};
  std::int64_t missed_cycles{0};
  std::int64_t setpoint_timeouts{0};
  std::int64_t encoder_zeroed_cycles{0};  ///< active cycles with a finger zeroed for a missing frame
  std::int64_t setpoints_accepted{0};
  std::int64_t servo_resends{0};                      ///< Servo ON / OFF sent again after a cycle could not send it
  std::array<CycleRecord, kHistoryLength> history{};  ///< ring, index cycles % kHistoryLength
};

/// Makes a state ready for the first cycle (idle, counters zero).
void ResetController(ControllerState& state);

/// Runs one control cycle. Order: record the measurement and velocity, latch faults (bus, tx,
/// encoder timeout, encoder jump, hand status, joint range), apply the operator command, take a
/// new setpoint, the setpoint watchdog, then the law and the limits. A finger whose angles did
/// not arrive in this cycle (not in `fresh_fingers`) gets zero duty: no torque is computed from
/// an angle older than one cycle. Never allocates.
CycleOutput Step(const ControllerConfig& config, ControllerState& state, const CycleInput& in);

/// Start-up check of the configuration: the hold gains lie inside the setpoint gain ranges.
bool HoldGainsWithinLimits(const ControllerConfig& config);

}  // namespace allegro
