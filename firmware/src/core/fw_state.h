// Firmware states, fault bits and operator commands. Their numbers are the protocol's
// (protocol/lcm/lcmt_allegro_status STATE_* / FAULT_*, lcmt_allegro_control COMMAND_*), so they go on
// the wire unchanged; the core does not depend on the LCM types, so static_asserts in
// shell/lcm_convert.cc bind every value to its constant.
#pragma once

#include <cstdint>

namespace allegro {

/// State machine of allegro-fw: init -> idle (servo off) -> armed (holding) -> tracking;
/// hold = setpoint watchdog engaged; fault is latched until an explicit clear.
enum class FwState : std::int8_t {
  kInit = 0,      ///< opening the bus, start-up sequence
  kIdle = 1,      ///< servo off, zero torque
  kArmed = 2,     ///< servo on, holding the position measured when armed
  kTracking = 3,  ///< following setpoints
  kHold = 4,      ///< no fresh setpoint within the timeout: holding with safe stiffness
  kFault = 5,     ///< latched fault: zero torque, servo off where possible
  kShutdown = 6,  ///< shut-down sequence in progress
};

/// Fault bits (lcmt_allegro_status.FAULT_*).
namespace fault {
inline constexpr std::int32_t kEncoderTimeout = 1;
inline constexpr std::int32_t kBusOff = 2;
inline constexpr std::int32_t kTxFailure = 4;
inline constexpr std::int32_t kHandTemperature = 8;
inline constexpr std::int32_t kHandCommTimeout = 16;
inline constexpr std::int32_t kJointLimit = 32;
inline constexpr std::int32_t kInternal = 64;
inline constexpr std::int32_t kEncoderJump = 128;
inline constexpr std::int32_t kAll = 255;
}  // namespace fault

/// Operator commands (lcmt_allegro_control.COMMAND_*); kNone = nothing pending.
enum class Command : std::int8_t { kNone = 0, kArm = 1, kHold = 2, kDisarm = 3, kClearFault = 4 };

/// Bits of the hand's status byte (information byte 6, status message), allegro-v4 manual p.15.
namespace hand_status {
inline constexpr std::int32_t kServoOn = 1 << 0;
inline constexpr std::int32_t kJointOverTemperature = 1 << 1;  ///< F1: a joint in temperature fault
inline constexpr std::int32_t kJointThrottling = 1 << 2;       ///< F2: a joint throttled (not a fault)
inline constexpr std::int32_t kJointCommTimeout = 1 << 3;      ///< F3: joint communication timeout
inline constexpr std::int32_t kPalmOverTemperature = 1 << 4;   ///< F4: palm temperature fault
}  // namespace hand_status

/// Lower-case command name as allegro-ctl spells it ("arm", "clear-fault", ...), static string.
const char* CommandName(Command command);

/// Fault bits implied by a hand status byte (-1 = unknown -> none). Throttling is reported, not
/// latched: the hand protects itself and keeps working.
constexpr std::int32_t FaultsFromHandStatus(std::int32_t status_bits) {
  if (status_bits < 0) return 0;
  std::int32_t f = 0;
  if ((status_bits & (hand_status::kJointOverTemperature | hand_status::kPalmOverTemperature)) != 0) {
    f |= fault::kHandTemperature;
  }
  if ((status_bits & hand_status::kJointCommTimeout) != 0) f |= fault::kHandCommTimeout;
  return f;
}

/// Lower-case state name ("idle", "armed", ...), static string.
const char* FwStateName(FwState state);
/// Name of one fault bit ("encoder_timeout", ...), static string; "" if not a single known bit.
const char* FaultName(std::int32_t fault_bit);
/// True when the loop commands torque (servo on) in this state.
constexpr bool IsActive(FwState s) { return s == FwState::kArmed || s == FwState::kTracking || s == FwState::kHold; }

}  // namespace allegro
