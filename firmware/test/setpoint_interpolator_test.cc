#include "setpoint_interpolator.h"

#include <gtest/gtest.h>

namespace allegro {
namespace {

ImpedanceTarget Target(double q, double kq, double kd) {
  ImpedanceTarget t;
  t.q_rad.setConstant(q);
  t.k_q_nm_per_rad.setConstant(kq);
  t.k_d_nm_s_per_rad.setConstant(kd);
  return t;
}

TEST(SetpointInterpolator, FiveStepLinearRamp) {
  InterpolatorState s;
  SetImmediately(s, Target(0.0, 1.0, 0.1));
  StartRamp(s, Target(1.0, 3.0, 0.2), 5);
  for (int k = 1; k <= 5; ++k) {
    const ImpedanceTarget& c = StepRamp(s);
    EXPECT_NEAR(c.q_rad(3), k / 5.0, 1e-15) << k;
    EXPECT_NEAR(c.k_q_nm_per_rad(3), 1.0 + 2.0 * k / 5.0, 1e-15) << k;
    EXPECT_NEAR(c.k_d_nm_s_per_rad(3), 0.1 + 0.1 * k / 5.0, 1e-15) << k;
  }
  // the last step lands exactly on the goal and stays there
  EXPECT_EQ(s.current.q_rad, JointVector::Constant(1.0));
  EXPECT_EQ(StepRamp(s).q_rad, JointVector::Constant(1.0));
}

TEST(SetpointInterpolator, OneCycleIsAStep) {
  InterpolatorState s;
  SetImmediately(s, Target(0.0, 1.0, 0.1));
  StartRamp(s, Target(0.5, 2.0, 0.1), 1);
  EXPECT_EQ(StepRamp(s).q_rad, JointVector::Constant(0.5));
}

TEST(SetpointInterpolator, NonPositiveCyclesBecomeOne) {
  InterpolatorState s;
  SetImmediately(s, Target(0.0, 1.0, 0.1));
  StartRamp(s, Target(0.5, 2.0, 0.1), -3);
  EXPECT_EQ(s.cycles_total, 1);
  EXPECT_EQ(StepRamp(s).q_rad, JointVector::Constant(0.5));
}

TEST(SetpointInterpolator, NewRampStartsFromWhereTheOldOneIs) {
  InterpolatorState s;
  SetImmediately(s, Target(0.0, 1.0, 0.1));
  StartRamp(s, Target(1.0, 1.0, 0.1), 4);
  StepRamp(s);
  StepRamp(s);  // at 0.5
  StartRamp(s, Target(0.0, 1.0, 0.1), 2);
  EXPECT_NEAR(StepRamp(s).q_rad(0), 0.25, 1e-15);
  EXPECT_NEAR(StepRamp(s).q_rad(0), 0.0, 1e-15);
}

}  // namespace
}  // namespace allegro
