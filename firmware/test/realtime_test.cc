// ApplyRealtime's CPU set-up on this machine: with realtime.cpu = "auto" the loop thread gets a
// CPU of its own and the other threads are moved off it (or, on one CPU, nothing is pinned).
#include "realtime.h"

#include <gtest/gtest.h>
#include <pthread.h>
#include <sched.h>

#include <atomic>
#include <set>
#include <thread>

namespace allegro {
namespace {

std::set<int> CpusOf(pthread_t t) {
  cpu_set_t set;
  CPU_ZERO(&set);
  std::set<int> out;
  if (pthread_getaffinity_np(t, sizeof(set), &set) != 0) return out;
  for (int cpu = 0; cpu < CPU_SETSIZE; ++cpu) {
    if (CPU_ISSET(cpu, &set)) out.insert(cpu);
  }
  return out;
}

TEST(Realtime, AutoCpuGivesTheLoopItsOwnCpu) {
  std::atomic<bool> stop{false};
  std::thread other([&] {
    while (!stop.load()) std::this_thread::yield();
  });
  const std::set<int> before = CpusOf(other.native_handle());
  RealtimeReport report;
  std::set<int> loop_cpus;
  // in a thread of its own, as the firmware's loop: the test runner's thread keeps its affinity
  std::thread loop([&] {
    RealtimeConfig config;
    config.cpu = RealtimeConfig::kCpuAuto;
    config.lock_memory = false;
    report = ApplyRealtime(config, {other.native_handle()});
    loop_cpus = CpusOf(pthread_self());
  });
  loop.join();
  const std::set<int> after = CpusOf(other.native_handle());
  stop = true;
  other.join();
  EXPECT_TRUE(report.refused.empty()) << report.refused.front();
  EXPECT_EQ(report.loop_cpu, AutoLoopCpu());
  if (before.size() < 2 && report.loop_cpu < 0) {
    EXPECT_EQ(after, before);  // one CPU: nothing pinned, nothing moved
    return;
  }
  ASSERT_GE(report.loop_cpu, 0);
  EXPECT_EQ(loop_cpus, std::set<int>{report.loop_cpu});
  EXPECT_FALSE(after.contains(report.loop_cpu));
  EXPECT_FALSE(after.empty());
}

TEST(Realtime, NoCpuRequestedPinsNothing) {
  std::set<int> before, after;
  RealtimeReport report;
  std::thread loop([&] {
    before = CpusOf(pthread_self());
    RealtimeConfig config;
    config.lock_memory = false;
    report = ApplyRealtime(config);
    after = CpusOf(pthread_self());
  });
  loop.join();
  EXPECT_EQ(report.loop_cpu, -1);
  EXPECT_EQ(after, before);
}

}  // namespace
}  // namespace allegro
