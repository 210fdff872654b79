#include "setpoint_auth.h"

#include <gtest/gtest.h>
#include <openssl/crypto.h>

#include <atomic>
#include <cstdlib>
#include <fstream>
#include <new>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

// allocation counters: C++ heap (operator new) and libcrypto's heap (CRYPTO_set_mem_functions)
namespace {
std::atomic<long> g_new_count{0};
std::atomic<long> g_crypto_count{0};

void* CountingMalloc(std::size_t n, const char*, int) {
  ++g_crypto_count;
  return std::malloc(n);
}
void* CountingRealloc(void* p, std::size_t n, const char*, int) {
  ++g_crypto_count;
  return std::realloc(p, n);
}
void CountingFree(void* p, const char*, int) { std::free(p); }

// must run before libcrypto allocates anything
const bool g_crypto_hooked = CRYPTO_set_mem_functions(CountingMalloc, CountingRealloc, CountingFree) == 1;
}  // namespace

void* operator new(std::size_t n) {
  ++g_new_count;
  if (void* p = std::malloc(n == 0 ? 1 : n)) return p;
  throw std::bad_alloc();
}
// GCC cannot see that the replaced operator new above allocates with malloc
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wmismatched-new-delete"
void operator delete(void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }
#pragma GCC diagnostic pop

namespace allegro::auth {
namespace {

using Bytes = std::vector<std::uint8_t>;

Bytes FromHex(const std::string& hex) {
  Bytes out;
  for (std::size_t i = 0; i + 1 < hex.size(); i += 2) {
    out.push_back(static_cast<std::uint8_t>(std::stoul(hex.substr(i, 2), nullptr, 16)));
  }
  return out;
}

std::string ToHex(std::span<const std::uint8_t> bytes) {
  static constexpr char kDigits[] = "0123456789abcdef";
  std::string out;
  for (const std::uint8_t b : bytes) {
    out += kDigits[b >> 4];
    out += kDigits[b & 0xf];
  }
  return out;
}

const nlohmann::json& Vectors() {
  static const nlohmann::json vectors = [] {
    std::ifstream in(ALLEGRO_AUTH_VECTORS);
    return nlohmann::json::parse(in);
  }();
  return vectors;
}

std::vector<Key> VectorKeys() {
  std::vector<Key> keys;
  for (const auto& k : Vectors()["keys"]) {
    keys.push_back({k["key_id"].get<std::uint32_t>(), FromHex(k["secret_hex"].get<std::string>())});
  }
  return keys;
}

// owns the bytes a SignedMessage views
struct OwnedMessage {
  std::uint8_t version{};
  std::uint32_t key_id{};
  std::int64_t sequence{};
  std::int64_t utime_us{};
  Bytes payload;
  std::array<std::uint8_t, kMacBytes> mac{};

