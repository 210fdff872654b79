// Conversions between the LCM types (protocol/lcm) and the firmware's fixed-size snapshots. The
// loop fills snapshots (no allocation); the LCM threads turn them into messages.
#pragma once

#include <array>
#include <cstdint>
#include <string>

#include "allegro_lcm/lcmt_allegro_setpoint.hpp"
#include "allegro_lcm/lcmt_allegro_state.hpp"
#include "allegro_lcm/lcmt_allegro_status.hpp"
#include "controller.h"
#include "setpoint_validation.h"
#include "timing_stats.h"

namespace allegro {

/// One cycle's published state (copied through a LatestSlot at 333 Hz).
struct StateSnapshot {
  std::int64_t sequence{0};
  std::int64_t cycle_mono_ns{0};
  std::int8_t device_id{0};
  FwState state{FwState::kInit};
  std::int32_t status_bits{-1};
  JointVector q_rad{JointVector::Zero()};
  JointVector qdot_rad_per_s{JointVector::Zero()};
  JointVector q_ref_rad{JointVector::Zero()};
  JointVector k_q_nm_per_rad{JointVector::Zero()};
  JointVector k_d_nm_s_per_rad{JointVector::Zero()};
  JointVector tau_g_nm{JointVector::Zero()};
  JointVector tau_cmd_nm{JointVector::Zero()};
  PwmVector pwm{PwmVector::Zero()};
  std::array<std::int16_t, kNumJoints> temperature_c{};
  std::int64_t setpoint_sequence{-1};
};

/// Firmware health (10 Hz and on every event), counters from the loop's side.
struct StatusSnapshot {
  FwState state{FwState::kInit};
  std::int32_t fault_flags{0};
  FaultDetail fault_detail;
  std::int32_t status_bits{-1};
  std::int64_t cycles{0};
  std::int64_t missed_cycles{0};
  std::int64_t frames_rx{0};
  std::int64_t frames_tx{0};
  std::int64_t frames_malformed{0};
  std::int64_t rx_dropped{0};
  std::int64_t tx_backpressure{0};
  std::int64_t tx_errors{0};
  std::int64_t error_frames{0};
  std::int64_t error_frames_bus_error{0};
  std::int64_t error_frames_lost_arbitration{0};
  std::int64_t error_frames_protocol{0};
  std::int64_t rx_drain_limited{0};
  std::int64_t encoder_zeroed_cycles{0};
  std::int64_t session{kNoSession};
  std::int64_t setpoints_accepted{0};
  std::int64_t setpoint_timeouts{0};
  std::int64_t commands_refused{0};
  TimingSummary compute;
  TimingSummary period;
  std::array<CycleRecord, kHistoryLength> history{};  ///< oldest first
  int history_length{0};
};

/// Spans into `msg` (valid while `msg` lives); sizes are checked by ValidateSetpoint.
SetpointRequest RequestFromLcm(const allegro_lcm::lcmt_allegro_setpoint& msg);

/// Fills a state message (allocates the vectors: publisher thread only).
void ToLcm(const StateSnapshot& s, std::int64_t utime, allegro_lcm::lcmt_allegro_state* msg);

/// Fills a status message; `setpoints_rejected` and `last_reject` from SetpointRejects (the loop
/// and the LCM input both refuse setpoints, and count them there).
void ToLcm(const StatusSnapshot& s, std::int64_t utime, std::int64_t sequence, std::int64_t setpoints_rejected,
           RejectReason last_reject, allegro_lcm::lcmt_allegro_status* msg);

/// Human-readable reason of a latched fault ("" when none), e.g. for the status and the log.
std::string FaultReason(const StatusSnapshot& s);

/// Sequence numbers skipped between two consecutive values a consumer received (0 for the first
/// value, `previous` < 0, or when `next` does not advance past `previous` + 1).
constexpr std::int64_t SkippedSequences(std::int64_t previous, std::int64_t next) {
  return previous >= 0 && next > previous + 1 ? next - previous - 1 : 0;
}

/// Captures the controller's state into snapshots.
void Capture(const ControllerState& c, StateSnapshot* s);
void Capture(const ControllerState& c, StatusSnapshot* s);

}  // namespace allegro
