#include "torque_limits.h"

#include <cmath>

namespace allegro {

JointVector LimitTorqueRate(const JointVector& tau_nm, const JointVector& tau_prev_nm, double max_step_nm) {
  return tau_prev_nm + (tau_nm - tau_prev_nm).cwiseMax(-max_step_nm).cwiseMin(max_step_nm);
}

JointVector ApplyJointLimitRule(const JointVector& tau_nm, const JointVector& q_rad, const JointVector& q_lower_rad,
                                const JointVector& q_upper_rad) {
  JointVector out = tau_nm;
  for (int i = 0; i < kNumJoints; ++i) {
    if (q_rad(i) >= q_upper_rad(i) && out(i) > 0.0) out(i) = 0.0;
    if (q_rad(i) <= q_lower_rad(i) && out(i) < 0.0) out(i) = 0.0;
  }
  return out;
}

JointVector TorqueBound(const TorqueLimitsConfig& config) { return config.pwm_limit / config.pwm_per_nm; }

PwmVector TorqueToPwm(const TorqueLimitsConfig& config, const JointVector& tau_nm) {
  PwmVector pwm;
  for (int i = 0; i < kNumJoints; ++i) {
    const double lim = config.pwm_limit(i);
    double v = std::round(tau_nm(i) * config.pwm_per_nm);
    if (!std::isfinite(v)) v = 0.0;  // never let a NaN reach the int16 conversion
    v = v > lim ? lim : (v < -lim ? -lim : v);
    pwm(i) = static_cast<std::int16_t>(v);
  }
  return pwm;
}

JointVector LimitTorque(const TorqueLimitsConfig& config, const JointVector& tau_nm, const JointVector& tau_prev_nm,
                        const JointVector& q_rad, PwmVector& pwm) {
  JointVector tau = tau_nm;
  if (config.tau_rate_limit_nm_per_s > 0.0) {
    tau = LimitTorqueRate(tau, tau_prev_nm, config.tau_rate_limit_nm_per_s * config.period_s);
  }
  tau = ApplyJointLimitRule(tau, q_rad, config.q_lower_rad, config.q_upper_rad);
  const JointVector bound = TorqueBound(config);
  tau = tau.cwiseMax(-bound).cwiseMin(bound);
  pwm = TorqueToPwm(config, tau);
  return tau;
}

}  // namespace allegro
