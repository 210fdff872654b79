#include "cycle_assembler.h"

#include <gtest/gtest.h>

namespace allegro {
namespace {

constexpr std::int64_t kMs = 1'000'000;
constexpr std::int64_t kDeadline = 4'500'000;

void Finger(double (&q)[4], double v) {
  for (double& x : q) x = v;
}

TEST(CycleAssembler, ClosesWhenAllFourFingersArrived) {
  CycleAssemblerState s;
  ResetCycleAssembler(s, 0);
  JointVector closed = JointVector::Constant(-1);
  double q[4];
  for (int f = 0; f < 3; ++f) {
    Finger(q, 0.1 * (f + 1));
    EXPECT_EQ(AddFingerPositions(s, f, q, f * 10'000, closed).how, CycleClose::kNone);
  }
  EXPECT_EQ(closed, JointVector::Constant(-1));  // untouched while collecting
  Finger(q, 0.4);
  const ClosedCycle c = AddFingerPositions(s, 3, q, 40'000, closed);
  EXPECT_EQ(c.how, CycleClose::kComplete);
  EXPECT_EQ(c.fresh, kAllFingersMask);
  EXPECT_DOUBLE_EQ(closed(0), 0.1);
  EXPECT_DOUBLE_EQ(closed(15), 0.4);
  EXPECT_EQ(s.seen, kAllFingersMask);
  EXPECT_EQ(s.opened_mono_ns, 40'000);  // the next deadline counts from the close
}

TEST(CycleAssembler, OrderDoesNotMatter) {
  CycleAssemblerState s;
  ResetCycleAssembler(s, 0);
  JointVector closed;
  double q[4] = {1, 2, 3, 4};
  EXPECT_EQ(AddFingerPositions(s, 2, q, 1, closed).how, CycleClose::kNone);
  EXPECT_EQ(AddFingerPositions(s, 0, q, 2, closed).how, CycleClose::kNone);
  EXPECT_EQ(AddFingerPositions(s, 3, q, 3, closed).how, CycleClose::kNone);
  EXPECT_EQ(AddFingerPositions(s, 1, q, 4, closed).how, CycleClose::kComplete);
  EXPECT_DOUBLE_EQ(closed(4 * 1 + 2), 3.0);
}

TEST(CycleAssembler, RepeatedFingerClosesTheIncompleteCycle) {
  // recorded sequence: cycle 1 loses finger 3's frame, cycle 2 is complete
  CycleAssemblerState s;
  ResetCycleAssembler(s, 0);
  JointVector closed;
  double q[4];
  Finger(q, 1.0);
  for (int f = 0; f < 3; ++f) AddFingerPositions(s, f, q, 3 * kMs, closed);
  Finger(q, 2.0);
  ClosedCycle c = AddFingerPositions(s, 0, q, 6 * kMs, closed);
  EXPECT_EQ(c.how, CycleClose::kRepeated);
  EXPECT_EQ(c.fresh, 0b0111);
  EXPECT_DOUBLE_EQ(closed(0), 1.0);  // the closed cycle's angles, not the repeat's
  for (int f = 1; f < 3; ++f) EXPECT_EQ(AddFingerPositions(s, f, q, 6 * kMs, closed).how, CycleClose::kNone);
  c = AddFingerPositions(s, 3, q, 6 * kMs, closed);
  EXPECT_EQ(c.how, CycleClose::kComplete);
  EXPECT_DOUBLE_EQ(closed(0), 2.0);
}

TEST(CycleAssembler, DeadlineClosesWithWhatArrived) {
  CycleAssemblerState s;
  ResetCycleAssembler(s, 10 * kMs);
  JointVector closed;
  EXPECT_EQ(CycleDeadline(s, kDeadline), 10 * kMs + kDeadline);
  EXPECT_EQ(CheckDeadline(s, 10 * kMs + kDeadline - 1, kDeadline, closed).how, CycleClose::kNone);
  double q[4] = {0.5, 0.5, 0.5, 0.5};
  AddFingerPositions(s, 1, q, 11 * kMs, closed);
  const ClosedCycle c = CheckDeadline(s, 10 * kMs + kDeadline, kDeadline, closed);
  EXPECT_EQ(c.how, CycleClose::kDeadline);
  EXPECT_EQ(c.fresh, 0b0010);
  EXPECT_DOUBLE_EQ(closed(5), 0.5);
  // with nothing arriving, deadlines keep closing empty cycles one deadline apart
  const ClosedCycle e = CheckDeadline(s, 10 * kMs + 2 * kDeadline, kDeadline, closed);
  EXPECT_EQ(e.how, CycleClose::kDeadline);
  EXPECT_EQ(e.fresh, 0);
}

TEST(CycleAssembler, MissingFingersKeepTheirLastAngles) {
  CycleAssemblerState s;
  ResetCycleAssembler(s, 0);
  JointVector closed;
  double q[4];
  Finger(q, 0.7);
  for (int f = 0; f < 4; ++f) AddFingerPositions(s, f, q, 0, closed);
  Finger(q, 0.9);
  AddFingerPositions(s, 0, q, kMs, closed);
  CheckDeadline(s, kDeadline, kDeadline, closed);
  EXPECT_DOUBLE_EQ(closed(0), 0.9);
  EXPECT_DOUBLE_EQ(closed(8), 0.7);
}

}  // namespace
}  // namespace allegro
