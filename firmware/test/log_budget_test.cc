// LogBudget: at most N lines per second from one path, the rest counted for the next line.
#include "log_budget.h"

#include <gtest/gtest.h>

namespace allegro {
namespace {

constexpr std::int64_t kSecondNs = 1'000'000'000;

TEST(LogBudget, AllowsNLinesPerSecondAndCountsTheRest) {
  LogBudget budget(2);
  const std::int64_t t0 = 5 * kSecondNs;
  EXPECT_TRUE(budget.Allow(t0));
  EXPECT_TRUE(budget.Allow(t0 + 1));
  for (int i = 0; i < 7; ++i) EXPECT_FALSE(budget.Allow(t0 + 2 + i));
  EXPECT_EQ(budget.TakeSuppressed(), 7);
  EXPECT_EQ(budget.TakeSuppressed(), 0) << "taken: reset";
  // a second later the budget is full again
  EXPECT_FALSE(budget.Allow(t0 + kSecondNs - 1));
  EXPECT_TRUE(budget.Allow(t0 + kSecondNs));
  EXPECT_TRUE(budget.Allow(t0 + kSecondNs + 1));
  EXPECT_FALSE(budget.Allow(t0 + kSecondNs + 2));
  EXPECT_EQ(budget.TakeSuppressed(), 2);
}

TEST(LogBudget, TheFirstLineAlwaysGoesOut) {
  LogBudget budget(1);
  EXPECT_TRUE(budget.Allow(0));
  EXPECT_FALSE(budget.Allow(0));
}

}  // namespace
}  // namespace allegro
