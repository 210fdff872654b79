#include "timing_stats.h"

#include <gtest/gtest.h>

namespace allegro {
namespace {

TEST(TimingStats, EmptyWindowIsZero) {
  TimingWindow w;
  const TimingSummary s = w.TakeSummary();
  EXPECT_EQ(s.count, 0u);
  EXPECT_EQ(s.max_us, 0.0f);
}

TEST(TimingStats, MinMeanMaxP99) {
  TimingWindow w;
  for (int i = 1; i <= 200; ++i) w.Add(static_cast<float>(i));
  const TimingSummary s = w.TakeSummary();
  EXPECT_EQ(s.count, 200u);
  EXPECT_EQ(s.min_us, 1.0f);
  EXPECT_EQ(s.max_us, 200.0f);
  EXPECT_FLOAT_EQ(s.mean_us, 100.5f);
  EXPECT_EQ(s.p99_us, 198.0f);           // nearest rank: ceil(0.99 * 200) = 198th value
  EXPECT_EQ(w.TakeSummary().count, 0u);  // taking the summary clears the window
}

TEST(TimingStats, SmallWindowP99IsTheMax) {
  TimingWindow w;
  for (float v : {3.0f, 1.0f, 2.0f}) w.Add(v);
  EXPECT_EQ(w.TakeSummary().p99_us, 3.0f);
}

TEST(TimingStats, OverflowStillCountsExtremes) {
  TimingWindow w;
  for (std::size_t i = 0; i < TimingWindow::kCapacity + 10; ++i) w.Add(1.0f);
  w.Add(50.0f);
  const TimingSummary s = w.TakeSummary();
  EXPECT_EQ(s.count, TimingWindow::kCapacity + 11);
  EXPECT_EQ(s.max_us, 50.0f);
}

}  // namespace
}  // namespace allegro
