// allegro-fw's LCM input (the LCM thread's handlers): every packet on the setpoint and command
// channels (plain, and signed in network mode) is bounded, decoded as untrusted, authenticated,
// validated and admitted, then handed to the control loop lock-free: setpoints latest-wins
// (ShellShared::setpoints), commands through a bounded queue so that none is lost. Refusals and
// malformed packets are counted in ShellShared and logged within a budget.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <lcm/lcm-cpp.hpp>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include "allegro_lcm/lcmt_allegro_control.hpp"
#include "allegro_lcm/lcmt_allegro_setpoint.hpp"
#include "allegro_lcm/lcmt_signed_setpoint.hpp"
#include "firmware_config.h"
#include "lcm_untrusted.h"
#include "log_budget.h"
#include "setpoint_auth.h"
#include "setpoint_validation.h"
#include "shell_shared.h"

namespace allegro {

/// Both verifiers of network mode (setpoints and commands keep separate replay state); a nullptr
/// pair without auth.required. Sets *error when a verifier cannot be built. Keys have roles
/// (auth.command_key_ids): the operators' keys go to the command verifier only, every other key
/// to the setpoint verifier only, so that a planner's key cannot arm the hand and an operator's
/// cannot stream setpoints.
bool MakeVerifiers(const FirmwareConfig& config, const std::vector<auth::Key>& keys,
                   std::unique_ptr<auth::Verifier>* setpoint_verifier,
                   std::unique_ptr<auth::Verifier>* control_verifier, std::string* error);

class LcmInput {
 public:
  /// `setpoint_verifier` / `control_verifier`: non-null exactly when auth.required.
  LcmInput(const FirmwareConfig& config, ShellShared& shared, std::unique_ptr<auth::Verifier> setpoint_verifier,
           std::unique_ptr<auth::Verifier> control_verifier);

  using Handler = void (LcmInput::*)(const lcm::ReceiveBuffer*, const std::string&);
  struct Route {
    std::string channel;
    LcmInputChannel which;
    Handler handler;
  };
  /// The channels this input takes with its configuration and their handlers: what RunFirmware
  /// subscribes and what LcmInputProbe delivers to.
  std::vector<Route> Routes() const;

  // Every handler is noexcept: LCM's C++ dispatch does not catch, and an exception would end the
  // process. What the guard catches is counted as malformed on the handler's channel.
  void OnSetpoint(const lcm::ReceiveBuffer* rbuf, const std::string& channel) noexcept;
  void OnSignedSetpoint(const lcm::ReceiveBuffer* rbuf, const std::string& channel) noexcept;
  void OnControl(const lcm::ReceiveBuffer* rbuf, const std::string& channel) noexcept;
  void OnSignedControl(const lcm::ReceiveBuffer* rbuf, const std::string& channel) noexcept;

 private:
  template <typename F>
  void Guarded(LcmInputChannel which, F&& body) noexcept;
  void Malformed(LcmInputChannel which, DecodeStatus why, std::size_t size);
  const std::string& ChannelName(LcmInputChannel which) const;
  void HandleSetpoint(const allegro_lcm::lcmt_allegro_setpoint& msg);
  void HandleControl(const allegro_lcm::lcmt_allegro_control& msg);
  void RejectCommand(std::int8_t auth_code);
  void Reject(RejectReason reason, std::int64_t sequence, std::int8_t auth_code = auth_reject::kNone);

  const FirmwareConfig& config_;
  ShellShared& shared_;
  // Verify() is not thread-safe: both are used from the one LCM handler thread only
  std::unique_ptr<auth::Verifier> setpoint_verifier_;
  std::unique_ptr<auth::Verifier> control_verifier_;
  SetpointAdmission admission_;
  std::int64_t last_log_ns_{0};
  LogBudget malformed_log_{1};  // the count is in the line
  LogBudget refused_log_{1};
  LogBudget command_log_{5};
};

/// allegro-fw's LCM input side - the very handlers RunFirmware subscribes, with their decoding,
/// authentication, validation and hand-over - without sockets or threads, so that a test can
/// deliver any bytes on any channel exactly as the LCM thread would (firmware/test/lcm_input_fuzz_test.cc).
class LcmInputProbe {
 public:
  struct Counts {
    std::array<std::int64_t, kLcmInputChannels> malformed{};  ///< packets not of the channel's type
    std::int64_t rejected = 0;                                ///< setpoints rejected (decode, auth, validation)
    std::int64_t setpoints_handed_over = 0;                   ///< setpoints written for the loop
    std::int64_t commands_handed_over = 0;                    ///< commands queued for the loop
    std::int64_t commands_dropped = 0;                        ///< commands that found the queue full
    std::int64_t auth_rejected_setpoint = 0;                  ///< network mode: signed setpoints refused
    std::int64_t auth_rejected_control = 0;                   ///< network mode: commands refused (unsigned or signed)
    std::int8_t auth_last_rejection = 0;  ///< newest reason (lcmt_signed_setpoint VERDICT_* / REJECT_*)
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

}  // namespace allegro
