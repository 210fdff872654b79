#include "setpoint_interpolator.h"

namespace allegro {

void StartRamp(InterpolatorState& state, const ImpedanceTarget& goal, int cycles) {
  state.start = state.current;
  state.goal = goal;
  state.cycles_total = cycles < 1 ? 1 : cycles;
  state.cycles_done = 0;
}

void SetImmediately(InterpolatorState& state, const ImpedanceTarget& target) {
  state.start = target;
  state.goal = target;
  state.current = target;
  state.cycles_total = 1;
  state.cycles_done = 1;
}

const ImpedanceTarget& StepRamp(InterpolatorState& state) {
  if (state.cycles_done >= state.cycles_total) {
    state.current = state.goal;
    return state.current;
  }
  ++state.cycles_done;
  const double s = static_cast<double>(state.cycles_done) / static_cast<double>(state.cycles_total);
  state.current.q_rad = state.start.q_rad + s * (state.goal.q_rad - state.start.q_rad);
  state.current.k_q_nm_per_rad =
      state.start.k_q_nm_per_rad + s * (state.goal.k_q_nm_per_rad - state.start.k_q_nm_per_rad);
  state.current.k_d_nm_s_per_rad =
      state.start.k_d_nm_s_per_rad + s * (state.goal.k_d_nm_s_per_rad - state.start.k_d_nm_s_per_rad);
  if (state.cycles_done == state.cycles_total) state.current = state.goal;
  return state.current;
}

}  // namespace allegro
