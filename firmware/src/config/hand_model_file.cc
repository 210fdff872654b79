#include "hand_model_file.h"

#include <Eigen/Geometry>
#include <cmath>
#include <stdexcept>

#include "toml_helpers.h"

namespace allegro {

namespace th = toml_helpers;

namespace {

constexpr std::string_view kFormat = "allegro-hand-model/1";

JointModel ParseJoint(const toml::table& t, const std::string& origin, const std::string& prefix) {
  th::CheckKnownKeys(t, {"xyz_m", "quat_wxyz", "axis", "lower_rad", "upper_rad", "bodies", "name"}, origin, prefix);
  JointModel j;
  j.p_parent_joint_m = th::GetVector<3>(t, "xyz_m", origin, prefix);
  const Eigen::Vector4d q = th::GetVector<4>(t, "quat_wxyz", origin, prefix);
  if (std::abs(q.norm() - 1.0) > 1e-4) {
    th::Fail(origin, prefix + "quat_wxyz", "not a unit quaternion (norm " + std::to_string(q.norm()) + ")");
  }
  j.R_parent_joint = Eigen::Quaterniond(q(0), q(1), q(2), q(3)).normalized().toRotationMatrix();
  const Eigen::Vector3d axis = th::GetVector<3>(t, "axis", origin, prefix);
  if (std::abs(axis.norm() - 1.0) > 1e-6) {
    th::Fail(origin, prefix + "axis", "not a unit vector (norm " + std::to_string(axis.norm()) + ")");
  }
  j.axis = axis.normalized();
  j.lower_rad = th::GetDouble(t, "lower_rad", origin, prefix);
  j.upper_rad = th::GetDouble(t, "upper_rad", origin, prefix);
  if (!(j.lower_rad < j.upper_rad)) th::Fail(origin, prefix + "lower_rad", "must be below upper_rad");

  const toml::node* bn = t.get("bodies");
  if (bn == nullptr) th::Fail(origin, prefix + "bodies", "missing (use [] for a massless joint)");
  const toml::array* bodies = bn->as_array();
  if (bodies == nullptr) th::Fail(origin, prefix + "bodies", "expected an array of tables");
  if (static_cast<int>(bodies->size()) > kMaxBodiesPerJoint) {
    th::Fail(origin, prefix + "bodies", "at most " + std::to_string(kMaxBodiesPerJoint) + " bodies per joint");
  }
  for (std::size_t b = 0; b < bodies->size(); ++b) {
    const std::string bp = prefix + "bodies[" + std::to_string(b) + "].";
    const toml::table* bt = bodies->get(b)->as_table();
    if (bt == nullptr) th::Fail(origin, bp, "expected a table {mass_kg, com_m}");
    th::CheckKnownKeys(*bt, {"mass_kg", "com_m", "name"}, origin, bp);
    BodyModel body;
    body.mass_kg = th::GetDouble(*bt, "mass_kg", origin, bp);
    if (body.mass_kg < 0.0) th::Fail(origin, bp + "mass_kg", "must be >= 0");
    body.com_m = th::GetVector<3>(*bt, "com_m", origin, bp);
    j.bodies[static_cast<int>(b)] = body;
  }
  j.num_bodies = static_cast<int>(bodies->size());
  return j;
}

}  // namespace

HandModel ParseHandModel(std::string_view toml_text, const std::string& origin) {
  const toml::table root = th::ParseToml(toml_text, origin);
  th::CheckKnownKeys(root, {"format", "source", "fingers"}, origin);
  const auto format = th::GetOptionalString(root, "format", origin);
  if (!format) th::Fail(origin, "format", "missing (expected \"" + std::string(kFormat) + "\")");
  if (*format != kFormat)
    th::Fail(origin, "format", "unsupported \"" + *format + "\" (expected \"" + std::string(kFormat) + "\")");
  HandModel model;
  model.source = th::GetOptionalString(root, "source", origin).value_or("");

  const toml::array* fingers = root["fingers"].as_array();
  if (fingers == nullptr) th::Fail(origin, "fingers", "missing array of tables [[fingers]]");
  if (fingers->size() != kNumFingers) {
    th::Fail(origin, "fingers",
             "expected 4 fingers in bus order (index, middle, ring, thumb), got " + std::to_string(fingers->size()));
  }
  for (int f = 0; f < kNumFingers; ++f) {
    const std::string fp = "fingers[" + std::to_string(f) + "].";
    const toml::table* ft = fingers->get(static_cast<std::size_t>(f))->as_table();
    if (ft == nullptr) th::Fail(origin, fp, "expected a table");
    th::CheckKnownKeys(*ft, {"name", "joints"}, origin, fp);
    model.fingers[f].name = th::GetOptionalString(*ft, "name", origin, fp).value_or("");
    const toml::array* joints = (*ft)["joints"].as_array();
    if (joints == nullptr || joints->size() != kJointsPerFinger) {
      th::Fail(origin, fp + "joints", "expected exactly 4 [[fingers.joints]] tables");
    }
    for (int j = 0; j < kJointsPerFinger; ++j) {
      const std::string jp = fp + "joints[" + std::to_string(j) + "].";
      const toml::table* jt = joints->get(static_cast<std::size_t>(j))->as_table();
      if (jt == nullptr) th::Fail(origin, jp, "expected a table");
      model.fingers[f].joints[j] = ParseJoint(*jt, origin, jp);
    }
  }
  return model;
}

HandModel ReadHandModel(const std::string& path) { return ParseHandModel(th::ReadTextFile(path, "model file"), path); }

}  // namespace allegro
