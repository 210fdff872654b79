// `allegro-fw --check-rt`: is this machine (and this process) fit to run the control loop?
//
// Thin shell ReadRtFacts() reads files below a root directory ("/" on the robot PC, a fake tree
// in tests); pure EvaluateRt() turns those facts into findings, each with what to fix. Nothing
// here runs in the control loop, so it allocates and uses strings freely.
#pragma once

#include <cstdint>
#include <filesystem>
#include <optional>
#include <set>
#include <string>
#include <string_view>
#include <vector>

namespace allegro::rt {

/// What the firmware is configured to ask for (firmware config [realtime] and --can).
struct RtRequirements {
  std::string can_interface = "can0";
  int sched_fifo_priority = 0;  ///< 0 = normal scheduling, 1..99 = SCHED_FIFO priority wanted
  int cpu = -1;                 ///< CPU the loop thread is pinned to, -1 = not pinned
  bool lock_memory = true;      ///< mlockall(MCL_CURRENT | MCL_FUTURE) wanted
};

/// Raw contents of the files the check reads; nullopt = file absent or unreadable.
struct RtFacts {
  std::optional<std::string> kernel_realtime;  ///< /sys/kernel/realtime ("1" on PREEMPT_RT)
  std::optional<std::string> kernel_version;   ///< /proc/sys/kernel/version ("#1 SMP PREEMPT_RT ...")
  std::optional<std::string> kernel_release;   ///< /proc/sys/kernel/osrelease
  std::optional<std::string> proc_status;      ///< /proc/self/status (CapEff)
  std::optional<std::string> proc_limits;      ///< /proc/self/limits
  std::optional<std::string> cmdline;          ///< /proc/cmdline
  std::optional<std::string> cpus_online;      ///< /sys/devices/system/cpu/online
  std::optional<std::string> cpus_isolated;    ///< /sys/devices/system/cpu/isolated
  std::optional<std::string> cpu_governor;     ///< .../cpu<cpu>/cpufreq/scaling_governor
  // /sys/class/net/<can_interface>/...
  bool can_exists = false;
  bool can_is_virtual = false;               ///< no `device` link: vcan (rig), not an adapter
  std::optional<std::string> can_type;       ///< "280" = ARPHRD_CAN
  std::optional<std::string> can_operstate;  ///< "up", "down", "unknown" (vcan)
  std::optional<std::string> can_flags;      ///< "0x40c1"; bit 0 = IFF_UP
  std::optional<std::string> can_tx_queue_len;
  std::optional<std::string> can_mtu;  ///< 16 = classic CAN, 72 = CAN FD
};

enum class RtStatus : std::uint8_t { kOk, kWarn, kFail };

/// One line of the report.
struct RtFinding {
  std::string check;  ///< "kernel", "sched_fifo", "memlock", "cpu", "cpu_isolation", "cpu_governor", "can"
  RtStatus status{};
  std::string detail;  ///< what was found
  std::string fix;     ///< what to do about it ("" when ok)
};

/// Smallest tx queue [frames] that absorbs a burst of torque frames with the bus busy.
inline constexpr long kMinCanTxQueueLen = 100;
/// ARPHRD_CAN from <linux/if_arp.h>.
inline constexpr long kArphrdCan = 280;
/// Capability bits (<linux/capability.h>).
inline constexpr int kCapIpcLock = 14;
inline constexpr int kCapSysNice = 23;

/// Reads the facts below `root` ("/" in production). Never throws; absent files stay nullopt.
RtFacts ReadRtFacts(const std::filesystem::path& root, const RtRequirements& requirements);

/// Findings for `facts` against `requirements` (pure).
std::vector<RtFinding> EvaluateRt(const RtFacts& facts, const RtRequirements& requirements);

/// Human-readable report, one check per line plus an indented `fix:` line where needed.
std::string FormatRtText(const std::vector<RtFinding>& findings);
/// {"ok": bool, "findings": [{"check", "status": "ok|warn|fail", "detail", "fix"}]}.
std::string FormatRtJson(const std::vector<RtFinding>& findings);
/// Exit code of --check-rt: 0 no failure (warnings allowed), 1 at least one failure.
int RtExitCode(const std::vector<RtFinding>& findings);

/// The loop's own CPU for realtime.cpu = "auto" (pure): the lowest isolated CPU that is online
/// (isolcpus=: the kernel keeps other work off it); else, with at least two CPUs `allowed` (the
/// process's affinity, e.g. the unit's CPUAffinity=), the highest of them - the others keep the
/// rest; else -1 (one CPU: nothing to own, the loop is not pinned).
int ResolveLoopCpu(const std::set<int>& isolated, const std::set<int>& online, const std::set<int>& allowed);

// Parsers, exposed for tests (pure).
/// CPU list as in sysfs and isolcpus= ("0-2,5"); nullopt when malformed.
std::optional<std::set<int>> ParseCpuList(std::string_view text);
/// CapEff of /proc/<pid>/status as a bit mask; nullopt when absent.
std::optional<std::uint64_t> ParseCapEff(std::string_view proc_status);
/// Soft limit of a /proc/<pid>/limits row ("Max realtime priority"); -1 = unlimited.
std::optional<long long> ParseSoftLimit(std::string_view proc_limits, std::string_view row);
/// Value of a kernel command-line parameter (`isolcpus=2,3` -> "2,3"); nullopt when absent.
std::optional<std::string> CmdlineValue(std::string_view cmdline, std::string_view key);

}  // namespace allegro::rt
