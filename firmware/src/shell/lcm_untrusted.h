// Decoding LCM messages that arrive from the network: any sender can put any bytes on a channel.
//
// lcm-gen's C++ decoders trust the length fields of the packet: a string length <= 0 makes
// std::string::assign throw std::length_error, a negative array length makes vector::resize throw,
// a string length of INT32_MIN wraps in the decoder's `length - 1` and copies 2 GiB from the
// packet (a segfault), and a large positive array length (lcmt_signed_setpoint::payload_size up
// to 2^31 - 1) is allocated and zeroed before the decoder checks that the bytes are there.
// DecodeUntrusted() bounds the packet size first, checks the fingerprint and the length of the
// string it is told about, catches what the decoder throws and requires the decoder to consume
// the packet exactly; it never throws. Setup-free and header-only; it allocates only what
// the (bounded) message itself holds, so it runs in the LCM thread, never in the control loop.
#pragma once

#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <span>
#include <string>
#include <string_view>
#include <vector>

namespace allegro {

/// Why an untrusted LCM packet was not decoded.
enum class DecodeStatus : std::uint8_t {
  kOk = 0,
  kTooShort,       ///< fewer bytes than the 8-byte fingerprint
  kTooLong,        ///< more bytes than the channel's limit
  kWrongType,      ///< the fingerprint is not the channel's type
  kBadLength,      ///< a length field the decoder could not honour (it threw)
  kTruncated,      ///< the decoder ran out of bytes (lcm-gen returned < 0)
  kTrailingBytes,  ///< bytes after the message
};

/// Stable lower-case name ("too_short", ...), for status and logs.
constexpr std::string_view DecodeStatusName(DecodeStatus s) {
  switch (s) {
    case DecodeStatus::kOk: return "ok";
    case DecodeStatus::kTooShort: return "too_short";
    case DecodeStatus::kTooLong: return "too_long";
    case DecodeStatus::kWrongType: return "wrong_type";
    case DecodeStatus::kBadLength: return "bad_length";
    case DecodeStatus::kTruncated: return "truncated";
    case DecodeStatus::kTrailingBytes: return "trailing_bytes";
  }
  return "unknown";
}

/// Bytes of an LCM fingerprint (the big-endian type hash every encoding starts with).
inline constexpr std::size_t kLcmFingerprintBytes = 8;

/// The big-endian 64-bit value at `p` (LCM's byte order).
inline std::uint64_t LoadBigEndian64(const std::uint8_t* p) {
  std::uint64_t v = 0;
  for (std::size_t i = 0; i < 8; ++i) v = (v << 8) | p[i];
  return v;
}

template <typename M>
struct MemberOf;
template <typename T>
struct MemberOf<std::string T::*> {
  using type = T;
};

/// Offset of the int32 length of string member `Field` in its type's encoding, for a string
/// that only fixed-size fields precede (e.g. `sender` after utime and sequence). Found from the
/// lcm-gen'd code itself: T encoded with "" and with "a" differ first in the length's last byte.
template <auto Field>
std::size_t StringLengthOffset() {
  using T = typename MemberOf<decltype(Field)>::type;
  static const std::size_t offset = [] {
    T a{}, b{};
    b.*Field = "a";
    std::vector<std::uint8_t> ea(static_cast<std::size_t>(a.getEncodedSize()));
    std::vector<std::uint8_t> eb(static_cast<std::size_t>(b.getEncodedSize()));
    a.encode(ea.data(), 0, static_cast<int>(ea.size()));
    b.encode(eb.data(), 0, static_cast<int>(eb.size()));
    return static_cast<std::size_t>(std::mismatch(ea.begin(), ea.end(), eb.begin()).first - ea.begin()) - 3;
  }();
  return offset;
}

/// Decodes `bytes` as an lcm-gen'd type T into *out, refusing more than `max_bytes`. Never throws.
/// `StringField` (optional): a string member whose length is checked before the decoder sees it.
template <auto StringField = nullptr, typename T>
DecodeStatus DecodeUntrusted(std::span<const std::uint8_t> bytes, std::size_t max_bytes, T* out) noexcept {
  if (bytes.size() < kLcmFingerprintBytes) return DecodeStatus::kTooShort;
  if (bytes.size() > max_bytes) return DecodeStatus::kTooLong;
  if (LoadBigEndian64(bytes.data()) != static_cast<std::uint64_t>(T::getHash())) return DecodeStatus::kWrongType;
  if constexpr (StringField != nullptr) {
    // the length counts the terminator: 1 .. the bytes after the length field
    const std::size_t at = StringLengthOffset<StringField>();
    if (bytes.size() < at + 4) return DecodeStatus::kTruncated;
    const std::uint32_t u = (std::uint32_t{bytes[at]} << 24) | (std::uint32_t{bytes[at + 1]} << 16) |
                            (std::uint32_t{bytes[at + 2]} << 8) | bytes[at + 3];
    if (u < 1 || u > bytes.size() - at - 4) return DecodeStatus::kBadLength;
  }
  int used = -1;
  try {
    used = out->decode(bytes.data(), 0, static_cast<int>(bytes.size()));
  } catch (...) {  // std::length_error / std::bad_alloc from a length field
    return DecodeStatus::kBadLength;
  }
  if (used < 0) return DecodeStatus::kTruncated;
  if (static_cast<std::size_t>(used) != bytes.size()) return DecodeStatus::kTrailingBytes;
  return DecodeStatus::kOk;
}

}  // namespace allegro
