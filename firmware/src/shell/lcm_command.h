// An operator command off the wire: lcmt_allegro_control.command (protocol/lcm) -> the core's
// Command. Header-only, so that the core's Python bindings take commands the same way.
#pragma once

#include <cstdint>

#include "allegro_lcm/lcmt_allegro_control.hpp"
#include "fw_state.h"

namespace allegro {

// the core does not depend on the LCM types: its numbers are bound to the protocol's here
static_assert(static_cast<int>(Command::kArm) == allegro_lcm::lcmt_allegro_control::COMMAND_ARM);
static_assert(static_cast<int>(Command::kHold) == allegro_lcm::lcmt_allegro_control::COMMAND_HOLD);
static_assert(static_cast<int>(Command::kDisarm) == allegro_lcm::lcmt_allegro_control::COMMAND_DISARM);
static_assert(static_cast<int>(Command::kClearFault) == allegro_lcm::lcmt_allegro_control::COMMAND_CLEAR_FAULT);

/// The command of an lcmt_allegro_control.command (its COMMAND_* constants); Command::kNone for a
/// number the protocol does not define.
inline Command CommandFromLcm(std::int8_t command) {
  using Control = allegro_lcm::lcmt_allegro_control;
  switch (command) {
    case Control::COMMAND_ARM: return Command::kArm;
    case Control::COMMAND_HOLD: return Command::kHold;
    case Control::COMMAND_DISARM: return Command::kDisarm;
    case Control::COMMAND_CLEAR_FAULT: return Command::kClearFault;
    default: return Command::kNone;
  }
}

}  // namespace allegro
