#include "velocity_filter.h"

#include <cmath>
#include <numbers>

namespace allegro {

double VelocityFilterConfig::Gain() const {
  if (cutoff_hz * 2.0 * period_s >= 1.0) return 1.0;
  return period_s / (period_s + 1.0 / (2.0 * std::numbers::pi * cutoff_hz));
}

const JointVector& UpdateVelocityFilter(const VelocityFilterConfig& config, VelocityFilterState& state,
                                        const JointVector& q_rad, std::uint8_t fresh_fingers) {
  const double a = config.Gain();
  for (int f = 0; f < kNumFingers; ++f) {
    const auto bit = static_cast<std::uint8_t>(1u << f);
    int& periods = state.periods_since_sample[static_cast<std::size_t>(f)];
    const int i = kJointsPerFinger * f;
    if ((fresh_fingers & bit) == 0) {
      if ((state.sampled_fingers & bit) != 0) ++periods;
      continue;
    }
    if ((state.sampled_fingers & bit) == 0) {
      state.q_prev_rad.segment<kJointsPerFinger>(i) = q_rad.segment<kJointsPerFinger>(i);
      state.qdot_rad_per_s.segment<kJointsPerFinger>(i).setZero();
      state.sampled_fingers |= bit;
      periods = 1;
      continue;
    }
    const double dt = config.period_s * periods;
    auto qdot = state.qdot_rad_per_s.segment<kJointsPerFinger>(i);
    qdot += a * ((q_rad.segment<kJointsPerFinger>(i) - state.q_prev_rad.segment<kJointsPerFinger>(i)) / dt - qdot);
    state.q_prev_rad.segment<kJointsPerFinger>(i) = q_rad.segment<kJointsPerFinger>(i);
    periods = 1;
  }
  return state.qdot_rad_per_s;
}

}  // namespace allegro
