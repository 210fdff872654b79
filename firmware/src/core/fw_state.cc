#include "fw_state.h"

namespace allegro {

const char* FwStateName(FwState state) {
  switch (state) {
    case FwState::kInit: return "init";
    case FwState::kIdle: return "idle";
    case FwState::kArmed: return "armed";
    case FwState::kTracking: return "tracking";
    case FwState::kHold: return "hold";
    case FwState::kFault: return "fault";
    case FwState::kShutdown: return "shutdown";
  }
  return "unknown";
}

const char* CommandName(Command command) {
  switch (command) {
    case Command::kNone: return "none";
    case Command::kArm: return "arm";
    case Command::kHold: return "hold";
    case Command::kDisarm: return "disarm";
    case Command::kClearFault: return "clear-fault";
  }
  return "unknown";
}

const char* FaultName(std::int32_t fault_bit) {
  switch (fault_bit) {
    case fault::kEncoderTimeout: return "encoder_timeout";
    case fault::kBusOff: return "bus_off";
    case fault::kTxFailure: return "tx_failure";
    case fault::kHandTemperature: return "hand_temperature";
    case fault::kHandCommTimeout: return "hand_comm_timeout";
    case fault::kJointLimit: return "joint_limit";
    case fault::kInternal: return "internal";
    case fault::kEncoderJump: return "encoder_jump";
    default: return "";
  }
}

}  // namespace allegro
