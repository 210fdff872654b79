// Real-time set-up of the loop thread: SCHED_FIFO priority, CPU affinity, mlockall and a
// prefaulted stack. Each request is reported as granted or not, with the reason and the fix.
#pragma once

#include <string>
#include <vector>

#include "firmware_config.h"

namespace allegro {

struct RealtimeReport {
  std::vector<std::string> granted;
  std::vector<std::string> refused;  ///< each with its errno reason and what to change
  bool kernel_preempt_rt{false};     ///< /sys/kernel/realtime == 1
};

/// Applies `config` to the calling thread (and mlockall to the process). Never throws.
RealtimeReport ApplyRealtime(const RealtimeConfig& config);

}  // namespace allegro
