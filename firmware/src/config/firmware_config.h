// allegro-fw configuration file (TOML, format "allegro-fw-config/1"). Every key is documented in
// firmware/config/allegro_v4_right.toml and firmware/README.md; unknown keys are errors (typos
// must not silently fall back to a default on a robot).
#pragma once

#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "channels.h"
#include "controller.h"

namespace allegro {

/// Bus and hand-session parameters.
struct BusConfig {
  int device_id{0};                           ///< hand device ID on the bus (0..3, low two ID bits)
  int position_period_ms{3};                  ///< report period requested from the hand (3 ms = 333 Hz)
  int temperature_period_ms{0};               ///< temperature report period, 0 = off
  std::int64_t cycle_deadline_ns{4'500'000};  ///< close a cycle after this even with frames missing
  int startup_reply_timeout_ms{100};          ///< wait for each information / serial reply
  int startup_retries{3};                     ///< re-sends of an unanswered request before going on
  int info_poll_period_ms{500};               ///< RTR information while running (hand status bits), 0 = off
  bool require_v4{true};                      ///< refuse a hand whose information reply is not hardware V4
};

struct LcmConfig {
  std::string url{"udpm://239.255.76.67:7667?ttl=0"};
  std::string setpoint_channel{channels::kSetpoint};
  std::string control_channel{channels::kControl};
  std::string state_channel{channels::kState};
  std::string status_channel{channels::kStatus};
  int status_period_ms{100};
};

/// Longest auth.window_ms [ms]: a captured message stays valid this long after it was signed
/// (and again after a restart of the firmware, which forgets the last sequences): seconds.
inline constexpr int kMaxAuthWindowMs = 10'000;

/// Setpoint authentication (network mode); checked against lcm.url by PrepareAuth (fw_app.h).
struct AuthConfig {
  bool required{false};  ///< only signed setpoints and signed commands are accepted
  std::string key_file{"/etc/allegro-cdscms/setpoint-keys"};  ///< `<key_id> <hex>` lines, not world-readable
  int window_ms{500};  ///< accepted |receiver clock - message utime| [ms], <= kMaxAuthWindowMs
  /// Key roles: the ids of the operators' keys, which sign commands (arm, hold, ...) and nothing
  /// else; every other key of the key file is a planner's and signs setpoints only. Required
  /// with `required`: a planner's key must not arm the hand.
  std::vector<std::uint32_t> command_key_ids;
  /// This hand's id, bound into every signed message's MAC (envelope v2): a message signed for
  /// another hand that shares a key is refused. Required with `required`; 1..32 of [A-Za-z0-9._-].
  std::string hand_id;
  std::string signed_setpoint_channel{channels::kSetpointSigned};
  std::string signed_control_channel{channels::kControlSigned};
  /// The key allegro-fw signs its state and status with (a third role: it signs nothing else
  /// and verifies nothing); -1 = feedback unsigned. The planner and allegro-ctl verify with it.
  std::int64_t feedback_key_id{-1};
  std::string signed_state_channel{channels::kStateSigned};
  std::string signed_status_channel{channels::kStatusSigned};
};

struct RealtimeConfig {
  int sched_fifo_priority{0};          ///< 0 = normal scheduling; 1..90 = SCHED_FIFO
  static constexpr int kCpuAuto = -2;  ///< realtime.cpu = "auto" (rt::ResolveLoopCpu at start)
  int cpu{-1};                         ///< pin the loop thread to this CPU, -1 = no pinning, kCpuAuto = choose
  bool lock_memory{true};              ///< mlockall(MCL_CURRENT | MCL_FUTURE)
  bool require{false};                 ///< exit if a requested real-time setting is not granted
};

struct FirmwareConfig {
  std::string path;        ///< file it was read from ("" = built-in defaults)
  std::string model_file;  ///< resolved path of the hand model file
  Eigen::Vector3d palm_rpy_rad{Eigen::Vector3d::Zero()};
  Eigen::Vector3d g_world_m_per_s2{0.0, 0.0, -9.81};
  BusConfig bus;
  LcmConfig lcm;
  RealtimeConfig realtime;
  AuthConfig auth;
  ControllerConfig controller;  ///< includes the loaded model and everything derived from it
};

/// Parses configuration text, loads the model file it names (relative paths are relative to
/// `base_dir`) and derives the controller configuration. Throws std::runtime_error naming the
/// file, the key and the problem.
FirmwareConfig ParseFirmwareConfig(std::string_view toml_text, const std::string& origin, const std::string& base_dir);
/// Same, from a file.
FirmwareConfig ReadFirmwareConfig(const std::string& path);

}  // namespace allegro
