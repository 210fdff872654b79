// The start-up and shut-down sequences of hand_session.h against a fake V4 (fake_hand.h): the
// frames in their order, the identity, the retries, the refusal of another hardware version.
#include "hand_session.h"

#include <gtest/gtest.h>

#include <variant>
#include <vector>

#include "fake_hand.h"

namespace allegro {
namespace {

using testing::FakeHand;

BusConfig QuickBus() {
  BusConfig bus;
  bus.startup_reply_timeout_ms = 20;  // only the unanswered requests wait this long
  bus.startup_retries = 2;
  return bus;
}

template <typename T>
int Count(const std::vector<can::Message>& sent) {
  int n = 0;
  for (const can::Message& m : sent) n += std::holds_alternative<T>(m.payload) ? 1 : 0;
  return n;
}

int Requests(const std::vector<can::Message>& sent, can::RequestTarget target) {
  int n = 0;
  for (const can::Message& m : sent) {
    const auto* r = std::get_if<can::Request>(&m.payload);
    n += r != nullptr && r->target == target ? 1 : 0;
  }
  return n;
}

TEST(HandSession, StartUpSendsServoOffInformationSerialThenSetPeriodicRead) {
  FakeHand hand;
  const BusConfig bus = QuickBus();
  const HandIdentity id = StartHandSession(hand, bus);
  ASSERT_TRUE(id.information.has_value());
  EXPECT_EQ(id.information->hardware_version >> 8, 4);
  EXPECT_EQ(SerialText(id), "SAH040R1234");

  const std::vector<can::Message> sent = hand.Sent();
  ASSERT_EQ(sent.size(), 4u);
  EXPECT_TRUE(std::holds_alternative<can::ServoOff>(sent[0].payload));
  EXPECT_EQ(std::get<can::Request>(sent[1].payload).target, can::RequestTarget::kInformation);
  EXPECT_EQ(std::get<can::Request>(sent[2].payload).target, can::RequestTarget::kSerial);
  const auto& period = std::get<can::SetPeriod>(sent[3].payload);
  EXPECT_EQ(period.position_ms, bus.position_period_ms);
  EXPECT_EQ(period.imu_ms, 0);
  EXPECT_EQ(period.temperature_ms, bus.temperature_period_ms);
  EXPECT_FALSE(period.has_status);  // DLC 6, as the vendor drivers
  EXPECT_TRUE(hand.streaming());
  EXPECT_FALSE(hand.servo_on()) << "idle is servo off: Servo ON only when the operator arms";
}

TEST(HandSession, UnansweredRequestsAreRetriedAndStartUpGoesOn) {
  FakeHand hand({.answer_information = false, .answer_serial = false});
  const BusConfig bus = QuickBus();
  const HandIdentity id = StartHandSession(hand, bus);
  EXPECT_FALSE(id.information.has_value());
  EXPECT_EQ(SerialText(id), "unknown");
  const std::vector<can::Message> sent = hand.Sent();
  EXPECT_EQ(Requests(sent, can::RequestTarget::kInformation), bus.startup_retries + 1);
  EXPECT_EQ(Requests(sent, can::RequestTarget::kSerial), bus.startup_retries + 1);
  // the configured V4 scaling is used: the stream is still requested
  EXPECT_TRUE(std::holds_alternative<can::SetPeriod>(sent.back().payload));
  EXPECT_TRUE(hand.streaming());
}

TEST(HandSession, AnotherHardwareVersionIsRefusedBeforeTheStream) {
  FakeHand hand({.hardware_version = 0x0300});
  BusConfig bus = QuickBus();
  EXPECT_THROW(StartHandSession(hand, bus), HandMismatch);
  EXPECT_EQ(Count<can::SetPeriod>(hand.Sent()), 0);
  EXPECT_FALSE(hand.streaming());

  FakeHand allowed({.hardware_version = 0x0300});
  bus.require_v4 = false;
  const HandIdentity id = StartHandSession(allowed, bus);
  EXPECT_EQ(id.information->hardware_version >> 8, 3);
  EXPECT_TRUE(allowed.streaming());
}

TEST(HandSession, ShutDownZeroesTorqueStopsTheStreamAndTurnsTheServosOff) {
  FakeHand hand;
  const BusConfig bus = QuickBus();
  StartHandSession(hand, bus);
  const std::size_t before = hand.Sent().size();
  EXPECT_TRUE(StopHandSession(hand, bus));
  const std::vector<can::Message> sent = hand.Sent();
  ASSERT_EQ(sent.size(), before + 6);
  for (std::size_t f = 0; f < 4; ++f) {
    const auto& t = std::get<can::Torque>(sent[before + f].payload);
    EXPECT_EQ(t.finger, f);
    EXPECT_EQ(t.pwm, (std::array<std::int16_t, 4>{0, 0, 0, 0}));
  }
  EXPECT_EQ(std::get<can::SetPeriod>(sent[before + 4].payload), can::SetPeriod{});
  EXPECT_TRUE(std::holds_alternative<can::ServoOff>(sent[before + 5].payload));
  EXPECT_FALSE(hand.streaming());
  EXPECT_FALSE(hand.servo_on());
}

TEST(HandSession, AStartUpFrameThatCannotBeSentNamesTheInterface) {
  FakeHand hand;
  hand.RefuseSends(true);
  try {
    StartHandSession(hand, QuickBus());
    FAIL() << "start-up went on without its frames";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("fake-v4: cannot send Servo OFF"), std::string::npos) << e.what();
  }
  EXPECT_FALSE(StopHandSession(hand, QuickBus()));
}

}  // namespace
}  // namespace allegro
