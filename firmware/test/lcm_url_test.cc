#include "lcm_url.h"

#include <gtest/gtest.h>

namespace allegro {
namespace {

constexpr const char* kConfigured = "udpm://239.255.76.67:7667?ttl=0";

TEST(LcmUrl, FlagThenEnvironmentThenConfiguration) {
  EXPECT_EQ(EffectiveLcmUrl("memq://", "udpm://239.255.76.67:7668?ttl=0", kConfigured), "memq://");
  EXPECT_EQ(EffectiveLcmUrl("", "udpm://239.255.76.67:7668?ttl=0", kConfigured), "udpm://239.255.76.67:7668?ttl=0");
  EXPECT_EQ(EffectiveLcmUrl("", nullptr, kConfigured), kConfigured);
  EXPECT_EQ(EffectiveLcmUrl("", "", kConfigured), kConfigured);  // an empty variable is no variable
}

}  // namespace
}  // namespace allegro
