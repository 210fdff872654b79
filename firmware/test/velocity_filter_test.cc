#include "velocity_filter.h"

#include <gtest/gtest.h>

#include <cmath>
#include <numbers>

namespace allegro {
namespace {

TEST(VelocityFilter, FirstSampleGivesZero) {
  VelocityFilterConfig c;
  VelocityFilterState s;
  EXPECT_EQ(UpdateVelocityFilter(c, s, JointVector::Constant(1.0)), JointVector::Zero());
  EXPECT_EQ(s.sampled_fingers, kAllFingersMask);
}

TEST(VelocityFilter, GainMatchesLibfrankaFormula) {
  VelocityFilterConfig c{0.003, 30.0};
  EXPECT_NEAR(c.Gain(), 0.003 / (0.003 + 1.0 / (2.0 * std::numbers::pi * 30.0)), 1e-15);
  c.cutoff_hz = 1000.0;  // above Nyquist: pure difference
  EXPECT_EQ(c.Gain(), 1.0);
}

TEST(VelocityFilter, ConvergesToTheSlopeOfARamp) {
  VelocityFilterConfig c{0.003, 30.0};
  VelocityFilterState s;
  JointVector v;
  for (int k = 0; k < 400; ++k) v = UpdateVelocityFilter(c, s, JointVector::LinSpaced(-1, 1) * (k * 0.003));
  for (int i = 0; i < kNumJoints; ++i) EXPECT_NEAR(v(i), -1.0 + 2.0 * i / 15.0, 1e-9);
}

TEST(VelocityFilter, PureDifferenceWithoutSmoothing) {
  VelocityFilterConfig c{0.003, 1e4};
  VelocityFilterState s;
  UpdateVelocityFilter(c, s, JointVector::Zero());
  const JointVector v = UpdateVelocityFilter(c, s, JointVector::Constant(0.003));
  EXPECT_TRUE(v.isApprox(JointVector::Constant(1.0)));
}

TEST(VelocityFilter, AttenuatesHighFrequencyNoise) {
  // alternating +-1 count quantisation noise (8.9e-5 rad) at Nyquist: raw difference 0.059 rad/s
  VelocityFilterConfig c{0.003, 30.0};
  VelocityFilterState s;
  double peak = 0.0;
  for (int k = 0; k < 300; ++k) {
    const JointVector& v = UpdateVelocityFilter(c, s, JointVector::Constant((k % 2) * 8.8763e-5));
    if (k > 100) peak = std::max(peak, std::abs(v(0)));
  }
  EXPECT_LT(peak, 0.059 * 0.5);
  EXPECT_GT(peak, 0.0);
}

TEST(VelocityFilter, AFingerWithoutAFreshSampleKeepsItsVelocityAndIsDifferencedOverTheGap) {
  VelocityFilterConfig c{0.003, 1e4};  // pure difference: the values are exact
  VelocityFilterState s;
  UpdateVelocityFilter(c, s, JointVector::Zero());
  UpdateVelocityFilter(c, s, JointVector::Constant(0.003));  // 1 rad/s everywhere
  // finger 2 misses two cycles (its angles stay at the last value, as the cycle assembler keeps them)
  JointVector q = JointVector::Constant(0.006);
  q.segment<4>(8).setConstant(0.003);
  EXPECT_TRUE(UpdateVelocityFilter(c, s, q, 0b1011).isApprox(JointVector::Constant(1.0)));
  q.head<8>().setConstant(0.009);
  q.tail<4>().setConstant(0.009);
  EXPECT_TRUE(UpdateVelocityFilter(c, s, q, 0b1011).isApprox(JointVector::Constant(1.0)));
  // back: 0.009 rad over three periods is still 1 rad/s, not a 3 rad/s spike
  const JointVector v = UpdateVelocityFilter(c, s, JointVector::Constant(0.012));
  EXPECT_TRUE(v.isApprox(JointVector::Constant(1.0))) << v.transpose();
}

TEST(VelocityFilter, AFingersFirstSampleStartsItAtZero) {
  VelocityFilterConfig c{0.003, 1e4};
  VelocityFilterState s;
  JointVector q = JointVector::Zero();
  UpdateVelocityFilter(c, s, q, 0b0001);  // only the index finger has reported
  q.segment<4>(4).setConstant(1.2);       // the middle finger's first angles: no velocity from 0
  const JointVector v = UpdateVelocityFilter(c, s, q, 0b0011);
  EXPECT_EQ(v, JointVector::Zero());
  EXPECT_EQ(s.sampled_fingers, 0b0011);
}

}  // namespace
}  // namespace allegro
