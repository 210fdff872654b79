// The control loop of control_loop.h natively against a fake V4 (fake_hand.h), with the real
// LCM input in front of it (lcm_input.h, the handlers allegro-fw subscribes): the hand streams
// from its own thread, the loop runs on another, the test waits for what appears on the bus.
// Every wait is a progress condition with a hang guard, never a time the loop has to beat.
#include "control_loop.h"

#include <gtest/gtest.h>
#include <sys/eventfd.h>
#include <unistd.h>

#include <cmath>
#include <cstdint>
#include <limits>
#include <thread>
#include <variant>
#include <vector>

#include "allegro_lcm/lcmt_allegro_setpoint.hpp"
#include "fake_hand.h"
#include "firmware_config.h"
#include "hand_session.h"
#include "lcm_input.h"

namespace allegro {
namespace {

using testing::FakeHand;
using Sent = std::vector<can::Message>;

// the loop on a thread of its own, stopped through an eventfd as allegro-fw's signalfd stops it
class RunningLoop {
 public:
  RunningLoop(const FirmwareConfig& config, bool arm_at_start, ShellShared& shared, CanBus& bus)
      : loop_(config, arm_at_start, shared, bus), stop_fd_(::eventfd(0, EFD_CLOEXEC)) {
    thread_ = std::thread([this] { loop_.Run(stop_fd_); });
  }
  ~RunningLoop() {
    Stop();
    ::close(stop_fd_);
  }
  void Stop() {
    if (!thread_.joinable()) return;
    const std::uint64_t one = 1;
    (void)!::write(stop_fd_, &one, sizeof(one));
    thread_.join();
  }
  ControlLoop& loop() { return loop_; }

 private:
  ControlLoop loop_;
  int stop_fd_;
  std::thread thread_;
};

class ControlLoopTest : public ::testing::Test {
 protected:
  void SetUp() override {
    config_ = ReadFirmwareConfig(ALLEGRO_CONFIG_DIR "/allegro_v4_right.toml");
    config_.bus.startup_reply_timeout_ms = 20;
    const SetpointLimits& l = config_.controller.setpoint_limits;
    for (int j = 0; j < kNumJoints; ++j)
      q_mid_rad_[static_cast<std::size_t>(j)] = 0.5 * (l.q_lower_rad(j) + l.q_upper_rad(j));
    hand_.SetAngles(q_mid_rad_);
    StartHandSession(hand_, config_.bus);
    shared_.fw_state = static_cast<std::int8_t>(FwState::kIdle);
    start_ = hand_.Sent().size();
  }

  // the torque frames sent since the start-up sequence, and the rest after `from`
  static std::vector<can::Torque> Torques(const Sent& sent, std::size_t from) {
    std::vector<can::Torque> out;
    for (std::size_t i = from; i < sent.size(); ++i) {
      if (const auto* t = std::get_if<can::Torque>(&sent[i].payload)) out.push_back(*t);
    }
    return out;
  }
  template <typename T>
  static std::size_t IndexOf(const Sent& sent, std::size_t from) {
    for (std::size_t i = from; i < sent.size(); ++i) {
      if (std::holds_alternative<T>(sent[i].payload)) return i;
    }
    return sent.size();
  }
  bool WaitForState(FwState state) {
    return hand_.WaitUntil([&](const Sent&) { return shared_.fw_state.load() == static_cast<std::int8_t>(state); });
  }
  // the newest status snapshot the loop handed to the publisher
  StatusSnapshot Status() {
    StatusSnapshot s;
    EXPECT_TRUE(hand_.WaitUntil([&](const Sent&) { return shared_.status_out.Read(s); }));
    return s;
  }

