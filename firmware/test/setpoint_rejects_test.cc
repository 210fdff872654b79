// SetpointRejects: the one count of refused setpoints and the newest refusal, recorded by the LCM
// input and by the loop from two threads.
#include "setpoint_rejects.h"

#include <gtest/gtest.h>

#include <thread>

namespace allegro {
namespace {

TEST(SetpointRejects, CountsEveryRefusalAndKeepsTheNewestReasonWithItsAuthCode) {
  SetpointRejects r;
  EXPECT_EQ(r.Read().count, 0);
  EXPECT_EQ(r.Read().reason, RejectReason::kNone);
  EXPECT_EQ(r.Read().auth_code, auth_reject::kNone);
  r.Record(RejectReason::kDecodeError, auth_reject::kUnauthenticated);
  EXPECT_EQ(r.Read().count, 1);
  EXPECT_EQ(r.Read().reason, RejectReason::kDecodeError);
  EXPECT_EQ(r.Read().auth_code, auth_reject::kUnauthenticated);
  // a refusal that is not about authentication clears the auth code: the pair is the newest one
  r.Record(RejectReason::kWrongSession);
  EXPECT_EQ(r.Read().count, 2);
  EXPECT_EQ(r.Read().reason, RejectReason::kWrongSession);
  EXPECT_EQ(r.Read().auth_code, auth_reject::kNone);
  // every auth code of lcmt_signed_setpoint survives the packing, negative ones too
  for (std::int8_t code : {auth_reject::kMalformedEnvelope, auth_reject::kPayloadNotSetpoint, std::int8_t{8}}) {
    r.Record(RejectReason::kDecodeError, code);
    EXPECT_EQ(r.Read().auth_code, code);
    EXPECT_EQ(r.Read().reason, RejectReason::kDecodeError);
  }
}

TEST(SetpointRejects, TwoRecordingThreadsLoseNoCountAndNeverMixAPair) {
  SetpointRejects r;
  constexpr int kEach = 100'000;
  std::thread lcm([&] {
    for (int i = 0; i < kEach; ++i) r.Record(RejectReason::kDecodeError, auth_reject::kUnauthenticated);
  });
  std::thread loop([&] {
    for (int i = 0; i < kEach; ++i) r.Record(RejectReason::kWrongSession);
  });
  // a reader meanwhile only ever sees one of the two pairs
  for (int i = 0; i < 10'000; ++i) {
    const SetpointRejects::View v = r.Read();
    if (v.reason == RejectReason::kDecodeError) {
      ASSERT_EQ(v.auth_code, auth_reject::kUnauthenticated);
    } else if (v.reason == RejectReason::kWrongSession) {
      ASSERT_EQ(v.auth_code, auth_reject::kNone);
    } else {
      ASSERT_EQ(v.reason, RejectReason::kNone);
      ASSERT_EQ(v.count, 0);
    }
  }
  lcm.join();
  loop.join();
  EXPECT_EQ(r.Read().count, 2 * kEach);
}

}  // namespace
}  // namespace allegro
