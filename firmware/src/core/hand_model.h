// Kinematic + mass model of the hand for gravity compensation. Read from its file (format
// "allegro-hand-model/1", see firmware/README.md, "Hand model file") by hand_model_file.h.
#pragma once

#include <Eigen/Core>
#include <array>
#include <string>

#include "joint_vector.h"

namespace allegro {

/// Most rigid bodies one joint may carry (its link plus fixed children such as the tip).
inline constexpr int kMaxBodiesPerJoint = 4;

/// A rigid body carried by a joint.
struct BodyModel {
  double mass_kg{0.0};
  Eigen::Vector3d com_m{Eigen::Vector3d::Zero()};  ///< centre of mass in the joint's (moving) frame
};

/// One revolute joint: fixed pose in its parent frame at q = 0, then a rotation about `axis`.
struct JointModel {
  Eigen::Vector3d p_parent_joint_m{Eigen::Vector3d::Zero()};    ///< origin in the parent frame
  Eigen::Matrix3d R_parent_joint{Eigen::Matrix3d::Identity()};  ///< orientation in the parent frame
  Eigen::Vector3d axis{Eigen::Vector3d::UnitZ()};               ///< unit rotation axis, own frame
  double lower_rad{0.0};
  double upper_rad{0.0};
  std::array<BodyModel, kMaxBodiesPerJoint> bodies{};
  int num_bodies{0};
};

/// A finger: a serial chain of 4 joints rooted at the palm.
struct FingerModel {
  std::string name;
  std::array<JointModel, kJointsPerFinger> joints{};
};

/// The whole hand, fingers in bus order. Immutable after loading.
struct HandModel {
  std::string source;  ///< free text: where the numbers come from
  std::array<FingerModel, kNumFingers> fingers{};

  /// Joint limits in bus order [rad].
  JointVector LowerLimits() const;
  JointVector UpperLimits() const;
  /// Total mass of all bodies carried by joints [kg] (the palm is not in the model).
  double TotalMass() const;
};

}  // namespace allegro
