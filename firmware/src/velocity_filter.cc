#include "velocity_filter.h"

#include <cmath>
#include <numbers>

namespace allegro {

double VelocityFilterConfig::Gain() const {
  if (cutoff_hz * 2.0 * period_s >= 1.0) return 1.0;
  return period_s / (period_s + 1.0 / (2.0 * std::numbers::pi * cutoff_hz));
}

const JointVector& UpdateVelocityFilter(const VelocityFilterConfig& config, VelocityFilterState& state,
                                        const JointVector& q_rad) {
  if (!state.initialised) {
    state.q_prev_rad = q_rad;
    state.qdot_rad_per_s.setZero();
    state.initialised = true;
    return state.qdot_rad_per_s;
  }
  const double a = config.Gain();
  state.qdot_rad_per_s += a * ((q_rad - state.q_prev_rad) / config.period_s - state.qdot_rad_per_s);
  state.q_prev_rad = q_rad;
  return state.qdot_rad_per_s;
}

}  // namespace allegro
