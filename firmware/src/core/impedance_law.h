// The joint-impedance law of the paper (section IV-B).
#pragma once

#include "joint_vector.h"

namespace allegro {

/// tau = k_q (q_ref - q) - k_d qdot + tau_g, element-wise, all [Nm-equivalent]
/// (k_q [Nm/rad], k_d [Nm s/rad]). No allocation, no branches.
inline JointVector ImpedanceTorque(const JointVector& q_ref_rad, const JointVector& k_q_nm_per_rad,
                                   const JointVector& k_d_nm_s_per_rad, const JointVector& q_rad,
                                   const JointVector& qdot_rad_per_s, const JointVector& tau_g_nm) {
  return k_q_nm_per_rad.cwiseProduct(q_ref_rad - q_rad) - k_d_nm_s_per_rad.cwiseProduct(qdot_rad_per_s) + tau_g_nm;
}

/// Damping from stiffness through the per-joint "already stable" constants c_f:
/// k_d = sqrt(k_q / c_f) (paper IV-B). c_f > 0 [rad/(Nm s^2)], k_q >= 0.
inline JointVector DampingFromStiffness(const JointVector& k_q_nm_per_rad, const JointVector& c_f) {
  return k_q_nm_per_rad.cwiseQuotient(c_f).cwiseSqrt();
}

}  // namespace allegro
