#include "hand_model.h"

#include <gtest/gtest.h>

#include <fstream>
#include <sstream>
#include <string>

namespace allegro {
namespace {

std::string DefaultText() {
  std::ifstream in(ALLEGRO_CONFIG_DIR "/allegro_v4_right.model.toml");
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

std::string ErrorOf(const std::string& text) {
  try {
    ParseHandModel(text, "m.toml");
  } catch (const std::runtime_error& e) {
    return e.what();
  }
  return "";
}

std::string Replace(std::string s, const std::string& from, const std::string& to) {
  const auto p = s.find(from);
  EXPECT_NE(p, std::string::npos) << from;
  if (p != std::string::npos) s.replace(p, from.size(), to);
  return s;
}

TEST(HandModel, DefaultFileLoads) {
  const HandModel m = ReadHandModel(ALLEGRO_CONFIG_DIR "/allegro_v4_right.model.toml");
  EXPECT_EQ(m.fingers[0].name, "index");
  EXPECT_EQ(m.fingers[3].name, "thumb");
  // Menagerie masses without the palm (allegro-v4.md 4.5: 0.6445 total, palm 0.351)
  EXPECT_NEAR(m.TotalMass(), 0.6445 - 0.3514, 2e-3);
  // joint limits of the V4 URDF / MJCF (allegro-v4.md 4.2)
  EXPECT_DOUBLE_EQ(m.LowerLimits()(0), -0.47);
  EXPECT_DOUBLE_EQ(m.UpperLimits()(1), 1.61);
  EXPECT_DOUBLE_EQ(m.LowerLimits()(12), 0.263);
  EXPECT_DOUBLE_EQ(m.UpperLimits()(15), 1.719);
  EXPECT_TRUE(m.fingers[3].joints[0].axis.isApprox(Eigen::Vector3d(-1, 0, 0)));
  EXPECT_EQ(m.fingers[0].joints[3].num_bodies, 2);  // distal link + tip
}

TEST(HandModel, ForwardKinematicsMatchesReferenceJointOrigins) {
  // allegro-v4.md 4.3 FK check values at q = 0: index j3 (0, 52.98, 106.84) mm, thumb j3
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

TEST(HandModel, ErrorsNameTheKey) {
  const std::string t = DefaultText();
  EXPECT_NE(ErrorOf(Replace(t, "format = \"allegro-hand-model/1\"", "format = \"allegro-hand-model/9\"")).find("format"), std::string::npos);
  EXPECT_NE(ErrorOf(Replace(t, "axis = [0, 0, 1]", "axis = [0, 0, 2]")).find("fingers[0].joints[0].axis"),
            std::string::npos);
  EXPECT_NE(ErrorOf(Replace(t, "quat_wxyz = [1, 0, 0, 0]", "quat_wxyz = [1, 1, 0, 0]")).find("quat_wxyz"),
            std::string::npos);
  EXPECT_NE(ErrorOf(Replace(t, "xyz_m = [0, 0, 0.0164]", "xyz_m = [0, 0.0164]")).find("expected 3 numbers"),
            std::string::npos);
  EXPECT_NE(ErrorOf(Replace(t, "lower_rad = -0.47", "lowr_rad = -0.47")).find("unknown key"), std::string::npos);
  EXPECT_NE(ErrorOf(Replace(t, "mass_kg = 0.00723201635", "mass_kg = -1")).find("mass_kg"), std::string::npos);
  EXPECT_NE(ErrorOf(Replace(t, "upper_rad = 0.47", "upper_rad = -0.5")).find("below upper_rad"), std::string::npos);
  EXPECT_NE(ErrorOf(t.substr(0, t.find("[[fingers]]", t.find("name = \"ring\"") - 30))).find("expected 4 fingers"),
            std::string::npos);
  EXPECT_NE(ErrorOf("format = ").find("TOML syntax error"), std::string::npos);
  EXPECT_EQ(ErrorOf(t), "");
}

TEST(HandModel, MissingFileIsAClearError) {
  EXPECT_THROW(ReadHandModel("/nonexistent/model.toml"), std::runtime_error);
}

}  // namespace
}  // namespace allegro
