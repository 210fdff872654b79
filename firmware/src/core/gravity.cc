#include "gravity.h"

#include <Eigen/Geometry>

namespace allegro {

namespace {

// Rodrigues' formula for a unit axis; cheaper than going through Eigen::AngleAxis.
Eigen::Matrix3d AxisRotation(const Eigen::Vector3d& a, double angle_rad) {
  const double c = std::cos(angle_rad), s = std::sin(angle_rad), t = 1.0 - c;
  Eigen::Matrix3d R;
  R << t * a.x() * a.x() + c, t * a.x() * a.y() - s * a.z(), t * a.x() * a.z() + s * a.y(),
      t * a.x() * a.y() + s * a.z(), t * a.y() * a.y() + c, t * a.y() * a.z() - s * a.x(),
      t * a.x() * a.z() - s * a.y(), t * a.y() * a.z() + s * a.x(), t * a.z() * a.z() + c;
  return R;
}

}  // namespace

JointVector GravityTorques(const HandModel& model, const Eigen::Vector3d& g_palm_m_per_s2, const JointVector& q_rad) {
  JointVector tau_g;
  for (int f = 0; f < kNumFingers; ++f) {
    const FingerModel& finger = model.fingers[f];
    // forward pass: joint origins/axes and per-joint mass moments in the palm frame
    Eigen::Vector3d o[kJointsPerFinger], z[kJointsPerFinger], moment[kJointsPerFinger];
    double mass[kJointsPerFinger];
    Eigen::Matrix3d R = Eigen::Matrix3d::Identity();
    Eigen::Vector3d p = Eigen::Vector3d::Zero();
    for (int j = 0; j < kJointsPerFinger; ++j) {
      const JointModel& jm = finger.joints[j];
      p += R * jm.p_parent_joint_m;
      R = R * jm.R_parent_joint;
      o[j] = p;
      z[j] = R * jm.axis;
      R = R * AxisRotation(jm.axis, q_rad(4 * f + j));
      mass[j] = 0.0;
      moment[j].setZero();
      for (int b = 0; b < jm.num_bodies; ++b) {
        mass[j] += jm.bodies[b].mass_kg;
        moment[j] += jm.bodies[b].mass_kg * (p + R * jm.bodies[b].com_m);
      }
    }
    // backward pass: everything distal of joint j hangs on joint j
    double m_sum = 0.0;
    Eigen::Vector3d s_sum = Eigen::Vector3d::Zero();
    for (int j = kJointsPerFinger - 1; j >= 0; --j) {
      m_sum += mass[j];
      s_sum += moment[j];
      tau_g(4 * f + j) = -z[j].dot((s_sum - m_sum * o[j]).cross(g_palm_m_per_s2));
    }
  }
  return tau_g;
}

Eigen::Vector3d GravityInPalm(const Eigen::Matrix3d& R_world_palm, const Eigen::Vector3d& g_world_m_per_s2) {
  return R_world_palm.transpose() * g_world_m_per_s2;
}

Eigen::Matrix3d RotationFromRpy(double roll_rad, double pitch_rad, double yaw_rad) {
  return (Eigen::AngleAxisd(yaw_rad, Eigen::Vector3d::UnitZ()) *
          Eigen::AngleAxisd(pitch_rad, Eigen::Vector3d::UnitY()) *
          Eigen::AngleAxisd(roll_rad, Eigen::Vector3d::UnitX()))
      .toRotationMatrix();
}

}  // namespace allegro
