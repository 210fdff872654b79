// Gravity-compensation torques of the hand for a given palm orientation.
#pragma once

#include <Eigen/Core>

#include "hand_model.h"
#include "joint_vector.h"

namespace allegro {

/// Gravity-compensating joint torques [Nm-equivalent], bus order:
///   tau_g_j = - sum_{bodies b carried by joint j or any later joint of the same finger}
///             (z_j x (c_b - o_j)) . (m_b g_palm)
/// with o_j, z_j the origin and axis of joint j and c_b the body's centre of mass, all in the
/// palm frame at the configuration q_rad. Adding tau_g to the command cancels gravity.
/// @param[in] model  kinematic + mass model (the file the hand or the simulator supplies)
/// @param[in] g_palm_m_per_s2  gravity vector expressed in the palm frame [m/s^2]
/// @param[in] q_rad  joint angles, dim 16
/// @return tau_g, dim 16. No allocation.
JointVector GravityTorques(const HandModel& model, const Eigen::Vector3d& g_palm_m_per_s2, const JointVector& q_rad);

/// Gravity vector in the palm frame from the palm's orientation in the world,
/// g_palm = R_world_palm^T g_world.
Eigen::Vector3d GravityInPalm(const Eigen::Matrix3d& R_world_palm, const Eigen::Vector3d& g_world_m_per_s2);

/// R_world_palm from URDF-convention fixed-axis roll-pitch-yaw [rad]: Rz(yaw) Ry(pitch) Rx(roll).
Eigen::Matrix3d RotationFromRpy(double roll_rad, double pitch_rad, double yaw_rad);

}  // namespace allegro
