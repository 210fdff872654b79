// Authentication of messages that arrive over the network (the lcmt_signed_setpoint envelope
// around a setpoint or a command; envelope version 2).
//
// HMAC-SHA256 (OpenSSL libcrypto) over a big-endian header and the LCM-encoded payload, with a
// shared key per key id and replay protection by a strictly increasing sequence per key and a
// time window around the receiver's clock. The header binds the message to what it is for: a
// per-purpose tag (setpoint, command, state, status), the LCM channel, the payload type's LCM
// fingerprint and the target hand's id (auth.hand_id), so that a message signed for one purpose,
// channel or hand fails the MAC anywhere else. The byte layout is specified in protocol/auth.md;
// protocol/vectors/auth.json holds the vectors that this module and
// protocol/python/allegro_protocol/auth.py are both tested against.
//
// Setup (ParseKeyFile, Verifier::Create) may allocate and reports errors as strings. Verify()
// never throws and allocates nothing itself; it returns a Verdict and counts it.
#pragma once

#include <openssl/types.h>

#include <array>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <span>
#include <string>
#include <string_view>
#include <vector>

namespace allegro::auth {

/// Envelope version this module produces and accepts (lcmt_signed_setpoint::AUTH_VERSION); a
/// version-1 envelope (whose MAC bound none of purpose, channel, type and hand) is refused.
inline constexpr std::uint8_t kVersion = 2;
/// HMAC-SHA256 output [bytes].
inline constexpr std::size_t kMacBytes = 32;
/// Shortest accepted key [bytes]: RFC 2104 advises at least the hash output length.
inline constexpr std::size_t kMinKeyBytes = 32;
/// Longest accepted key [bytes]: the SHA-256 block size; HMAC would hash longer keys, which adds
/// nothing but confusion about which bytes are the key.
inline constexpr std::size_t kMaxKeyBytes = 64;
/// Most keys one verifier holds (one per sender, plus one during a key rotation).
inline constexpr std::size_t kMaxKeys = 8;
/// Largest payload accepted [bytes]; an encoded 16-joint lcmt_allegro_setpoint is ~600 bytes.
inline constexpr std::size_t kMaxPayloadBytes = 4096;
/// Longest hand id (auth.hand_id) [bytes]; 1.. of [A-Za-z0-9._-].
inline constexpr std::size_t kMaxHandIdBytes = 32;
/// Longest LCM channel name [bytes] (LCM's own limit, LCM_MAX_CHANNEL_NAME_LENGTH).
inline constexpr std::size_t kMaxChannelBytes = 63;

/// What a signed message is for; each has its own tag in the MAC input (protocol/auth.md).
enum class Purpose : std::uint8_t { kSetpoint, kCommand, kState, kStatus };
/// The purpose's domain-separation tag (ASCII, e.g. "ALLEGRO-AUTH-SETPOINT").
std::string_view PurposeTag(Purpose purpose);
/// Longest tag [bytes].
inline constexpr std::size_t kMaxTagBytes = 21;

/// What a verifier's messages must have been signed for: fixed per verifier (one channel each).
struct Binding {
  Purpose purpose = Purpose::kSetpoint;
  std::string channel;             ///< the LCM channel the envelope travels on, 1..kMaxChannelBytes
  std::string hand_id;             ///< the target hand (auth.hand_id), CheckHandId
  std::uint64_t payload_type = 0;  ///< LCM fingerprint of the payload's type (T::getHash())
};

/// True when `hand_id` is usable (1..kMaxHandIdBytes of [A-Za-z0-9._-]); else sets *error.
bool CheckHandId(std::string_view hand_id, std::string* error);
/// True when `binding` can be encoded (hand id, channel length); else sets *error.
bool CheckBinding(const Binding& binding, std::string* error);

/// tag_len u8 | tag | version u8 | key_id u32 | sequence i64 | utime i64 | hand_id_len u8 |
/// hand_id | channel_len u8 | channel | payload_type u64 | payload_size u32, at most [bytes].
inline constexpr std::size_t kMaxHeaderBytes =
    1 + kMaxTagBytes + 1 + 4 + 8 + 8 + 1 + kMaxHandIdBytes + 1 + kMaxChannelBytes + 8 + 4;
/// The MAC-input header of one message, in a fixed buffer (no allocation).
struct MacHeader {
  std::array<std::uint8_t, kMaxHeaderBytes> bytes{};
  std::size_t size = 0;
  std::span<const std::uint8_t> view() const { return {bytes.data(), size}; }
};
/// Default acceptance window around the receiver's clock [us]. Network senders need NTP/PTP.
inline constexpr std::int64_t kDefaultWindowUs = 500'000;

/// One shared key.
struct Key {
  std::uint32_t key_id{};
  std::vector<std::uint8_t> secret;  ///< kMinKeyBytes..kMaxKeyBytes
};

/// A decoded lcmt_signed_setpoint, as views into the LCM message (no copies).
struct SignedMessage {
  std::uint8_t version{};
  std::uint32_t key_id{};
  std::int64_t sequence{};
  std::int64_t utime_us{};                       ///< sender CLOCK_REALTIME [us since epoch]
  std::span<const std::uint8_t> payload;         ///< lcmt_allegro_setpoint encoding
  std::span<const std::uint8_t, kMacBytes> mac;  ///< claimed HMAC
};

/// Outcome of Verify(); everything but kAccepted means "drop the message, change nothing". The
/// values are the numeric reasons of lcmt_signed_setpoint.lcm (VERDICT_*), as allegro-fw reports
/// them in lcmt_allegro_status.auth_last_rejection. A message signed for another purpose,
/// channel, payload type or hand is kBadMac: the MAC is what carries them.
enum class Verdict : std::uint8_t {
  kAccepted = 0,
  kBadVersion,       ///< version != kVersion
  kUnknownKey,       ///< key_id not in the key file
  kPayloadTooLarge,  ///< payload > kMaxPayloadBytes
  kStale,            ///< utime older than now - window (delayed or replayed later)
  kFromFuture,       ///< utime newer than now + window (sender clock off)
  kReplayed,         ///< sequence <= last accepted sequence of this key
  kBadMac,           ///< MAC mismatch: forged, corrupted, or wrong key
  kCryptoError,      ///< libcrypto failed (should not happen; counted, message dropped)
};
inline constexpr std::size_t kVerdictCount = 9;

/// Stable lower-case name of a verdict ("accepted", "bad_mac", ...), for status and logs.
std::string_view VerdictName(Verdict verdict);

/// The MAC-input header of a message (pure). The binding must pass CheckBinding (longer
/// strings are cut to their limits).
MacHeader EncodeMacHeader(const Binding& binding, std::uint8_t version, std::uint32_t key_id, std::int64_t sequence,
                          std::int64_t utime_us, std::uint32_t payload_size);

/// HMAC-SHA256 of `data` under `secret` (any length), for signers and tests. Returns false only
/// if libcrypto fails. Allocates (one-shot libcrypto context).
bool HmacSha256(std::span<const std::uint8_t> secret, std::span<const std::uint8_t> data,
                std::span<std::uint8_t, kMacBytes> mac_out);

/// MAC of a message as the signer computes it (header + payload).
bool ComputeMac(std::span<const std::uint8_t> secret, const Binding& binding, std::uint8_t version,
                std::uint32_t key_id, std::int64_t sequence, std::int64_t utime_us,
                std::span<const std::uint8_t> payload, std::span<std::uint8_t, kMacBytes> mac_out);

/// Parses a key file: one key per line, `<key_id> <secret as hex>`; `#` starts a comment; blank
/// lines are ignored. Returns false and sets *error (with the line number) on any bad line,
/// duplicate key id, key of the wrong length, or a file without keys.
bool ParseKeyFile(std::string_view text, std::vector<Key>* keys, std::string* error);

/// Reads a key file without trusting its path: opened with O_NOFOLLOW (a symlink is refused),
/// then checked on the opened descriptor (fstat: no window between check and read): a regular
/// file, owned by root or by this process's user, writable by nobody else (no group or other
/// write bit) and not accessible to others (no other bits; group read is how the firmware's
/// user reads a root-owned 0640 file). Returns false and sets *error naming the path and the
/// fix. The same rules as load_key_file in protocol/python/allegro_protocol/auth.py.
bool ReadKeyFile(const std::string& path, std::string* text, std::string* error);

/// True when LCM on `url` can carry messages off this machine, so that commands must be
/// authenticated: udpm with ttl > 0, tcpq to a host other than localhost, or any provider this
/// function does not know (fail safe). False for udpm with ttl=0 or no ttl (LCM's default is 0),
/// memq:// and file://. An empty url means LCM's default (udpm, ttl 0); note that the
/// LCM_DEFAULT_URL environment variable can change it, so the firmware should pass its url
/// explicitly.
bool LcmUrlReachesNetwork(std::string_view url);

/// Signs the messages of one binding with one key (allegro-fw signs its state and status with
/// it in network mode). The sequence is the signing time [us], or the previous sequence + 1 when
/// that is not larger, as the Python signer does: it keeps increasing across restarts.
class Signer {
 public:
  struct Signature {
    std::int64_t sequence = 0;
    std::array<std::uint8_t, kMacBytes> mac{};
  };
  /// Returns nullptr and sets *error on a bad key length, a binding CheckBinding refuses or a
  /// libcrypto failure. Allocates (the keyed libcrypto context).
  static std::unique_ptr<Signer> Create(const Key& key, const Binding& binding, std::string* error);
  ~Signer();
  Signer(const Signer&) = delete;
  Signer& operator=(const Signer&) = delete;