  // a setpoint as the planner sends it, for the current session, through the LCM input
  void DeliverSetpoint(LcmInput& input, std::int64_t sequence, const std::array<double, 16>& q_d_rad, double k_q) {
    allegro_lcm::lcmt_allegro_setpoint m;
    m.sequence = sequence;
    m.session = shared_.session.load();
    m.sender = "test";
    m.num_joints = kNumJoints;
    m.q_d_rad.assign(q_d_rad.begin(), q_d_rad.end());
    m.stiffness_mode = kStiffnessPerJoint;
    m.k_q_nm_per_rad.assign(kNumJoints, k_q);
    m.alpha_nm_per_rad = 0;
    m.gamma.assign(kNumJoints, 0.0);
    m.has_k_d = false;
    m.k_d_nm_s_per_rad.assign(kNumJoints, 0.0);
    m.interpolation_cycles = 1;
    std::vector<std::uint8_t> bytes(static_cast<std::size_t>(m.getEncodedSize()));
    m.encode(bytes.data(), 0, static_cast<int>(bytes.size()));
    lcm::ReceiveBuffer rbuf{bytes.data(), static_cast<std::uint32_t>(bytes.size()), 0};
    input.OnSetpoint(&rbuf, config_.lcm.setpoint_channel);
  }

  FirmwareConfig config_;
  FakeHand hand_;
  ShellShared shared_;
  std::array<double, 16> q_mid_rad_{};
  std::size_t start_{0};
};

TEST_F(ControlLoopTest, IdleSendsZeroTorqueFramesForEveryFingerAndNoServoOn) {
  RunningLoop running(config_, false, shared_, hand_);
  ASSERT_TRUE(hand_.WaitUntil([&](const Sent& s) { return Torques(s, start_).size() >= 40; }));
  running.Stop();
  const Sent sent = hand_.Sent();
  const std::vector<can::Torque> torques = Torques(sent, start_);
  std::array<int, 4> per_finger{};
  for (const can::Torque& t : torques) {
    EXPECT_EQ(t.pwm, (std::array<std::int16_t, 4>{0, 0, 0, 0}));
    ++per_finger[t.finger];
  }
  for (int n : per_finger) EXPECT_GE(n, 9);
  EXPECT_EQ(IndexOf<can::ServoOn>(sent, start_), sent.size());
  EXPECT_EQ(hand_.undecodable_sent(), 0);
}

TEST_F(ControlLoopTest, TheStatusTickCountsTheFrames) {
  RunningLoop running(config_, false, shared_, hand_);
  StatusSnapshot s;
  // the first status goes out at start, the next ones every lcm.status_period_ms
  ASSERT_TRUE(hand_.WaitUntil([&](const Sent&) { return shared_.status_out.Read(s) && s.cycles >= 10; }));
  EXPECT_EQ(s.state, FwState::kIdle);
  // four position frames in every cycle that closed complete; one closed by the deadline (a loaded
  // machine: the fake hand answered late) has fewer, and the newest cycle may still be open
  EXPECT_GE(s.frames_rx, 4 * (s.cycles - s.missed_cycles) - 4) << s.missed_cycles << " of " << s.cycles << " missed";
  EXPECT_GE(s.frames_tx, 4 * s.cycles);
  EXPECT_EQ(s.frames_malformed, 0);
  EXPECT_EQ(s.tx_backpressure, 0);
}

TEST_F(ControlLoopTest, ArmSendsServoOnThenHoldsAndASetpointPullsTheJoint) {
  LcmInput input(config_, shared_, nullptr, nullptr);
  RunningLoop running(config_, false, shared_, hand_);
  ASSERT_TRUE(hand_.WaitUntil([&](const Sent& s) { return !Torques(s, start_).empty(); }));
  ASSERT_TRUE(shared_.commands.Push(Command::kArm));
  ASSERT_TRUE(WaitForState(FwState::kArmed));
  EXPECT_TRUE(hand_.servo_on());
  EXPECT_NE(shared_.session.load(), kNoSession);

  // the index finger's second joint asked 0.2 rad further than measured, at high stiffness: its
  // duty grows positive (the rate limit ramps it in) while the hold's stays near gravity's
  const SetpointLimits& l = config_.controller.setpoint_limits;
  std::array<double, 16> q_d = q_mid_rad_;
  q_d[1] = std::min(q_d[1] + 0.2, l.q_upper_rad(1));
  const double law_pwm = l.k_q_max_nm_per_rad * (q_d[1] - q_mid_rad_[1]) * config_.controller.torque.pwm_per_nm;
  const double expected_pwm = 0.25 * std::min<double>(law_pwm, can::kPwmLimits[0][1]);
  const std::size_t before = hand_.Sent().size();
  std::size_t streamed_at = before;
  std::int64_t sequence = 1;
  DeliverSetpoint(input, sequence, q_d, l.k_q_max_nm_per_rad);
  ASSERT_TRUE(hand_.WaitUntil([&](const Sent& s) {
    for (const can::Torque& t : Torques(s, before)) {
      if (t.finger == 0 && t.pwm[1] > expected_pwm) return true;
    }
    // a planner streams: the same target again every few cycles (a stalled loop may have held)
    if (s.size() >= streamed_at + 16) {
      streamed_at = s.size();
      DeliverSetpoint(input, ++sequence, q_d, l.k_q_max_nm_per_rad);
    }
    return false;
  })) << "no torque frame pulls joint 1 towards the setpoint";
  // the planner falls silent: the setpoint watchdog holds the measured position
  ASSERT_TRUE(WaitForState(FwState::kHold));
  running.Stop();
  const StatusSnapshot s = Status();
  EXPECT_GE(s.setpoints_accepted, 1);
  EXPECT_GE(s.setpoint_timeouts, 1);
  EXPECT_EQ(shared_.setpoint_rejects.Read().count, 0);
}

TEST_F(ControlLoopTest, ArmAtStartArmsOnTheFirstPositions) {
  RunningLoop running(config_, true, shared_, hand_);
  ASSERT_TRUE(WaitForState(FwState::kArmed));
  const Sent sent = hand_.Sent();
  const std::size_t servo_on = IndexOf<can::ServoOn>(sent, start_);
  ASSERT_LT(servo_on, sent.size());
  EXPECT_TRUE(hand_.servo_on());
}

TEST_F(ControlLoopTest, ANonFiniteOrMalformedSetpointIsRefusedAndChangesNothing) {
  LcmInput input(config_, shared_, nullptr, nullptr);
  RunningLoop running(config_, true, shared_, hand_);
  ASSERT_TRUE(WaitForState(FwState::kArmed));
  std::array<double, 16> q_d = q_mid_rad_;
  q_d[5] = std::numeric_limits<double>::quiet_NaN();
  DeliverSetpoint(input, 1, q_d, 1.0);
  EXPECT_EQ(shared_.setpoint_rejects.Read().count, 1);
  EXPECT_EQ(shared_.setpoint_rejects.Read().reason, RejectReason::kNonFinite);
  const std::uint8_t garbage[] = {0xde, 0xad, 0xbe, 0xef, 1, 2, 3};
  lcm::ReceiveBuffer rbuf{const_cast<std::uint8_t*>(garbage), sizeof(garbage), 0};
  input.OnSetpoint(&rbuf, config_.lcm.setpoint_channel);
  EXPECT_EQ(shared_.setpoint_rejects.Read().count, 2);
  EXPECT_EQ(shared_.setpoint_rejects.Read().reason, RejectReason::kDecodeError);
  EXPECT_EQ(shared_.lcm_malformed[static_cast<std::size_t>(LcmInputChannel::kSetpoint)].load(), 1);
  EXPECT_EQ(shared_.lcm_setpoints_handed_over.load(), 0);

  // the loop goes on holding: more cycles, still armed, nothing accepted, every duty finite
  const std::size_t before = hand_.Sent().size();
  ASSERT_TRUE(hand_.WaitUntil([&](const Sent& s) { return Torques(s, before).size() >= 40; }));
  EXPECT_EQ(shared_.fw_state.load(), static_cast<std::int8_t>(FwState::kArmed));
  running.Stop();
  EXPECT_EQ(Status().setpoints_accepted, 0);
  EXPECT_EQ(running.loop().controller().setpoints_accepted, 0);
}

// A full transmit queue at the moment of the arm (can0's default queue is 10 frames): the refused
// Servo ON goes out in a later cycle, so the armed hand has its drivers engaged.
TEST_F(ControlLoopTest, ARefusedServoOnIsSentAgainAndTheDriversEngage) {
  hand_.RefuseNext([](const can::Message& m) { return std::holds_alternative<can::ServoOn>(m.payload); }, 3);
  RunningLoop running(config_, true, shared_, hand_);
  ASSERT_TRUE(WaitForState(FwState::kArmed));
  ASSERT_TRUE(hand_.WaitUntil([&](const Sent& s) { return IndexOf<can::ServoOn>(s, start_) < s.size(); }))
      << "Servo ON never went out";
  running.Stop();
  EXPECT_TRUE(hand_.servo_on());
  EXPECT_EQ(running.loop().controller().servo_resends, 3);
}

TEST_F(ControlLoopTest, ASilentHandLatchesTheEncoderTimeoutAndTheServosGoOff) {
  RunningLoop running(config_, true, shared_, hand_);
  ASSERT_TRUE(WaitForState(FwState::kArmed));
  hand_.SetSilent(true);
  ASSERT_TRUE(WaitForState(FwState::kFault));
  EXPECT_FALSE(hand_.servo_on()) << "the fault sends Servo OFF";
  const Sent sent = hand_.Sent();
  const std::size_t servo_off = IndexOf<can::ServoOff>(sent, IndexOf<can::ServoOn>(sent, start_));
  ASSERT_LT(servo_off, sent.size());
  for (const can::Torque& t : Torques(sent, servo_off)) EXPECT_EQ(t.pwm, (std::array<std::int16_t, 4>{0, 0, 0, 0}));
  running.Stop();
  const StatusSnapshot s = Status();
  EXPECT_NE(s.fault_flags & fault::kEncoderTimeout, 0);
  EXPECT_GE(s.missed_cycles, config_.controller.encoder_timeout_cycles);
}

TEST_F(ControlLoopTest, BusOffErrorFrameLatchesTheFault) {
  RunningLoop running(config_, true, shared_, hand_);
  ASSERT_TRUE(WaitForState(FwState::kArmed));
  hand_.InjectErrorFrame(BusOffErrorClasses());
  ASSERT_TRUE(WaitForState(FwState::kFault));
  running.Stop();
  const StatusSnapshot s = Status();
  EXPECT_NE(s.fault_flags & fault::kBusOff, 0);
  EXPECT_GE(s.error_frames, 1);
  EXPECT_FALSE(hand_.servo_on());
}

TEST_F(ControlLoopTest, StopEndsTheLoopAndTheShutDownLeavesTheServosOff) {
  RunningLoop running(config_, true, shared_, hand_);
  ASSERT_TRUE(WaitForState(FwState::kArmed));
  running.Stop();
  running.loop().EnterShutdown();
  EXPECT_EQ(shared_.fw_state.load(), static_cast<std::int8_t>(FwState::kShutdown));
  EXPECT_TRUE(StopHandSession(hand_, config_.bus));
  const Sent sent = hand_.Sent();
  EXPECT_TRUE(std::holds_alternative<can::ServoOff>(sent.back().payload));
  EXPECT_FALSE(hand_.servo_on());
  EXPECT_FALSE(hand_.streaming());
  EXPECT_EQ(Status().state, FwState::kShutdown);
}

}  // namespace
}  // namespace allegro
