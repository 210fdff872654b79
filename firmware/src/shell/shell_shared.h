// What the shell's three threads (control loop, LCM input, status publisher) share: only atomics
// and the lock-free hand-overs (latest_slot.h, spsc_queue.h), so the loop never waits for the others.
#pragma once

#include <semaphore.h>

#include <array>
#include <atomic>
#include <cstddef>
#include <cstdint>

#include "auth_reject.h"
#include "controller.h"
#include "fw_state.h"
#include "latest_slot.h"
#include "lcm_convert.h"
#include "setpoint_rejects.h"
#include "spsc_queue.h"

namespace allegro {

/// The LCM channels allegro-fw takes input on (index of the per-channel counters).
enum class LcmInputChannel : std::uint8_t { kSetpoint, kControl, kSignedSetpoint, kSignedControl };
inline constexpr std::size_t kLcmInputChannels = 4;

struct ShellShared {
  ShellShared() { sem_init(&wake_publisher, 0, 0); }
  ~ShellShared() { sem_destroy(&wake_publisher); }
  ShellShared(const ShellShared&) = delete;
  ShellShared& operator=(const ShellShared&) = delete;

  std::atomic<bool> stop{false};
  std::atomic<std::int8_t> fw_state{static_cast<std::int8_t>(FwState::kInit)};
  std::atomic<std::int64_t> session{kNoSession};  // the loop's current arm session
  LatestSlot<Setpoint> setpoints;
  SpscQueue<Command, 16> commands;
  LatestSlot<StateSnapshot> state_out;
  LatestSlot<StatusSnapshot> status_out;
  sem_t wake_publisher{};  // posted by the loop with every snapshot
  // every refused setpoint, by the LCM input and by the loop, and the newest reason
  SetpointRejects setpoint_rejects;
  std::atomic<std::int64_t> commands_dropped{0};
  // network mode: refused signed (or unsigned) messages per purpose and the newest reason
  std::atomic<std::int64_t> auth_rejected_setpoint{0};
  std::atomic<std::int64_t> auth_rejected_control{0};
  std::atomic<std::int8_t> auth_last_rejection{auth_reject::kNone};
  // packets on each input channel that were not a message of its type (LcmInputChannel order)
  std::array<std::atomic<std::int64_t>, kLcmInputChannels> lcm_malformed{};
  // what the LCM thread handed to the loop (LcmInputProbe's view)
  std::atomic<std::int64_t> lcm_setpoints_handed_over{0};
  std::atomic<std::int64_t> lcm_commands_handed_over{0};
  // advanced by the loop on every wake-up (frame, cycle deadline, status tick); the publisher
  // feeds systemd's watchdog only while it moves, so a stuck loop thread gets the unit restarted
  // while a hand that merely stopped streaming (loop healthy, fault latched) does not
  std::atomic<std::uint64_t> loop_heartbeat{0};
};

}  // namespace allegro