  /// Signature of `payload` signed at utime_us (CLOCK_REALTIME [us]); false when the payload is
  /// larger than kMaxPayloadBytes or libcrypto fails. Not thread-safe.
  bool Sign(std::span<const std::uint8_t> payload, std::int64_t utime_us, Signature* out) noexcept;

  std::uint32_t key_id() const { return key_id_; }
  const Binding& binding() const { return binding_; }

 private:
  Signer(std::uint32_t key_id, const Binding& binding) : key_id_(key_id), binding_(binding) {}
  std::uint32_t key_id_;
  Binding binding_;
  EVP_MAC_CTX* ctx_ = nullptr;
  bool has_last_ = false;
  std::int64_t last_sequence_ = 0;
};

/// Verifies signed messages of one binding (purpose, channel, payload type, hand) against a fixed
/// key set and keeps the replay state.
///
/// Check order is cheapest first (version, key id, size, time window, sequence), then the MAC;
/// the replay state changes only for an accepted message, so a forged message can neither be
/// accepted nor lock out the genuine sender.
class Verifier {
 public:
  struct Options {
    std::int64_t window_us = kDefaultWindowUs;  ///< |now - utime| limit [us], > 0
  };
  struct Counters {
    std::array<std::int64_t, kVerdictCount> by_verdict{};  ///< messages per Verdict
    Verdict last_rejection = Verdict::kAccepted;           ///< kAccepted = none rejected yet
    std::int64_t accepted() const { return by_verdict[0]; }
    std::int64_t rejected() const;
  };

