#include "status_publisher.h"

#include <systemd/sd-daemon.h>
#include <time.h>

#include <algorithm>
#include <cstdio>
#include <utility>

#include "log.h"
#include "shell_clock.h"

namespace allegro {

bool MakeFeedbackSigners(const FirmwareConfig& config, const std::vector<auth::Key>& keys,
                         std::unique_ptr<auth::Signer>* state_signer, std::unique_ptr<auth::Signer>* status_signer,
                         std::string* error) {
  const AuthConfig& a = config.auth;
  if (!a.required || a.feedback_key_id < 0) return true;
  const auto key = std::find_if(keys.begin(), keys.end(), [&](const auth::Key& k) {
    return static_cast<std::int64_t>(k.key_id) == a.feedback_key_id;
  });
  if (key == keys.end()) {
    *error =
        "auth.feedback_key_id names key " + std::to_string(a.feedback_key_id) + ", which the key file does not hold";
    return false;
  }
  const auth::Binding state{auth::Purpose::kState, a.signed_state_channel, a.hand_id,
                            static_cast<std::uint64_t>(allegro_lcm::lcmt_allegro_state::getHash())};
  const auth::Binding status{auth::Purpose::kStatus, a.signed_status_channel, a.hand_id,
                             static_cast<std::uint64_t>(allegro_lcm::lcmt_allegro_status::getHash())};
  *state_signer = auth::Signer::Create(*key, state, error);
  if (*state_signer) *status_signer = auth::Signer::Create(*key, status, error);
  return *state_signer && *status_signer;
}

StatusPublisher::StatusPublisher(const FirmwareConfig& config, ShellShared& shared, lcm::LCM& lcm,
                                 std::unique_ptr<auth::Signer> state_signer,
                                 std::unique_ptr<auth::Signer> status_signer)
    : config_(config),
      shared_(shared),
      lcm_(lcm),
      state_signer_(std::move(state_signer)),
      status_signer_(std::move(status_signer)) {
  // WATCHDOG_USEC from systemd (WatchdogSec=); 0 when unset: no pings. Ping at a quarter of
  // the period so that one late status tick never costs a restart.
  std::uint64_t watchdog_us = 0;
  if (sd_watchdog_enabled(0, &watchdog_us) > 0) {
    watchdog_ping_ns_ = std::max<std::int64_t>(static_cast<std::int64_t>(watchdog_us) * 1000 / 4, 1'000'000);
  }
}

void StatusPublisher::Run() {
  auto state = std::make_unique<StateSnapshot>();
  auto status = std::make_unique<StatusSnapshot>();
  allegro_lcm::lcmt_allegro_state state_msg;
  allegro_lcm::lcmt_allegro_status status_msg;
  while (!shared_.stop.load()) {
    timespec until{};
    clock_gettime(CLOCK_REALTIME, &until);
    until.tv_nsec += 100'000'000;
    if (until.tv_nsec >= 1'000'000'000) {
      until.tv_nsec -= 1'000'000'000;
      ++until.tv_sec;
    }
    sem_timedwait(&shared_.wake_publisher, &until);
    if (shared_.state_out.Read(*state)) {
      state_publishes_skipped_ += SkippedSequences(last_state_sequence_, state->sequence);
      last_state_sequence_ = state->sequence;
      ToLcm(*state, WallUs(), &state_msg);
      lcm_.publish(config_.lcm.state_channel, &state_msg);
      if (state_signer_) PublishSigned(*state_signer_, state_msg);
    }
    if (shared_.status_out.Read(*status)) Publish(*status, status_msg);
    FeedWatchdog();
  }
  // the final status (shutdown) goes out even if the loop wrote it just before stopping
  if (shared_.status_out.Read(*status)) Publish(*status, status_msg);
}

void StatusPublisher::Publish(const StatusSnapshot& s, allegro_lcm::lcmt_allegro_status& msg) {
  const SetpointRejects::View rejects = shared_.setpoint_rejects.Read();
  ToLcm(s, WallUs(), sequence_++, rejects.count, rejects.reason, &msg);
  msg.state_publishes_skipped = state_publishes_skipped_;
  msg.malformed_setpoint = shared_.lcm_malformed[static_cast<std::size_t>(LcmInputChannel::kSetpoint)].load();
  msg.malformed_control = shared_.lcm_malformed[static_cast<std::size_t>(LcmInputChannel::kControl)].load();
  msg.malformed_signed_setpoint =
      shared_.lcm_malformed[static_cast<std::size_t>(LcmInputChannel::kSignedSetpoint)].load();
  msg.malformed_signed_control =
      shared_.lcm_malformed[static_cast<std::size_t>(LcmInputChannel::kSignedControl)].load();
  msg.auth_last_rejection = shared_.auth_last_rejection.load();
  msg.auth_rejected_setpoint = shared_.auth_rejected_setpoint.load();
  msg.auth_rejected_control = shared_.auth_rejected_control.load();
  if (rejects.auth_code != auth_reject::kNone) {
    msg.last_reject_reason = auth_reject::Name(rejects.auth_code);
    msg.last_reject_code = allegro_lcm::lcmt_allegro_status::REJECT_AUTH;
  }
  lcm_.publish(config_.lcm.status_channel, &msg);
  if (status_signer_) PublishSigned(*status_signer_, msg);
  LogTransitions(s, msg);
}

template <typename T>
void StatusPublisher::PublishSigned(auth::Signer& signer, const T& msg) {
  payload_.resize(static_cast<std::size_t>(msg.getEncodedSize()));
  msg.encode(payload_.data(), 0, static_cast<int>(payload_.size()));
  const std::int64_t utime = WallUs();
  auth::Signer::Signature sig;
  if (!signer.Sign(payload_, utime, &sig)) {
    if (sign_failures_++ == 0)
      Log(LogLevel::kError, "cannot sign %s (%zu bytes)", signer.binding().channel.c_str(), payload_.size());
    return;
  }
  envelope_.version = static_cast<std::int8_t>(auth::kVersion);
  envelope_.key_id = static_cast<std::int32_t>(signer.key_id());
  envelope_.sequence = sig.sequence;
  envelope_.utime = utime;
  envelope_.payload_size = static_cast<std::int32_t>(payload_.size());
  envelope_.payload = payload_;
  std::copy(sig.mac.begin(), sig.mac.end(), envelope_.hmac);
  lcm_.publish(signer.binding().channel, &envelope_);
}

void StatusPublisher::FeedWatchdog() {
  if (watchdog_ping_ns_ == 0) return;
  const std::uint64_t beat = shared_.loop_heartbeat.load(std::memory_order_relaxed);
  const std::int64_t now = MonoNs();
  if (beat == last_beat_ || now - last_ping_ns_ < watchdog_ping_ns_) return;
  last_beat_ = beat;
  last_ping_ns_ = now;
  sd_notify(0, "WATCHDOG=1");
}

void StatusPublisher::LogTransitions(const StatusSnapshot& s, const allegro_lcm::lcmt_allegro_status& msg) {
  if (s.state != last_state_) {
    // `systemctl status allegro-fw` shows it; a no-op without NOTIFY_SOCKET
    if (s.fault_flags != 0) {
      sd_notifyf(0, "STATUS=%s: %s", FwStateName(s.state), msg.fault_reason.c_str());
    } else {
      sd_notifyf(0, "STATUS=%s", FwStateName(s.state));
    }
    Log(s.state == FwState::kFault ? LogLevel::kError : LogLevel::kNotice, "state %s -> %s", FwStateName(last_state_),
        FwStateName(s.state));
  }
  if (s.fault_flags != 0 && last_faults_ == 0) {
    Log(LogLevel::kError, "FAULT latched: %s", msg.fault_reason.c_str());
    for (int k = 0; k < s.history_length; ++k) {
      const CycleRecord& r = s.history[static_cast<std::size_t>(k)];
      Log(LogLevel::kError,
          "  cycle %lld t=%.3f ms fingers=0x%x state=%s q[0..3]=%.4f %.4f %.4f %.4f tau[0..3]=%.4f %.4f %.4f %.4f",
          static_cast<long long>(r.cycle), static_cast<double>(r.mono_ns) * 1e-6, r.fresh_fingers, FwStateName(r.state),
          r.q_rad(0), r.q_rad(1), r.q_rad(2), r.q_rad(3), r.tau_cmd_nm(0), r.tau_cmd_nm(1), r.tau_cmd_nm(2),
          r.tau_cmd_nm(3));
    }
  }
  if (s.setpoint_timeouts > last_timeouts_) {
    Log(LogLevel::kWarning, "setpoint watchdog: no fresh setpoint within %lld ms, holding the measured position",
        static_cast<long long>(config_.controller.setpoint_timeout_ns / 1'000'000));
  }
  if (s.rx_dropped > last_dropped_) {
    Log(LogLevel::kWarning, "kernel dropped %lld received frames so far (SO_RXQ_OVFL)",
        static_cast<long long>(s.rx_dropped));
  }
  last_state_ = s.state;
  last_faults_ = s.fault_flags;
  last_timeouts_ = s.setpoint_timeouts;
  last_dropped_ = s.rx_dropped;
}

}  // namespace allegro
