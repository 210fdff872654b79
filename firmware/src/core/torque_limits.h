// The command path after the law: rate limit, joint-limit rule, PWM conversion and clamp.
#pragma once

#include "joint_vector.h"

namespace allegro {

/// Limits on the torque command (immutable).
struct TorqueLimitsConfig {
  double pwm_per_nm{1200.0};                           ///< duty counts per Nm-equivalent (vendor: 1200)
  JointVector pwm_limit{JointVector::Constant(1200)};  ///< |pwm| bound per joint [counts]
  double tau_rate_limit_nm_per_s{0.0};                 ///< max |d tau / dt|; 0 = off
  double period_s{0.003};
  JointVector q_lower_rad{JointVector::Constant(-1e9)};
  JointVector q_upper_rad{JointVector::Constant(1e9)};
};

/// Per-joint rate limit: |tau - tau_prev| <= rate * dt (libfranka limitRate on torque).
JointVector LimitTorqueRate(const JointVector& tau_nm, const JointVector& tau_prev_nm, double max_step_nm);

/// ros2_control's position rule: at or beyond a joint limit, torque that pushes further out is 0.
JointVector ApplyJointLimitRule(const JointVector& tau_nm, const JointVector& q_rad, const JointVector& q_lower_rad,
                                const JointVector& q_upper_rad);

/// Symmetric torque bound implied by the PWM limits: pwm_limit / pwm_per_nm.
JointVector TorqueBound(const TorqueLimitsConfig& config);

/// Torque [Nm-eq] -> PWM duty: round(tau * pwm_per_nm), clamped to +-pwm_limit; non-finite -> 0.
PwmVector TorqueToPwm(const TorqueLimitsConfig& config, const JointVector& tau_nm);

/// The whole command path, in order: rate limit against the last commanded torque, the
/// joint-limit rule (which wins over the rate limit: it is the safety rule), then the
/// symmetric bound. Returns the commanded torque; `pwm` receives the duty sent on the bus.
JointVector LimitTorque(const TorqueLimitsConfig& config, const JointVector& tau_nm, const JointVector& tau_prev_nm,
                        const JointVector& q_rad, PwmVector& pwm);

}  // namespace allegro
