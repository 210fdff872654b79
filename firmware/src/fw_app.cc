#include "fw_app.h"

#include <poll.h>
#include <pthread.h>
#include <semaphore.h>
#include <signal.h>
#include <systemd/sd-daemon.h>
#include <sys/signalfd.h>
#include <time.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <atomic>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <lcm/lcm-cpp.hpp>
#include <memory>
#include <random>
#include <span>
#include <stdexcept>
#include <thread>
#include <utility>
#include <vector>

#include "allegro_lcm/lcmt_allegro_control.hpp"
#include "allegro_lcm/lcmt_signed_setpoint.hpp"
#include "can_codec.h"
#include "can_socket.h"
#include "cycle_assembler.h"
#include "hand_session.h"
#include "latest_slot.h"
#include "lcm_untrusted.h"
#include "lcm_convert.h"
#include "log.h"
#include "realtime.h"
#include "spsc_queue.h"

namespace allegro {

namespace {

std::int64_t MonoNs() {
  timespec ts{};
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<std::int64_t>(ts.tv_sec) * 1'000'000'000 + ts.tv_nsec;
}

std::int64_t WallUs() {
  timespec ts{};
  clock_gettime(CLOCK_REALTIME, &ts);
  return static_cast<std::int64_t>(ts.tv_sec) * 1'000'000 + ts.tv_nsec / 1000;
}

// Why the LCM thread dropped a message before validation, beyond RejectReason: authentication.
// 1..kVerdictCount-1 are auth::Verdict values; the rest are envelope-level reasons. All are the
// numeric reasons of lcmt_signed_setpoint.lcm (lcmt_allegro_status.auth_last_rejection).
namespace auth_reject {
using Env = allegro_lcm::lcmt_signed_setpoint;
inline constexpr std::int8_t kNone = Env::VERDICT_ACCEPTED;
inline constexpr std::int8_t kUnauthenticated = Env::REJECT_UNSIGNED;  // plain message while auth.required
inline constexpr std::int8_t kMalformedEnvelope = Env::REJECT_MALFORMED_ENVELOPE;
inline constexpr std::int8_t kPayloadNotSetpoint = Env::REJECT_PAYLOAD_TYPE;
}  // namespace auth_reject
static_assert(allegro_lcm::lcmt_signed_setpoint::AUTH_VERSION == auth::kVersion);
static_assert(static_cast<int>(auth::Verdict::kBadVersion) == allegro_lcm::lcmt_signed_setpoint::VERDICT_BAD_VERSION);
static_assert(static_cast<int>(auth::Verdict::kUnknownKey) == allegro_lcm::lcmt_signed_setpoint::VERDICT_UNKNOWN_KEY);
static_assert(static_cast<int>(auth::Verdict::kPayloadTooLarge) == allegro_lcm::lcmt_signed_setpoint::VERDICT_PAYLOAD_TOO_LARGE);
static_assert(static_cast<int>(auth::Verdict::kStale) == allegro_lcm::lcmt_signed_setpoint::VERDICT_STALE);
static_assert(static_cast<int>(auth::Verdict::kFromFuture) == allegro_lcm::lcmt_signed_setpoint::VERDICT_FROM_FUTURE);
static_assert(static_cast<int>(auth::Verdict::kReplayed) == allegro_lcm::lcmt_signed_setpoint::VERDICT_REPLAYED);
static_assert(static_cast<int>(auth::Verdict::kBadMac) == allegro_lcm::lcmt_signed_setpoint::VERDICT_BAD_MAC);
static_assert(static_cast<int>(auth::Verdict::kCryptoError) == allegro_lcm::lcmt_signed_setpoint::VERDICT_CRYPTO_ERROR);
static_assert(auth::kVerdictCount == 9);

std::string AuthRejectName(std::int8_t code) {
  switch (code) {
    case auth_reject::kUnauthenticated: return "auth: unauthenticated";
    case auth_reject::kMalformedEnvelope: return "auth: malformed envelope";
    case auth_reject::kPayloadNotSetpoint: return "auth: payload is not an lcmt_allegro_setpoint";
    default: return "auth: " + std::string(auth::VerdictName(static_cast<auth::Verdict>(code)));
  }
}

// State shared between the three threads: only atomics and lock-free hand-overs.
struct Shared {
  std::atomic<bool> stop{false};
  std::atomic<std::int8_t> fw_state{static_cast<std::int8_t>(FwState::kInit)};
  std::atomic<std::int64_t> session{kNoSession};  // the loop's current arm session
  LatestSlot<Setpoint> setpoints;
  SpscQueue<Command, 16> commands;
  LatestSlot<StateSnapshot> state_out;
  LatestSlot<StatusSnapshot> status_out;
  sem_t wake_publisher{};
  // rejections before the loop (decode, validation, not armed), by the LCM thread
  std::atomic<std::int64_t> lcm_rejected{0};
  std::atomic<std::int8_t> lcm_last_reject{0};
  std::atomic<std::int8_t> lcm_last_auth_reject{auth_reject::kNone};  // set with lcm_last_reject
  std::atomic<std::int64_t> lcm_last_reject_ns{0};
  std::atomic<std::int64_t> loop_last_reject_ns{0};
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

// ---------------------------------------------------------------------------- LCM thread
// Largest packet taken on each input channel [bytes]: a 16-joint lcmt_allegro_setpoint encodes to
// ~600 bytes plus its sender name, a command to ~30 plus the name. Bigger packets are refused
// before decoding (lcm_untrusted.h).
inline constexpr std::size_t kMaxSetpointBytes = auth::kMaxPayloadBytes;
inline constexpr std::size_t kMaxControlBytes = 1024;

// An lcmt_signed_setpoint with an empty payload [bytes]: the envelope's fixed part. Its
// payload_size field is the int32 just before the payload, and the hmac follows the payload.
std::size_t EmptyEnvelopeBytes() {
  static const std::size_t n = static_cast<std::size_t>(allegro_lcm::lcmt_signed_setpoint().getEncodedSize());
  return n;
}

// lcmt_signed_setpoint's decoder resizes the payload to payload_size before it checks that the
// bytes are there: the declared size must be within the limit and match the packet's length.
bool EnvelopeLengthConsistent(std::span<const std::uint8_t> bytes) {
  const std::size_t fixed = EmptyEnvelopeBytes();
  if (bytes.size() < fixed || bytes.size() - fixed > auth::kMaxPayloadBytes) return false;
  const std::uint8_t* p = bytes.data() + fixed - auth::kMacBytes - 4;
  const std::uint32_t declared = (std::uint32_t{p[0]} << 24) | (std::uint32_t{p[1]} << 16) | (std::uint32_t{p[2]} << 8) | p[3];
  return declared == bytes.size() - fixed;
}

// At most `lines` log lines per second from one attacker-reachable path; what it suppresses is
// counted and named with the next line that goes out.
class LogBudget {
 public:
  explicit LogBudget(int lines) : lines_(lines) {}
  bool Allow() {
    const std::int64_t now = MonoNs();
    if (now - window_start_ns_ >= 1'000'000'000) {
      window_start_ns_ = now;
      used_ = 0;
    }
    if (used_ >= lines_) {
      ++suppressed_;
      return false;
    }
    ++used_;
    return true;
  }
  /// Lines suppressed since the last call (then reset), for "(n more not logged)".
  std::int64_t TakeSuppressed() { return std::exchange(suppressed_, 0); }

