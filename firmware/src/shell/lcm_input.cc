#include "lcm_input.h"

#include <algorithm>
#include <cstdio>
#include <stdexcept>
#include <utility>

#include "lcm_command.h"
#include "lcm_convert.h"
#include "log.h"
#include "shell_clock.h"

namespace allegro {

namespace {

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
  const std::uint32_t declared =
      (std::uint32_t{p[0]} << 24) | (std::uint32_t{p[1]} << 16) | (std::uint32_t{p[2]} << 8) | p[3];
  return declared == bytes.size() - fixed;
}

std::span<const std::uint8_t> Bytes(const lcm::ReceiveBuffer* rbuf) {
  return {static_cast<const std::uint8_t*>(rbuf->data), rbuf->data_size};
}

template <typename T>
bool PayloadIs(const allegro_lcm::lcmt_signed_setpoint& env) {
  return env.payload.size() >= kLcmFingerprintBytes &&
         LoadBigEndian64(env.payload.data()) == static_cast<std::uint64_t>(T::getHash());
}

DecodeStatus DecodeEnvelope(const lcm::ReceiveBuffer* rbuf, allegro_lcm::lcmt_signed_setpoint* env) {
  const std::span<const std::uint8_t> bytes = Bytes(rbuf);
  if (bytes.size() >= kLcmFingerprintBytes &&
      LoadBigEndian64(bytes.data()) == static_cast<std::uint64_t>(allegro_lcm::lcmt_signed_setpoint::getHash()) &&
      !EnvelopeLengthConsistent(bytes)) {
    return DecodeStatus::kBadLength;
  }
  return DecodeUntrusted(bytes, EmptyEnvelopeBytes() + auth::kMaxPayloadBytes, env);
}

auth::Verdict Verify(auth::Verifier& verifier, const allegro_lcm::lcmt_signed_setpoint& env) {
  const auth::SignedMessage m{static_cast<std::uint8_t>(env.version),
                              static_cast<std::uint32_t>(env.key_id),
                              env.sequence,
                              env.utime,
                              env.payload,
                              std::span<const std::uint8_t, auth::kMacBytes>(env.hmac, auth::kMacBytes)};
  return verifier.Verify(m, WallUs());
}

}  // namespace

LcmInput::LcmInput(const FirmwareConfig& config, ShellShared& shared, std::unique_ptr<auth::Verifier> setpoint_verifier,
                   std::unique_ptr<auth::Verifier> control_verifier)
    : config_(config),
      shared_(shared),
      setpoint_verifier_(std::move(setpoint_verifier)),
      control_verifier_(std::move(control_verifier)) {}

std::vector<LcmInput::Route> LcmInput::Routes() const {
  std::vector<Route> r{{config_.lcm.setpoint_channel, LcmInputChannel::kSetpoint, &LcmInput::OnSetpoint},
                       {config_.lcm.control_channel, LcmInputChannel::kControl, &LcmInput::OnControl}};
  if (setpoint_verifier_) {
    r.push_back({config_.auth.signed_setpoint_channel, LcmInputChannel::kSignedSetpoint, &LcmInput::OnSignedSetpoint});
    r.push_back({config_.auth.signed_control_channel, LcmInputChannel::kSignedControl, &LcmInput::OnSignedControl});
  }
  return r;
}

template <typename F>
void LcmInput::Guarded(LcmInputChannel which, F&& body) noexcept {
  try {
    body();
  } catch (...) {  // std::bad_alloc while logging or converting: counted, the thread goes on
    ++shared_.lcm_malformed[static_cast<std::size_t>(which)];
  }
}

void LcmInput::OnSetpoint(const lcm::ReceiveBuffer* rbuf, const std::string& /*channel*/) noexcept {
  Guarded(LcmInputChannel::kSetpoint, [&] {
    allegro_lcm::lcmt_allegro_setpoint msg;
    const DecodeStatus d =
        DecodeUntrusted<&allegro_lcm::lcmt_allegro_setpoint::sender>(Bytes(rbuf), kMaxSetpointBytes, &msg);
    if (d != DecodeStatus::kOk) {
      Malformed(LcmInputChannel::kSetpoint, d, rbuf->data_size);
      return Reject(RejectReason::kDecodeError, -1);
    }
    // counted, so that a planner that does not sign is visible in status
    if (setpoint_verifier_) return Reject(RejectReason::kDecodeError, msg.sequence, auth_reject::kUnauthenticated);
    HandleSetpoint(msg);
  });
}

