#include "realtime.h"

#include <pthread.h>
#include <sched.h>
#include <sys/mman.h>

#include <cerrno>
#include <cstring>
#include <fstream>

namespace allegro {

namespace {

// touch the stack the loop will use so its pages are resident before the first cycle
void PrefaultStack() {
  constexpr std::size_t kBytes = 256 * 1024;
  unsigned char buffer[kBytes];
  for (std::size_t i = 0; i < kBytes; i += 4096) buffer[i] = 0;
  asm volatile("" : : "r"(buffer) : "memory");  // keep the writes: they are the point
}

}  // namespace

RealtimeReport ApplyRealtime(const RealtimeConfig& config) {
  RealtimeReport r;
  std::ifstream rt("/sys/kernel/realtime");
  int flag = 0;
  r.kernel_preempt_rt = static_cast<bool>(rt >> flag) && flag == 1;

  if (config.lock_memory) {
    if (::mlockall(MCL_CURRENT | MCL_FUTURE) == 0) {
      r.granted.push_back("mlockall(MCL_CURRENT|MCL_FUTURE)");
      PrefaultStack();
    } else {
      r.refused.push_back(std::string("mlockall: ") + std::strerror(errno) +
                          " (needs CAP_IPC_LOCK or 'memlock unlimited' in /etc/security/limits.conf)");
    }
  }
  if (config.cpu >= 0) {
    cpu_set_t set;
    CPU_ZERO(&set);
    CPU_SET(config.cpu, &set);
    const int e = pthread_setaffinity_np(pthread_self(), sizeof(set), &set);
    if (e == 0) {
      r.granted.push_back("CPU affinity: CPU " + std::to_string(config.cpu));
    } else {
      r.refused.push_back("CPU affinity " + std::to_string(config.cpu) + ": " + std::strerror(e) +
                          " (is the CPU online and in this process's cpuset?)");
    }
  }
  if (config.sched_fifo_priority > 0) {
    sched_param p{};
    p.sched_priority = config.sched_fifo_priority;
    const int e = pthread_setschedparam(pthread_self(), SCHED_FIFO, &p);
    if (e == 0) {
      r.granted.push_back("SCHED_FIFO priority " + std::to_string(config.sched_fifo_priority));
    } else {
      r.refused.push_back("SCHED_FIFO " + std::to_string(config.sched_fifo_priority) + ": " + std::strerror(e) +
                          " (needs CAP_SYS_NICE or 'rtprio 90' in /etc/security/limits.conf)");
    }
  }
  return r;
}

}  // namespace allegro
