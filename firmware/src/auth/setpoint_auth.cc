#include "setpoint_auth.h"

#include <openssl/core_names.h>
#include <openssl/crypto.h>
#include <openssl/evp.h>
#include <openssl/params.h>

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <charconv>
#include <cstdio>
#include <cstring>
#include <numeric>

namespace allegro::auth {
namespace {

// big-endian stores of the MAC header fields
template <typename T>
std::uint8_t* PutBigEndian(std::uint8_t* out, T value) {
  using U = std::make_unsigned_t<T>;
  const U u = static_cast<U>(value);
  for (std::size_t i = 0; i < sizeof(T); ++i) {
    out[i] = static_cast<std::uint8_t>(u >> (8 * (sizeof(T) - 1 - i)));
  }
  return out + sizeof(T);
}

// HMAC with SHA-256, the only MAC this module uses
EVP_MAC_CTX* NewKeyedContext(std::span<const std::uint8_t> secret) {
  EVP_MAC* mac = EVP_MAC_fetch(nullptr, "HMAC", nullptr);
  if (mac == nullptr) return nullptr;
  EVP_MAC_CTX* ctx = EVP_MAC_CTX_new(mac);
  EVP_MAC_free(mac);  // the context keeps its own reference
  if (ctx == nullptr) return nullptr;
  char digest[] = "SHA256";
  const OSSL_PARAM params[] = {OSSL_PARAM_construct_utf8_string(OSSL_MAC_PARAM_DIGEST, digest, 0),
                               OSSL_PARAM_construct_end()};
  if (EVP_MAC_init(ctx, secret.data(), secret.size(), params) != 1) {
    EVP_MAC_CTX_free(ctx);
    return nullptr;
  }
  return ctx;
}

// header + payload through an already keyed context (re-initialised, same key)
bool MacWithContext(EVP_MAC_CTX* ctx, bool reinit, std::span<const std::uint8_t> header,
                    std::span<const std::uint8_t> payload, std::span<std::uint8_t, kMacBytes> out) {
  std::size_t out_len = 0;
  if (reinit && EVP_MAC_init(ctx, nullptr, 0, nullptr) != 1) return false;
  if (EVP_MAC_update(ctx, header.data(), header.size()) != 1) return false;
  if (!payload.empty() && EVP_MAC_update(ctx, payload.data(), payload.size()) != 1) return false;
  if (EVP_MAC_final(ctx, out.data(), &out_len, out.size()) != 1) return false;
  return out_len == kMacBytes;
}

int HexNibble(char c) {
  if (c >= '0' && c <= '9') return c - '0';
  if (c >= 'a' && c <= 'f') return c - 'a' + 10;
  if (c >= 'A' && c <= 'F') return c - 'A' + 10;
  return -1;
}

std::string_view Trim(std::string_view s) {
  const auto first = s.find_first_not_of(" \t\r");
  if (first == std::string_view::npos) return {};
  const auto last = s.find_last_not_of(" \t\r");
  return s.substr(first, last - first + 1);
}

bool KeyLengthOk(std::size_t n) { return n >= kMinKeyBytes && n <= kMaxKeyBytes; }

}  // namespace

std::string_view VerdictName(Verdict verdict) {
  switch (verdict) {
    case Verdict::kAccepted: return "accepted";
    case Verdict::kBadVersion: return "bad_version";
    case Verdict::kUnknownKey: return "unknown_key";
    case Verdict::kPayloadTooLarge: return "payload_too_large";
    case Verdict::kStale: return "stale";
    case Verdict::kFromFuture: return "from_future";
    case Verdict::kReplayed: return "replayed";
    case Verdict::kBadMac: return "bad_mac";
    case Verdict::kCryptoError: return "crypto_error";
  }
  return "unknown";
}

std::string_view PurposeTag(Purpose purpose) {
  switch (purpose) {
    case Purpose::kSetpoint: return "ALLEGRO-AUTH-SETPOINT";
    case Purpose::kCommand: return "ALLEGRO-AUTH-COMMAND";
    case Purpose::kState: return "ALLEGRO-AUTH-STATE";
    case Purpose::kStatus: return "ALLEGRO-AUTH-STATUS";
  }
  return "ALLEGRO-AUTH-UNKNOWN";
}

bool CheckHandId(std::string_view hand_id, std::string* error) {
  const bool chars_ok = std::all_of(hand_id.begin(), hand_id.end(), [](char c) {
    return (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') || c == '.' || c == '_' ||
           c == '-';
  });
  if (hand_id.empty() || hand_id.size() > kMaxHandIdBytes || !chars_ok) {
    *error = "hand id must be 1.." + std::to_string(kMaxHandIdBytes) + " characters of [A-Za-z0-9._-]";
    return false;
  }
  return true;
}

bool CheckBinding(const Binding& binding, std::string* error) {
  if (!CheckHandId(binding.hand_id, error)) return false;
  if (binding.channel.empty() || binding.channel.size() > kMaxChannelBytes) {
    *error = "channel `" + binding.channel + "` must be 1.." + std::to_string(kMaxChannelBytes) + " bytes";
    return false;
  }
  return true;
}

MacHeader EncodeMacHeader(const Binding& binding, std::uint8_t version, std::uint32_t key_id, std::int64_t sequence,
                          std::int64_t utime_us, std::uint32_t payload_size) {
  MacHeader header;
  std::uint8_t* p = header.bytes.data();
  // a length byte before each string: no two different bindings give the same bytes
  const auto put_string = [&p](std::string_view text, std::size_t limit) {
    text = text.substr(0, limit);
    *p++ = static_cast<std::uint8_t>(text.size());
    p = std::copy(text.begin(), text.end(), p);
  };
  put_string(PurposeTag(binding.purpose), kMaxTagBytes);
  *p++ = version;
  p = PutBigEndian(p, key_id);
  p = PutBigEndian(p, sequence);
  p = PutBigEndian(p, utime_us);
  put_string(binding.hand_id, kMaxHandIdBytes);
  put_string(binding.channel, kMaxChannelBytes);
  p = PutBigEndian(p, binding.payload_type);
  p = PutBigEndian(p, payload_size);
  header.size = static_cast<std::size_t>(p - header.bytes.data());
  return header;
}

bool HmacSha256(std::span<const std::uint8_t> secret, std::span<const std::uint8_t> data,
                std::span<std::uint8_t, kMacBytes> mac_out) {
  EVP_MAC_CTX* ctx = NewKeyedContext(secret);
  if (ctx == nullptr) return false;
  const bool ok = MacWithContext(ctx, /*reinit=*/false, data, {}, mac_out);
  EVP_MAC_CTX_free(ctx);
  return ok;
}

bool ComputeMac(std::span<const std::uint8_t> secret, const Binding& binding, std::uint8_t version,
                std::uint32_t key_id, std::int64_t sequence, std::int64_t utime_us,
                std::span<const std::uint8_t> payload, std::span<std::uint8_t, kMacBytes> mac_out) {
  if (payload.size() > UINT32_MAX) return false;
  const MacHeader header =
      EncodeMacHeader(binding, version, key_id, sequence, utime_us, static_cast<std::uint32_t>(payload.size()));
  EVP_MAC_CTX* ctx = NewKeyedContext(secret);
  if (ctx == nullptr) return false;
  const bool ok = MacWithContext(ctx, /*reinit=*/false, header.view(), payload, mac_out);
  EVP_MAC_CTX_free(ctx);
  return ok;
}

bool ParseKeyFile(std::string_view text, std::vector<Key>* keys, std::string* error) {
  keys->clear();
  int line_no = 0;
  while (!text.empty()) {
    const auto eol = text.find('\n');
    std::string_view line = text.substr(0, eol);
    text = eol == std::string_view::npos ? std::string_view{} : text.substr(eol + 1);
    ++line_no;
    const std::string where = "key file line " + std::to_string(line_no) + ": ";
    line = Trim(line.substr(0, line.find('#')));
    if (line.empty()) continue;

    // `<key_id> <hex>`
    const auto space = line.find_first_of(" \t");
    if (space == std::string_view::npos) {
      *error = where + "expected `<key_id> <secret hex>`";
      return false;
    }
    const std::string_view id_text = line.substr(0, space);
    const std::string_view hex = Trim(line.substr(space));
    Key key;
    const auto [ptr, ec] = std::from_chars(id_text.data(), id_text.data() + id_text.size(), key.key_id);
    if (ec != std::errc{} || ptr != id_text.data() + id_text.size()) {
      *error = where + "key id `" + std::string(id_text) + "` is not an unsigned 32-bit integer";
      return false;
    }
    if (hex.size() % 2 != 0 || !KeyLengthOk(hex.size() / 2)) {
      *error = where + "secret must be " + std::to_string(2 * kMinKeyBytes) + ".." + std::to_string(2 * kMaxKeyBytes) +
               " hex digits, got " + std::to_string(hex.size());
      return false;
    }
    for (std::size_t i = 0; i < hex.size(); i += 2) {
      const int hi = HexNibble(hex[i]);
      const int lo = HexNibble(hex[i + 1]);
      if (hi < 0 || lo < 0) {
        *error = where + "secret is not hexadecimal";
        return false;
      }
      key.secret.push_back(static_cast<std::uint8_t>(hi * 16 + lo));
    }
    const bool duplicate =
        std::any_of(keys->begin(), keys->end(), [&](const Key& k) { return k.key_id == key.key_id; });
    if (duplicate) {
      *error = where + "duplicate key id " + std::to_string(key.key_id);
      return false;
    }
    keys->push_back(std::move(key));
  }
  if (keys->empty()) {
    *error = "key file holds no keys";
    return false;
  }
  return true;
}

bool ReadKeyFile(const std::string& path, std::string* text, std::string* error) {
  const int fd = ::open(path.c_str(), O_RDONLY | O_NOFOLLOW | O_CLOEXEC | O_NONBLOCK | O_NOCTTY);
  if (fd < 0) {
    *error = path + ": " +
             (errno == ELOOP ? "is a symbolic link (refused: point auth.key_file at the file itself)"
                             : std::string(std::strerror(errno)));
    return false;
  }
  struct stat st {};
  std::string why;
  char mode[8];
  if (::fstat(fd, &st) != 0) {
    why = std::strerror(errno);
  } else {
    std::snprintf(mode, sizeof(mode), "%04o", static_cast<unsigned>(st.st_mode & 07777));
    if (!S_ISREG(st.st_mode)) {
      why = "is not a regular file";
    } else if (st.st_uid != 0 && st.st_uid != ::geteuid()) {
      why = "is owned by uid " + std::to_string(st.st_uid) + ", neither root nor this user: chown root it";
    } else if ((st.st_mode & 0022) != 0) {
      why = std::string("is writable by group or others (mode ") + mode + "): chmod go-w it";
    } else if ((st.st_mode & 0007) != 0) {
      why = std::string("is readable by others (mode ") + mode + "): chmod o-rwx it (0640 root:allegro)";
    }
  }
  if (why.empty()) {
    text->clear();
    char buf[4096];
    for (;;) {
      const ssize_t n = ::read(fd, buf, sizeof(buf));
      if (n < 0 && errno == EINTR) continue;
      if (n < 0) why = std::strerror(errno);
      if (n <= 0) break;
      text->append(buf, static_cast<std::size_t>(n));
      if (text->size() > 65536) {
        why = "is larger than a key file (64 KiB)";
        break;
      }
    }
  }
  ::close(fd);
  if (!why.empty()) *error = path + " " + why;
  return why.empty();
}

bool LcmUrlReachesNetwork(std::string_view url) {
  if (url.empty()) return false;
  const auto scheme_end = url.find("://");
  if (scheme_end == std::string_view::npos) return true;
  const std::string_view provider = url.substr(0, scheme_end);
  const std::string_view rest = url.substr(scheme_end + 3);
  const auto query_start = rest.find('?');
  const std::string_view address = rest.substr(0, query_start);
  std::string_view query = query_start == std::string_view::npos ? "" : rest.substr(query_start + 1);
  if (provider == "memq" || provider == "file") return false;
  if (provider == "tcpq") {
    const std::string_view host = address.substr(0, address.rfind(':'));
    return !(host.empty() || host == "localhost" || host.starts_with("127.") || host == "[::1]");
  }
  if (provider != "udpm") return true;
  // udpm: the last ttl= option decides, as in LCM's option parser
  std::int64_t ttl = 0;
  while (!query.empty()) {
    const auto amp = query.find('&');
    const std::string_view option = query.substr(0, amp);
    query = amp == std::string_view::npos ? std::string_view{} : query.substr(amp + 1);
    if (option.starts_with("ttl=")) {
      const std::string_view value = option.substr(4);
      const auto [ptr, ec] = std::from_chars(value.data(), value.data() + value.size(), ttl);
      if (ec != std::errc{} || ptr != value.data() + value.size()) return true;  // unreadable: fail safe
    }
  }
  return ttl != 0;
}

std::int64_t Verifier::Counters::rejected() const {
  return std::accumulate(by_verdict.begin() + 1, by_verdict.end(), std::int64_t{0});
}

std::unique_ptr<Verifier> Verifier::Create(std::span<const Key> keys, const Binding& binding, Options options,
                                           std::string* error) {
  if (keys.empty() || keys.size() > kMaxKeys) {
    *error = "need 1.." + std::to_string(kMaxKeys) + " keys, got " + std::to_string(keys.size());
    return nullptr;
  }
  if (options.window_us <= 0) {
    *error = "auth time window must be > 0 us";
    return nullptr;
  }
  if (!CheckBinding(binding, error)) return nullptr;
  std::unique_ptr<Verifier> verifier(new Verifier(binding, options));
  for (const Key& key : keys) {
    if (!KeyLengthOk(key.secret.size())) {
      *error = "key " + std::to_string(key.key_id) + ": secret must be " + std::to_string(kMinKeyBytes) + ".." +
               std::to_string(kMaxKeyBytes) + " bytes";
      return nullptr;
    }
    for (std::size_t i = 0; i < verifier->slot_count_; ++i) {
      if (verifier->slots_[i].key_id == key.key_id) {
        *error = "duplicate key id " + std::to_string(key.key_id);
        return nullptr;
      }
    }
    Slot& slot = verifier->slots_[verifier->slot_count_];
    slot.key_id = key.key_id;
    slot.ctx = NewKeyedContext(key.secret);
    if (slot.ctx == nullptr) {
      *error = "libcrypto: cannot create an HMAC-SHA256 context";
      return nullptr;
    }
    ++verifier->slot_count_;
  }
  return verifier;
}

std::unique_ptr<Signer> Signer::Create(const Key& key, const Binding& binding, std::string* error) {
  if (!KeyLengthOk(key.secret.size())) {
    *error = "key " + std::to_string(key.key_id) + ": secret must be " + std::to_string(kMinKeyBytes) + ".." +
             std::to_string(kMaxKeyBytes) + " bytes";
    return nullptr;
  }
  if (!CheckBinding(binding, error)) return nullptr;
  std::unique_ptr<Signer> signer(new Signer(key.key_id, binding));
  signer->ctx_ = NewKeyedContext(key.secret);
  if (signer->ctx_ == nullptr) {
    *error = "libcrypto: cannot create an HMAC-SHA256 context";
    return nullptr;
  }
  return signer;
}

Signer::~Signer() { EVP_MAC_CTX_free(ctx_); }

bool Signer::Sign(std::span<const std::uint8_t> payload, std::int64_t utime_us, Signature* out) noexcept {
  if (payload.size() > kMaxPayloadBytes) return false;
  const std::int64_t sequence = has_last_ && last_sequence_ >= utime_us ? last_sequence_ + 1 : utime_us;
  const MacHeader header =
      EncodeMacHeader(binding_, kVersion, key_id_, sequence, utime_us, static_cast<std::uint32_t>(payload.size()));
  if (!MacWithContext(ctx_, /*reinit=*/true, header.view(), payload, out->mac)) return false;
  out->sequence = sequence;
  has_last_ = true;
  last_sequence_ = sequence;
  return true;
}

Verifier::~Verifier() {
  for (std::size_t i = 0; i < slot_count_; ++i) EVP_MAC_CTX_free(slots_[i].ctx);
}

Verdict Verifier::Verify(const SignedMessage& message, std::int64_t now_us) noexcept {
  const Verdict verdict = Decide(message, now_us);
  ++counters_.by_verdict[static_cast<std::size_t>(verdict)];
  if (verdict != Verdict::kAccepted) counters_.last_rejection = verdict;
  return verdict;
}

Verdict Verifier::Decide(const SignedMessage& message, std::int64_t now_us) noexcept {
  if (message.version != kVersion) return Verdict::kBadVersion;
  Slot* slot = nullptr;
  for (std::size_t i = 0; i < slot_count_; ++i) {
    if (slots_[i].key_id == message.key_id) slot = &slots_[i];
  }
  if (slot == nullptr) return Verdict::kUnknownKey;
  if (message.payload.size() > kMaxPayloadBytes) return Verdict::kPayloadTooLarge;

  // time window; written so that extreme utime values cannot overflow
  if (message.utime_us < now_us && now_us - options_.window_us > message.utime_us) {
    return Verdict::kStale;
  }
  if (message.utime_us > now_us && message.utime_us - options_.window_us > now_us) {
    return Verdict::kFromFuture;
  }
  if (slot->has_last && message.sequence <= slot->last_sequence) return Verdict::kReplayed;

  // the receiver's own binding, never one the message claims
  const MacHeader header = EncodeMacHeader(binding_, message.version, message.key_id, message.sequence,
                                           message.utime_us, static_cast<std::uint32_t>(message.payload.size()));
  std::array<std::uint8_t, kMacBytes> expected{};
  if (!MacWithContext(slot->ctx, /*reinit=*/true, header.view(), message.payload, expected)) {
    return Verdict::kCryptoError;
  }
  if (CRYPTO_memcmp(expected.data(), message.mac.data(), kMacBytes) != 0) return Verdict::kBadMac;

  slot->has_last = true;
  slot->last_sequence = message.sequence;
  return Verdict::kAccepted;
}

}  // namespace allegro::auth