 private:
  int lines_;
  int used_{0};
  std::int64_t window_start_ns_{0};
  std::int64_t suppressed_{0};
};

class LcmInput {
 public:
  /// `setpoint_verifier` / `control_verifier`: non-null exactly when auth.required.
  LcmInput(const FirmwareConfig& config, Shared& shared, std::unique_ptr<auth::Verifier> setpoint_verifier,
           std::unique_ptr<auth::Verifier> control_verifier)
      : config_(config), shared_(shared), setpoint_verifier_(std::move(setpoint_verifier)),
        control_verifier_(std::move(control_verifier)) {}

  using Handler = void (LcmInput::*)(const lcm::ReceiveBuffer*, const std::string&);
  struct Route {
    std::string channel;
    LcmInputChannel which;
    Handler handler;
  };
  /// The channels this input takes with its configuration and their handlers: what RunFirmware
  /// subscribes and what LcmInputProbe delivers to.
  std::vector<Route> Routes() const {
    std::vector<Route> r{{config_.lcm.setpoint_channel, LcmInputChannel::kSetpoint, &LcmInput::OnSetpoint},
                         {config_.lcm.control_channel, LcmInputChannel::kControl, &LcmInput::OnControl}};
    if (setpoint_verifier_) {
      r.push_back({config_.auth.signed_setpoint_channel, LcmInputChannel::kSignedSetpoint, &LcmInput::OnSignedSetpoint});
      r.push_back({config_.auth.signed_control_channel, LcmInputChannel::kSignedControl, &LcmInput::OnSignedControl});
    }
    return r;
  }

  // Every handler is noexcept: LCM's C++ dispatch does not catch, and an exception would end the
  // process. What the guard catches is counted as malformed on the handler's channel.
  void OnSetpoint(const lcm::ReceiveBuffer* rbuf, const std::string& /*channel*/) noexcept {
    Guarded(LcmInputChannel::kSetpoint, [&] {
      allegro_lcm::lcmt_allegro_setpoint msg;
      const DecodeStatus d = DecodeUntrusted<&allegro_lcm::lcmt_allegro_setpoint::sender>(Bytes(rbuf), kMaxSetpointBytes, &msg);
      if (d != DecodeStatus::kOk) {
        Malformed(LcmInputChannel::kSetpoint, d, rbuf->data_size);
        return Reject(RejectReason::kDecodeError, -1);
      }
      // counted, so that a planner that does not sign is visible in status
      if (setpoint_verifier_) return Reject(RejectReason::kDecodeError, msg.sequence, auth_reject::kUnauthenticated);
      HandleSetpoint(msg);
    });
  }

  void OnSignedSetpoint(const lcm::ReceiveBuffer* rbuf, const std::string& /*channel*/) noexcept {
    Guarded(LcmInputChannel::kSignedSetpoint, [&] {
      allegro_lcm::lcmt_signed_setpoint env;
      const DecodeStatus d = DecodeEnvelope(rbuf, &env);
      if (d != DecodeStatus::kOk) {
        Malformed(LcmInputChannel::kSignedSetpoint, d, rbuf->data_size);
        return Reject(RejectReason::kDecodeError, -1, auth_reject::kMalformedEnvelope);
      }
      // the payload's type before the verifier: a signed command replayed onto this channel is
      // refused without advancing this verifier's sequence (which would lock out the planner)
      if (!PayloadIs<allegro_lcm::lcmt_allegro_setpoint>(env)) {
        return Reject(RejectReason::kDecodeError, env.sequence, auth_reject::kPayloadNotSetpoint);
      }
      const auth::Verdict verdict = Verify(*setpoint_verifier_, env);
      if (verdict != auth::Verdict::kAccepted) {
        return Reject(RejectReason::kDecodeError, env.sequence, static_cast<std::int8_t>(verdict));
      }
      allegro_lcm::lcmt_allegro_setpoint msg;
      if (DecodeUntrusted<&allegro_lcm::lcmt_allegro_setpoint::sender>(std::span<const std::uint8_t>(env.payload), kMaxSetpointBytes, &msg) != DecodeStatus::kOk) {
        return Reject(RejectReason::kDecodeError, env.sequence, auth_reject::kPayloadNotSetpoint);
      }
      HandleSetpoint(msg);
    });
  }

  void OnControl(const lcm::ReceiveBuffer* rbuf, const std::string& /*channel*/) noexcept {
    Guarded(LcmInputChannel::kControl, [&] {
      allegro_lcm::lcmt_allegro_control msg;
      const DecodeStatus d = DecodeUntrusted<&allegro_lcm::lcmt_allegro_control::sender>(Bytes(rbuf), kMaxControlBytes, &msg);
      if (d != DecodeStatus::kOk) return Malformed(LcmInputChannel::kControl, d, rbuf->data_size);
      // in network mode every command must be signed, hold and disarm too: an unsigned disarm
      // from anyone on the network (or replayed, it has no replay check) would turn the servos
      // off mid-grasp, and a flood of them would fill the command queue before a genuine ARM.
      // LCM does not say where a packet came from, so "only from this machine" cannot be told.
      if (control_verifier_) {
        RejectCommand(auth_reject::kUnauthenticated);
        if (refused_log_.Allow()) {
          Log(LogLevel::kWarning, "unsigned control command %d from '%.64s' refused (auth.required: sign it on %s; %lld more not logged)",
              msg.command, msg.sender.c_str(), config_.auth.signed_control_channel.c_str(),
              static_cast<long long>(refused_log_.TakeSuppressed()));
        }
        return;
      }
      HandleControl(msg);
    });
  }

