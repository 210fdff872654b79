// lcm-gen's decode() trips GCC 12's -Wmaybe-uninitialized once inlined here (generated code)
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#include "lcm_convert.h"

#include <gtest/gtest.h>

#include "allegro_lcm/lcmt_allegro_control.hpp"
#include "firmware_config.h"

namespace allegro {
namespace {

allegro_lcm::lcmt_allegro_setpoint Message() {
  allegro_lcm::lcmt_allegro_setpoint m;
  m.utime = 5;
  m.sequence = 3;
  m.sender = "test";
  m.num_joints = 16;
  m.q_d_rad.assign(16, 0.2);
  m.stiffness_mode = allegro_lcm::lcmt_allegro_setpoint::STIFFNESS_ALPHA_GAMMA;
  m.k_q_nm_per_rad.assign(16, 0.0);
  m.alpha_nm_per_rad = 4.0;
  m.gamma = {0.7, 0.95, 1, 0.8, 0.7, 0.95, 1, 0.8, 0.7, 0.95, 1, 0.8, 1, 0.95, 1, 0.95};
  m.has_k_d = false;
  m.k_d_nm_s_per_rad.assign(16, 0.0);
  m.interpolation_cycles = 5;
  return m;
}

TEST(LcmConvert, SetpointThroughEncodeDecodeValidates) {
  const auto cfg = ReadFirmwareConfig(ALLEGRO_CONFIG_DIR "/allegro_v4_right.toml");
  auto m = Message();
  m.q_d_rad[12] = 0.5;  // thumb j0 lower limit is 0.263
  // through the wire format, as the LCM thread sees it
  std::vector<std::uint8_t> buf(static_cast<std::size_t>(m.getEncodedSize()));
  ASSERT_EQ(m.encode(buf.data(), 0, static_cast<int>(buf.size())), static_cast<int>(buf.size()));
  allegro_lcm::lcmt_allegro_setpoint d;
  ASSERT_GE(d.decode(buf.data(), 0, static_cast<int>(buf.size())), 0);
  Setpoint sp;
  ASSERT_EQ(ValidateSetpoint(cfg.controller.setpoint_limits, RequestFromLcm(d), kNoSequence, sp), RejectReason::kNone);
  EXPECT_NEAR(sp.target.k_q_nm_per_rad(0), 2.8, 1e-12);
  EXPECT_EQ(sp.interpolation_cycles, 5);
  EXPECT_EQ(sp.sequence, 3);
}

TEST(LcmConvert, WrongSizeMessageIsRejected) {
  const auto cfg = ReadFirmwareConfig(ALLEGRO_CONFIG_DIR "/allegro_v4_right.toml");
  auto m = Message();
  m.num_joints = 15;
  m.q_d_rad.resize(15);
  m.k_q_nm_per_rad.resize(15);
  m.gamma.resize(15);
  m.k_d_nm_s_per_rad.resize(15);
  Setpoint sp;
  EXPECT_EQ(ValidateSetpoint(cfg.controller.setpoint_limits, RequestFromLcm(m), kNoSequence, sp),
            RejectReason::kWrongSize);
}

TEST(LcmConvert, SkippedSequencesBetweenConsecutiveReads) {
  static_assert(SkippedSequences(-1, 0) == 0);    // first value
  static_assert(SkippedSequences(-1, 500) == 0);  // first value after a late start: nothing known
  EXPECT_EQ(SkippedSequences(4, 5), 0);
  EXPECT_EQ(SkippedSequences(4, 7), 2);
  EXPECT_EQ(SkippedSequences(0, 1), 0);
  EXPECT_EQ(SkippedSequences(7, 7), 0);  // repeated
  EXPECT_EQ(SkippedSequences(7, 3), 0);  // backwards (restart): not a skip
  EXPECT_EQ(SkippedSequences(0, 1'000'001), 1'000'000);
}

TEST(LcmConvert, StateAndStatusMessages) {
  ControllerState c;
  c.cycles = 10;
  c.state = FwState::kTracking;
  c.q_rad.setConstant(0.3);
  c.interpolator.current.q_rad.setConstant(0.4);
  c.pwm(3) = -120;
  c.active_setpoint_sequence = 9;
  StateSnapshot s;
  s.temperature_c.fill(allegro_lcm::lcmt_allegro_state::TEMPERATURE_UNKNOWN);
  Capture(c, &s);
  allegro_lcm::lcmt_allegro_state m;
  ToLcm(s, 77, &m);
  EXPECT_EQ(m.sequence, 9);
  EXPECT_EQ(m.fw_state, allegro_lcm::lcmt_allegro_status::STATE_TRACKING);
  EXPECT_EQ(m.q_ref_rad[0], 0.4);
  EXPECT_EQ(m.pwm_cmd[3], -120);
  EXPECT_EQ(m.temperature_c[0], allegro_lcm::lcmt_allegro_state::TEMPERATURE_UNKNOWN);
  EXPECT_EQ(m.setpoint_sequence, 9);
  EXPECT_GT(m.getEncodedSize(), 0);

  c.state = FwState::kFault;
  c.fault_flags = fault::kEncoderTimeout | fault::kBusOff;
  c.fault_detail.flag = fault::kEncoderTimeout;
  c.fault_detail.fresh_fingers = 0x7;
  StatusSnapshot st;
  Capture(c, &st);
  EXPECT_EQ(st.history_length, 10);
  allegro_lcm::lcmt_allegro_status sm;
  ToLcm(st, 1, 4, 5, RejectReason::kNotArmed, &sm);
  EXPECT_EQ(sm.state, allegro_lcm::lcmt_allegro_status::STATE_FAULT);
  EXPECT_EQ(sm.setpoints_rejected, 5);
  EXPECT_EQ(sm.last_reject_reason, "firmware not armed");
  EXPECT_NE(sm.fault_reason.find("encoder_timeout"), std::string::npos);
  EXPECT_NE(sm.fault_reason.find("also bus_off"), std::string::npos);
  // the LCM constants and the firmware enums are one set of numbers
  EXPECT_EQ(static_cast<int>(FwState::kHold), allegro_lcm::lcmt_allegro_status::STATE_HOLD);
  EXPECT_EQ(fault::kJointLimit, allegro_lcm::lcmt_allegro_status::FAULT_JOINT_LIMIT);
  EXPECT_EQ(fault::kInternal, allegro_lcm::lcmt_allegro_status::FAULT_INTERNAL);
  EXPECT_EQ(static_cast<int>(Command::kClearFault), allegro_lcm::lcmt_allegro_control::COMMAND_CLEAR_FAULT);
}

}  // namespace
}  // namespace allegro
