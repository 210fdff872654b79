// The hand model (limits, masses, the joint frames), on the default model file.
#include "hand_model.h"

#include <gtest/gtest.h>

#include "hand_model_file.h"

namespace allegro {
namespace {

TEST(HandModel, DefaultFileLoads) {
  const HandModel m = ReadHandModel(ALLEGRO_CONFIG_DIR "/allegro_v4_right.model.toml");
  EXPECT_EQ(m.fingers[0].name, "index");
  EXPECT_EQ(m.fingers[3].name, "thumb");
  // Menagerie masses without the palm (wonik_allegro/right_hand.xml loaded in MuJoCo: 0.6445 total, palm 0.351)
  EXPECT_NEAR(m.TotalMass(), 0.6445 - 0.3514, 2e-3);
  // joint limits of the V4 URDF / MJCF (allegro_hand_description_right.urdf, right_hand.xml)
  EXPECT_DOUBLE_EQ(m.LowerLimits()(0), -0.47);
  EXPECT_DOUBLE_EQ(m.UpperLimits()(1), 1.61);
  EXPECT_DOUBLE_EQ(m.LowerLimits()(12), 0.263);
  EXPECT_DOUBLE_EQ(m.UpperLimits()(15), 1.719);
  EXPECT_TRUE(m.fingers[3].joints[0].axis.isApprox(Eigen::Vector3d(-1, 0, 0)));
  EXPECT_EQ(m.fingers[0].joints[3].num_bodies, 2);  // distal link + tip
}

TEST(HandModel, ForwardKinematicsMatchesReferenceJointOrigins) {
  // FK check values at q = 0 (the V4 URDF's chain): index j3 (0, 52.98, 106.84) mm, thumb j3
  // (-13.2, 125.57, -82.38) mm
  const HandModel m = ReadHandModel(ALLEGRO_CONFIG_DIR "/allegro_v4_right.model.toml");
  auto origin = [&](int f, int j) {
    Eigen::Matrix3d R = Eigen::Matrix3d::Identity();
    Eigen::Vector3d p = Eigen::Vector3d::Zero();
    for (int k = 0; k <= j; ++k) {
      p += R * m.fingers[f].joints[k].p_parent_joint_m;
      R = R * m.fingers[f].joints[k].R_parent_joint;
    }
    return p;
  };
  EXPECT_TRUE(origin(0, 3).isApprox(Eigen::Vector3d(0, 0.05298, 0.10684), 1e-3));
  EXPECT_TRUE(origin(3, 3).isApprox(Eigen::Vector3d(-0.0132, 0.12557, -0.08238), 1e-3));
}

}  // namespace
}  // namespace allegro
