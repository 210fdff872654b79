// The status publisher of status_publisher.h on LCM's in-process memq:// transport: the loop's
// snapshots go out as lcmt_allegro_state / lcmt_allegro_status with the counters of the LCM
// input and the one count of refused setpoints (SetpointRejects), and the final status goes out
// after the stop. Every wait is for a message to arrive (a hang guard, not a time bound).
#include "status_publisher.h"

#include <gtest/gtest.h>

#include <lcm/lcm-cpp.hpp>
#include <optional>
#include <thread>

#include "allegro_lcm/lcmt_allegro_state.hpp"
#include "allegro_lcm/lcmt_allegro_status.hpp"
#include "firmware_config.h"

namespace allegro {
namespace {

class Received {
 public:
  void OnState(const lcm::ReceiveBuffer*, const std::string&, const allegro_lcm::lcmt_allegro_state* m) { state = *m; }
  void OnStatus(const lcm::ReceiveBuffer*, const std::string&, const allegro_lcm::lcmt_allegro_status* m) {
    status = *m;
    ++statuses;
  }
  std::optional<allegro_lcm::lcmt_allegro_state> state;
  std::optional<allegro_lcm::lcmt_allegro_status> status;
  int statuses = 0;
};

class StatusPublisherTest : public ::testing::Test {
 protected:
  void SetUp() override {
    ASSERT_TRUE(lcm_.good());
    lcm_.subscribe(config_.lcm.state_channel, &Received::OnState, &received_);
    lcm_.subscribe(config_.lcm.status_channel, &Received::OnStatus, &received_);
  }
  void Start() {
    thread_ = std::thread([this] { publisher_.Run(); });
  }
  void Stop() {
    shared_.stop = true;
    sem_post(&shared_.wake_publisher);
    thread_.join();
  }
  // handles messages until `done` holds; false after 600 empty waits of 100 ms (a hang guard)
  template <typename F>
  bool HandleUntil(F done) {
    for (int idle = 0; !done() && idle < 600;) {
      if (lcm_.handleTimeout(100) <= 0) ++idle;
    }
    return done();
  }
  void Snapshots(FwState state, std::int64_t sequence) {
    StateSnapshot st;
    st.sequence = sequence;
    shared_.state_out.Write(st);
    StatusSnapshot s;
    s.state = state;
    s.cycles = sequence;
    s.setpoints_accepted = 3;
    shared_.status_out.Write(s);
    sem_post(&shared_.wake_publisher);
  }

  FirmwareConfig config_;
  lcm::LCM lcm_{"memq://"};
  ShellShared shared_;
  StatusPublisher publisher_{config_, shared_, lcm_, nullptr, nullptr};
  Received received_;
  std::thread thread_;
};

TEST_F(StatusPublisherTest, TheSnapshotsGoOutWithTheOneCountOfRefusedSetpoints) {
  // refused by the LCM input (one of them by authentication) and by the loop's hand-over guard
  shared_.setpoint_rejects.Record(RejectReason::kNonFinite);
  shared_.setpoint_rejects.Record(RejectReason::kDecodeError, auth_reject::kUnauthenticated);
  shared_.setpoint_rejects.Record(RejectReason::kWrongSession);
  shared_.lcm_malformed[static_cast<std::size_t>(LcmInputChannel::kControl)] = 7;
  Start();
  Snapshots(FwState::kArmed, 1);
  ASSERT_TRUE(HandleUntil([&] { return received_.status && received_.state; }));
  const allegro_lcm::lcmt_allegro_status& s = *received_.status;
  EXPECT_EQ(s.state, allegro_lcm::lcmt_allegro_status::STATE_ARMED);
  EXPECT_EQ(s.cycles, 1);
  EXPECT_EQ(s.setpoints_accepted, 3);
  EXPECT_EQ(s.setpoints_rejected, 3);
  EXPECT_EQ(s.last_reject_code, allegro_lcm::lcmt_allegro_status::REJECT_WRONG_SESSION);
  EXPECT_EQ(s.last_reject_reason, RejectReasonName(RejectReason::kWrongSession));
  EXPECT_EQ(s.malformed_control, 7);
  EXPECT_EQ(received_.state->sequence, 1);

  // the newest refusal is an authentication one: the status names it as such
  shared_.setpoint_rejects.Record(RejectReason::kDecodeError, auth_reject::kUnauthenticated);
  received_.status.reset();
  Snapshots(FwState::kArmed, 2);
  ASSERT_TRUE(HandleUntil([&] { return received_.status.has_value(); }));
  EXPECT_EQ(received_.status->setpoints_rejected, 4);
  EXPECT_EQ(received_.status->last_reject_code, allegro_lcm::lcmt_allegro_status::REJECT_AUTH);
  EXPECT_EQ(received_.status->last_reject_reason, auth_reject::Name(auth_reject::kUnauthenticated));
  Stop();
}

TEST_F(StatusPublisherTest, TheFinalStatusGoesOutAfterTheStop) {
  Start();
  Snapshots(FwState::kIdle, 1);
  ASSERT_TRUE(HandleUntil([&] { return received_.status.has_value(); }));
  // written just before the stop, as the loop's shut-down status is
  shared_.stop = true;
  StatusSnapshot last;
  last.state = FwState::kShutdown;
  shared_.status_out.Write(last);
  sem_post(&shared_.wake_publisher);
  thread_.join();
  ASSERT_TRUE(HandleUntil([&] { return received_.status->state == allegro_lcm::lcmt_allegro_status::STATE_SHUTDOWN; }));
  EXPECT_EQ(received_.status->setpoints_rejected, 0);
  EXPECT_EQ(received_.status->last_reject_code, allegro_lcm::lcmt_allegro_status::REJECT_NONE);
}

}  // namespace
}  // namespace allegro
