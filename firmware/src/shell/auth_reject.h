// Why the LCM input dropped a message before validation, beyond RejectReason: authentication.
// 1..kVerdictCount-1 are auth::Verdict values; the rest are envelope-level reasons. All are the
// numeric reasons of lcmt_signed_setpoint.lcm (lcmt_allegro_status.auth_last_rejection).
#pragma once

#include <cstdint>
#include <string>

#include "allegro_lcm/lcmt_signed_setpoint.hpp"

namespace allegro::auth_reject {

using Env = allegro_lcm::lcmt_signed_setpoint;
inline constexpr std::int8_t kNone = Env::VERDICT_ACCEPTED;
inline constexpr std::int8_t kUnauthenticated = Env::REJECT_UNSIGNED;  // plain message while auth.required
inline constexpr std::int8_t kMalformedEnvelope = Env::REJECT_MALFORMED_ENVELOPE;
inline constexpr std::int8_t kPayloadNotSetpoint = Env::REJECT_PAYLOAD_TYPE;

/// "auth: <reason>" for the status's last_reject_reason and the log.
std::string Name(std::int8_t code);

}  // namespace allegro::auth_reject
