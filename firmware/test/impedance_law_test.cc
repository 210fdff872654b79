#include "impedance_law.h"

#include <gtest/gtest.h>

namespace allegro {
namespace {

TEST(ImpedanceLaw, MatchesTheFormulaPerJoint) {
  JointVector q_ref, k_q, k_d, q, qdot, tau_g;
  for (int i = 0; i < kNumJoints; ++i) {
    q_ref(i) = 0.1 * i;
    k_q(i) = 0.5 + 0.25 * i;
    k_d(i) = 0.01 * (i + 1);
    q(i) = 0.05 * i - 0.2;
    qdot(i) = 0.3 - 0.07 * i;
    tau_g(i) = 0.001 * (i - 8);
  }
  const JointVector tau = ImpedanceTorque(q_ref, k_q, k_d, q, qdot, tau_g);
  for (int i = 0; i < kNumJoints; ++i) {
    EXPECT_DOUBLE_EQ(tau(i), k_q(i) * (q_ref(i) - q(i)) - k_d(i) * qdot(i) + tau_g(i)) << i;
  }
}

TEST(ImpedanceLaw, AtRestOnTargetOnlyGravityRemains) {
  const JointVector q = JointVector::LinSpaced(-0.3, 1.2);
  const JointVector tau_g = JointVector::Constant(0.02);
  const JointVector tau =
      ImpedanceTorque(q, JointVector::Constant(3.0), JointVector::Constant(0.1), q, JointVector::Zero(), tau_g);
  EXPECT_EQ(tau, tau_g);
}

TEST(ImpedanceLaw, DampingFromStiffnessIsSqrtKqOverCf) {
  JointVector k_q = JointVector::LinSpaced(0.0, 6.0);
  JointVector c_f = JointVector::LinSpaced(100.0, 900.0);
  const JointVector k_d = DampingFromStiffness(k_q, c_f);
  for (int i = 0; i < kNumJoints; ++i) EXPECT_DOUBLE_EQ(k_d(i), std::sqrt(k_q(i) / c_f(i)));
  EXPECT_EQ(k_d(0), 0.0);  // zero stiffness -> zero damping
  // k_q = c_f k_d^2: the relation the planner can invert
  EXPECT_NEAR(c_f(5) * k_d(5) * k_d(5), k_q(5), 1e-12);
}

TEST(ImpedanceLaw, AlphaGammaScalesLinearly) {
  // CMS: k_q = alpha * Gamma; doubling alpha doubles the spring torque
  JointVector gamma;
  gamma << 0.7, 0.95, 1, 0.8, 0.7, 0.95, 1, 0.8, 0.7, 0.95, 1, 0.8, 1, 0.95, 1, 0.95;
  const JointVector q_ref = JointVector::Constant(0.5), q = JointVector::Constant(0.4);
  const JointVector z = JointVector::Zero();
  const JointVector t2 = ImpedanceTorque(q_ref, 2.0 * gamma, z, q, z, z);
  const JointVector t4 = ImpedanceTorque(q_ref, 4.0 * gamma, z, q, z, z);
  EXPECT_TRUE(t4.isApprox(2.0 * t2));
  EXPECT_NEAR(t2(0), 2.0 * 0.7 * 0.1, 1e-15);
}

}  // namespace
}  // namespace allegro
