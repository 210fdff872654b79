#include "latest_slot.h"

#include <gtest/gtest.h>

#include <atomic>
#include <thread>

namespace allegro {
namespace {

struct Big {
  std::int64_t sequence;
  std::int64_t payload[32];  // every element equals sequence: a torn copy would show
};

TEST(LatestSlot, EmptyUntilWritten) {
  LatestSlot<int> slot;
  int v = -1;
  EXPECT_FALSE(slot.Read(v));
  EXPECT_EQ(v, -1);
}

TEST(LatestSlot, LatestWinsAndEachValueIsReadOnce) {
  LatestSlot<int> slot;
  slot.Write(1);
  slot.Write(2);
  slot.Write(3);
  int v = 0;
  ASSERT_TRUE(slot.Read(v));
  EXPECT_EQ(v, 3);
  EXPECT_FALSE(slot.Read(v));
  slot.Write(4);
  ASSERT_TRUE(slot.Read(v));
  EXPECT_EQ(v, 4);
}

TEST(LatestSlot, ConcurrentWriterNeverTearsAndNeverGoesBack) {
  LatestSlot<Big> slot;
  constexpr std::int64_t kWrites = 200000;
  std::atomic<bool> done{false};
  std::thread writer([&] {
    Big b{};
    for (std::int64_t i = 1; i <= kWrites; ++i) {
      b.sequence = i;
      for (auto& p : b.payload) p = i;
      slot.Write(b);
    }
    done = true;
  });
  std::int64_t last = 0;
  Big got{};
  bool torn = false, backwards = false;
  for (;;) {
    const bool finished = done.load();  // read before draining: the last write is then visible
    while (slot.Read(got)) {
      for (auto p : got.payload) torn = torn || p != got.sequence;
      backwards = backwards || got.sequence <= last;
      last = got.sequence;
    }
    if (finished) break;
    std::this_thread::yield();
  }
  writer.join();
  EXPECT_FALSE(torn);
  EXPECT_FALSE(backwards);
  EXPECT_EQ(last, kWrites);  // the final value always gets through
}

}  // namespace
}  // namespace allegro
