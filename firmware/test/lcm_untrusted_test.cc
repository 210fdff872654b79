// DecodeUntrusted: every way a packet can fail is named, nothing throws, a valid one decodes.
#include "lcm_untrusted.h"

#include <gtest/gtest.h>

#include <vector>

#include "allegro_lcm/lcmt_allegro_control.hpp"
#include "allegro_lcm/lcmt_allegro_state.hpp"

namespace allegro {
namespace {

std::vector<std::uint8_t> EncodedControl(const std::string& sender) {
  allegro_lcm::lcmt_allegro_control m;
  m.utime = 1;
  m.sequence = 2;
  m.sender = sender;
  m.command = allegro_lcm::lcmt_allegro_control::COMMAND_HOLD;
  std::vector<std::uint8_t> b(static_cast<std::size_t>(m.getEncodedSize()));
  m.encode(b.data(), 0, static_cast<int>(b.size()));
  return b;
}

TEST(DecodeUntrusted, ValidMessageDecodes) {
  allegro_lcm::lcmt_allegro_control m;
  ASSERT_EQ(DecodeUntrusted(EncodedControl("ctl"), 1024, &m), DecodeStatus::kOk);
  EXPECT_EQ(m.sender, "ctl");
  EXPECT_EQ(m.command, allegro_lcm::lcmt_allegro_control::COMMAND_HOLD);
}

TEST(DecodeUntrusted, EachFailureIsNamed) {
  allegro_lcm::lcmt_allegro_control m;
  std::vector<std::uint8_t> b = EncodedControl("ctl");
  EXPECT_EQ(DecodeUntrusted(std::span(b).first(7), 1024, &m), DecodeStatus::kTooShort);
  EXPECT_EQ(DecodeUntrusted(b, b.size() - 1, &m), DecodeStatus::kTooLong);
  EXPECT_EQ(DecodeUntrusted(std::span(b).first(b.size() - 1), 1024, &m), DecodeStatus::kTruncated);
  std::vector<std::uint8_t> longer = b;
  longer.push_back(0);
  EXPECT_EQ(DecodeUntrusted(longer, 1024, &m), DecodeStatus::kTrailingBytes);
  allegro_lcm::lcmt_allegro_state other;
  EXPECT_EQ(DecodeUntrusted(b, 1024, &other), DecodeStatus::kWrongType);
  // sender length 0 and negative: lcm-gen's decoder throws std::length_error
  for (const std::uint8_t fill : {std::uint8_t{0x00}, std::uint8_t{0xff}}) {
    std::vector<std::uint8_t> bad = b;
    for (std::size_t i = 24; i < 28; ++i) bad[i] = fill;
    EXPECT_EQ(DecodeUntrusted(bad, 1024, &m), DecodeStatus::kBadLength) << int{fill};
  }
  EXPECT_EQ(DecodeStatusName(DecodeStatus::kBadLength), "bad_length");
}

TEST(DecodeUntrusted, StringLengthIsCheckedBeforeTheDecoder) {
  EXPECT_EQ(StringLengthOffset<&allegro_lcm::lcmt_allegro_control::sender>(), 24u);  // fingerprint, utime, sequence
  allegro_lcm::lcmt_allegro_control m;
  const std::vector<std::uint8_t> b = EncodedControl("ctl");
  // INT32_MIN wraps in lcm-gen's `length - 1` to a 2 GiB copy; the pre-check refuses it, and
  // every other length that does not fit
  for (const std::uint32_t len : {0x80000000u, 0u, 0xffffffffu, 100u}) {
    std::vector<std::uint8_t> bad = b;
    for (int i = 0; i < 4; ++i) bad[24 + static_cast<std::size_t>(i)] = static_cast<std::uint8_t>(len >> (24 - 8 * i));
    EXPECT_EQ(DecodeUntrusted<&allegro_lcm::lcmt_allegro_control::sender>(bad, 1024, &m), DecodeStatus::kBadLength)
        << len;
  }
  EXPECT_EQ(DecodeUntrusted<&allegro_lcm::lcmt_allegro_control::sender>(b, 1024, &m), DecodeStatus::kOk);
}

}  // namespace
}  // namespace allegro
