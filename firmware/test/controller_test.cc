#include "controller.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>

#include "firmware_config.h"
#include "impedance_law.h"

namespace allegro {
namespace {

constexpr std::int64_t kPeriodNs = 3'000'000;

class ControllerTest : public ::testing::Test {
 protected:
  void SetUp() override {
    config_ = ReadFirmwareConfig(ALLEGRO_CONFIG_DIR "/allegro_v4_right.toml").controller;
    ResetController(state_);
    q_ = 0.5 * (config_.model.LowerLimits() + config_.model.UpperLimits());
  }

  CycleOutput Cycle(Command cmd = Command::kNone, const Setpoint* sp = nullptr, std::uint8_t fresh = kAllFingersMask) {
    CycleInput in;
    now_ns_ += kPeriodNs;
    in.now_mono_ns = now_ns_;
    in.q_rad = q_;
    in.fresh_fingers = fresh;
    in.all_fingers_seen = true;
    in.command = cmd;
    in.setpoint = sp;
    in.bus_faults = bus_faults_;
    in.tx_failed = tx_failed_;
    in.servo_failed = servo_failed_;
    in.hand_status_bits = hand_status_;
    return Step(config_, state_, in);
  }

  Setpoint MakeSetpoint(std::int64_t seq, double dq, double k_q, int cycles) {
    Setpoint sp;
    sp.session = state_.session;  // a planner that started its stream in the current session
    sp.sequence = seq;
    sp.receipt_mono_ns = now_ns_;
    sp.target.q_rad = q_ + JointVector::Constant(dq);
    sp.target.k_q_nm_per_rad.setConstant(k_q);
    sp.target.k_d_nm_s_per_rad = sp.target.k_q_nm_per_rad.cwiseQuotient(config_.setpoint_limits.c_f).cwiseSqrt();
    sp.interpolation_cycles = cycles;
    return sp;
  }

  void Arm() {
    Cycle();
    const CycleOutput out = Cycle(Command::kArm);
    ASSERT_TRUE(out.servo_on);
    ASSERT_EQ(state_.state, FwState::kArmed);
  }

