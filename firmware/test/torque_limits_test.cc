#include "torque_limits.h"

#include <gtest/gtest.h>

#include <limits>

namespace allegro {
namespace {

TorqueLimitsConfig Config() {
  TorqueLimitsConfig c;
  c.pwm_limit << 375, 675, 450, 285, 375, 675, 450, 285, 375, 675, 450, 285, 525, 405, 270, 270;
  c.q_lower_rad.setConstant(-0.2);
  c.q_upper_rad.setConstant(1.6);
  return c;
}

TEST(TorqueLimits, PwmIsRoundedTorqueTimes1200) {
  const TorqueLimitsConfig c = Config();
  JointVector tau = JointVector::Zero();
  tau(0) = 0.1;       // 120
  tau(1) = -0.10042;  // -120.504 -> -121
  tau(2) = 0.000416;  // 0.4992 -> 0
  const PwmVector pwm = TorqueToPwm(c, tau);
  EXPECT_EQ(pwm(0), 120);
  EXPECT_EQ(pwm(1), -121);
  EXPECT_EQ(pwm(2), 0);
}

TEST(TorqueLimits, PwmClampedPerJoint) {
  const TorqueLimitsConfig c = Config();
  const PwmVector hi = TorqueToPwm(c, JointVector::Constant(50.0));  // far beyond int16 too
  const PwmVector lo = TorqueToPwm(c, JointVector::Constant(-50.0));
  for (int i = 0; i < kNumJoints; ++i) {
    EXPECT_EQ(hi(i), static_cast<std::int16_t>(c.pwm_limit(i))) << i;
    EXPECT_EQ(lo(i), -static_cast<std::int16_t>(c.pwm_limit(i))) << i;
  }
}

TEST(TorqueLimits, NonFiniteBecomesZeroDuty) {
  const TorqueLimitsConfig c = Config();
  JointVector tau = JointVector::Constant(0.1);
  tau(4) = std::numeric_limits<double>::quiet_NaN();
  EXPECT_EQ(TorqueToPwm(c, tau)(4), 0);
}

TEST(TorqueLimits, RateLimitBoundsTheStep) {
  const JointVector prev = JointVector::Constant(0.1);
  JointVector want = JointVector::Constant(0.1);
  want(0) = 1.0;
  want(1) = -1.0;
  want(2) = 0.12;
  const JointVector out = LimitTorqueRate(want, prev, 0.05);
  EXPECT_DOUBLE_EQ(out(0), 0.15);
  EXPECT_DOUBLE_EQ(out(1), 0.05);
  EXPECT_DOUBLE_EQ(out(2), 0.12);  // within the step: unchanged
}

TEST(TorqueLimits, JointLimitRuleKillsOutwardTorqueOnly) {
  JointVector q = JointVector::Constant(0.5);
  q(0) = 1.7;   // above upper
  q(1) = -0.3;  // below lower
  q(2) = 1.6;   // exactly at the limit counts
  JointVector tau = JointVector::Constant(0.2);
  tau(1) = -0.2;
  JointVector out = ApplyJointLimitRule(tau, q, JointVector::Constant(-0.2), JointVector::Constant(1.6));
  EXPECT_EQ(out(0), 0.0);
  EXPECT_EQ(out(1), 0.0);
  EXPECT_EQ(out(2), 0.0);
  EXPECT_EQ(out(3), 0.2);
  // inward torque beyond the limit is allowed: it brings the joint back
  tau = -tau;
  out = ApplyJointLimitRule(tau, q, JointVector::Constant(-0.2), JointVector::Constant(1.6));
  EXPECT_EQ(out(0), -0.2);
  EXPECT_EQ(out(1), 0.2);
}

TEST(TorqueLimits, WholePathInOrder) {
  TorqueLimitsConfig c = Config();
  c.tau_rate_limit_nm_per_s = 100.0;  // 0.3 per 3 ms
  JointVector q = JointVector::Constant(0.5);
  q(5) = 2.0;  // beyond upper
  PwmVector pwm;
  const JointVector tau = LimitTorque(c, JointVector::Constant(1.0), JointVector::Zero(), q, pwm);
  EXPECT_NEAR(tau(0), 0.3, 1e-12);             // rate limited
  EXPECT_NEAR(tau(3), 285.0 / 1200.0, 1e-12);  // then bounded by the PWM limit
  EXPECT_EQ(tau(5), 0.0);                      // joint-limit rule
  EXPECT_EQ(pwm(0), 360);
  EXPECT_EQ(pwm(3), 285);
  EXPECT_EQ(pwm(5), 0);
  c.tau_rate_limit_nm_per_s = 0.0;  // off
  const JointVector tau2 = LimitTorque(c, JointVector::Constant(0.2), JointVector::Zero(), q, pwm);
  EXPECT_DOUBLE_EQ(tau2(0), 0.2);
}

TEST(TorqueLimits, BoundFollowsPwmLimit) {
  const TorqueLimitsConfig c = Config();
  EXPECT_DOUBLE_EQ(TorqueBound(c)(12), 525.0 / 1200.0);
}

}  // namespace
}  // namespace allegro
