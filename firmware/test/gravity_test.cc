#include "gravity.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <numbers>

#include "hand_model_file.h"

namespace allegro {
namespace {

const HandModel& DefaultModel() {
  static const HandModel m = ReadHandModel(ALLEGRO_CONFIG_DIR "/allegro_v4_right.model.toml");
  return m;
}

// Independent computation: potential energy from homogeneous transforms (Eigen::Isometry3d and
// AngleAxis, not the Rodrigues code under test), differentiated numerically. The compensating
// torque is dV/dq, V = -sum m_b g . c_b(q).
double PotentialEnergy(const HandModel& model, const Eigen::Vector3d& g, const JointVector& q) {
  double v = 0.0;
  for (int f = 0; f < kNumFingers; ++f) {
    Eigen::Isometry3d X = Eigen::Isometry3d::Identity();
    for (int j = 0; j < kJointsPerFinger; ++j) {
      const JointModel& jm = model.fingers[f].joints[j];
      Eigen::Isometry3d fixed = Eigen::Isometry3d::Identity();
      fixed.translate(jm.p_parent_joint_m);
      fixed.rotate(jm.R_parent_joint);
      X = X * fixed * Eigen::AngleAxisd(q(4 * f + j), jm.axis);
      for (int b = 0; b < jm.num_bodies; ++b) v -= jm.bodies[b].mass_kg * g.dot(X * jm.bodies[b].com_m);
    }
  }
  return v;
}

JointVector NumericGravity(const HandModel& model, const Eigen::Vector3d& g, const JointVector& q) {
  JointVector tau;
  const double h = 1e-6;
  for (int i = 0; i < kNumJoints; ++i) {
    JointVector qp = q, qm = q;
    qp(i) += h;
    qm(i) -= h;
    tau(i) = (PotentialEnergy(model, g, qp) - PotentialEnergy(model, g, qm)) / (2 * h);
  }
  return tau;
}

TEST(Gravity, MatchesNumericDerivativeOfPotentialEnergy) {
  const HandModel& model = DefaultModel();
  const JointVector lo = model.LowerLimits(), hi = model.UpperLimits();
  const Eigen::Vector3d gs[] = {
      {0, 0, -9.81}, {9.81, 0, 0}, {0, -9.81, 0}, GravityInPalm(RotationFromRpy(0.3, -1.1, 2.0), {0, 0, -9.81})};
  // deterministic spread of configurations across the joint ranges
  for (int k = 0; k <= 6; ++k) {
    JointVector q;
    for (int i = 0; i < kNumJoints; ++i) {
      const double s = std::fmod(0.37 * k + 0.11 * i, 1.0);
      q(i) = lo(i) + s * (hi(i) - lo(i));
    }
    for (const auto& g : gs) {
      const JointVector analytic = GravityTorques(model, g, q);
      const JointVector numeric = NumericGravity(model, g, q);
      for (int i = 0; i < kNumJoints; ++i) EXPECT_NEAR(analytic(i), numeric(i), 1e-8) << "k " << k << " joint " << i;
    }
  }
}

TEST(Gravity, SinglePointMassByHand) {
  // one 0.1 kg mass 0.05 m along z of a joint rotating about y at the palm origin; gravity -x
  // (fingers horizontal-ish). tau = dV/dq with c = 0.05 (sin q, 0, cos q): V = -m g . c
  HandModel model;
  JointModel& j = model.fingers[1].joints[1];
  j.axis = Eigen::Vector3d::UnitY();
  j.bodies[0].mass_kg = 0.1;
  j.bodies[0].com_m = {0, 0, 0.05};
  j.num_bodies = 1;
  const Eigen::Vector3d g(-9.81, 0, 0);
  JointVector q = JointVector::Zero();
  for (double qi : {0.0, 0.4, 1.2}) {
    q(5) = qi;
    // V = -0.1 * (-9.81) * 0.05 sin q  ->  dV/dq = 0.1 * 9.81 * 0.05 cos q
    EXPECT_NEAR(GravityTorques(model, g, q)(5), 0.1 * 9.81 * 0.05 * std::cos(qi), 1e-12);
    EXPECT_NEAR(GravityTorques(model, g, q)(4), 0.0, 1e-12);  // j0 axis z: no lever about it
  }
}

TEST(Gravity, NoGravityNoTorque) {
  EXPECT_EQ(GravityTorques(DefaultModel(), Eigen::Vector3d::Zero(), JointVector::Constant(0.3)), JointVector::Zero());
}

TEST(Gravity, FingersPointingUpCarryNoFlexionTorqueAtZero) {
  // fingers straight along +z with gravity along -z: the middle finger's flexion joints (axis y,
  // CoMs on the z axis up to a tiny offset) need almost nothing
  const JointVector tau = GravityTorques(DefaultModel(), {0, 0, -9.81}, JointVector::Zero());
  for (int j = 1; j < 4; ++j) EXPECT_LT(std::abs(tau(4 + j)), 2e-4) << j;
  // palm horizontal (fingers along world x): the middle finger's j1 holds the whole finger
  const JointVector tau_h = GravityTorques(DefaultModel(), {9.81, 0, 0}, JointVector::Zero());
  EXPECT_GT(std::abs(tau_h(5)), 0.01);
  EXPECT_GT(std::abs(tau_h(5)), std::abs(tau_h(6)));
  EXPECT_GT(std::abs(tau_h(6)), std::abs(tau_h(7)));
}

TEST(Gravity, RpyConvention) {
  const Eigen::Matrix3d R = RotationFromRpy(0, std::numbers::pi / 2, 0);  // pitch 90 deg about y
  EXPECT_TRUE((R * Eigen::Vector3d::UnitZ()).isApprox(Eigen::Vector3d::UnitX()));
  // palm z (fingers) pointing along world x: world -z gravity appears along palm +x... check
  const Eigen::Vector3d g = GravityInPalm(R, {0, 0, -9.81});
  EXPECT_TRUE(g.isApprox(Eigen::Vector3d(9.81, 0, 0)));
}

}  // namespace
}  // namespace allegro
