// Validation of an impedance setpoint: it is accepted whole or rejected whole with a reason.
#pragma once

#include <cstdint>
#include <limits>
#include <span>

#include "joint_vector.h"
#include "setpoint_interpolator.h"

namespace allegro {

/// Why a setpoint was refused. The values are lcmt_allegro_status.REJECT_* (checked in lcm_convert.cc).
enum class RejectReason : std::int8_t {
  kNone = 0,
  kWrongSize = 1,            ///< num_joints or an array length is not 16
  kNonFinite = 2,            ///< NaN or Inf anywhere
  kOutsideJointLimits = 3,   ///< a q_d outside [lower, upper]
  kStiffnessOutOfRange = 4,  ///< a k_q (or alpha*gamma) outside the configured range
  kDampingOutOfRange = 5,    ///< a k_d outside the configured range
  kBadStiffnessMode = 6,     ///< unknown stiffness_mode
  kBadInterpolation = 7,     ///< interpolation_cycles < 0 or above the configured maximum
  kStaleSequence = 8,        ///< sequence not above the last accepted one (repeat or older)
  kNotArmed = 9,             ///< the firmware is not armed (start guard: a stale planner)
  kDecodeError = 10,         ///< the LCM message did not decode (wrong type or fingerprint)
  kWrongSession = 11,        ///< not from the current arm session (stream started before arm / hold)
};

/// Short human-readable name of a reason (static string).
const char* RejectReasonName(RejectReason reason);

/// Stiffness modes of lcmt_allegro_setpoint.
inline constexpr std::int8_t kStiffnessPerJoint = 0;
inline constexpr std::int8_t kStiffnessAlphaGamma = 1;

/// Sentinel for "no setpoint accepted yet".
inline constexpr std::int64_t kNoSequence = std::numeric_limits<std::int64_t>::min();
/// No arm session (idle, fault): lcmt_allegro_status.SESSION_NONE.
inline constexpr std::int64_t kNoSession = 0;

/// What a setpoint may contain (immutable, from the configuration).
struct SetpointLimits {
  JointVector q_lower_rad{JointVector::Constant(-1.0)};
  JointVector q_upper_rad{JointVector::Constant(1.0)};
  double k_q_min_nm_per_rad{0.0};
  double k_q_max_nm_per_rad{3.0};
  double k_d_min_nm_s_per_rad{0.0};
  double k_d_max_nm_s_per_rad{0.3};
  JointVector c_f{JointVector::Constant(400.0)};  ///< k_d = sqrt(k_q / c_f) when not given
  int default_interpolation_cycles{5};
  int max_interpolation_cycles{3333};
};

/// A setpoint as received, independent of the transport (spans into the decoded message).
struct SetpointRequest {
  std::int64_t session{kNoSession};  ///< the arm session the sender's stream belongs to
  std::int64_t sequence{0};
  std::int64_t sender_utime{0};
  int num_joints{0};
  std::span<const double> q_d_rad;
  std::int8_t stiffness_mode{kStiffnessPerJoint};
  std::span<const double> k_q_nm_per_rad;
  double alpha_nm_per_rad{0.0};
  std::span<const double> gamma;
  bool has_k_d{false};
  std::span<const double> k_d_nm_s_per_rad;
  std::int32_t interpolation_cycles{0};
};

/// A validated setpoint, ready for the loop (trivially copyable, fixed size).
struct Setpoint {
  std::int64_t session{kNoSession};
  std::int64_t sequence{kNoSequence};
  std::int64_t sender_utime{0};
  std::int64_t receipt_mono_ns{0};  ///< CLOCK_MONOTONIC when the transport received it
  ImpedanceTarget target;
  int interpolation_cycles{1};  ///< resolved: >= 1
};

/// Checks `request` against `limits` and the last accepted sequence. On kNone fills `out`
/// (receipt time left to the caller); otherwise `out` is untouched. Never allocates.
RejectReason ValidateSetpoint(const SetpointLimits& limits, const SetpointRequest& request,
                              std::int64_t last_accepted_sequence, Setpoint& out);

/// Sequence bookkeeping of the side that receives setpoints: per arm session (a new session may
/// start counting again), the last accepted sequence.
struct SetpointAdmission {
  std::int64_t session{kNoSession};
  std::int64_t last_sequence{kNoSequence};
};

/// A received setpoint as allegro-fw takes it: refused unless the firmware is armed
/// (`firmware_active`) and the setpoint names the current arm `session` (a stream started before
/// the last arm or operator hold names an older one), sequence check restarted per session,
/// validated; on kNone `out` is ready for the loop (receipt time set) and `admission` advanced.
/// Never allocates.
RejectReason AdmitSetpoint(const SetpointLimits& limits, bool firmware_active, std::int64_t session,
                           const SetpointRequest& request, std::int64_t receipt_mono_ns, SetpointAdmission& admission,
                           Setpoint& out);

}  // namespace allegro
