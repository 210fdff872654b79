// Proves that a control cycle performs no heap allocation: malloc and operator new are replaced
// by counting versions for this binary, and the count must not move across many Step() calls in
// every state (armed, tracking with ramps, watchdog hold, fault, idle).
#include <gtest/gtest.h>

#include <cstdlib>

#include "alloc_counter.h"
#include "controller.h"
#include "cycle_assembler.h"
#include "firmware_config.h"
#include "latest_slot.h"
#include "timing_stats.h"

namespace allegro {
namespace {

TEST(NoAllocation, CounterWorks) {
  g_allocations = 0;
  g_counting = true;
  void* volatile p = std::malloc(16);
  g_counting = false;
  std::free(p);
  EXPECT_EQ(g_allocations.load(), 1);
}

TEST(NoAllocation, ControlCycleInEveryState) {
  const FirmwareConfig fw = ReadFirmwareConfig(ALLEGRO_CONFIG_DIR "/allegro_v4_right.toml");
  const ControllerConfig& config = fw.controller;
  ControllerState state;
  CycleAssemblerState assembler;
  LatestSlot<Setpoint> slot;
  TimingWindow window;
  ResetController(state);
  ResetCycleAssembler(assembler, 0);
  const JointVector q0 = 0.5 * (config.model.LowerLimits() + config.model.UpperLimits());
  Setpoint sp;
  sp.target.q_rad = q0;
  sp.target.k_q_nm_per_rad.setConstant(3.0);
  sp.target.k_d_nm_s_per_rad.setConstant(0.1);
  sp.interpolation_cycles = 5;

  g_allocations = 0;
  g_counting = true;
  std::int64_t now = 0;
  JointVector closed;
  for (int k = 0; k < 2000; ++k) {
    now += 3'000'000;
    // frames in (the encoder drops out between cycles 1000 and 1020 -> fault)
    const bool dropout = k >= 1000 && k < 1020;
    ClosedCycle c{};
    for (int f = 0; f < kNumFingers && !dropout; ++f) {
      double q4[4];
      for (int j = 0; j < 4; ++j) q4[j] = q0(4 * f + j) + 0.01 * std::sin(0.01 * k + j);
      c = AddFingerPositions(assembler, f, q4, now, closed);
    }
    if (dropout) c = CheckDeadline(assembler, now + 5'000'000, 4'500'000, closed);
    CycleInput in;
    in.now_mono_ns = now;
    in.q_rad = closed;
    in.fresh_fingers = c.fresh;
    in.all_fingers_seen = assembler.seen == kAllFingersMask;
    in.command =
        k == 1 ? Command::kArm : (k == 1030 ? Command::kClearFault : (k == 1031 ? Command::kArm : Command::kNone));
    // setpoints every other cycle until 600, then silence (watchdog hold), then again
    Setpoint taken;
    if ((k < 600 || k > 1100) && k % 2 == 0) {
      sp.session = state.session;  // the planner streams in the current arm session
      sp.sequence = k;
      sp.receipt_mono_ns = now;
      sp.target.q_rad(0) = q0(0) + 0.001 * (k % 50);
      slot.Write(sp);
    }
    in.setpoint = slot.Read(taken) ? &taken : nullptr;
    const CycleOutput out = Step(config, state, in);
    window.Add(static_cast<float>(out.pwm(0)));
    if (k % 33 == 0) window.TakeSummary();
  }
  g_counting = false;
  EXPECT_EQ(g_allocations.load(), 0);
  // the run went through the states it claims to cover
  EXPECT_GT(state.setpoint_timeouts, 0);
  EXPECT_GT(state.setpoints_accepted, 500);
  EXPECT_EQ(state.state, FwState::kTracking);
  EXPECT_GT(state.missed_cycles, 0);
  EXPECT_GT(state.encoder_zeroed_cycles, 0);
}

}  // namespace
}  // namespace allegro

int main(int argc, char** argv) {
  ::testing::InitGoogleTest(&argc, argv);
  return RUN_ALL_TESTS();
}