  void OnSignedControl(const lcm::ReceiveBuffer* rbuf, const std::string& /*channel*/) noexcept {
    Guarded(LcmInputChannel::kSignedControl, [&] {
      allegro_lcm::lcmt_signed_setpoint env;
      const DecodeStatus d = DecodeEnvelope(rbuf, &env);
      if (d != DecodeStatus::kOk) {
        RejectCommand(auth_reject::kMalformedEnvelope);
        return Malformed(LcmInputChannel::kSignedControl, d, rbuf->data_size);
      }
      if (!PayloadIs<allegro_lcm::lcmt_allegro_control>(env)) {
        RejectCommand(auth_reject::kPayloadNotSetpoint);
        if (refused_log_.Allow()) Log(LogLevel::kWarning, "signed control payload is not an lcmt_allegro_control");
        return;
      }
      const auth::Verdict verdict = Verify(*control_verifier_, env);
      if (verdict != auth::Verdict::kAccepted) {
        RejectCommand(static_cast<std::int8_t>(verdict));
        if (refused_log_.Allow()) {
          Log(LogLevel::kWarning, "signed control command refused: auth: %s (key %d; %lld more not logged)",
              std::string(auth::VerdictName(verdict)).c_str(), env.key_id,
              static_cast<long long>(refused_log_.TakeSuppressed()));
        }
        return;
      }
      allegro_lcm::lcmt_allegro_control msg;
      if (DecodeUntrusted<&allegro_lcm::lcmt_allegro_control::sender>(std::span<const std::uint8_t>(env.payload), kMaxControlBytes, &msg) != DecodeStatus::kOk) {
        RejectCommand(auth_reject::kPayloadNotSetpoint);
        if (refused_log_.Allow()) Log(LogLevel::kWarning, "signed control payload is not an lcmt_allegro_control");
        return;
      }
      HandleControl(msg);
    });
  }

 private:
  static std::span<const std::uint8_t> Bytes(const lcm::ReceiveBuffer* rbuf) {
    return {static_cast<const std::uint8_t*>(rbuf->data), rbuf->data_size};
  }

  template <typename T>
  static bool PayloadIs(const allegro_lcm::lcmt_signed_setpoint& env) {
    return env.payload.size() >= kLcmFingerprintBytes &&
           LoadBigEndian64(env.payload.data()) == static_cast<std::uint64_t>(T::getHash());
  }

  static DecodeStatus DecodeEnvelope(const lcm::ReceiveBuffer* rbuf, allegro_lcm::lcmt_signed_setpoint* env) {
    const std::span<const std::uint8_t> bytes = Bytes(rbuf);
    if (bytes.size() >= kLcmFingerprintBytes &&
        LoadBigEndian64(bytes.data()) == static_cast<std::uint64_t>(allegro_lcm::lcmt_signed_setpoint::getHash()) &&
        !EnvelopeLengthConsistent(bytes)) {
      return DecodeStatus::kBadLength;
    }
    return DecodeUntrusted(bytes, EmptyEnvelopeBytes() + auth::kMaxPayloadBytes, env);
  }

  template <typename F>
  void Guarded(LcmInputChannel which, F&& body) noexcept {
    try {
      body();
    } catch (...) {  // std::bad_alloc while logging or converting: counted, the thread goes on
      ++shared_.lcm_malformed[static_cast<std::size_t>(which)];
    }
  }

  // a packet that is not a message of the channel's type: counted per channel, logged at most
  // once a second (forged traffic must not flood the journal)
  void Malformed(LcmInputChannel which, DecodeStatus why, std::size_t size) {
    const std::int64_t n = ++shared_.lcm_malformed[static_cast<std::size_t>(which)];
    if (!malformed_log_.Allow()) return;
    malformed_log_.TakeSuppressed();
    Log(LogLevel::kWarning, "%s: dropped a packet of %zu bytes that is not a message of the channel's type: %s (%lld so far)",
        ChannelName(which).c_str(), size, std::string(DecodeStatusName(why)).c_str(), static_cast<long long>(n));
  }

  const std::string& ChannelName(LcmInputChannel which) const {
    switch (which) {
      case LcmInputChannel::kSetpoint: return config_.lcm.setpoint_channel;
      case LcmInputChannel::kControl: return config_.lcm.control_channel;
      case LcmInputChannel::kSignedSetpoint: return config_.auth.signed_setpoint_channel;
      case LcmInputChannel::kSignedControl: return config_.auth.signed_control_channel;
    }
    return config_.lcm.setpoint_channel;
  }

  static auth::Verdict Verify(auth::Verifier& verifier, const allegro_lcm::lcmt_signed_setpoint& env) {
    const auth::SignedMessage m{static_cast<std::uint8_t>(env.version), static_cast<std::uint32_t>(env.key_id),
                                env.sequence, env.utime, env.payload,
                                std::span<const std::uint8_t, auth::kMacBytes>(env.hmac, auth::kMacBytes)};
    return verifier.Verify(m, WallUs());
  }

  void HandleSetpoint(const allegro_lcm::lcmt_allegro_setpoint& msg) {
    Setpoint sp;
    const RejectReason r = AdmitSetpoint(config_.controller.setpoint_limits,
                                         IsActive(static_cast<FwState>(shared_.fw_state.load())),
                                         shared_.session.load(), RequestFromLcm(msg), MonoNs(), admission_, sp);
    if (r != RejectReason::kNone) return Reject(r, msg.sequence);
    shared_.setpoints.Write(sp);
    ++shared_.lcm_setpoints_handed_over;
  }

  void HandleControl(const allegro_lcm::lcmt_allegro_control& msg) {
    if (msg.command < 1 || msg.command > 4) {
      if (refused_log_.Allow()) {
        Log(LogLevel::kWarning, "unknown control command %d from '%.64s' ignored", msg.command, msg.sender.c_str());
      }
      return;
    }
    static constexpr const char* kNames[] = {"", "arm", "hold", "disarm", "clear-fault"};
    // accepted commands are the operator's record, within a budget of their own: a flood of
    // unsigned hold / disarm must not flood the journal, nor hide a genuine command behind refusals
    if (command_log_.Allow()) {
      Log(LogLevel::kNotice, "command %s from '%.64s' (%lld more not logged)", kNames[msg.command], msg.sender.c_str(),
          static_cast<long long>(command_log_.TakeSuppressed()));
    }
    if (shared_.commands.Push(static_cast<Command>(msg.command))) {
      ++shared_.lcm_commands_handed_over;
    } else {
      ++shared_.commands_dropped;
    }
  }

  // a command refused in network mode: counted with its numeric reason (reason first, count last)
  void RejectCommand(std::int8_t auth_code) {
    shared_.auth_last_rejection = auth_code;
    ++shared_.auth_rejected_control;
  }

  void Reject(RejectReason reason, std::int64_t sequence, std::int8_t auth_code = auth_reject::kNone) {
    if (auth_code != auth_reject::kNone) {
      shared_.auth_last_rejection = auth_code;
      ++shared_.auth_rejected_setpoint;
    }
    // reason first, count last: a status that shows the new count also shows its reason
    shared_.lcm_last_reject = static_cast<std::int8_t>(reason);
    shared_.lcm_last_auth_reject = auth_code;
    shared_.lcm_last_reject_ns = MonoNs();
    ++shared_.lcm_rejected;
    // throttled: a stale planner streaming at 333 Hz must not flood the journal
    const std::int64_t now = MonoNs();
    if (now - last_log_ns_ > 1'000'000'000) {
      last_log_ns_ = now;
      const std::string why = auth_code != auth_reject::kNone ? AuthRejectName(auth_code) : RejectReasonName(reason);
      Log(LogLevel::kWarning, "setpoint %lld rejected: %s (%lld rejected so far)", static_cast<long long>(sequence),
          why.c_str(), static_cast<long long>(shared_.lcm_rejected.load()));
    }
  }