  static OwnedMessage FromJson(const nlohmann::json& j) {
    OwnedMessage m;
    m.version = j["version"].get<std::uint8_t>();
    m.key_id = j["key_id"].get<std::uint32_t>();
    m.sequence = j["sequence"].get<std::int64_t>();
    m.utime_us = j["utime_us"].get<std::int64_t>();
    m.payload = FromHex(j["payload_hex"].get<std::string>());
    const Bytes mac = FromHex(j["mac_hex"].get<std::string>());
    std::copy(mac.begin(), mac.end(), m.mac.begin());
    return m;
  }
  SignedMessage View() const { return {version, key_id, sequence, utime_us, payload, mac}; }
};

Purpose PurposeFromName(const std::string& name) {
  if (name == "setpoint") return Purpose::kSetpoint;
  if (name == "command") return Purpose::kCommand;
  if (name == "state") return Purpose::kState;
  EXPECT_EQ(name, "status");
  return Purpose::kStatus;
}

Binding BindingFromJson(const nlohmann::json& j) {
  const Bytes type = FromHex(j["payload_type_hex"].get<std::string>());
  std::uint64_t payload_type = 0;
  for (const std::uint8_t b : type) payload_type = (payload_type << 8) | b;
  return {PurposeFromName(j["purpose"].get<std::string>()), j["channel"].get<std::string>(),
          j["hand_id"].get<std::string>(), payload_type};
}

Binding VectorBinding() { return BindingFromJson(Vectors()["binding"]); }

std::unique_ptr<Verifier> MakeVerifier(const Binding& binding = VectorBinding()) {
  std::string error;
  const auto keys = VectorKeys();
  auto verifier = Verifier::Create(keys, binding, {Vectors()["window_us"].get<std::int64_t>()}, &error);
  EXPECT_NE(verifier, nullptr) << error;
  return verifier;
}

TEST(SetpointAuth, VersionAndPurposeTagsMatchVectors) {
  EXPECT_EQ(kVersion, Vectors()["version"].get<int>());
  for (const auto& [name, tag] : Vectors()["purpose_tags"].items()) {
    EXPECT_EQ(PurposeTag(PurposeFromName(name)), tag.get<std::string>()) << name;
    EXPECT_LE(tag.get<std::string>().size(), kMaxTagBytes);
  }
}

TEST(SetpointAuth, HmacMatchesRfc4231) {
  for (const auto& v : Vectors()["hmac_sha256_rfc4231"]) {
    std::array<std::uint8_t, kMacBytes> mac{};
    ASSERT_TRUE(HmacSha256(FromHex(v["key_hex"]), FromHex(v["data_hex"]), mac));
    EXPECT_EQ(ToHex(mac), v["mac_hex"].get<std::string>()) << v["name"];
  }
}

TEST(SetpointAuth, MacInputAndMacMatchVectors) {
  const auto keys = VectorKeys();
  for (const auto& v : Vectors()["mac_vectors"]) {
    const OwnedMessage m = OwnedMessage::FromJson(v);
    const Binding binding = BindingFromJson(v["binding"]);
    std::string error;
    ASSERT_TRUE(CheckBinding(binding, &error)) << v["name"] << ": " << error;
    const MacHeader header = EncodeMacHeader(binding, m.version, m.key_id, m.sequence, m.utime_us,
                                             static_cast<std::uint32_t>(m.payload.size()));
    EXPECT_EQ(ToHex(header.view()) + ToHex(m.payload), v["mac_input_hex"].get<std::string>()) << v["name"];
    const auto& key = *std::find_if(keys.begin(), keys.end(), [&](const Key& k) { return k.key_id == m.key_id; });
    std::array<std::uint8_t, kMacBytes> mac{};
    ASSERT_TRUE(ComputeMac(key.secret, binding, m.version, m.key_id, m.sequence, m.utime_us, m.payload, mac));
    EXPECT_EQ(ToHex(mac), v["mac_hex"].get<std::string>()) << v["name"];
  }
}

TEST(SetpointAuth, SessionsGiveExpectedVerdicts) {
  for (const auto& session : Vectors()["sessions"]) {
    auto verifier = MakeVerifier(session.contains("binding") ? BindingFromJson(session["binding"]) : VectorBinding());
    ASSERT_NE(verifier, nullptr);
    std::int64_t rejected = 0;
    for (const auto& step : session["steps"]) {
      const OwnedMessage m = OwnedMessage::FromJson(step["message"]);
      const Verdict verdict = verifier->Verify(m.View(), step["now_us"].get<std::int64_t>());
      EXPECT_EQ(VerdictName(verdict), step["expect"].get<std::string>()) << session["name"] << ": " << step["note"];
      if (verdict != Verdict::kAccepted) {
        ++rejected;
        EXPECT_EQ(verifier->counters().last_rejection, verdict);
      }
    }
    EXPECT_EQ(verifier->counters().rejected(), rejected) << session["name"];
    EXPECT_EQ(verifier->counters().accepted() + rejected, static_cast<std::int64_t>(session["steps"].size()));
  }
}

// every single-bit change of an authenticated message (fields, payload, MAC) is rejected
TEST(SetpointAuth, EveryBitFlipIsRejected) {
  const OwnedMessage genuine = OwnedMessage::FromJson(Vectors()["mac_vectors"][0]);
  const std::int64_t now = genuine.utime_us;
  auto check = [&](const OwnedMessage& m, const std::string& what) {
    auto verifier = MakeVerifier();
    EXPECT_NE(verifier->Verify(m.View(), now), Verdict::kAccepted) << what;
  };
  for (std::size_t byte = 0; byte < genuine.payload.size(); ++byte) {
    for (int bit = 0; bit < 8; ++bit) {
      OwnedMessage m = genuine;
      m.payload[byte] ^= static_cast<std::uint8_t>(1u << bit);
      check(m, "payload byte " + std::to_string(byte));
    }
  }
  for (std::size_t byte = 0; byte < kMacBytes; ++byte) {
    OwnedMessage m = genuine;
    m.mac[byte] ^= 0x10;
    check(m, "mac byte " + std::to_string(byte));
  }
  for (int bit = 0; bit < 64; ++bit) {
    OwnedMessage m = genuine;
    m.sequence ^= std::int64_t{1} << bit;
    check(m, "sequence bit " + std::to_string(bit));
    m = genuine;
    m.utime_us ^= std::int64_t{1} << bit;
    check(m, "utime bit " + std::to_string(bit));
  }
  OwnedMessage truncated = genuine;
  truncated.payload.pop_back();
  check(truncated, "payload one byte short");
  OwnedMessage v1 = genuine;
  v1.version = 1;
  check(v1, "version 1");

  // the same message at a verifier of any other binding: every bit of the binding counts
  const Binding own = VectorBinding();
  auto check_binding = [&](const Binding& b, const std::string& what) {
    auto verifier = MakeVerifier(b);
    EXPECT_EQ(verifier->Verify(genuine.View(), now), Verdict::kBadMac) << what;
  };
  for (const Purpose p : {Purpose::kCommand, Purpose::kState, Purpose::kStatus}) {
    Binding b = own;
    b.purpose = p;
    check_binding(b, "purpose " + std::string(PurposeTag(p)));
  }
  for (std::size_t i = 0; i < own.hand_id.size(); ++i) {
    Binding b = own;
    b.hand_id[i] = b.hand_id[i] == 'x' ? 'y' : 'x';
    check_binding(b, "hand id byte " + std::to_string(i));
  }
  Binding longer_hand = own;
  longer_hand.hand_id += "0";
  check_binding(longer_hand, "hand id one longer");
  for (std::size_t i = 0; i < own.channel.size(); ++i) {
    Binding b = own;
    b.channel[i] = b.channel[i] == 'X' ? 'Y' : 'X';
    check_binding(b, "channel byte " + std::to_string(i));
  }
  for (int bit = 0; bit < 64; ++bit) {
    Binding b = own;
    b.payload_type ^= std::uint64_t{1} << bit;
    check_binding(b, "payload type bit " + std::to_string(bit));
  }

  auto verifier = MakeVerifier();
  EXPECT_EQ(verifier->Verify(genuine.View(), now), Verdict::kAccepted);
}

// allegro-fw's own signer (state and status): what it signs verifies at a verifier of the same
// binding only, with strictly increasing sequences, and its MAC is ComputeMac's (vector-tested)
TEST(SetpointAuth, SignerOutputVerifiesForItsBindingOnly) {
  const auto keys = VectorKeys();
  Binding state = VectorBinding();
  state.purpose = Purpose::kState;
  state.channel = "ALLEGRO_STATE_SIGNED";
  std::string error;
  auto signer = Signer::Create(keys[0], state, &error);
  ASSERT_NE(signer, nullptr) << error;
  const Bytes payload = FromHex(Vectors()["mac_vectors"][0]["payload_hex"].get<std::string>());
  auto own = MakeVerifier(state);
  auto other = MakeVerifier(VectorBinding());  // the setpoint binding of the same hand and key
  const std::int64_t t = 1'765'000'000'000'000;
  std::int64_t last = 0;
  for (int i = 0; i < 3; ++i) {
    Signer::Signature sig;
    ASSERT_TRUE(signer->Sign(payload, t, &sig));  // the same microsecond three times
    EXPECT_GT(sig.sequence, last);
    last = sig.sequence;
    std::array<std::uint8_t, kMacBytes> mac{};
    ASSERT_TRUE(ComputeMac(keys[0].secret, state, kVersion, keys[0].key_id, sig.sequence, t, payload, mac));
    EXPECT_EQ(mac, sig.mac);
    const SignedMessage m{kVersion, keys[0].key_id, sig.sequence, t, payload, sig.mac};
    EXPECT_EQ(own->Verify(m, t), Verdict::kAccepted);
    EXPECT_EQ(other->Verify(m, t), Verdict::kBadMac);
  }
  Signer::Signature sig;
  EXPECT_FALSE(signer->Sign(Bytes(kMaxPayloadBytes + 1), t, &sig));
  state.hand_id = "";
  EXPECT_EQ(Signer::Create(keys[0], state, &error), nullptr);
  EXPECT_NE(error.find("hand id"), std::string::npos);
}

TEST(SetpointAuth, KeyFiles) {
  for (const auto& v : Vectors()["key_files"]) {
    std::vector<Key> keys;
    std::string error;
    const bool ok = ParseKeyFile(v["text"].get<std::string>(), &keys, &error);
    if (v.contains("key_ids")) {
      ASSERT_TRUE(ok) << v["name"] << ": " << error;
      ASSERT_EQ(keys.size(), v["key_ids"].size());
      for (std::size_t i = 0; i < keys.size(); ++i) EXPECT_EQ(keys[i].key_id, v["key_ids"][i].get<std::uint32_t>());
      EXPECT_EQ(keys[0].secret, VectorKeys()[0].secret);
    } else {
      EXPECT_FALSE(ok) << v["name"];
      EXPECT_NE(error.find(v["error_contains"].get<std::string>()), std::string::npos) << v["name"] << ": " << error;
    }
  }
}

TEST(SetpointAuth, CreateRejectsBadKeySets) {
  std::string error;
  const Binding b = VectorBinding();
  EXPECT_EQ(Verifier::Create({}, b, {}, &error), nullptr);
  EXPECT_NE(error.find("keys"), std::string::npos);

  std::vector<Key> short_key{{1, Bytes(kMinKeyBytes - 1, 0xab)}};
  EXPECT_EQ(Verifier::Create(short_key, b, {}, &error), nullptr);
  EXPECT_NE(error.find("key 1"), std::string::npos);

  std::vector<Key> dup{{2, Bytes(32, 1)}, {2, Bytes(32, 2)}};
  EXPECT_EQ(Verifier::Create(dup, b, {}, &error), nullptr);
  EXPECT_NE(error.find("duplicate"), std::string::npos);

  std::vector<Key> many;
  for (std::uint32_t i = 0; i <= kMaxKeys; ++i) many.push_back({i, Bytes(32, 3)});
  EXPECT_EQ(Verifier::Create(many, b, {}, &error), nullptr);

  EXPECT_EQ(Verifier::Create(VectorKeys(), b, {0}, &error), nullptr);
  EXPECT_NE(error.find("window"), std::string::npos);
}

TEST(SetpointAuth, CreateRejectsBadBindings) {
  std::string error;
  for (const std::string& hand : {std::string(), std::string(kMaxHandIdBytes + 1, 'h'), std::string("right 1"),
                                  std::string("right\n1"), std::string("r\xc3\xa9")}) {
    Binding b = VectorBinding();
    b.hand_id = hand;
    EXPECT_EQ(Verifier::Create(VectorKeys(), b, {}, &error), nullptr) << hand;
    EXPECT_NE(error.find("hand id"), std::string::npos) << error;
  }
  Binding longest = VectorBinding();
  longest.hand_id = std::string(kMaxHandIdBytes, 'h');
  longest.channel = std::string(kMaxChannelBytes, 'C');
  EXPECT_NE(Verifier::Create(VectorKeys(), longest, {}, &error), nullptr) << error;
  EXPECT_EQ(EncodeMacHeader(longest, kVersion, 1, 2, 3, 4).size, kMaxHeaderBytes);
  for (const std::string& channel : {std::string(), std::string(kMaxChannelBytes + 1, 'C')}) {
    Binding b = VectorBinding();
    b.channel = channel;
    EXPECT_EQ(Verifier::Create(VectorKeys(), b, {}, &error), nullptr) << channel;
    EXPECT_NE(error.find("channel"), std::string::npos) << error;
  }
}

// Verify() itself allocates nothing; libcrypto does so only on the MAC path (OpenSSL 3.0
// re-initialising an HMAC context duplicates a digest context: 2 allocations per message).
TEST(SetpointAuth, VerifyAllocation) {
  ASSERT_TRUE(g_crypto_hooked) << "libcrypto allocated before the test hooks were installed";
  auto verifier = MakeVerifier();
  std::vector<OwnedMessage> steps;
  std::vector<std::int64_t> now;
  for (const auto& step : Vectors()["sessions"][0]["steps"]) {
    steps.push_back(OwnedMessage::FromJson(step["message"]));
    now.push_back(step["now_us"].get<std::int64_t>());
  }
  OwnedMessage unknown_key = steps[0];
  unknown_key.key_id = 999;

  const long new_before = g_new_count;
  const long crypto_before = g_crypto_count;
  EXPECT_EQ(verifier->Verify(unknown_key.View(), now[0]), Verdict::kUnknownKey);
  EXPECT_EQ(verifier->Verify(steps[0].View(), now[0] - 10'000'000), Verdict::kFromFuture);
  const long crypto_early = g_crypto_count - crypto_before;
  for (std::size_t i = 0; i < steps.size(); ++i) verifier->Verify(steps[i].View(), now[i]);
  const long crypto_total = g_crypto_count - crypto_before;
  EXPECT_EQ(g_new_count - new_before, 0) << "Verify allocated with operator new";
  EXPECT_EQ(crypto_early, 0) << "cheap rejections must not reach libcrypto";
  // 12 steps, 2 replays rejected before the MAC: at most 2 libcrypto allocations per MAC
  EXPECT_LE(crypto_total, 2 * 10);
}

TEST(SetpointAuth, LcmUrlReachesNetwork) {
  EXPECT_FALSE(LcmUrlReachesNetwork("udpm://239.255.76.67:7667?ttl=0"));
  EXPECT_FALSE(LcmUrlReachesNetwork("udpm://239.255.76.67:7667"));  // LCM's default ttl is 0
  EXPECT_FALSE(LcmUrlReachesNetwork("udpm://239.255.76.67:7667?recv_buf_size=2097152&ttl=0"));
  EXPECT_FALSE(LcmUrlReachesNetwork("memq://"));
  EXPECT_FALSE(LcmUrlReachesNetwork("file:///tmp/x.lcmlog?mode=r"));
  EXPECT_FALSE(LcmUrlReachesNetwork(""));
  EXPECT_FALSE(LcmUrlReachesNetwork("tcpq://127.0.0.1:7700"));
  EXPECT_FALSE(LcmUrlReachesNetwork("tcpq://localhost:7700"));
  EXPECT_TRUE(LcmUrlReachesNetwork("udpm://239.255.76.67:7667?ttl=1"));
  EXPECT_TRUE(LcmUrlReachesNetwork("udpm://239.255.76.67:7667?ttl=0&ttl=2"));
  EXPECT_TRUE(LcmUrlReachesNetwork("udpm://239.255.76.67:7667?ttl=x"));
  EXPECT_TRUE(LcmUrlReachesNetwork("tcpq://10.0.0.5:7700"));
  EXPECT_TRUE(LcmUrlReachesNetwork("mpudpm://239.255.76.67:7667"));
  EXPECT_TRUE(LcmUrlReachesNetwork("garbage"));
}

TEST(SetpointAuth, VerdictNamesAreDistinct) {
  std::vector<std::string_view> names;
  for (std::size_t i = 0; i < kVerdictCount; ++i) {
    const auto name = VerdictName(static_cast<Verdict>(i));
    EXPECT_NE(name, "unknown");
    EXPECT_EQ(std::count(names.begin(), names.end(), name), 0);
    names.push_back(name);
  }
}

}  // namespace
}  // namespace allegro::auth
