// Groups the hand's position frames into control cycles. The hand streams four position frames
// (one per finger) every report period; a cycle closes when all four have arrived, when a finger
// repeats before the others came (a frame was lost: keep the hand's cadence), or at the deadline.
#pragma once

#include <cstdint>

#include "joint_vector.h"

namespace allegro {

/// How a cycle was closed.
enum class CycleClose : std::int8_t {
  kNone = 0,      ///< still collecting
  kComplete = 1,  ///< all four fingers arrived
  kRepeated = 2,  ///< a finger arrived twice: closed incomplete, the repeat opens the next cycle
  kDeadline = 3,  ///< deadline passed with fingers missing (possibly all)
};

struct CycleAssemblerState {
  JointVector q_rad{JointVector::Zero()};  ///< latest angle per joint (missing fingers keep theirs)
  std::uint8_t fresh{0};                   ///< fingers received in the open cycle
  std::uint8_t seen{0};                    ///< fingers received at least once since start
  std::int64_t opened_mono_ns{0};          ///< when the open cycle's deadline started counting
};

/// Closed cycle handed to the controller.
struct ClosedCycle {
  CycleClose how{CycleClose::kNone};
  std::uint8_t fresh{0};  ///< fingers with a new frame in this cycle
};

/// Starts counting the first deadline at `now_mono_ns`.
void ResetCycleAssembler(CycleAssemblerState& s, std::int64_t now_mono_ns);

/// Absolute CLOCK_MONOTONIC time at which the open cycle is closed by the deadline.
inline std::int64_t CycleDeadline(const CycleAssemblerState& s, std::int64_t deadline_ns) {
  return s.opened_mono_ns + deadline_ns;
}

/// Feeds the angles of one finger (4 joints, [rad]) received at `now_mono_ns`. If this closes a
/// cycle (complete, or a repeat that closes the previous one), returns how and copies that
/// cycle's angles to `closed_q_rad`; otherwise returns kNone and leaves `closed_q_rad` alone.
ClosedCycle AddFingerPositions(CycleAssemblerState& s, int finger, const double (&q4_rad)[kJointsPerFinger],
                               std::int64_t now_mono_ns, JointVector& closed_q_rad);

/// Closes the open cycle if its deadline has passed at `now_mono_ns` (kDeadline), else kNone.
ClosedCycle CheckDeadline(CycleAssemblerState& s, std::int64_t now_mono_ns, std::int64_t deadline_ns,
                          JointVector& closed_q_rad);

}  // namespace allegro