  const FirmwareConfig& config_;
  Shared& shared_;
  // Verify() is not thread-safe: both are used from the one LCM handler thread only
  std::unique_ptr<auth::Verifier> setpoint_verifier_;
  std::unique_ptr<auth::Verifier> control_verifier_;
  SetpointAdmission admission_;
  std::int64_t last_log_ns_{0};
  LogBudget malformed_log_{1};  // the count is in the line
  LogBudget refused_log_{1};
  LogBudget command_log_{5};
};

// Both verifiers of network mode (setpoints and commands keep separate replay state); nullptr
// pair without auth.required. Sets *error when a verifier cannot be built.
// Keys have roles (auth.command_key_ids): the operators' keys go to the command verifier only,
// every other key to the setpoint verifier only, so that a planner's key cannot arm the hand and
// an operator's cannot stream setpoints.
bool MakeVerifiers(const FirmwareConfig& config, const std::vector<auth::Key>& keys,
                   std::unique_ptr<auth::Verifier>* setpoint_verifier, std::unique_ptr<auth::Verifier>* control_verifier,
                   std::string* error) {
  if (!config.auth.required) return true;
  const std::vector<std::uint32_t>& operators = config.auth.command_key_ids;
  if (operators.empty()) {
    *error = "auth.command_key_ids is not set: name the key ids of the operators (they sign commands; the "
             "other keys sign setpoints only), e.g. command_key_ids = [2]";
    return false;
  }
  if (std::find(operators.begin(), operators.end(), config.auth.feedback_key_id) != operators.end()) {
    *error = "auth.feedback_key_id " + std::to_string(config.auth.feedback_key_id) +
             " is also in auth.command_key_ids: give the firmware a key of its own";
    return false;
  }
  std::vector<auth::Key> setpoint_keys, command_keys;
  for (const auth::Key& k : keys) {
    if (static_cast<std::int64_t>(k.key_id) == config.auth.feedback_key_id) continue;  // signs state/status only
    const bool op = std::find(operators.begin(), operators.end(), k.key_id) != operators.end();
    (op ? command_keys : setpoint_keys).push_back(k);
  }
  for (const std::uint32_t id : operators) {
    if (std::none_of(keys.begin(), keys.end(), [&](const auth::Key& k) { return k.key_id == id; })) {
      *error = "auth.command_key_ids names key " + std::to_string(id) + ", which the key file does not hold";
      return false;
    }
  }
  if (setpoint_keys.empty()) {
    *error = "every key is in auth.command_key_ids: none is left to sign setpoints (give the planner its own key)";
    return false;
  }
  if (!auth::CheckHandId(config.auth.hand_id, error)) {
    *error = "auth.hand_id `" + config.auth.hand_id + "`: " + *error +
             " (name this hand, e.g. its serial number; every signer is given it with --hand-id)";
    return false;
  }
  if (config.auth.signed_setpoint_channel == config.auth.signed_control_channel) {
    *error = "auth.signed_setpoint_channel and auth.signed_control_channel must differ";
    return false;
  }
  // each verifier takes only what was signed for its purpose, its channel, its payload type and
  // this hand (envelope v2): a signed command replayed onto the setpoint channel, or a message
  // signed for another hand that shares the key, fails the MAC
  const auth::Binding setpoint_binding{auth::Purpose::kSetpoint, config.auth.signed_setpoint_channel, config.auth.hand_id,
                                       static_cast<std::uint64_t>(allegro_lcm::lcmt_allegro_setpoint::getHash())};
  const auth::Binding command_binding{auth::Purpose::kCommand, config.auth.signed_control_channel, config.auth.hand_id,
                                      static_cast<std::uint64_t>(allegro_lcm::lcmt_allegro_control::getHash())};
  const auth::Verifier::Options vo{static_cast<std::int64_t>(config.auth.window_ms) * 1000};
  *setpoint_verifier = auth::Verifier::Create(setpoint_keys, setpoint_binding, vo, error);
  if (*setpoint_verifier) *control_verifier = auth::Verifier::Create(command_keys, command_binding, vo, error);
  if (!*setpoint_verifier || !*control_verifier) {
    *error = (*setpoint_verifier ? "auth.signed_control_channel: " : "auth.signed_setpoint_channel: ") + *error;
  }
  return *setpoint_verifier && *control_verifier;
}

// The signers of the firmware's state and status (network mode with auth.feedback_key_id): both
// null when feedback is unsigned. Sets *error when the key is missing, has another role, or a
// signer cannot be built.
bool MakeFeedbackSigners(const FirmwareConfig& config, const std::vector<auth::Key>& keys,
                         std::unique_ptr<auth::Signer>* state_signer, std::unique_ptr<auth::Signer>* status_signer,
                         std::string* error) {
  const AuthConfig& a = config.auth;
  if (!a.required || a.feedback_key_id < 0) return true;
  const auto key = std::find_if(keys.begin(), keys.end(),
                                [&](const auth::Key& k) { return static_cast<std::int64_t>(k.key_id) == a.feedback_key_id; });
  if (key == keys.end()) {
    *error = "auth.feedback_key_id names key " + std::to_string(a.feedback_key_id) + ", which the key file does not hold";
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

// ---------------------------------------------------------------------------- publisher thread
class Publisher {
 public:
  /// `state_signer` / `status_signer`: non-null when the feedback is signed (MakeFeedbackSigners).
  Publisher(const FirmwareConfig& config, Shared& shared, lcm::LCM& lcm, std::unique_ptr<auth::Signer> state_signer,
            std::unique_ptr<auth::Signer> status_signer)
      : config_(config), shared_(shared), lcm_(lcm), state_signer_(std::move(state_signer)),
        status_signer_(std::move(status_signer)) {
    // WATCHDOG_USEC from systemd (WatchdogSec=); 0 when unset: no pings. Ping at a quarter of
    // the period so that one late status tick never costs a restart.
    std::uint64_t watchdog_us = 0;
    if (sd_watchdog_enabled(0, &watchdog_us) > 0) {
      watchdog_ping_ns_ = std::max<std::int64_t>(static_cast<std::int64_t>(watchdog_us) * 1000 / 4, 1'000'000);
    }
  }

  void Run() {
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

 private:
  void Publish(const StatusSnapshot& s, allegro_lcm::lcmt_allegro_status& msg) {
    // the newer of the two last rejections (LCM side, loop side) names the reason
    const bool lcm_newer = shared_.lcm_last_reject_ns.load() >= shared_.loop_last_reject_ns.load();
    const RejectReason last = lcm_newer && shared_.lcm_rejected.load() > 0
                                  ? static_cast<RejectReason>(shared_.lcm_last_reject.load())
                                  : s.last_reject;
    ToLcm(s, WallUs(), sequence_++, shared_.lcm_rejected.load(), last, &msg);
    msg.state_publishes_skipped = state_publishes_skipped_;
    msg.malformed_setpoint = shared_.lcm_malformed[static_cast<std::size_t>(LcmInputChannel::kSetpoint)].load();
    msg.malformed_control = shared_.lcm_malformed[static_cast<std::size_t>(LcmInputChannel::kControl)].load();
    msg.malformed_signed_setpoint = shared_.lcm_malformed[static_cast<std::size_t>(LcmInputChannel::kSignedSetpoint)].load();
    msg.malformed_signed_control = shared_.lcm_malformed[static_cast<std::size_t>(LcmInputChannel::kSignedControl)].load();
    msg.auth_last_rejection = shared_.auth_last_rejection.load();
    msg.auth_rejected_setpoint = shared_.auth_rejected_setpoint.load();
    msg.auth_rejected_control = shared_.auth_rejected_control.load();
    const std::int8_t auth_code = shared_.lcm_last_auth_reject.load();
    if (lcm_newer && shared_.lcm_rejected.load() > 0 && auth_code != auth_reject::kNone) {
      msg.last_reject_reason = AuthRejectName(auth_code);
      msg.last_reject_code = allegro_lcm::lcmt_allegro_status::REJECT_AUTH;
    }
    lcm_.publish(config_.lcm.status_channel, &msg);
    if (status_signer_) PublishSigned(*status_signer_, msg);
    LogTransitions(s, msg);
  }

  // the message again, in the signed envelope on the signer's channel (the plain one stays for
  // the recorder and the local tools); publisher thread only, so allocating here is fine
  template <typename T>
  void PublishSigned(auth::Signer& signer, const T& msg) {
    payload_.resize(static_cast<std::size_t>(msg.getEncodedSize()));
    msg.encode(payload_.data(), 0, static_cast<int>(payload_.size()));
    const std::int64_t utime = WallUs();
    auth::Signer::Signature sig;
    if (!signer.Sign(payload_, utime, &sig)) {
      if (sign_failures_++ == 0) Log(LogLevel::kError, "cannot sign %s (%zu bytes)", signer.binding().channel.c_str(), payload_.size());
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

  // publisher thread only: sd_notify allocates and makes syscalls, never from the loop
  void FeedWatchdog() {
    if (watchdog_ping_ns_ == 0) return;
    const std::uint64_t beat = shared_.loop_heartbeat.load(std::memory_order_relaxed);
    const std::int64_t now = MonoNs();
    if (beat == last_beat_ || now - last_ping_ns_ < watchdog_ping_ns_) return;
    last_beat_ = beat;
    last_ping_ns_ = now;
    sd_notify(0, "WATCHDOG=1");
  }

  void LogTransitions(const StatusSnapshot& s, const allegro_lcm::lcmt_allegro_status& msg) {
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
        Log(LogLevel::kError, "  cycle %lld t=%.3f ms fingers=0x%x state=%s q[0..3]=%.4f %.4f %.4f %.4f tau[0..3]=%.4f %.4f %.4f %.4f",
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
      Log(LogLevel::kWarning, "kernel dropped %lld received frames so far (SO_RXQ_OVFL)", static_cast<long long>(s.rx_dropped));
    }
    last_state_ = s.state;
    last_faults_ = s.fault_flags;
    last_timeouts_ = s.setpoint_timeouts;
    last_dropped_ = s.rx_dropped;
  }

  const FirmwareConfig& config_;
  Shared& shared_;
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

// ---------------------------------------------------------------------------- the loop
// Frames read per loop wake-up. A cycle brings 4 position frames (plus a rare information or
// temperature reply); 32 is 8 cycles' worth, so a healthy stream never hits it, while a flood
// (or a BUSERROR storm) yields to the cycle deadline, the info poll and the status every 32 frames.
inline constexpr int kMaxFramesPerWake = 32;

// High bits of every arm session of this process (ControllerState::session_base): random, so a
// planner left running from an earlier allegro-fw process never names a current session.
std::int64_t RandomSessionBase() {
  std::random_device rd;
  return (static_cast<std::int64_t>(rd() & 0x3fffffffu) + 1) << 32;
}

class Loop {
 public:
  Loop(const AppOptions& options, Shared& shared, CanSocket& socket)
      : options_(options), config_(options.config), shared_(shared), socket_(socket),
        device_id_(static_cast<std::uint8_t>(options.config.bus.device_id)) {
    ResetController(controller_);
    controller_.session_base = RandomSessionBase();
    state_snapshot_.temperature_c.fill(allegro_lcm::lcmt_allegro_state::TEMPERATURE_UNKNOWN);
    state_snapshot_.device_id = static_cast<std::int8_t>(device_id_);
  }

  /// Runs until a signal arrives on `signal_fd`.
  void Run(int signal_fd) {
    const std::int64_t start = MonoNs();
    ResetCycleAssembler(assembler_, start);
    next_status_ns_ = start;
    const std::int64_t info_period_ns = static_cast<std::int64_t>(config_.bus.info_poll_period_ms) * 1'000'000;
    next_info_ns_ = start + info_period_ns;
    const std::int64_t status_period_ns = static_cast<std::int64_t>(config_.lcm.status_period_ms) * 1'000'000;
    pollfd fds[2] = {{socket_.fd(), POLLIN, 0}, {signal_fd, POLLIN, 0}};
    for (;;) {
      // wait until a frame arrives or the earliest absolute deadline (cycle, status, info poll)
      std::int64_t wake = CycleDeadline(assembler_, config_.bus.cycle_deadline_ns);
      wake = std::min(wake, next_status_ns_);
      if (info_period_ns > 0) wake = std::min(wake, next_info_ns_);
      const std::int64_t wait_ns = std::max<std::int64_t>(0, wake - MonoNs());
      const timespec timeout{static_cast<time_t>(wait_ns / 1'000'000'000), static_cast<long>(wait_ns % 1'000'000'000)};
      const int n = ::ppoll(fds, 2, &timeout, nullptr);
      shared_.loop_heartbeat.fetch_add(1, std::memory_order_relaxed);
      if (n > 0 && (fds[1].revents & POLLIN) != 0) return;
      // at most kMaxFramesPerWake frames, then the deadline, info poll and status below: a flood
      // on the bus delays them by one bounded batch, never until the queue runs dry
      if (n > 0 && (fds[0].revents & (POLLIN | POLLERR)) != 0) DrainBus();
      std::int64_t now = MonoNs();
      const ClosedCycle c = CheckDeadline(assembler_, now, config_.bus.cycle_deadline_ns, closed_q_);
      if (c.how != CycleClose::kNone) RunCycle(c, now, now);
      now = MonoNs();
      if (info_period_ns > 0 && now >= next_info_ns_) {
        // the hand's status bits (temperature, comm faults) come with the information reply
        Send({device_id_, can::Request{can::RequestTarget::kInformation, 0}});
        next_info_ns_ = SkipMissed(next_info_ns_, info_period_ns, now);
      }
      if (now >= next_status_ns_) {
        PublishStatus();
        next_status_ns_ = SkipMissed(next_status_ns_, status_period_ns, now);
      }
    }
  }

  /// Marks the firmware as shutting down and publishes it.
  void EnterShutdown() {
    controller_.state = FwState::kShutdown;
    shared_.fw_state = static_cast<std::int8_t>(FwState::kShutdown);
    PublishStatus();
  }

  const ControllerState& controller() const { return controller_; }

 private:
  // next periodic deadline after `now` without a catch-up burst (ros2_control's rule)
  static std::int64_t SkipMissed(std::int64_t next, std::int64_t period, std::int64_t now) {
    next += period;
    if (next <= now) next += ((now - next) / period + 1) * period;
    return next;
  }

  void DrainBus() {
    int k = 0;
    for (; k < kMaxFramesPerWake; ++k) {
      const std::int64_t t_read = MonoNs();
      can::Frame frame;
      std::uint32_t error_class = 0;
      const RxResult r = socket_.Receive(&frame, &error_class);
      if (r == RxResult::kEmpty) break;
      switch (r) {
        case RxResult::kFrame: ++frames_rx_; HandleFrame(frame, t_read); break;
        case RxResult::kErrorFrame:
          ++error_frames_;
          if ((error_class & BusErrorClass()) != 0) ++error_frames_bus_error_;
          if ((error_class & LostArbitrationClass()) != 0) ++error_frames_lost_arbitration_;
          if ((error_class & ProtocolErrorClass()) != 0) ++error_frames_protocol_;
          if ((error_class & BusOffErrorClasses()) != 0) pending_bus_faults_ |= fault::kBusOff;
          break;
        case RxResult::kMalformed: ++frames_rx_; ++frames_malformed_; break;
        case RxResult::kError: ++error_frames_; return;  // e.g. ENETDOWN: the deadline keeps the cycles going
        case RxResult::kEmpty: break;
      }
    }
    // the bound was reached: frames may be left (the next ppoll returns at once for them)
    if (k == kMaxFramesPerWake) ++rx_drain_limited_;
    rx_dropped_ = socket_.rx_dropped();
  }

  void HandleFrame(const can::Frame& frame, std::int64_t t_read) {
    can::Message m;
    if (can::Decode(frame, &m) != can::Status::kOk || m.device_id != device_id_) {
      ++frames_malformed_;  // wrong DLC, remote frame, unknown content: counted, never used
      return;
    }
    if (const auto* p = std::get_if<can::Position>(&m.payload)) {
      const std::array<double, 4> q = can::PositionRad(*p);
      const double q4[4] = {q[0], q[1], q[2], q[3]};
      const ClosedCycle c = AddFingerPositions(assembler_, p->finger, q4, t_read, closed_q_);
      if (c.how != CycleClose::kNone) RunCycle(c, t_read, t_read);
    } else if (const auto* info = std::get_if<can::Information>(&m.payload)) {
      status_bits_ = info->status_bits;
    } else if (const auto* st = std::get_if<can::HandStatus>(&m.payload)) {
      status_bits_ = st->status_bits;
    } else if (const auto* t = std::get_if<can::Temperature>(&m.payload)) {
      for (int j = 0; j < kJointsPerFinger; ++j) {
        state_snapshot_.temperature_c[static_cast<std::size_t>(4 * t->finger + j)] = t->temperature_c[static_cast<std::size_t>(j)];
      }
    }
  }

  bool Send(const can::Message& m) {
    can::Frame f;
    if (can::Encode(m, &f) != can::Status::kOk) {
      ++tx_errors_;
      return false;
    }
    return SendFrame(f);
  }

  bool SendFrame(const can::Frame& f) {
    switch (socket_.Send(f)) {
      case TxResult::kOk: ++frames_tx_; return true;
      case TxResult::kBackpressure: ++tx_backpressure_; return false;  // dropped, never retried in the loop
      case TxResult::kError: ++tx_errors_; return false;
    }
    return false;
  }

  void RunCycle(const ClosedCycle& closed, std::int64_t t_close, std::int64_t t_start) {
    CycleInput in;
    in.now_mono_ns = t_close;
    in.q_rad = closed_q_;
    in.fresh_fingers = closed.fresh;
    in.all_fingers_seen = assembler_.seen == kAllFingersMask;
    Setpoint sp;
    in.setpoint = shared_.setpoints.Read(sp) ? &sp : nullptr;
    Command cmd = Command::kNone;
    if (options_.arm_at_start && !auto_armed_ && in.all_fingers_seen && controller_.state == FwState::kIdle) {
      cmd = Command::kArm;
      auto_armed_ = true;
    } else {
      shared_.commands.Pop(cmd);
    }
    in.command = cmd;
    in.bus_faults = pending_bus_faults_;
    pending_bus_faults_ = 0;
    in.tx_failed = tx_failed_;
    in.hand_status_bits = status_bits_;
    const FwState before = controller_.state;
    const std::int64_t session_before = controller_.session;
    const std::int64_t rejected_before = controller_.setpoints_rejected;

    const CycleOutput out = Step(config_.controller, controller_, in);
    std::array<can::Frame, kNumFingers> torque{};
    bool encoded = true;
    for (int f = 0; f < kNumFingers; ++f) {
      const std::array<std::int32_t, 4> pwm = {out.pwm(4 * f), out.pwm(4 * f + 1), out.pwm(4 * f + 2), out.pwm(4 * f + 3)};
      encoded = can::EncodeTorquePwm(device_id_, f, pwm, &torque[static_cast<std::size_t>(f)]) == can::Status::kOk && encoded;
    }
    const std::int64_t t_computed = MonoNs();

    bool sent = true;
    if (out.servo_on) sent = Send({device_id_, can::ServoOn{}}) && sent;
    if (out.send_torque && encoded) {
      for (const can::Frame& f : torque) sent = SendFrame(f) && sent;
    }
    if (out.servo_off) sent = Send({device_id_, can::ServoOff{}}) && sent;
    tx_failed_ = !sent || !encoded;

    compute_window_.Add(static_cast<float>(t_computed - t_start) * 1e-3f);
    if (last_close_ns_ != 0) period_window_.Add(static_cast<float>(t_close - last_close_ns_) * 1e-3f);
    last_close_ns_ = t_close;
    if (out.command_refused) ++commands_refused_;
    if (controller_.setpoints_rejected != rejected_before) shared_.loop_last_reject_ns = t_close;
    shared_.fw_state = static_cast<std::int8_t>(controller_.state);
    shared_.session = controller_.session;

    Capture(controller_, &state_snapshot_);
    state_snapshot_.cycle_mono_ns = t_close;
    state_snapshot_.status_bits = status_bits_;
    shared_.state_out.Write(state_snapshot_);
    sem_post(&shared_.wake_publisher);
    // events go out at once, not at the next 10 Hz tick
    if (controller_.state != before || controller_.session != session_before || out.fault_latched ||
        out.entered_hold) {
      PublishStatus();
    }
  }

  void PublishStatus() {
    Capture(controller_, &status_snapshot_);
    status_snapshot_.status_bits = status_bits_;
    status_snapshot_.frames_rx = frames_rx_;
    status_snapshot_.frames_tx = frames_tx_;
    status_snapshot_.frames_malformed = frames_malformed_;
    status_snapshot_.rx_dropped = rx_dropped_;
    status_snapshot_.tx_backpressure = tx_backpressure_;
    status_snapshot_.tx_errors = tx_errors_;
    status_snapshot_.error_frames = error_frames_;
    status_snapshot_.error_frames_bus_error = error_frames_bus_error_;
    status_snapshot_.error_frames_lost_arbitration = error_frames_lost_arbitration_;
    status_snapshot_.error_frames_protocol = error_frames_protocol_;
    status_snapshot_.rx_drain_limited = rx_drain_limited_;
    status_snapshot_.commands_refused = commands_refused_;
    status_snapshot_.compute = compute_window_.TakeSummary();
    status_snapshot_.period = period_window_.TakeSummary();
    shared_.status_out.Write(status_snapshot_);
    sem_post(&shared_.wake_publisher);
  }

  const AppOptions& options_;
  const FirmwareConfig& config_;
  Shared& shared_;
  CanSocket& socket_;
  const std::uint8_t device_id_;
  ControllerState controller_;
  CycleAssemblerState assembler_;
  JointVector closed_q_{JointVector::Zero()};
  StateSnapshot state_snapshot_;
  StatusSnapshot status_snapshot_;
  TimingWindow compute_window_;
  TimingWindow period_window_;
  std::int64_t last_close_ns_{0};
  std::int64_t next_status_ns_{0};
  std::int64_t next_info_ns_{0};
  std::int32_t status_bits_{-1};
  std::int32_t pending_bus_faults_{0};
  bool tx_failed_{false};
  bool auto_armed_{false};
  std::int64_t frames_rx_{0}, frames_tx_{0}, frames_malformed_{0}, rx_dropped_{0};
  std::int64_t tx_backpressure_{0}, tx_errors_{0}, error_frames_{0}, commands_refused_{0};
  std::int64_t error_frames_bus_error_{0}, error_frames_lost_arbitration_{0}, error_frames_protocol_{0};
  std::int64_t rx_drain_limited_{0};
};

}  // namespace

std::vector<auth::Key> PrepareAuth(const FirmwareConfig& config, const RouteProbe& probe) {
  const AuthConfig& a = config.auth;
  if (auth::LcmUrlReachesNetwork(config.lcm.url) && !a.required) {
    throw std::runtime_error("lcm.url " + config.lcm.url +
                             " reaches other machines (ttl > 0): set auth.required = true and auth.key_file, so "
                             "that only authenticated setpoints move the hand");
  }
  // ttl=0 keeps what LCM sends on this machine, not what it receives: the group is joined on the
  // interface its route picks, and with a route via the LAN any host there can publish to it
  if (const std::optional<std::string> group = UdpmGroup(config.lcm.url); group && !a.required) {
    const RouteInfo route = probe(*group);
    if (!route.via_loopback) {
      throw std::runtime_error("lcm.url " + config.lcm.url + ": multicast group " + *group +
                               (route.found ? " routes via " + route.source + ", not lo"
                                            : " has no route (" + route.source + ")") +
                               ", so other hosts could command the hand without auth: route it via lo (`ip route "
                               "replace " + *group + "/32 dev lo`, which allegro-can-setup does) or set "
                               "auth.required = true");
    }
  }
  if (!a.required) return {};
  std::vector<auth::Key> keys;
  std::string text, error;
  if (!auth::ReadKeyFile(a.key_file, &text, &error)) throw std::runtime_error("auth.key_file " + error);
  if (!auth::ParseKeyFile(text, &keys, &error)) throw std::runtime_error("auth.key_file " + a.key_file + ": " + error);
  std::unique_ptr<auth::Verifier> setpoints, commands;
  if (!MakeVerifiers(config, keys, &setpoints, &commands, &error)) {
    throw std::runtime_error("auth.key_file " + a.key_file + ": " + error);
  }
  std::unique_ptr<auth::Signer> state_signer, status_signer;
  if (!MakeFeedbackSigners(config, keys, &state_signer, &status_signer, &error)) {
    throw std::runtime_error("auth.key_file " + a.key_file + ": " + error);
  }
  return keys;
}

struct LcmInputProbe::Impl {
  Impl(const FirmwareConfig& c, std::unique_ptr<auth::Verifier> sv, std::unique_ptr<auth::Verifier> cv)
      : config(c), input(config, shared, std::move(sv), std::move(cv)), routes(input.Routes()) {}
  FirmwareConfig config;
  Shared shared;
  LcmInput input;
  std::vector<LcmInput::Route> routes;
};

LcmInputProbe::LcmInputProbe(const FirmwareConfig& config, const std::vector<auth::Key>& keys, bool armed) {
  std::unique_ptr<auth::Verifier> sv, cv;
  std::string error;
  if (!MakeVerifiers(config, keys, &sv, &cv, &error)) throw std::runtime_error(error);
  impl_ = std::make_unique<Impl>(config, std::move(sv), std::move(cv));
  impl_->shared.fw_state = static_cast<std::int8_t>(armed ? FwState::kArmed : FwState::kIdle);
  impl_->shared.session = armed ? kSession : kNoSession;
}

LcmInputProbe::~LcmInputProbe() = default;

bool LcmInputProbe::Deliver(const std::string& channel, std::span<const std::uint8_t> bytes) {
  for (const LcmInput::Route& r : impl_->routes) {
    if (r.channel != channel) continue;
    lcm::ReceiveBuffer rbuf{const_cast<std::uint8_t*>(bytes.data()), static_cast<std::uint32_t>(bytes.size()), WallUs()};
    (impl_->input.*r.handler)(&rbuf, channel);
    return true;
  }
  return false;
}

std::vector<std::string> LcmInputProbe::Channels() const {
  std::vector<std::string> out;
  for (const LcmInput::Route& r : impl_->routes) out.push_back(r.channel);
  return out;
}

LcmInputProbe::Counts LcmInputProbe::counts() const {
  Counts c;
  for (std::size_t i = 0; i < kLcmInputChannels; ++i) c.malformed[i] = impl_->shared.lcm_malformed[i].load();
  c.rejected = impl_->shared.lcm_rejected.load();
  c.setpoints_handed_over = impl_->shared.lcm_setpoints_handed_over.load();
  c.commands_handed_over = impl_->shared.lcm_commands_handed_over.load();
  c.commands_dropped = impl_->shared.commands_dropped.load();
  c.auth_rejected_setpoint = impl_->shared.auth_rejected_setpoint.load();
  c.auth_rejected_control = impl_->shared.auth_rejected_control.load();
  c.auth_last_rejection = impl_->shared.auth_last_rejection.load();
  return c;
}

int LcmInputProbe::TakeCommands() {
  int n = 0;
  Command cmd = Command::kNone;
  while (impl_->shared.commands.Pop(cmd)) ++n;
  return n;
}

int RunFirmware(const AppOptions& options) {
  const FirmwareConfig& config = options.config;

  // SIGINT/SIGTERM are taken from a signalfd by the loop; blocked before any thread starts so
  // that no thread is interrupted mid-write
  sigset_t signals;
  sigemptyset(&signals);
  sigaddset(&signals, SIGINT);
  sigaddset(&signals, SIGTERM);
  pthread_sigmask(SIG_BLOCK, &signals, nullptr);
  const int signal_fd = signalfd(-1, &signals, SFD_CLOEXEC | SFD_NONBLOCK);
  if (signal_fd < 0) {
    Log(LogLevel::kError, "signalfd: %s", std::strerror(errno));
    return exit_code::kInternal;
  }

  auto shared = std::make_unique<Shared>();
  sem_init(&shared->wake_publisher, 0, 0);

  lcm::LCM lcm(config.lcm.url);
  if (!lcm.good()) {
    Log(LogLevel::kError, "cannot open LCM at '%s' (udpm needs a multicast route: ip route add 224.0.0.0/4 dev lo)",
        config.lcm.url.c_str());
    return exit_code::kLcm;
  }
  std::unique_ptr<auth::Verifier> setpoint_verifier, control_verifier;
  std::string error;
  if (!MakeVerifiers(config, options.auth_keys, &setpoint_verifier, &control_verifier, &error)) {
    Log(LogLevel::kError, "%s: %s", config.auth.key_file.c_str(), error.c_str());
    return exit_code::kUsage;
  }
  LcmInput input(config, *shared, std::move(setpoint_verifier), std::move(control_verifier));
  for (const LcmInput::Route& r : input.Routes()) lcm.subscribe(r.channel, r.handler, &input);
  if (config.auth.required) {
    Log(LogLevel::kNotice, "auth: only signed setpoints (%s) and signed commands (%s) for hand '%s' are accepted; %zu key(s), window %d ms",
        config.auth.signed_setpoint_channel.c_str(), config.auth.signed_control_channel.c_str(), config.auth.hand_id.c_str(),
        options.auth_keys.size(), config.auth.window_ms);
  }
  std::unique_ptr<auth::Signer> state_signer, status_signer;
  if (!MakeFeedbackSigners(config, options.auth_keys, &state_signer, &status_signer, &error)) {
    Log(LogLevel::kError, "%s: %s", config.auth.key_file.c_str(), error.c_str());
    return exit_code::kUsage;
  }
  if (state_signer) {
    Log(LogLevel::kNotice, "auth: state and status signed with key %lld (%s, %s)", static_cast<long long>(config.auth.feedback_key_id),
        config.auth.signed_state_channel.c_str(), config.auth.signed_status_channel.c_str());
  }
  Publisher publisher(config, *shared, lcm, std::move(state_signer), std::move(status_signer));
  std::thread lcm_thread([&] {
    while (!shared->stop.load()) lcm.handleTimeout(100);
  });
  std::thread publisher_thread([&] { publisher.Run(); });
  auto stop_threads = [&] {
    shared->stop = true;
    sem_post(&shared->wake_publisher);
    lcm_thread.join();
    publisher_thread.join();
  };

  std::unique_ptr<CanSocket> socket;
  try {
    socket = std::make_unique<CanSocket>(options.can_interface, static_cast<std::uint8_t>(config.bus.device_id));
  } catch (const std::exception& e) {
    Log(LogLevel::kError, "%s", e.what());
    stop_threads();
    return exit_code::kCan;
  }
  Log(LogLevel::kInfo, "CAN %s open for device %d; config %s; model %s (%.4f kg on the joints); LCM %s",
      options.can_interface.c_str(), config.bus.device_id, config.path.empty() ? "(built-in)" : config.path.c_str(),
      config.model_file.c_str(), config.controller.model.TotalMass(), config.lcm.url.c_str());

  // the loop, memory locking and the real-time set-up come first: the hand is told to stream
  // (Set Periodic Read, the last start-up frame) only when the loop can take the stream at once.
  // mlockall can take seconds on a large or slow machine; before, frames piled up meanwhile and
  // ran as a burst of stale cycles (or were dropped by the socket).
  auto loop = std::make_unique<Loop>(options, *shared, *socket);
  const RealtimeReport rt = ApplyRealtime(config.realtime, {lcm_thread.native_handle(), publisher_thread.native_handle()});
  for (const std::string& g : rt.granted) Log(LogLevel::kInfo, "real-time: granted %s", g.c_str());
  for (const std::string& r : rt.refused) Log(LogLevel::kWarning, "real-time: NOT granted %s", r.c_str());
  Log(rt.kernel_preempt_rt ? LogLevel::kInfo : LogLevel::kWarning, "real-time: kernel %s PREEMPT_RT",
      rt.kernel_preempt_rt ? "is" : "is not");
  if (config.realtime.require && !rt.refused.empty()) {
    stop_threads();
    return exit_code::kRealtime;
  }

  try {
    StartHandSession(*socket, config.bus);
  } catch (const HandMismatch& e) {
    Log(LogLevel::kError, "%s", e.what());
    StopHandSession(*socket, config.bus);
    stop_threads();
    return exit_code::kHandMismatch;
  } catch (const std::exception& e) {
    Log(LogLevel::kError, "start-up: %s", e.what());
    stop_threads();
    return exit_code::kCan;
  }
  shared->fw_state = static_cast<std::int8_t>(FwState::kIdle);
  Log(LogLevel::kNotice, "running: idle (servo off) until armed%s", options.arm_at_start ? " (--arm: arming on the first positions)" : "");
  // Type=notify: the unit counts as started only now, with the hand session up (no-op without
  // NOTIFY_SOCKET)
  sd_notify(0, "READY=1\nSTATUS=idle");

  loop->Run(signal_fd);

  signalfd_siginfo si{};
  const ssize_t got = ::read(signal_fd, &si, sizeof(si));
  Log(LogLevel::kNotice, "%s: shutting down", got == sizeof(si) ? strsignal(static_cast<int>(si.ssi_signo)) : "signal");
  sd_notify(0, "STOPPING=1\nSTATUS=shutting down");
  loop->EnterShutdown();
  const bool clean = StopHandSession(*socket, config.bus);
  const ControllerState& c = loop->controller();
  Log(LogLevel::kInfo, "stopped after %lld cycles (%lld missed), %lld setpoints accepted, %lld watchdog holds",
      static_cast<long long>(c.cycles), static_cast<long long>(c.missed_cycles),
      static_cast<long long>(c.setpoints_accepted), static_cast<long long>(c.setpoint_timeouts));
  stop_threads();
  sem_destroy(&shared->wake_publisher);
  ::close(signal_fd);
  return clean ? exit_code::kOk : exit_code::kCan;
}

}  // namespace allegro