  /// Builds a verifier (allocates the libcrypto contexts, keyed once). Returns nullptr and sets
  /// *error on an empty or oversized key set, a bad key length, duplicate ids, a non-positive
  /// window, a binding CheckBinding refuses, or a libcrypto failure.
  static std::unique_ptr<Verifier> Create(std::span<const Key> keys, const Binding& binding, Options options,
                                          std::string* error);
  ~Verifier();
  Verifier(const Verifier&) = delete;
  Verifier& operator=(const Verifier&) = delete;

  /// Verifies one message received at receiver time now_us (CLOCK_REALTIME [us]) and, when it
  /// is accepted, records its sequence. Never throws; no allocation by this module (OpenSSL 3.0
  /// itself makes two small allocations when it re-initialises the HMAC context, measured in
  /// setpoint_auth_test.cc; the verifier runs in the LCM thread, never in the control loop).
  Verdict Verify(const SignedMessage& message, std::int64_t now_us) noexcept;

  const Counters& counters() const { return counters_; }
  std::int64_t window_us() const { return options_.window_us; }
  const Binding& binding() const { return binding_; }

 private:
  struct Slot {
    std::uint32_t key_id = 0;
    EVP_MAC_CTX* ctx = nullptr;  // keyed once in Create; re-initialised per message
    bool has_last = false;
    std::int64_t last_sequence = 0;
  };
  Verifier(const Binding& binding, Options options) : binding_(binding), options_(options) {}
  Verdict Decide(const SignedMessage& message, std::int64_t now_us) noexcept;

  Binding binding_;
  Options options_;
  std::array<Slot, kMaxKeys> slots_{};
  std::size_t slot_count_ = 0;
  Counters counters_;
};

}  // namespace allegro::auth
