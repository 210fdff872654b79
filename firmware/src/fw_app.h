// allegro-fw: the I/O shell around the pure control core. Three threads:
//   loop (the calling thread, optionally SCHED_FIFO): CAN in -> cycle -> CAN out, no allocation;
//   LCM: decodes and validates setpoints and operator commands, hands them over lock-free;
//   publisher: turns the loop's snapshots into state (every cycle) and status (10 Hz) messages
//              and writes the log.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include "firmware_config.h"
#include "lcm_route.h"
#include "setpoint_auth.h"

namespace allegro {

/// Exit codes of allegro-fw (documented in --help and firmware/README.md).
namespace exit_code {
inline constexpr int kOk = 0;              ///< clean shut-down after SIGINT / SIGTERM
inline constexpr int kInternal = 1;        ///< unexpected error
inline constexpr int kUsage = 2;           ///< bad flags or configuration / model file
inline constexpr int kRealtime = 3;        ///< realtime.require and a setting was not granted
inline constexpr int kHandMismatch = 4;    ///< the hand is not a V4 (bus.require_v4)
inline constexpr int kCan = 5;             ///< CAN interface cannot be opened or written
inline constexpr int kLcm = 6;             ///< LCM URL cannot be opened
}  // namespace exit_code

struct AppOptions {
  std::string can_interface{"can0"};
  FirmwareConfig config;
  bool arm_at_start{false};  ///< arm as soon as every finger has reported (scripts, the sim)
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

/// The LCM channels allegro-fw takes input on (index of the per-channel counters).
enum class LcmInputChannel : std::uint8_t { kSetpoint, kControl, kSignedSetpoint, kSignedControl };
inline constexpr std::size_t kLcmInputChannels = 4;

/// allegro-fw's LCM input side - the very handlers RunFirmware subscribes, with their decoding,
/// authentication, validation and hand-over - without sockets or threads, so that a test can
/// deliver any bytes on any channel exactly as the LCM thread would (firmware/test/lcm_input_fuzz_test.cc).
class LcmInputProbe {
 public:
  struct Counts {
    std::array<std::int64_t, kLcmInputChannels> malformed{};  ///< packets not of the channel's type
    std::int64_t rejected = 0;               ///< setpoints rejected (decode, auth, validation)
    std::int64_t setpoints_handed_over = 0;  ///< setpoints written for the loop
    std::int64_t commands_handed_over = 0;   ///< commands queued for the loop
    std::int64_t commands_dropped = 0;       ///< commands that found the queue full
    std::int64_t auth_rejected_setpoint = 0; ///< network mode: signed setpoints refused
    std::int64_t auth_rejected_control = 0;  ///< network mode: commands refused (unsigned or signed)
    std::int8_t auth_last_rejection = 0;     ///< newest reason (lcmt_signed_setpoint VERDICT_* / REJECT_*)
  };
  /// The arm session an armed probe admits setpoints of (setpoints name their session).
  static constexpr std::int64_t kSession = 1;
  /// `keys`: as from PrepareAuth (used with config.auth.required). `armed`: the firmware state
  /// the handlers see (setpoints are admitted only while armed, of session kSession). Throws
  /// std::runtime_error when the verifiers cannot be built.
  LcmInputProbe(const FirmwareConfig& config, const std::vector<auth::Key>& keys, bool armed);
  ~LcmInputProbe();
  /// Delivers one packet on `channel`; false when allegro-fw does not subscribe to it.
  bool Deliver(const std::string& channel, std::span<const std::uint8_t> bytes);
  /// The subscribed channels.
  std::vector<std::string> Channels() const;
  Counts counts() const;
  /// Empties the command queue as the loop would; returns how many commands were in it.
  int TakeCommands();

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

/// Runs allegro-fw until SIGINT or SIGTERM; returns the exit code.
int RunFirmware(const AppOptions& options);

}  // namespace allegro
