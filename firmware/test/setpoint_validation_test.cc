#include "setpoint_validation.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <vector>

namespace allegro {
namespace {

struct Fixture {
  SetpointLimits limits;
  std::vector<double> q = std::vector<double>(16, 0.2);
  std::vector<double> kq = std::vector<double>(16, 2.0);
  std::vector<double> gamma = std::vector<double>(16, 0.8);
  std::vector<double> kd = std::vector<double>(16, 0.05);
  SetpointRequest r;
  Fixture() {
    limits.q_lower_rad.setConstant(-0.5);
    limits.q_upper_rad.setConstant(1.5);
    limits.k_q_max_nm_per_rad = 10.0;
    limits.k_d_max_nm_s_per_rad = 0.5;
    limits.c_f.setConstant(400.0);
    r.sequence = 7;
    r.sender_utime = 123;
    r.num_joints = 16;
    Bind();
  }
  void Bind() {
    r.q_d_rad = q;
    r.k_q_nm_per_rad = kq;
    r.gamma = gamma;
    r.k_d_nm_s_per_rad = kd;
  }
  RejectReason Validate(std::int64_t last = kNoSequence) {
    Bind();
    return ValidateSetpoint(limits, r, last, out);
  }
  Setpoint out;
};

TEST(SetpointValidation, AcceptsAValidPerJointSetpoint) {
  Fixture f;
  ASSERT_EQ(f.Validate(), RejectReason::kNone);
  EXPECT_EQ(f.out.sequence, 7);
  EXPECT_EQ(f.out.target.q_rad, JointVector::Constant(0.2));
  EXPECT_EQ(f.out.target.k_q_nm_per_rad, JointVector::Constant(2.0));
  EXPECT_NEAR(f.out.target.k_d_nm_s_per_rad(0), std::sqrt(2.0 / 400.0), 1e-15);  // k_d from c_f
  EXPECT_EQ(f.out.interpolation_cycles, f.limits.default_interpolation_cycles);  // 0 -> default
}

TEST(SetpointValidation, AlphaGammaModeMultiplies) {
  Fixture f;
  f.r.stiffness_mode = kStiffnessAlphaGamma;
  f.r.alpha_nm_per_rad = 4.0;
  f.kq.assign(16, std::numeric_limits<double>::quiet_NaN());  // unused in this mode
  ASSERT_EQ(f.Validate(), RejectReason::kNone);
  EXPECT_NEAR(f.out.target.k_q_nm_per_rad(5), 3.2, 1e-15);
}

TEST(SetpointValidation, ExplicitDampingIsUsed) {
  Fixture f;
  f.r.has_k_d = true;
  ASSERT_EQ(f.Validate(), RejectReason::kNone);
  EXPECT_EQ(f.out.target.k_d_nm_s_per_rad, JointVector::Constant(0.05));
}

TEST(SetpointValidation, RejectsEveryKindOfBadInput) {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const double inf = std::numeric_limits<double>::infinity();
  struct Case {
    const char* name;
    void (*mutate)(Fixture&);
    RejectReason expected;
  };
  const Case cases[] = {
      {"num_joints", [](Fixture& f) { f.r.num_joints = 15; }, RejectReason::kWrongSize},
      {"q length", [](Fixture& f) { f.q.resize(15); }, RejectReason::kWrongSize},
      {"kq length", [](Fixture& f) { f.kq.resize(17); }, RejectReason::kWrongSize},
      {"kd length",
       [](Fixture& f) {
         f.r.has_k_d = true;
         f.kd.resize(3);
       },
       RejectReason::kWrongSize},
      {"gamma length",
       [](Fixture& f) {
         f.r.stiffness_mode = kStiffnessAlphaGamma;
         f.gamma.clear();
       },
       RejectReason::kWrongSize},
      {"q nan", [](Fixture& f) { f.q[4] = std::numeric_limits<double>::quiet_NaN(); }, RejectReason::kNonFinite},
      {"kq inf", [](Fixture& f) { f.kq[0] = std::numeric_limits<double>::infinity(); }, RejectReason::kNonFinite},
      {"alpha nan",
       [](Fixture& f) {
         f.r.stiffness_mode = kStiffnessAlphaGamma;
         f.r.alpha_nm_per_rad = std::numeric_limits<double>::quiet_NaN();
       },
       RejectReason::kNonFinite},
      {"gamma nan",
       [](Fixture& f) {
         f.r.stiffness_mode = kStiffnessAlphaGamma;
         f.r.alpha_nm_per_rad = 1;
         f.gamma[15] = std::numeric_limits<double>::quiet_NaN();
       },
       RejectReason::kNonFinite},
      {"alpha*gamma overflow",
       [](Fixture& f) {
         f.r.stiffness_mode = kStiffnessAlphaGamma;
         f.r.alpha_nm_per_rad = 1e300;
         f.gamma.assign(16, 1e300);
       },
       RejectReason::kNonFinite},
      {"kd nan",
       [](Fixture& f) {
         f.r.has_k_d = true;
         f.kd[2] = std::numeric_limits<double>::quiet_NaN();
       },
       RejectReason::kNonFinite},
      {"q above", [](Fixture& f) { f.q[3] = 1.5000001; }, RejectReason::kOutsideJointLimits},
      {"q below", [](Fixture& f) { f.q[12] = -0.6; }, RejectReason::kOutsideJointLimits},
      {"kq negative", [](Fixture& f) { f.kq[1] = -0.1; }, RejectReason::kStiffnessOutOfRange},
      {"kq high", [](Fixture& f) { f.kq[1] = 10.5; }, RejectReason::kStiffnessOutOfRange},
      {"alpha high",
       [](Fixture& f) {
         f.r.stiffness_mode = kStiffnessAlphaGamma;
         f.r.alpha_nm_per_rad = 20;
       },
       RejectReason::kStiffnessOutOfRange},
      {"kd high",
       [](Fixture& f) {
         f.r.has_k_d = true;
         f.kd[9] = 0.6;
       },
       RejectReason::kDampingOutOfRange},
      {"kd negative",
       [](Fixture& f) {
         f.r.has_k_d = true;
         f.kd[9] = -0.01;
       },
       RejectReason::kDampingOutOfRange},
      {"mode", [](Fixture& f) { f.r.stiffness_mode = 2; }, RejectReason::kBadStiffnessMode},
      {"interp negative", [](Fixture& f) { f.r.interpolation_cycles = -1; }, RejectReason::kBadInterpolation},
      {"interp huge", [](Fixture& f) { f.r.interpolation_cycles = 1 << 30; }, RejectReason::kBadInterpolation},
  };
  (void)nan;
  (void)inf;
  for (const Case& c : cases) {
    Fixture f;
    c.mutate(f);
    f.out.sequence = 4242;
    EXPECT_EQ(f.Validate(), c.expected) << c.name;
    EXPECT_EQ(f.out.sequence, 4242) << c.name << ": a rejected setpoint must leave `out` untouched";
    EXPECT_STRNE(RejectReasonName(c.expected), "") << c.name;
  }
}

TEST(SetpointValidation, SequenceMustStrictlyIncrease) {
  Fixture f;
  EXPECT_EQ(f.Validate(7), RejectReason::kStaleSequence);  // repeat
  EXPECT_EQ(f.Validate(8), RejectReason::kStaleSequence);  // older
  EXPECT_EQ(f.Validate(6), RejectReason::kNone);
  EXPECT_EQ(f.Validate(kNoSequence), RejectReason::kNone);  // first of a session
}

TEST(SetpointValidation, AdmissionPerArmSession) {
  Fixture f;
  f.Bind();
  SetpointAdmission adm;
  Setpoint out;
  f.r.session = 1;
  // not armed: refused, nothing remembered
  EXPECT_EQ(AdmitSetpoint(f.limits, false, 1, f.r, 100, adm, out), RejectReason::kNotArmed);
  EXPECT_EQ(AdmitSetpoint(f.limits, true, kNoSession, f.r, 100, adm, out), RejectReason::kNotArmed);
  EXPECT_EQ(adm.last_sequence, kNoSequence);
  ASSERT_EQ(AdmitSetpoint(f.limits, true, 1, f.r, 100, adm, out), RejectReason::kNone);
  EXPECT_EQ(out.receipt_mono_ns, 100);
  EXPECT_EQ(out.sequence, 7);
  EXPECT_EQ(out.session, 1);
  EXPECT_EQ(adm.last_sequence, 7);
  EXPECT_EQ(adm.session, 1);
  // the same sequence again in the same session: stale, the admission unchanged
  Setpoint again;
  EXPECT_EQ(AdmitSetpoint(f.limits, true, 1, f.r, 200, adm, again), RejectReason::kStaleSequence);
  EXPECT_EQ(adm.last_sequence, 7);
  // re-armed (session 2): the stream of session 1 is refused whatever its sequence
  f.r.sequence = 1000;
  EXPECT_EQ(AdmitSetpoint(f.limits, true, 2, f.r, 250, adm, again), RejectReason::kWrongSession);
  EXPECT_EQ(adm.session, 1);
  // a stream started for session 2 may start counting again
  f.r.session = 2;
  f.r.sequence = 1;
  ASSERT_EQ(AdmitSetpoint(f.limits, true, 2, f.r, 300, adm, out), RejectReason::kNone);
  EXPECT_EQ(adm.last_sequence, 1);
  EXPECT_EQ(adm.session, 2);
  // a rejected setpoint of a new session still starts that session
  f.r.session = 3;
  f.q[0] = 9.0;
  EXPECT_EQ(AdmitSetpoint(f.limits, true, 3, f.r, 400, adm, out), RejectReason::kOutsideJointLimits);
  EXPECT_EQ(adm.session, 3);
  EXPECT_EQ(adm.last_sequence, kNoSequence);
}

TEST(SetpointValidation, LimitsAreInclusive) {
  Fixture f;
  f.q.assign(16, 1.5);
  f.kq.assign(16, 10.0);
  EXPECT_EQ(f.Validate(), RejectReason::kNone);
  f.q.assign(16, -0.5);
  f.kq.assign(16, 0.0);
  EXPECT_EQ(f.Validate(), RejectReason::kNone);
}

}  // namespace
}  // namespace allegro
