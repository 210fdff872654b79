// Joint velocity from encoder angles: backward difference followed by a first-order low-pass.
#pragma once

#include <array>
#include <cstdint>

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

/// State (preallocated); each finger starts with its first fresh sample.
struct VelocityFilterState {
  JointVector q_prev_rad{JointVector::Zero()};  ///< last fresh sample per joint
  JointVector qdot_rad_per_s{JointVector::Zero()};
  std::array<int, kNumFingers> periods_since_sample{};  ///< periods from q_prev to the next sample (>= 1)
  std::uint8_t sampled_fingers{0};                      ///< bit f: finger f has had a fresh sample
};

/// Feeds one sample of joint angles; returns the filtered velocity [rad/s]. A finger's first
/// fresh sample only initialises it (velocity 0). Fingers not in `fresh_fingers` brought no new
/// angle: their velocity and previous sample are kept, and their next fresh sample is
/// differenced over every period since the last one (no spike after a lost frame).
const JointVector& UpdateVelocityFilter(const VelocityFilterConfig& config, VelocityFilterState& state,
                                        const JointVector& q_rad, std::uint8_t fresh_fingers = kAllFingersMask);

}  // namespace allegro