  // public: the table-driven fault test injects through these
 public:
  ControllerConfig config_;
  ControllerState state_;
  JointVector q_;
  std::int64_t now_ns_{1'000'000'000};
  std::int32_t bus_faults_{0};
  bool tx_failed_{false};
  bool servo_failed_{false};
  std::int32_t hand_status_{0};
};

TEST_F(ControllerTest, StartsIdleSendingZeroTorque) {
  const CycleOutput out = Cycle();
  EXPECT_EQ(state_.state, FwState::kIdle);
  EXPECT_TRUE(out.send_torque);
  EXPECT_EQ(out.pwm, PwmVector::Zero());
  EXPECT_FALSE(out.servo_on);
}

TEST_F(ControllerTest, SetpointBeforeArmIsRefused) {
  const Setpoint sp = MakeSetpoint(1, 0.1, 2.0, 5);
  const CycleOutput out = Cycle(Command::kNone, &sp);
  EXPECT_EQ(out.setpoint_reject, RejectReason::kNotArmed);
  EXPECT_EQ(state_.state, FwState::kIdle);
  EXPECT_EQ(state_.setpoints_accepted, 0);
  EXPECT_EQ(out.pwm, PwmVector::Zero());
}

TEST_F(ControllerTest, ArmNeedsPositions) {
  CycleInput in;
  in.now_mono_ns = now_ns_;
  in.command = Command::kArm;
  in.all_fingers_seen = false;
  const CycleOutput out = Step(config_, state_, in);
  EXPECT_TRUE(out.command_refused);
  EXPECT_EQ(state_.state, FwState::kIdle);
}

TEST_F(ControllerTest, ArmedHoldsTheMeasuredPositionWithGravityCompensation) {
  Arm();
  // at the held position with zero velocity, only gravity remains (ramped in by the rate limit)
  for (int k = 0; k < 20; ++k) Cycle();
  const JointVector tau_g = GravityTorques(config_.model, config_.g_palm_m_per_s2, q_);
  EXPECT_TRUE(state_.tau_cmd_nm.isApprox(tau_g, 1e-12));
  EXPECT_EQ(state_.interpolator.current.q_rad, q_);
  EXPECT_EQ(state_.interpolator.current.k_q_nm_per_rad, config_.hold_k_q_nm_per_rad);
  for (int i = 0; i < kNumJoints; ++i) EXPECT_EQ(state_.pwm(i), static_cast<std::int16_t>(std::round(tau_g(i) * 1200)));
}

TEST_F(ControllerTest, TrackingRampsToTheSetpointAndTorqueMatchesTheLaw) {
  Arm();
  const Setpoint sp = MakeSetpoint(1, 0.05, 2.0, 5);
  const CycleOutput out = Cycle(Command::kNone, &sp);
  EXPECT_TRUE(out.setpoint_accepted);
  EXPECT_EQ(state_.state, FwState::kTracking);
  EXPECT_EQ(state_.active_setpoint_sequence, 1);
  // step 1 of 5: reference moved one fifth of the way
  EXPECT_NEAR(state_.interpolator.current.q_rad(0), q_(0) + 0.01, 1e-12);
  for (int k = 0; k < 4; ++k) {
    Setpoint again = MakeSetpoint(2 + k, 0.05, 2.0, 5);  // planner streams the same target
    Cycle(Command::kNone, &again);
  }
  EXPECT_EQ(state_.interpolator.current.q_rad, sp.target.q_rad);
  // steady state: q at rest, so tau = k_q (q_d - q) + tau_g, within the rate limit after a few cycles
  for (int k = 0; k < 10; ++k) {
    Setpoint again = MakeSetpoint(10 + k, 0.05, 2.0, 5);
    Cycle(Command::kNone, &again);
  }
  const JointVector tau_g = GravityTorques(config_.model, config_.g_palm_m_per_s2, q_);
  const JointVector expected_raw = ImpedanceTorque(sp.target.q_rad, sp.target.k_q_nm_per_rad,
                                                   sp.target.k_d_nm_s_per_rad, q_, JointVector::Zero(), tau_g);
  const JointVector bound = TorqueBound(config_.torque);
  for (int i = 0; i < kNumJoints; ++i) {
    const double e = std::clamp(expected_raw(i), -bound(i), bound(i));
    EXPECT_NEAR(state_.tau_cmd_nm(i), e, 1e-12) << i;
    EXPECT_EQ(state_.pwm(i), static_cast<std::int16_t>(std::clamp(std::round(e * 1200), -config_.torque.pwm_limit(i),
                                                                  config_.torque.pwm_limit(i))))
        << i;
  }
}

TEST_F(ControllerTest, StaleSequenceRefusedByTheLoop) {
  Arm();
  const Setpoint a = MakeSetpoint(5, 0.05, 2.0, 5);
  Cycle(Command::kNone, &a);
  const Setpoint b = MakeSetpoint(5, 0.1, 2.0, 5);
  EXPECT_EQ(Cycle(Command::kNone, &b).setpoint_reject, RejectReason::kStaleSequence);
  EXPECT_EQ(state_.interpolator.goal.q_rad, a.target.q_rad);
}

TEST_F(ControllerTest, SetpointWatchdogHoldsAndAFreshSetpointResumes) {
  Arm();
  const Setpoint sp = MakeSetpoint(1, 0.05, 2.0, 1);
  Cycle(Command::kNone, &sp);
  // received one period before its first cycle; 50 ms timeout: (16 + 1) * 3 ms > 50 ms engages
  int cycles = 0;
  bool held = false;
  while (!held && cycles < 40) {
    q_(3) += 0.001;  // the hand drifts: hold must latch the measured position, not the target
    held = Cycle().entered_hold;
    ++cycles;
  }
  EXPECT_TRUE(held);
  EXPECT_EQ(cycles, 16);
  EXPECT_EQ(state_.state, FwState::kHold);
  EXPECT_EQ(state_.setpoint_timeouts, 1);
  EXPECT_EQ(state_.active_setpoint_sequence, -1);
  EXPECT_EQ(state_.interpolator.current.q_rad, q_);
  EXPECT_EQ(state_.interpolator.current.k_q_nm_per_rad, config_.hold_k_q_nm_per_rad);
  for (int k = 0; k < 30; ++k) EXPECT_FALSE(Cycle().entered_hold);  // reported once
  EXPECT_EQ(state_.state, FwState::kHold);
  const Setpoint fresh = MakeSetpoint(2, 0.0, 2.0, 1);
  EXPECT_TRUE(Cycle(Command::kNone, &fresh).setpoint_accepted);
  EXPECT_EQ(state_.state, FwState::kTracking);
}

TEST_F(ControllerTest, EncoderTimeoutLatchesAndOnlyClearFaultClears) {
  Arm();
  CycleOutput out;
  for (int k = 0; k < config_.encoder_timeout_cycles - 1; ++k) {
    out = Cycle(Command::kNone, nullptr, 0b0111);
    EXPECT_EQ(state_.state, FwState::kArmed);
  }
  out = Cycle(Command::kNone, nullptr, 0);
  EXPECT_TRUE(out.fault_latched);
  EXPECT_TRUE(out.servo_off);
  EXPECT_EQ(state_.state, FwState::kFault);
  EXPECT_EQ(state_.fault_flags, fault::kEncoderTimeout);
  EXPECT_EQ(state_.fault_detail.flag, fault::kEncoderTimeout);
  EXPECT_EQ(out.pwm, PwmVector::Zero());
  EXPECT_EQ(state_.missed_cycles, config_.encoder_timeout_cycles);
  // positions come back: still latched; arm refused
  Cycle();
  EXPECT_TRUE(Cycle(Command::kArm).command_refused);
  EXPECT_EQ(state_.state, FwState::kFault);
  Cycle(Command::kClearFault);
  EXPECT_EQ(state_.state, FwState::kIdle);
  EXPECT_EQ(state_.fault_flags, 0);
  Cycle(Command::kArm);
  EXPECT_EQ(state_.state, FwState::kArmed);
}

TEST_F(ControllerTest, EncoderWatchdogStartsWithTheStream) {
  // the hand has not streamed yet (start-up): deadline cycles are counted but do not fault
  for (int k = 0; k < 3 * config_.encoder_timeout_cycles; ++k) {
    CycleInput in;
    now_ns_ += kPeriodNs;
    in.now_mono_ns = now_ns_;
    Step(config_, state_, in);
  }
  EXPECT_EQ(state_.state, FwState::kIdle);
  EXPECT_EQ(state_.missed_cycles, 3 * config_.encoder_timeout_cycles);
  // once streaming, a dropout faults even while idle
  Cycle();
  for (int k = 0; k < config_.encoder_timeout_cycles; ++k) Cycle(Command::kNone, nullptr, 0);
  EXPECT_EQ(state_.state, FwState::kFault);
}

TEST_F(ControllerTest, IncompleteCyclesInterleavedWithCompleteOnesDoNotFault) {
  Arm();
  for (int k = 0; k < 100; ++k) Cycle(Command::kNone, nullptr, k % 2 ? kAllFingersMask : 0b1011);
  EXPECT_EQ(state_.state, FwState::kArmed);
  EXPECT_EQ(state_.missed_cycles, 50);
}

TEST_F(ControllerTest, BusOffTxFailureHandStatusAndJointRangeFaults) {
  struct Case {
    const char* name;
    std::int32_t flag;
    void (*inject)(ControllerTest&);
  };
  const Case cases[] = {
      {"bus off", fault::kBusOff, [](ControllerTest& t) { t.bus_faults_ = fault::kBusOff; }},
      {"tx", fault::kTxFailure, [](ControllerTest& t) { t.tx_failed_ = true; }},
      {"temperature", fault::kHandTemperature,
       [](ControllerTest& t) { t.hand_status_ = hand_status::kJointOverTemperature | 1; }},
      {"palm temperature", fault::kHandTemperature,
       [](ControllerTest& t) { t.hand_status_ = hand_status::kPalmOverTemperature; }},
      {"comm", fault::kHandCommTimeout, [](ControllerTest& t) { t.hand_status_ = hand_status::kJointCommTimeout; }},
      {"joint range", fault::kJointLimit, [](ControllerTest& t) { t.q_(9) = t.config_.model.UpperLimits()(9) + 0.5; }},
  };
  for (const Case& c : cases) {
    SetUp();
    bus_faults_ = 0;
    tx_failed_ = false;
    hand_status_ = 0;
    Arm();
    c.inject(*this);
    for (int k = 0; k < config_.tx_failure_cycles && state_.state != FwState::kFault; ++k) Cycle();
    EXPECT_EQ(state_.state, FwState::kFault) << c.name;
    EXPECT_EQ(state_.fault_flags & c.flag, c.flag) << c.name;
    EXPECT_EQ(state_.fault_detail.flag, c.flag) << c.name;
    if (c.flag == fault::kJointLimit) {
      EXPECT_EQ(state_.fault_detail.joint, 9);
    }
  }
}

// A Servo ON / OFF the bus refused (back-pressure) is sent again, every cycle until it goes out:
// an arm must not leave the drivers off, a fault must not leave them on.
TEST_F(ControllerTest, AServoFrameThatWasNotSentIsSentAgainUntilItGoesOut) {
  Arm();
  servo_failed_ = true;  // the arm's Servo ON was refused
  for (int k = 0; k < 3; ++k) {
    const CycleOutput out = Cycle();
    EXPECT_TRUE(out.servo_on) << "resend " << k;
    EXPECT_FALSE(out.servo_off);
  }
  servo_failed_ = false;  // it went out
  EXPECT_FALSE(Cycle().servo_on);
  EXPECT_EQ(state_.servo_resends, 3);
  EXPECT_EQ(state_.state, FwState::kArmed) << "a resend is not a transition";

  // refused again, and a fault latches in the same cycle: the state wants OFF now
  servo_failed_ = true;
  bus_faults_ = fault::kBusOff;
  CycleOutput out = Cycle();
  bus_faults_ = 0;
  ASSERT_EQ(state_.state, FwState::kFault);
  EXPECT_TRUE(out.servo_off) << "the fault's own Servo OFF";
  EXPECT_FALSE(out.servo_on);
  out = Cycle();  // that Servo OFF was refused too
  EXPECT_TRUE(out.servo_off);
  EXPECT_FALSE(out.servo_on);
  servo_failed_ = false;
  EXPECT_FALSE(Cycle().servo_off);

  // a disarm's refused Servo OFF is resent while idle
  SetUp();
  Arm();
  ASSERT_TRUE(Cycle(Command::kDisarm).servo_off);
  servo_failed_ = true;
  EXPECT_TRUE(Cycle().servo_off);
  EXPECT_EQ(state_.state, FwState::kIdle);
}

// Nothing is resent by a controller that never asked for a servo frame to go out at start-up
// (the shell owns the bus before the first cycle and after the shut-down).
TEST_F(ControllerTest, NoServoResendWhileShuttingDown) {
  Arm();
  state_.state = FwState::kShutdown;
  servo_failed_ = true;
  const CycleOutput out = Cycle();
  EXPECT_FALSE(out.servo_on);
  EXPECT_FALSE(out.servo_off);
}

TEST_F(ControllerTest, ThrottlingIsNotAFault) {
  hand_status_ = hand_status::kJointThrottling | hand_status::kServoOn;
  Arm();
  for (int k = 0; k < 5; ++k) Cycle();
  EXPECT_EQ(state_.state, FwState::kArmed);
}

TEST_F(ControllerTest, DisarmAndHoldCommands) {
  Arm();
  const Setpoint sp = MakeSetpoint(1, 0.05, 2.0, 5);
  Cycle(Command::kNone, &sp);
  Cycle(Command::kHold);
  EXPECT_EQ(state_.state, FwState::kArmed);
  EXPECT_EQ(state_.active_setpoint_sequence, -1);
  EXPECT_EQ(state_.interpolator.current.q_rad, q_);
  const CycleOutput out = Cycle(Command::kDisarm);
  EXPECT_TRUE(out.servo_off);
  EXPECT_EQ(state_.state, FwState::kIdle);
  EXPECT_EQ(out.pwm, PwmVector::Zero());
  EXPECT_TRUE(Cycle(Command::kDisarm).command_refused);
  EXPECT_TRUE(Cycle(Command::kClearFault).command_refused);
}

TEST_F(ControllerTest, NewArmSessionRestartsTheSequenceCheck) {
  Arm();
  const Setpoint a = MakeSetpoint(100, 0.0, 2.0, 1);
  Cycle(Command::kNone, &a);
  Cycle(Command::kDisarm);
  EXPECT_EQ(state_.session, kNoSession);
  const std::uint32_t epoch = state_.arm_epoch;
  Cycle(Command::kArm);
  EXPECT_EQ(state_.arm_epoch, epoch + 1);
  const Setpoint b = MakeSetpoint(1, 0.0, 2.0, 1);  // a restarted planner counts from 1 again
  EXPECT_TRUE(Cycle(Command::kNone, &b).setpoint_accepted);
}

TEST_F(ControllerTest, SessionsComeFromTheBaseAndNeverRepeatWithinAProcess) {
  state_.session_base = std::int64_t{7} << 32;
  Arm();
  const std::int64_t first = state_.session;
  EXPECT_EQ(first, (std::int64_t{7} << 32) + 1);
  Cycle(Command::kHold);
  EXPECT_EQ(state_.session, first + 1);
  Cycle(Command::kDisarm);
  Cycle(Command::kArm);
  EXPECT_EQ(state_.session, first + 2);
}

// A planner that keeps streaming (the same session, a new sequence every cycle) while the operator
// holds: the hold sticks, the stream is refused, only a stream in the new session resumes.
TEST_F(ControllerTest, OperatorHoldSticksAgainstAStreamingPlanner) {
  Arm();
  const std::int64_t planner_session = state_.session;
  std::int64_t seq = 0;
  auto stream = [&]() {
    Setpoint sp = MakeSetpoint(++seq, 0.05, 2.0, 1);
    sp.session = planner_session;
    return Cycle(Command::kNone, &sp);
  };
  EXPECT_TRUE(stream().setpoint_accepted);
  EXPECT_EQ(state_.state, FwState::kTracking);
  Setpoint during = MakeSetpoint(++seq, 0.05, 2.0, 1);
  Cycle(Command::kHold, &during);  // a setpoint in the same cycle as the hold is refused as well
  EXPECT_EQ(state_.state, FwState::kArmed);
  EXPECT_NE(state_.session, planner_session);
  EXPECT_EQ(state_.interpolator.current.q_rad, q_);
  const std::int64_t accepted = state_.setpoints_accepted;
  for (int k = 0; k < 100; ++k) {
    const CycleOutput out = stream();
    ASSERT_EQ(out.setpoint_reject, RejectReason::kWrongSession) << k;
    ASSERT_EQ(state_.state, FwState::kArmed) << k;
  }
  EXPECT_EQ(state_.setpoints_accepted, accepted);
  // the explicit resume: a stream started for the new session
  const Setpoint resumed = MakeSetpoint(1, 0.02, 2.0, 1);
  EXPECT_TRUE(Cycle(Command::kNone, &resumed).setpoint_accepted);
  EXPECT_EQ(state_.state, FwState::kTracking);
}

// Re-arming after a fault: the planner that streamed before it (old session) stays refused.
TEST_F(ControllerTest, ReArmAfterAFaultRefusesTheStaleStream) {
  Arm();
  Setpoint sp = MakeSetpoint(1, 0.05, 2.0, 1);
  EXPECT_TRUE(Cycle(Command::kNone, &sp).setpoint_accepted);
  const std::int64_t old_session = state_.session;
  tx_failed_ = true;
  for (int k = 0; k < config_.tx_failure_cycles; ++k) Cycle();
  tx_failed_ = false;
  ASSERT_EQ(state_.state, FwState::kFault);
  EXPECT_EQ(state_.session, kNoSession);
  Cycle(Command::kClearFault);
  Cycle(Command::kArm);
  ASSERT_EQ(state_.state, FwState::kArmed);
  for (int k = 0; k < 50; ++k) {
    Setpoint stale = MakeSetpoint(2 + k, 0.05, 2.0, 1);
    stale.session = old_session;
    ASSERT_EQ(Cycle(Command::kNone, &stale).setpoint_reject, RejectReason::kWrongSession);
    ASSERT_EQ(state_.state, FwState::kArmed);
  }
}

// The rule for missing positions: a finger whose frame did not arrive gets zero duty in that cycle
// (never a torque computed from its older angles, nor the previous torque re-sent); the other
// fingers go on; after encoder_timeout_cycles such cycles in a row the encoder fault latches.
TEST_F(ControllerTest, NoTorqueFromPositionsOlderThanOneCycle) {
  config_.torque.tau_rate_limit_nm_per_s = 0.0;
  config_.gravity_compensation = false;
  Arm();
  const Setpoint sp = MakeSetpoint(1, 0.05, 2.0, 1);
  Cycle(Command::kNone, &sp);
  Cycle();
  const PwmVector tracking = state_.pwm;
  ASSERT_NE(tracking.segment<4>(12), (PwmVector::Zero().segment<4>(12)));
  // the thumb's frame is missing: its four joints get zero, the others keep the law
  CycleOutput out = Cycle(Command::kNone, nullptr, 0b0111);
  EXPECT_EQ(out.zeroed_fingers, 0b1000);
  EXPECT_TRUE(out.send_torque);
  EXPECT_EQ(out.pwm.segment<4>(12), (PwmVector::Zero().segment<4>(12)));
  EXPECT_EQ(out.pwm.head<12>(), tracking.head<12>());
  EXPECT_EQ(state_.tau_cmd_nm.segment<4>(12), (JointVector::Zero().segment<4>(12)));
  // every frame missing: zero for the whole hand on every cycle until the fault
  for (int k = 1; k < config_.encoder_timeout_cycles - 1; ++k) {
    out = Cycle(Command::kNone, nullptr, 0);
    ASSERT_EQ(out.pwm, PwmVector::Zero()) << k;
    ASSERT_EQ(out.zeroed_fingers, kAllFingersMask) << k;
    ASSERT_EQ(state_.state, FwState::kTracking) << k;
  }
  out = Cycle(Command::kNone, nullptr, 0);
  EXPECT_TRUE(out.fault_latched);
  EXPECT_EQ(state_.fault_flags, fault::kEncoderTimeout);
  EXPECT_EQ(out.pwm, PwmVector::Zero());
}

TEST_F(ControllerTest, TorqueRampsBackInAfterAMissingFrame) {
  Arm();
  const Setpoint sp = MakeSetpoint(1, 0.2, 10.0, 1);
  Cycle(Command::kNone, &sp);
  for (int k = 0; k < 10; ++k) Cycle();  // saturated at the PWM bounds by now
  Cycle(Command::kNone, nullptr, 0b1110);
  EXPECT_EQ(state_.tau_cmd_nm.head<4>(), (JointVector::Zero().head<4>()));
  Cycle();
  const double step = config_.torque.tau_rate_limit_nm_per_s * config_.torque.period_s;
  for (int i = 0; i < 4; ++i) EXPECT_LE(std::abs(state_.tau_cmd_nm(i)), step + 1e-12) << i;
}

TEST_F(ControllerTest, AnImplausibleJumpInsideTheLimitsLatchesEncoderJump) {
  Arm();
  for (int k = 0; k < 5; ++k) Cycle();
  const double bound = config_.max_joint_speed_rad_per_s(6) * config_.velocity_filter.period_s;
  // just inside the bound: accepted motion
  q_(6) += 0.9 * bound;
  Cycle();
  ASSERT_EQ(state_.state, FwState::kArmed);
  // the middle finger misses two cycles: three periods of motion are plausible when it returns
  Cycle(Command::kNone, nullptr, 0b1101);
  Cycle(Command::kNone, nullptr, 0b1101);
  q_(6) += 2.9 * bound;
  Cycle();
  ASSERT_EQ(state_.state, FwState::kArmed);
  // a jump no finger makes in one period, well inside the joint range
  q_(6) += 1.5 * bound;
  ASSERT_LT(q_(6), config_.model.UpperLimits()(6));
  const CycleOutput out = Cycle();
  EXPECT_TRUE(out.fault_latched);
  EXPECT_EQ(state_.fault_flags, fault::kEncoderJump);
  EXPECT_EQ(state_.fault_detail.joint, 6);
  EXPECT_NEAR(state_.fault_detail.value, 1.5 * bound, 1e-12);
  EXPECT_NEAR(state_.fault_detail.bound, bound, 1e-12);
  EXPECT_EQ(out.pwm, PwmVector::Zero());
  // the new angle is the reference from now on: after clear-fault the hand can be armed again
  Cycle(Command::kClearFault);
  Cycle(Command::kArm);
  EXPECT_EQ(state_.state, FwState::kArmed);
}

TEST_F(ControllerTest, RateLimitSoftensTheFirstTorque) {
  Arm();
  const Setpoint sp = MakeSetpoint(1, 0.2, 10.0, 1);  // 2 Nm wanted at once
  Cycle(Command::kNone, &sp);
  const double step = config_.torque.tau_rate_limit_nm_per_s * config_.torque.period_s;
  for (int i = 0; i < kNumJoints; ++i) EXPECT_LE(std::abs(state_.tau_cmd_nm(i)), 3 * step + 1e-12) << i;
}

TEST_F(ControllerTest, NoTorquePushesFurtherPastAJointLimit) {
  config_.torque.tau_rate_limit_nm_per_s = 0.0;
  config_.max_joint_speed_rad_per_s.setConstant(1e4);  // the test moves joint 2 there in one cycle
  Arm();
  // joint 2 measured just above its upper limit (inside the fault margin); target further out is
  // impossible (validation), but gravity and the hold pull: outward torque must be zero
  q_(2) = config_.model.UpperLimits()(2) + 0.05;
  config_.g_palm_m_per_s2 = {-9.81, 0, 0};
  Cycle(Command::kHold);
  for (int k = 0; k < 3; ++k) Cycle();
  EXPECT_LE(state_.tau_cmd_nm(2), 0.0);
}

TEST_F(ControllerTest, HistoryKeepsTheLastCycles) {
  for (int k = 0; k < 40; ++k) Cycle();
  const CycleRecord& last = state_.history[static_cast<std::size_t>((state_.cycles - 1) % kHistoryLength)];
  EXPECT_EQ(last.cycle, 39);
  EXPECT_EQ(last.mono_ns, now_ns_);
}

}  // namespace
}  // namespace allegro
