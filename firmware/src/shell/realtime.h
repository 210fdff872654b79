// Real-time set-up of the loop thread: SCHED_FIFO priority, CPU affinity, mlockall and a
// prefaulted stack. Each request is reported as granted or not, with the reason and the fix.
#pragma once

#include <pthread.h>

#include <string>
#include <vector>

#include "firmware_config.h"

namespace allegro {

struct RealtimeReport {
  int loop_cpu{-1};  ///< the CPU the loop was pinned to, -1 = none
  std::vector<std::string> granted;
  std::vector<std::string> refused;  ///< each with its errno reason and what to change
  bool kernel_preempt_rt{false};     ///< /sys/kernel/realtime == 1
};

/// realtime.cpu = "auto" on this machine: rt::ResolveLoopCpu of /sys/devices/system/cpu/{isolated,
/// online} and the calling thread's affinity.
int AutoLoopCpu();

/// Applies `config` to the calling thread (the loop; and mlockall to the process). When the loop
/// gets a CPU, `other_threads` (LCM, publisher) are moved off it, onto the CPUs the loop thread had
/// before. Never throws.
RealtimeReport ApplyRealtime(const RealtimeConfig& config, const std::vector<pthread_t>& other_threads = {});

}  // namespace allegro
