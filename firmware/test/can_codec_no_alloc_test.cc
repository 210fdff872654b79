// allegro_codec performs no heap allocation: malloc and operator new are replaced by counting
// versions for this binary, and the count must not move while every message type is decoded and
// encoded, through SocketCAN conversion and the torque helpers.
#include <gtest/gtest.h>

#include <cstdlib>

#include "alloc_counter.h"
#include "can_codec.h"

namespace allegro::can {
namespace {

TEST(CanCodecNoAllocation, CounterWorks) {
  g_allocations = 0;
  g_counting = true;
  void* volatile p = std::malloc(16);
  g_counting = false;
  std::free(p);
  EXPECT_EQ(g_allocations.load(), 1);
}

TEST(CanCodecNoAllocation, EveryIdDlcAndDirection) {
  long decoded = 0;
  g_allocations = 0;
  g_counting = true;
  for (std::uint32_t id = 0; id <= kMaxStandardId; ++id)
    for (int rtr = 0; rtr < 2; ++rtr)
      for (std::uint8_t dlc = 0; dlc <= 8; ++dlc) {
        Frame f;
        f.id = id;
        f.rtr = rtr != 0;
        f.dlc = dlc;
        ::can_frame raw;
        ToSocketCan(f, &raw);
        Frame back;
        Message m;
        if (FromSocketCan(raw, &back) == Status::kOk && Decode(back, &m) == Status::kOk) {
          ++decoded;
          Frame again;
          (void)Encode(m, &again);
          (void)MessageName(m);
        }
      }
  for (int finger = 0; finger < kNumFingers; ++finger) {
    Frame f;
    (void)EncodeTorqueNm(0, finger, {0.1, -0.2, 5.0, -5.0}, kDefaultPwmPerNm, &f);
    (void)EncodeTorquePwm(1, finger, {100, -100, 100000, -100000}, &f);
    std::int16_t c = 0;
    (void)RadToCounts(0.5 * finger, &c);
  }
  g_counting = false;
  EXPECT_GT(decoded, 0);
  EXPECT_EQ(g_allocations.load(), 0);
}

}  // namespace
}  // namespace allegro::can
