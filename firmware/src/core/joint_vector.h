// Fixed-size joint vectors of the Allegro Hand V4 (16 joints, bus order).
#pragma once

#include <Eigen/Core>
#include <cstdint>

namespace allegro {

/// Number of fingers on the bus (0 index, 1 middle, 2 ring, 3 thumb).
inline constexpr int kNumFingers = 4;
/// Joints per finger (0 = base/abduction ... 3 = distal).
inline constexpr int kJointsPerFinger = 4;
/// Flat joint count; flat index = 4 * finger + joint.
inline constexpr int kNumJoints = kNumFingers * kJointsPerFinger;

/// Bit mask with one bit per finger set.
inline constexpr std::uint8_t kAllFingersMask = (1u << kNumFingers) - 1;

/// One value per joint, bus order. Fixed size: never allocates.
using JointVector = Eigen::Matrix<double, kNumJoints, 1>;
/// PWM duty counts per joint, bus order.
using PwmVector = Eigen::Matrix<std::int16_t, kNumJoints, 1>;

}  // namespace allegro
