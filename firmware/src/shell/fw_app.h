// allegro-fw: the wiring of the I/O shell around the pure control core. Three threads, one file
// each, sharing only ShellShared (shell_shared.h):
//   loop (the calling thread, optionally SCHED_FIFO): control_loop.h, CAN in -> cycle -> CAN out;
//   LCM: lcm_input.h, decodes and admits setpoints and operator commands, hands them over lock-free;
//   publisher: status_publisher.h, the loop's snapshots as state and status messages, the log.
// RunFirmware opens the bus and LCM, starts the threads, runs the hand session around the loop.
#pragma once

#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "firmware_config.h"
#include "lcm_route.h"
#include "setpoint_auth.h"

namespace allegro {

/// Exit codes of allegro-fw (documented in --help and firmware/README.md).
namespace exit_code {
inline constexpr int kOk = 0;            ///< clean shut-down after SIGINT / SIGTERM
inline constexpr int kInternal = 1;      ///< unexpected error
inline constexpr int kUsage = 2;         ///< bad flags or configuration / model file
inline constexpr int kRealtime = 3;      ///< realtime.require and a setting was not granted
inline constexpr int kHandMismatch = 4;  ///< the hand is not a V4 (bus.require_v4)
inline constexpr int kCan = 5;           ///< CAN interface cannot be opened or written
inline constexpr int kLcm = 6;           ///< LCM URL cannot be opened
}  // namespace exit_code

struct AppOptions {
  std::string can_interface{"can0"};
  FirmwareConfig config;
  bool arm_at_start{false};          ///< arm as soon as every finger has reported (scripts, the sim)
  std::vector<auth::Key> auth_keys;  ///< from PrepareAuth; used only with config.auth.required
};

/// The route lookup PrepareAuth uses (ProbeRoute of lcm_route.h on the real machine).
using RouteProbe = std::function<RouteInfo(const std::string& ipv4)>;

/// Network-mode rules, on the configuration after the flag overrides: refuses an lcm.url that
/// reaches other machines unless auth.required, and a udpm url whose group does not route via
/// `lo` (so that hosts on the LAN could publish to it) unless auth.required; with auth.required
/// reads auth.key_file (refused if readable by others) and checks that a verifier can be built
/// from it. Returns the keys (empty without auth.required); throws std::runtime_error naming the
/// url or the file.
std::vector<auth::Key> PrepareAuth(const FirmwareConfig& config, const RouteProbe& probe = ProbeRoute);

/// Runs allegro-fw until SIGINT or SIGTERM; returns the exit code.
int RunFirmware(const AppOptions& options);

}  // namespace allegro
