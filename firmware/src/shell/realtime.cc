#include "realtime.h"

#include <pthread.h>
#include <sched.h>
#include <sys/mman.h>

#include <cerrno>
#include <cstring>
#include <fstream>
#include <set>
#include <sstream>

#include "rt_check.h"

namespace allegro {

namespace {

// touch the stack the loop will use so its pages are resident before the first cycle
void PrefaultStack() {
  constexpr std::size_t kBytes = 256 * 1024;
  unsigned char buffer[kBytes];
  for (std::size_t i = 0; i < kBytes; i += 4096) buffer[i] = 0;
  asm volatile("" : : "r"(buffer) : "memory");  // keep the writes: they are the point
}

std::set<int> CpuListFile(const char* path) {
  std::ifstream in(path);
  std::stringstream text;
  text << in.rdbuf();
  return rt::ParseCpuList(text.str()).value_or(std::set<int>{});
}

std::set<int> ThreadCpus() {
  cpu_set_t set;
  CPU_ZERO(&set);
  std::set<int> cpus;
  if (pthread_getaffinity_np(pthread_self(), sizeof(set), &set) != 0) return cpus;
  for (int cpu = 0; cpu < CPU_SETSIZE; ++cpu) {
    if (CPU_ISSET(cpu, &set)) cpus.insert(cpu);
  }
  return cpus;
}

}  // namespace

int AutoLoopCpu() {
  return rt::ResolveLoopCpu(CpuListFile("/sys/devices/system/cpu/isolated"),
                            CpuListFile("/sys/devices/system/cpu/online"), ThreadCpus());
}

RealtimeReport ApplyRealtime(const RealtimeConfig& config, const std::vector<pthread_t>& other_threads) {
  RealtimeReport r;
  std::ifstream rt("/sys/kernel/realtime");
  int flag = 0;
  r.kernel_preempt_rt = static_cast<bool>(rt >> flag) && flag == 1;

  if (config.lock_memory) {
    if (::mlockall(MCL_CURRENT | MCL_FUTURE) == 0) {
      r.granted.emplace_back("mlockall(MCL_CURRENT|MCL_FUTURE)");
      PrefaultStack();
    } else {
      r.refused.push_back(std::string("mlockall: ") + std::strerror(errno) +
                          " (needs CAP_IPC_LOCK or 'memlock unlimited' in /etc/security/limits.conf)");
    }
  }
  const bool automatic = config.cpu == RealtimeConfig::kCpuAuto;
  const int loop_cpu = automatic ? AutoLoopCpu() : config.cpu;
  if (automatic && loop_cpu < 0) {
    r.granted.emplace_back("CPU affinity: not pinned (cpu = \"auto\" with a single CPU: nothing to own)");
  }
  if (loop_cpu >= 0) {
    cpu_set_t others;  // what the loop thread had, without its own CPU: where the other threads go
    CPU_ZERO(&others);
    pthread_getaffinity_np(pthread_self(), sizeof(others), &others);
    CPU_CLR(loop_cpu, &others);
    cpu_set_t set;
    CPU_ZERO(&set);
    CPU_SET(loop_cpu, &set);
    const std::string which = "CPU " + std::to_string(loop_cpu) + (automatic ? " (cpu = \"auto\")" : "");
    const int e = pthread_setaffinity_np(pthread_self(), sizeof(set), &set);
    if (e == 0) {
      r.loop_cpu = loop_cpu;
      r.granted.push_back("CPU affinity: loop on " + which);
      if (CPU_COUNT(&others) > 0 && !other_threads.empty()) {
        int failed = 0;
        for (const pthread_t t : other_threads) {
          if (pthread_setaffinity_np(t, sizeof(others), &others) != 0) ++failed;
        }
        if (failed == 0) {
          r.granted.push_back("CPU affinity: the other " + std::to_string(other_threads.size()) + " threads off CPU " +
                              std::to_string(loop_cpu));
        } else {
          r.refused.push_back("CPU affinity: " + std::to_string(failed) + " other thread(s) could not leave CPU " +
                              std::to_string(loop_cpu));
        }
      } else if (!other_threads.empty()) {
        r.refused.push_back("CPU affinity: the other threads share CPU " + std::to_string(loop_cpu) +
                            " with the loop (the service may use no other CPU: widen CPUAffinity=)");
      }
    } else {
      r.refused.push_back("CPU affinity " + which + ": " + std::strerror(e) +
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
