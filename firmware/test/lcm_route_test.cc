// UdpmGroup parses the group out of LCM urls; ProbeRoute asks this machine's kernel.
#include "lcm_route.h"

#include <gtest/gtest.h>

namespace allegro {
namespace {

TEST(UdpmGroup, GroupOfEachUrlForm) {
  EXPECT_EQ(UdpmGroup("udpm://239.255.76.67:7667?ttl=0"), "239.255.76.67");
  EXPECT_EQ(UdpmGroup("udpm://239.1.2.3?ttl=0"), "239.1.2.3");
  EXPECT_EQ(UdpmGroup("udpm://239.1.2.4"), "239.1.2.4");
  EXPECT_EQ(UdpmGroup(""), std::string(kLcmDefaultGroup));
  EXPECT_EQ(UdpmGroup("udpm://"), std::string(kLcmDefaultGroup));
  EXPECT_EQ(UdpmGroup("udpm://:7667?ttl=0"), std::string(kLcmDefaultGroup));
  EXPECT_EQ(UdpmGroup("memq://"), std::nullopt);
  EXPECT_EQ(UdpmGroup("tcpq://localhost:7700"), std::nullopt);
}

TEST(ProbeRoute, LoopbackIsViaLoopback) {
  const RouteInfo r = ProbeRoute("127.0.0.1");
  ASSERT_TRUE(r.found) << r.source;
  EXPECT_TRUE(r.via_loopback);
  EXPECT_EQ(r.source, "lo");
}

TEST(ProbeRoute, NotAnAddressIsNamed) {
  const RouteInfo r = ProbeRoute("239.255.76");
  EXPECT_FALSE(r.found);
  EXPECT_FALSE(r.via_loopback);
  EXPECT_NE(r.source.find("not an IPv4 address"), std::string::npos) << r.source;
}

}  // namespace
}  // namespace allegro
