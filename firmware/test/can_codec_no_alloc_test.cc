// allegro_codec performs no heap allocation: malloc and operator new are replaced by counting
// versions for this binary, and the count must not move while every message type is decoded and
// encoded, through SocketCAN conversion and the torque helpers.
#include <gtest/gtest.h>

#include <atomic>
#include <cstdlib>
#include <new>

#include "can_codec.h"

namespace {
std::atomic<long> g_allocations{0};
std::atomic<bool> g_counting{false};
}  // namespace

extern "C" void* __libc_malloc(std::size_t);
extern "C" void* malloc(std::size_t size) {
  if (g_counting.load(std::memory_order_relaxed)) g_allocations.fetch_add(1, std::memory_order_relaxed);
  return __libc_malloc(size);
}
void* operator new(std::size_t size) {
  if (g_counting.load(std::memory_order_relaxed)) g_allocations.fetch_add(1, std::memory_order_relaxed);
  void* p = __libc_malloc(size == 0 ? 1 : size);
  if (p == nullptr) throw std::bad_alloc();
  return p;
}
void operator delete(void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }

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
