// Compute time of one control cycle (make bench). Targets (issue 3): the bare law within 2x of a
// plain arithmetic loop doing the same work, the whole cycle with gravity compensation (decode
// four position frames + law + limits + encode four torque frames) under 5 us, zero allocations
// (proved by firmware/test/no_alloc_test.cc). BM_Cycle* report the per-cycle median and p99
// measured call by call (clock_gettime around each cycle), besides Google Benchmark's mean.
#include <benchmark/benchmark.h>
#include <time.h>

#include <algorithm>
#include <array>
#include <vector>

#include "can_codec.h"
#include "controller.h"
#include "cycle_assembler.h"
#include "firmware_config.h"
#include "impedance_law.h"

namespace allegro {
namespace {

const FirmwareConfig& Config() {
  static const FirmwareConfig c = ReadFirmwareConfig(ALLEGRO_CONFIG_DIR "/allegro_v4_right.toml");
  return c;
}

JointVector Mid() { return 0.5 * (Config().controller.model.LowerLimits() + Config().controller.model.UpperLimits()); }

// The reference: the same arithmetic on plain arrays, no Eigen.
void BM_PlainArithmeticLaw(benchmark::State& state) {
  alignas(32) double q_ref[16], k_q[16], k_d[16], q[16], qdot[16], tau_g[16], tau[16];
  for (int i = 0; i < 16; ++i) {
    q_ref[i] = 0.1 * i, k_q[i] = 2.0, k_d[i] = 0.05, q[i] = 0.09 * i, qdot[i] = 0.01, tau_g[i] = 0.001;
  }
  for (auto _ : state) {
    benchmark::DoNotOptimize(q);
    for (int i = 0; i < 16; ++i) tau[i] = k_q[i] * (q_ref[i] - q[i]) - k_d[i] * qdot[i] + tau_g[i];
    benchmark::DoNotOptimize(tau);
    benchmark::ClobberMemory();
  }
}
BENCHMARK(BM_PlainArithmeticLaw);

void BM_ImpedanceLaw(benchmark::State& state) {
  const JointVector q_ref = JointVector::LinSpaced(0.0, 1.5), k_q = JointVector::Constant(2.0),
                    k_d = JointVector::Constant(0.05), qdot = JointVector::Constant(0.01),
                    tau_g = JointVector::Constant(0.001);
  JointVector q = JointVector::LinSpaced(0.0, 1.35);
  JointVector tau;
  for (auto _ : state) {
    benchmark::DoNotOptimize(q.data());
    tau = ImpedanceTorque(q_ref, k_q, k_d, q, qdot, tau_g);
    benchmark::DoNotOptimize(tau.data());
    benchmark::ClobberMemory();
  }
}
BENCHMARK(BM_ImpedanceLaw);

void BM_GravityTorques(benchmark::State& state) {
  JointVector q = Mid();
  JointVector tau;
  for (auto _ : state) {
    benchmark::DoNotOptimize(q.data());
    tau = GravityTorques(Config().controller.model, Config().controller.g_palm_m_per_s2, q);
    benchmark::DoNotOptimize(tau.data());
  }
}
BENCHMARK(BM_GravityTorques);

std::int64_t NowNs() {
  timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<std::int64_t>(ts.tv_sec) * 1'000'000'000 + ts.tv_nsec;
}

// decode 4 position frames -> assemble -> Step (tracking a ramping setpoint) -> encode 4 torques
void CycleBench(benchmark::State& state, bool gravity) {
  ControllerConfig config = Config().controller;
  config.gravity_compensation = gravity;
  ControllerState cs;
  ResetController(cs);
  CycleAssemblerState assembler;
  ResetCycleAssembler(assembler, 0);
  const JointVector q0 = Mid();
  std::array<can::Frame, 4> rx{};
  for (int f = 0; f < 4; ++f) {
    can::Position p{static_cast<std::uint8_t>(f), {}};
    for (int j = 0; j < 4; ++j) can::RadToCounts(q0(4 * f + j), &p.counts[static_cast<std::size_t>(j)]);
    can::Encode({0, p}, &rx[static_cast<std::size_t>(f)]);
  }
  Setpoint sp;
  sp.target.q_rad = q0 + JointVector::Constant(0.05);
  sp.target.k_q_nm_per_rad.setConstant(3.0);
  sp.target.k_d_nm_s_per_rad.setConstant(0.08);
  sp.interpolation_cycles = 5;
  std::vector<std::int64_t> samples;
  samples.reserve(1 << 22);
  std::int64_t now = 0;
  JointVector closed;
  std::array<can::Frame, 4> tx{};
  for (auto _ : state) {
    const std::int64_t t0 = NowNs();
    now += 3'000'000;
    ClosedCycle c{};
    for (const can::Frame& frame : rx) {
      can::Message m;
      can::Decode(frame, &m);
      const auto& p = std::get<can::Position>(m.payload);
      const std::array<double, 4> q = can::PositionRad(p);
      const double q4[4] = {q[0], q[1], q[2], q[3]};
      c = AddFingerPositions(assembler, p.finger, q4, now, closed);
    }
    CycleInput in;
    in.now_mono_ns = now;
    in.q_rad = closed;
    in.fresh_fingers = c.fresh;
    in.all_fingers_seen = true;
    in.command = cs.cycles == 1 ? Command::kArm : Command::kNone;
    sp.sequence = cs.cycles;
    sp.receipt_mono_ns = now;
    sp.target.q_rad(0) = q0(0) + 0.001 * static_cast<double>(cs.cycles % 40);  // a new ramp every cycle
    in.setpoint = cs.cycles > 1 ? &sp : nullptr;
    const CycleOutput out = Step(config, cs, in);
    for (int f = 0; f < 4; ++f) {
      const std::array<std::int32_t, 4> pwm = {out.pwm(4 * f), out.pwm(4 * f + 1), out.pwm(4 * f + 2),
                                               out.pwm(4 * f + 3)};
      can::EncodeTorquePwm(0, f, pwm, &tx[static_cast<std::size_t>(f)]);
    }
    benchmark::DoNotOptimize(tx);
    if (samples.size() < samples.capacity()) samples.push_back(NowNs() - t0);
  }
  if (state.iterations() > 10 && cs.state != FwState::kTracking)
    state.SkipWithError("the benchmark did not reach tracking");
  std::sort(samples.begin(), samples.end());
  if (!samples.empty()) {
    state.counters["median_ns"] = static_cast<double>(samples[samples.size() / 2]);
    state.counters["p99_ns"] = static_cast<double>(samples[samples.size() * 99 / 100]);
  }
}

void BM_CycleWithGravity(benchmark::State& state) { CycleBench(state, true); }
void BM_CycleWithoutGravity(benchmark::State& state) { CycleBench(state, false); }
BENCHMARK(BM_CycleWithGravity);
BENCHMARK(BM_CycleWithoutGravity);

}  // namespace
}  // namespace allegro

BENCHMARK_MAIN();
