#include "auth_reject.h"

#include "setpoint_auth.h"

namespace allegro::auth_reject {

static_assert(Env::AUTH_VERSION == auth::kVersion);
static_assert(static_cast<int>(auth::Verdict::kBadVersion) == Env::VERDICT_BAD_VERSION);
static_assert(static_cast<int>(auth::Verdict::kUnknownKey) == Env::VERDICT_UNKNOWN_KEY);
static_assert(static_cast<int>(auth::Verdict::kPayloadTooLarge) == Env::VERDICT_PAYLOAD_TOO_LARGE);
static_assert(static_cast<int>(auth::Verdict::kStale) == Env::VERDICT_STALE);
static_assert(static_cast<int>(auth::Verdict::kFromFuture) == Env::VERDICT_FROM_FUTURE);
static_assert(static_cast<int>(auth::Verdict::kReplayed) == Env::VERDICT_REPLAYED);
static_assert(static_cast<int>(auth::Verdict::kBadMac) == Env::VERDICT_BAD_MAC);
static_assert(static_cast<int>(auth::Verdict::kCryptoError) == Env::VERDICT_CRYPTO_ERROR);
static_assert(auth::kVerdictCount == 9);

std::string Name(std::int8_t code) {
  switch (code) {
    case kUnauthenticated: return "auth: unauthenticated";
    case kMalformedEnvelope: return "auth: malformed envelope";
    case kPayloadNotSetpoint: return "auth: payload is not an lcmt_allegro_setpoint";
    default: return "auth: " + std::string(auth::VerdictName(static_cast<auth::Verdict>(code)));
  }
}

}  // namespace allegro::auth_reject