void LcmInput::OnSignedSetpoint(const lcm::ReceiveBuffer* rbuf, const std::string& /*channel*/) noexcept {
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
    if (DecodeUntrusted<&allegro_lcm::lcmt_allegro_setpoint::sender>(std::span<const std::uint8_t>(env.payload),
                                                                     kMaxSetpointBytes, &msg) != DecodeStatus::kOk) {
      return Reject(RejectReason::kDecodeError, env.sequence, auth_reject::kPayloadNotSetpoint);
    }
    HandleSetpoint(msg);
  });
}

void LcmInput::OnControl(const lcm::ReceiveBuffer* rbuf, const std::string& /*channel*/) noexcept {
  Guarded(LcmInputChannel::kControl, [&] {
    allegro_lcm::lcmt_allegro_control msg;
    const DecodeStatus d =
        DecodeUntrusted<&allegro_lcm::lcmt_allegro_control::sender>(Bytes(rbuf), kMaxControlBytes, &msg);
    if (d != DecodeStatus::kOk) return Malformed(LcmInputChannel::kControl, d, rbuf->data_size);
    // in network mode every command must be signed, hold and disarm too: an unsigned disarm
    // from anyone on the network (or replayed, it has no replay check) would turn the servos
    // off mid-grasp, and a flood of them would fill the command queue before a genuine ARM.
    // LCM does not say where a packet came from, so "only from this machine" cannot be told.
    if (control_verifier_) {
      RejectCommand(auth_reject::kUnauthenticated);
      if (refused_log_.Allow(MonoNs())) {
        Log(LogLevel::kWarning,
            "unsigned control command %d from '%.64s' refused (auth.required: sign it on %s; %lld more not logged)",
            msg.command, msg.sender.c_str(), config_.auth.signed_control_channel.c_str(),
            static_cast<long long>(refused_log_.TakeSuppressed()));
      }
      return;
    }
    HandleControl(msg);
  });
}

void LcmInput::OnSignedControl(const lcm::ReceiveBuffer* rbuf, const std::string& /*channel*/) noexcept {
  Guarded(LcmInputChannel::kSignedControl, [&] {
    allegro_lcm::lcmt_signed_setpoint env;
    const DecodeStatus d = DecodeEnvelope(rbuf, &env);
    if (d != DecodeStatus::kOk) {
      RejectCommand(auth_reject::kMalformedEnvelope);
      return Malformed(LcmInputChannel::kSignedControl, d, rbuf->data_size);
    }
    if (!PayloadIs<allegro_lcm::lcmt_allegro_control>(env)) {
      RejectCommand(auth_reject::kPayloadNotSetpoint);
      if (refused_log_.Allow(MonoNs()))
        Log(LogLevel::kWarning, "signed control payload is not an lcmt_allegro_control");
      return;
    }
    const auth::Verdict verdict = Verify(*control_verifier_, env);
    if (verdict != auth::Verdict::kAccepted) {
      RejectCommand(static_cast<std::int8_t>(verdict));
      if (refused_log_.Allow(MonoNs())) {
        Log(LogLevel::kWarning, "signed control command refused: auth: %s (key %d; %lld more not logged)",
            std::string(auth::VerdictName(verdict)).c_str(), env.key_id,
            static_cast<long long>(refused_log_.TakeSuppressed()));
      }
      return;
    }
    allegro_lcm::lcmt_allegro_control msg;
    if (DecodeUntrusted<&allegro_lcm::lcmt_allegro_control::sender>(std::span<const std::uint8_t>(env.payload),
                                                                    kMaxControlBytes, &msg) != DecodeStatus::kOk) {
      RejectCommand(auth_reject::kPayloadNotSetpoint);
      if (refused_log_.Allow(MonoNs()))
        Log(LogLevel::kWarning, "signed control payload is not an lcmt_allegro_control");
      return;
    }
    HandleControl(msg);
  });
}

// a packet that is not a message of the channel's type: counted per channel, logged at most
// once a second (forged traffic must not flood the journal)
void LcmInput::Malformed(LcmInputChannel which, DecodeStatus why, std::size_t size) {
  const std::int64_t n = ++shared_.lcm_malformed[static_cast<std::size_t>(which)];
  if (!malformed_log_.Allow(MonoNs())) return;
  malformed_log_.TakeSuppressed();
  Log(LogLevel::kWarning,
      "%s: dropped a packet of %zu bytes that is not a message of the channel's type: %s (%lld so far)",
      ChannelName(which).c_str(), size, std::string(DecodeStatusName(why)).c_str(), static_cast<long long>(n));
}

