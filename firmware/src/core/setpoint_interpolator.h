// Linear ramp from the current reference to a new setpoint over N control cycles
// (the paper drives each new configuration as a 5-step linear trajectory).
#pragma once

#include "joint_vector.h"

namespace allegro {

/// One impedance target: reference angles and gains.
struct ImpedanceTarget {
  JointVector q_rad{JointVector::Zero()};
  JointVector k_q_nm_per_rad{JointVector::Zero()};
  JointVector k_d_nm_s_per_rad{JointVector::Zero()};
};

/// Ramp state (preallocated).
struct InterpolatorState {
  ImpedanceTarget start;
  ImpedanceTarget goal;
  ImpedanceTarget current;  ///< what the law uses this cycle
  int cycles_total{1};
  int cycles_done{1};
};

/// Starts a ramp from `state.current` to `goal` over `cycles` >= 1 steps (1 = jump now).
void StartRamp(InterpolatorState& state, const ImpedanceTarget& goal, int cycles);
/// Jumps to `target` at once (hold, arm).
void SetImmediately(InterpolatorState& state, const ImpedanceTarget& target);
/// Advances one cycle; after step k of N, current = start + (goal - start) k / N.
const ImpedanceTarget& StepRamp(InterpolatorState& state);

}  // namespace allegro
