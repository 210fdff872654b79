// protocol/vectors/lcm_examples.json (encoded with the lcm-gen'd Python types) against the
// lcm-gen'd C++ types: same fingerprint, and every example decodes and re-encodes byte for byte.
// The type list (ALLEGRO_LCM_TYPES) is generated from protocol/lcm/*.lcm by protocol.cmake.
#include <gtest/gtest.h>

#include <cstdint>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <set>
#include <string>
#include <vector>

#include "lcm_examples_types.h"

namespace {

using nlohmann::json;

std::vector<std::uint8_t> FromHex(const std::string& hex) {
  std::vector<std::uint8_t> out(hex.size() / 2);
  for (std::size_t k = 0; k < out.size(); ++k)
    out[k] = static_cast<std::uint8_t>(std::stoul(hex.substr(2 * k, 2), nullptr, 16));
  return out;
}

std::string HashHex(std::int64_t hash) {
  // The fingerprint on the wire is the big-endian 8-byte hash.
  static const char* digits = "0123456789abcdef";
  std::string s;
  const auto u = static_cast<std::uint64_t>(hash);
  for (int shift = 60; shift >= 0; shift -= 4) s.push_back(digits[(u >> shift) & 0xF]);
  return s;
}

template <typename T>
void CheckExample(const json& entry) {
  EXPECT_EQ(HashHex(T::getHash()), entry.at("fingerprint").get<std::string>())
      << "C++ and Python lcm-gen disagree on the fingerprint, or lcm_examples.json is stale";
  const std::vector<std::uint8_t> bytes = FromHex(entry.at("encoded").get<std::string>());
  T msg;
  const int used = msg.decode(bytes.data(), 0, static_cast<int>(bytes.size()));
  ASSERT_EQ(used, static_cast<int>(bytes.size())) << "the C++ type cannot decode the example";
  ASSERT_EQ(msg.getEncodedSize(), used);
  std::vector<std::uint8_t> again(bytes.size());
  ASSERT_EQ(msg.encode(again.data(), 0, static_cast<int>(again.size())), used);
  EXPECT_EQ(again, bytes) << "re-encoding differs";
}

using Checker = void (*)(const json&);

const std::map<std::string, Checker>& Checkers() {
#define ALLEGRO_LCM_CHECKER(name) {"allegro_lcm." #name, &CheckExample<allegro_lcm::name>},
  static const std::map<std::string, Checker> checkers{ALLEGRO_LCM_TYPES(ALLEGRO_LCM_CHECKER)};
#undef ALLEGRO_LCM_CHECKER
  return checkers;
}

json Examples() {
  std::ifstream in(std::string(ALLEGRO_VECTOR_DIR) + "/lcm_examples.json");
  EXPECT_TRUE(in.good());
  json doc = json::parse(in);
  EXPECT_EQ(doc.at("format").get<std::string>(), "allegro-lcm-examples/1");
  return doc;
}

TEST(LcmExamples, EveryTypeHasAnExampleAndViceVersa) {
  const json doc = Examples();
  std::set<std::string> in_examples;
  for (const json& e : doc.at("types")) in_examples.insert(e.at("type").get<std::string>());
  std::set<std::string> in_cpp;
  for (const auto& [name, check] : Checkers()) in_cpp.insert(name);
  EXPECT_EQ(in_examples, in_cpp) << "run protocol/tools/make_lcm_vectors.py after changing protocol/lcm/";
}

TEST(LcmExamples, CppTypesDecodeAndReencodeEveryExample) {
  const json doc = Examples();  // a named value: a range-for over a temporary's member dangles
  ASSERT_FALSE(doc.at("types").empty());
  int checked = 0;
  for (const json& e : doc.at("types")) {
    const auto name = e.at("type").get<std::string>();
    SCOPED_TRACE(name);
    const auto it = Checkers().find(name);
    if (it == Checkers().end()) continue;  // reported by the test above
    it->second(e);
    ++checked;
  }
  EXPECT_EQ(checked, static_cast<int>(doc.at("types").size()));
}

}  // namespace