const std::string& LcmInput::ChannelName(LcmInputChannel which) const {
  switch (which) {
    case LcmInputChannel::kSetpoint: return config_.lcm.setpoint_channel;
    case LcmInputChannel::kControl: return config_.lcm.control_channel;
    case LcmInputChannel::kSignedSetpoint: return config_.auth.signed_setpoint_channel;
    case LcmInputChannel::kSignedControl: return config_.auth.signed_control_channel;
  }
  return config_.lcm.setpoint_channel;
}

void LcmInput::HandleSetpoint(const allegro_lcm::lcmt_allegro_setpoint& msg) {
  Setpoint sp;
  const RejectReason r =
      AdmitSetpoint(config_.controller.setpoint_limits, IsActive(static_cast<FwState>(shared_.fw_state.load())),
                    shared_.session.load(), RequestFromLcm(msg), MonoNs(), admission_, sp);
  if (r != RejectReason::kNone) return Reject(r, msg.sequence);
  shared_.setpoints.Write(sp);
  ++shared_.lcm_setpoints_handed_over;
}

void LcmInput::HandleControl(const allegro_lcm::lcmt_allegro_control& msg) {
  const Command command = CommandFromLcm(msg.command);
  if (command == Command::kNone) {
    if (refused_log_.Allow(MonoNs())) {
      Log(LogLevel::kWarning, "unknown control command %d from '%.64s' ignored", msg.command, msg.sender.c_str());
    }
    return;
  }
  // accepted commands are the operator's record, within a budget of their own: a flood of
  // unsigned hold / disarm must not flood the journal, nor hide a genuine command behind refusals
  if (command_log_.Allow(MonoNs())) {
    Log(LogLevel::kNotice, "command %s from '%.64s' (%lld more not logged)", CommandName(command), msg.sender.c_str(),
        static_cast<long long>(command_log_.TakeSuppressed()));
  }
  if (shared_.commands.Push(command)) {
    ++shared_.lcm_commands_handed_over;
  } else {
    ++shared_.commands_dropped;
  }
}

// a command refused in network mode: counted with its numeric reason (reason first, count last)
void LcmInput::RejectCommand(std::int8_t auth_code) {
  shared_.auth_last_rejection = auth_code;
  ++shared_.auth_rejected_control;
}

void LcmInput::Reject(RejectReason reason, std::int64_t sequence, std::int8_t auth_code) {
  if (auth_code != auth_reject::kNone) {
    shared_.auth_last_rejection = auth_code;
    ++shared_.auth_rejected_setpoint;
  }
  shared_.setpoint_rejects.Record(reason, auth_code);
  // throttled: a stale planner streaming at 333 Hz must not flood the journal
  const std::int64_t now = MonoNs();
  if (now - last_log_ns_ > 1'000'000'000) {
    last_log_ns_ = now;
    const std::string why = auth_code != auth_reject::kNone ? auth_reject::Name(auth_code) : RejectReasonName(reason);
    Log(LogLevel::kWarning, "setpoint %lld rejected: %s (%lld rejected so far)", static_cast<long long>(sequence),
        why.c_str(), static_cast<long long>(shared_.setpoint_rejects.Read().count));
  }
}

bool MakeVerifiers(const FirmwareConfig& config, const std::vector<auth::Key>& keys,
                   std::unique_ptr<auth::Verifier>* setpoint_verifier,
                   std::unique_ptr<auth::Verifier>* control_verifier, std::string* error) {
  if (!config.auth.required) return true;
  const std::vector<std::uint32_t>& operators = config.auth.command_key_ids;
  if (operators.empty()) {
    *error =
        "auth.command_key_ids is not set: name the key ids of the operators (they sign commands; the "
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
  const auth::Binding setpoint_binding{auth::Purpose::kSetpoint, config.auth.signed_setpoint_channel,
                                       config.auth.hand_id,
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

struct LcmInputProbe::Impl {
  Impl(const FirmwareConfig& c, std::unique_ptr<auth::Verifier> sv, std::unique_ptr<auth::Verifier> cv)
      : config(c), input(config, shared, std::move(sv), std::move(cv)), routes(input.Routes()) {}
  FirmwareConfig config;
  ShellShared shared;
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
    lcm::ReceiveBuffer rbuf{const_cast<std::uint8_t*>(bytes.data()), static_cast<std::uint32_t>(bytes.size()),
                            WallUs()};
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
  c.rejected = impl_->shared.setpoint_rejects.Read().count;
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

}  // namespace allegro
