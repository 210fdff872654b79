// allegro-fw's output (the publisher thread): turns the control loop's snapshots into
// lcmt_allegro_state (every cycle) and lcmt_allegro_status (lcm.status_period_ms and on every
// event), signed too in network mode with auth.feedback_key_id; logs state changes and faults;
// feeds systemd's watchdog while the loop's heartbeat moves. Never called from the loop: it
// waits on ShellShared::wake_publisher and reads the latest-wins slots.
#pragma once

#include <cstdint>
#include <lcm/lcm-cpp.hpp>
#include <memory>
#include <string>
#include <vector>

#include "allegro_lcm/lcmt_allegro_state.hpp"
#include "allegro_lcm/lcmt_allegro_status.hpp"
#include "allegro_lcm/lcmt_signed_setpoint.hpp"
#include "firmware_config.h"
#include "setpoint_auth.h"
#include "shell_shared.h"

namespace allegro {

/// The signers of the firmware's state and status (network mode with auth.feedback_key_id): both
/// null when feedback is unsigned. Sets *error when the key is missing, has another role, or a
/// signer cannot be built.
bool MakeFeedbackSigners(const FirmwareConfig& config, const std::vector<auth::Key>& keys,
                         std::unique_ptr<auth::Signer>* state_signer, std::unique_ptr<auth::Signer>* status_signer,
                         std::string* error);

class StatusPublisher {
 public:
  /// `state_signer` / `status_signer`: non-null when the feedback is signed (MakeFeedbackSigners).
  StatusPublisher(const FirmwareConfig& config, ShellShared& shared, lcm::LCM& lcm,
                  std::unique_ptr<auth::Signer> state_signer, std::unique_ptr<auth::Signer> status_signer);

  /// Publishes until ShellShared::stop, then the final status once more.
  void Run();

 private:
  void Publish(const StatusSnapshot& s, allegro_lcm::lcmt_allegro_status& msg);
  // the message again, in the signed envelope on the signer's channel (the plain one stays for
  // the recorder and the local tools); publisher thread only, so allocating here is fine
  template <typename T>
  void PublishSigned(auth::Signer& signer, const T& msg);
  // publisher thread only: sd_notify allocates and makes syscalls, never from the loop
  void FeedWatchdog();
  void LogTransitions(const StatusSnapshot& s, const allegro_lcm::lcmt_allegro_status& msg);

  const FirmwareConfig& config_;
  ShellShared& shared_;
  lcm::LCM& lcm_;
  std::unique_ptr<auth::Signer> state_signer_;
  std::unique_ptr<auth::Signer> status_signer_;
  std::vector<std::uint8_t> payload_;
  allegro_lcm::lcmt_signed_setpoint envelope_;
  std::int64_t sign_failures_{0};
  std::int64_t sequence_{0};
  std::int64_t last_state_sequence_{-1};
  std::int64_t state_publishes_skipped_{0};
  FwState last_state_{FwState::kInit};
  std::int32_t last_faults_{0};
  std::int64_t last_timeouts_{0};
  std::int64_t last_dropped_{0};
  std::int64_t watchdog_ping_ns_{0};  // 0 = systemd watchdog off
  std::int64_t last_ping_ns_{0};
  std::uint64_t last_beat_{0};
};

}  // namespace allegro
