#include "hand_model.h"

namespace allegro {

JointVector HandModel::LowerLimits() const {
  JointVector v;
  for (int f = 0; f < kNumFingers; ++f)
    for (int j = 0; j < kJointsPerFinger; ++j) v(4 * f + j) = fingers[f].joints[j].lower_rad;
  return v;
}

JointVector HandModel::UpperLimits() const {
  JointVector v;
  for (int f = 0; f < kNumFingers; ++f)
    for (int j = 0; j < kJointsPerFinger; ++j) v(4 * f + j) = fingers[f].joints[j].upper_rad;
  return v;
}

double HandModel::TotalMass() const {
  double m = 0.0;
  for (const auto& f : fingers)
    for (const auto& j : f.joints)
      for (int b = 0; b < j.num_bodies; ++b) m += j.bodies[b].mass_kg;
  return m;
}

}  // namespace allegro
