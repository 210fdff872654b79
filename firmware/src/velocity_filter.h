// Joint velocity from encoder angles: backward difference followed by a first-order low-pass.
#pragma once

#include "joint_vector.h"

namespace allegro {

/// Parameters (immutable). The filter assumes the nominal period, like libfranka's filters:
/// the hand's stream is the clock, a late cycle does not change the sample spacing it reports.
struct VelocityFilterConfig {
  double period_s{0.003};
  double cutoff_hz{30.0};  ///< >= Nyquist disables smoothing (pure difference)
  /// Smoothing gain of y += a (x - y): a = dt / (dt + 1 / (2 pi fc)) (libfranka lowpass_filter).
  double Gain() const;
};

/// State (preallocated); reset by the first sample.
struct VelocityFilterState {
  JointVector q_prev_rad{JointVector::Zero()};
  JointVector qdot_rad_per_s{JointVector::Zero()};
  bool initialised{false};
};

/// Feeds one sample of joint angles; returns the filtered velocity [rad/s]. The first sample
/// only initialises (velocity 0).
const JointVector& UpdateVelocityFilter(const VelocityFilterConfig& config, VelocityFilterState& state,
                                        const JointVector& q_rad);

}  // namespace allegro
