#include "setpoint_validation.h"

#include <cmath>

namespace allegro {

const char* RejectReasonName(RejectReason reason) {
  switch (reason) {
    case RejectReason::kNone: return "";
    case RejectReason::kWrongSize: return "wrong size (num_joints or array length != 16)";
    case RejectReason::kNonFinite: return "non-finite value";
    case RejectReason::kOutsideJointLimits: return "q_d outside the joint limits";
    case RejectReason::kStiffnessOutOfRange: return "stiffness outside the configured range";
    case RejectReason::kDampingOutOfRange: return "damping outside the configured range";
    case RejectReason::kBadStiffnessMode: return "unknown stiffness_mode";
    case RejectReason::kBadInterpolation: return "interpolation_cycles out of range";
    case RejectReason::kStaleSequence: return "stale or repeated sequence";
    case RejectReason::kNotArmed: return "firmware not armed";
    case RejectReason::kDecodeError: return "message did not decode";
    case RejectReason::kWrongSession: return "not from the current arm session (restart the stream after arm or hold)";
  }
  return "unknown";
}

namespace {

bool AllFinite(std::span<const double> v) {
  for (double x : v)
    if (!std::isfinite(x)) return false;
  return true;
}

}  // namespace

RejectReason ValidateSetpoint(const SetpointLimits& limits, const SetpointRequest& r,
                              std::int64_t last_accepted_sequence, Setpoint& out) {
  constexpr std::size_t n = kNumJoints;
  if (r.num_joints != kNumJoints || r.q_d_rad.size() != n) return RejectReason::kWrongSize;
  if (r.stiffness_mode != kStiffnessPerJoint && r.stiffness_mode != kStiffnessAlphaGamma) {
    return RejectReason::kBadStiffnessMode;
  }
  const bool per_joint = r.stiffness_mode == kStiffnessPerJoint;
  if (per_joint ? r.k_q_nm_per_rad.size() != n : r.gamma.size() != n) return RejectReason::kWrongSize;
  if (r.has_k_d && r.k_d_nm_s_per_rad.size() != n) return RejectReason::kWrongSize;

  // every value that is used must be finite
  if (!AllFinite(r.q_d_rad)) return RejectReason::kNonFinite;
  if (per_joint ? !AllFinite(r.k_q_nm_per_rad) : (!std::isfinite(r.alpha_nm_per_rad) || !AllFinite(r.gamma))) {
    return RejectReason::kNonFinite;
  }
  if (r.has_k_d && !AllFinite(r.k_d_nm_s_per_rad)) return RejectReason::kNonFinite;

  ImpedanceTarget t;
  for (int i = 0; i < kNumJoints; ++i) {
    t.q_rad(i) = r.q_d_rad[i];
    t.k_q_nm_per_rad(i) = per_joint ? r.k_q_nm_per_rad[i] : r.alpha_nm_per_rad * r.gamma[i];
  }
  if ((t.q_rad.array() < limits.q_lower_rad.array()).any() || (t.q_rad.array() > limits.q_upper_rad.array()).any()) {
    return RejectReason::kOutsideJointLimits;
  }
  if (!std::isfinite(t.k_q_nm_per_rad.sum())) return RejectReason::kNonFinite;  // alpha*gamma overflow
  if (t.k_q_nm_per_rad.minCoeff() < limits.k_q_min_nm_per_rad ||
      t.k_q_nm_per_rad.maxCoeff() > limits.k_q_max_nm_per_rad) {
    return RejectReason::kStiffnessOutOfRange;
  }
  if (r.has_k_d) {
    for (int i = 0; i < kNumJoints; ++i) t.k_d_nm_s_per_rad(i) = r.k_d_nm_s_per_rad[i];
  } else {
    t.k_d_nm_s_per_rad = t.k_q_nm_per_rad.cwiseQuotient(limits.c_f).cwiseSqrt();
  }
  if (t.k_d_nm_s_per_rad.minCoeff() < limits.k_d_min_nm_s_per_rad ||
      t.k_d_nm_s_per_rad.maxCoeff() > limits.k_d_max_nm_s_per_rad) {
    return RejectReason::kDampingOutOfRange;
  }
  if (r.interpolation_cycles < 0 || r.interpolation_cycles > limits.max_interpolation_cycles) {
    return RejectReason::kBadInterpolation;
  }
  if (last_accepted_sequence != kNoSequence && r.sequence <= last_accepted_sequence) {
    return RejectReason::kStaleSequence;
  }
  out.session = r.session;
  out.sequence = r.sequence;
  out.sender_utime = r.sender_utime;
  out.target = t;
  out.interpolation_cycles = r.interpolation_cycles == 0 ? limits.default_interpolation_cycles : r.interpolation_cycles;
  return RejectReason::kNone;
}

RejectReason AdmitSetpoint(const SetpointLimits& limits, bool firmware_active, std::int64_t session,
                           const SetpointRequest& request, std::int64_t receipt_mono_ns, SetpointAdmission& admission,
                           Setpoint& out) {
  if (!firmware_active || session == kNoSession) return RejectReason::kNotArmed;
  if (request.session != session) return RejectReason::kWrongSession;
  if (session != admission.session) {  // a new arm session: the planner may start counting again
    admission.session = session;
    admission.last_sequence = kNoSequence;
  }
  const RejectReason r = ValidateSetpoint(limits, request, admission.last_sequence, out);
  if (r != RejectReason::kNone) return r;
  out.receipt_mono_ns = receipt_mono_ns;
  admission.last_sequence = out.sequence;
  return RejectReason::kNone;
}

}  // namespace allegro
