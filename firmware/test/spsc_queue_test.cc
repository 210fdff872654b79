#include "spsc_queue.h"

#include <gtest/gtest.h>

#include <thread>

namespace allegro {
namespace {

TEST(SpscQueue, FifoAndBounded) {
  SpscQueue<int, 4> q;
  int v = 0;
  EXPECT_FALSE(q.Pop(v));
  for (int i = 0; i < 4; ++i) EXPECT_TRUE(q.Push(i));
  EXPECT_FALSE(q.Push(99));  // full: dropped, the caller counts it
  for (int i = 0; i < 4; ++i) {
    ASSERT_TRUE(q.Pop(v));
    EXPECT_EQ(v, i);
  }
  EXPECT_FALSE(q.Pop(v));
}

TEST(SpscQueue, ConcurrentEveryItemOnceInOrder) {
  SpscQueue<int, 16> q;
  constexpr int kItems = 100000;
  std::thread producer([&] {
    for (int i = 0; i < kItems; ++i) {
      while (!q.Push(i)) std::this_thread::yield();
    }
  });
  int expected = 0, v = 0;
  bool in_order = true;
  while (expected < kItems) {
    if (q.Pop(v)) {
      in_order = in_order && v == expected;
      ++expected;
    } else {
      std::this_thread::yield();
    }
  }
  producer.join();
  EXPECT_TRUE(in_order);
}

}  // namespace
}  // namespace allegro
