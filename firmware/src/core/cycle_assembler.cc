#include "cycle_assembler.h"

namespace allegro {

void ResetCycleAssembler(CycleAssemblerState& s, std::int64_t now_mono_ns) {
  s.q_rad.setZero();
  s.fresh = 0;
  s.seen = 0;
  s.opened_mono_ns = now_mono_ns;
}

ClosedCycle AddFingerPositions(CycleAssemblerState& s, int finger, const double (&q4_rad)[kJointsPerFinger],
                               std::int64_t now_mono_ns, JointVector& closed_q_rad) {
  ClosedCycle closed;
  const auto bit = static_cast<std::uint8_t>(1u << finger);
  if ((s.fresh & bit) != 0) {
    // the previous cycle lost a frame: close it as it is, this frame opens the next one
    closed = {CycleClose::kRepeated, s.fresh};
    closed_q_rad = s.q_rad;
    s.fresh = 0;
    s.opened_mono_ns = now_mono_ns;
  }
  for (int j = 0; j < kJointsPerFinger; ++j) s.q_rad(kJointsPerFinger * finger + j) = q4_rad[j];
  s.fresh |= bit;
  s.seen |= bit;
  if (closed.how == CycleClose::kNone && s.fresh == kAllFingersMask) {
    closed = {CycleClose::kComplete, s.fresh};
    closed_q_rad = s.q_rad;
    s.fresh = 0;
    s.opened_mono_ns = now_mono_ns;
  }
  return closed;
}

ClosedCycle CheckDeadline(CycleAssemblerState& s, std::int64_t now_mono_ns, std::int64_t deadline_ns,
                          JointVector& closed_q_rad) {
  if (now_mono_ns < CycleDeadline(s, deadline_ns)) return {};
  ClosedCycle closed{CycleClose::kDeadline, s.fresh};
  closed_q_rad = s.q_rad;
  s.fresh = 0;
  s.opened_mono_ns = now_mono_ns;
  return closed;
}

}  // namespace allegro
