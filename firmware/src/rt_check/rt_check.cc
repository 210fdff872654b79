#include "rt_check.h"

#include <nlohmann/json.hpp>

#include <charconv>
#include <fstream>
#include <sstream>
#include <system_error>

namespace allegro::rt {
namespace {

std::optional<std::string> ReadFile(const std::filesystem::path& path) {
  std::ifstream in(path);
  if (!in) return std::nullopt;
  std::ostringstream text;
  text << in.rdbuf();
  if (in.bad()) return std::nullopt;
  return text.str();
}

std::string_view Trim(std::string_view s) {
  const auto first = s.find_first_not_of(" \t\r\n");
  if (first == std::string_view::npos) return {};
  return s.substr(first, s.find_last_not_of(" \t\r\n") - first + 1);
}

template <typename T>
std::optional<T> ParseNumber(std::string_view text, int base = 10) {
  text = Trim(text);
  if (base == 16 && text.starts_with("0x")) text.remove_prefix(2);
  T value{};
  const auto [ptr, ec] = std::from_chars(text.data(), text.data() + text.size(), value, base);
  if (ec != std::errc{} || ptr != text.data() + text.size() || text.empty()) return std::nullopt;
  return value;
}

std::string Join(const std::set<int>& cpus) {
  std::string out;
  for (const int cpu : cpus) {
    if (!out.empty()) out += ',';
    out += std::to_string(cpu);
  }
  return out.empty() ? "none" : out;
}

// soft rlimits: kUnlimited, a value >= 0, or kUnknown when /proc/self/limits lacks the row
constexpr long long kUnlimited = -1;
constexpr long long kUnknown = -2;

long long LimitOr(const std::optional<std::string>& limits, std::string_view row) {
  if (!limits) return kUnknown;
  return ParseSoftLimit(*limits, row).value_or(kUnknown);
}

std::string LimitText(long long value, long long unit) {
  if (value == kUnlimited) return "unlimited";
  if (value == kUnknown) return "unknown";
  return unit == 1 ? std::to_string(value) : std::to_string(value / unit) + " KiB";
}

bool HasCap(std::optional<std::uint64_t> caps, int bit) {
  return caps.has_value() && ((caps.value() >> bit) & 1u) != 0;
}

RtFinding Ok(std::string check, std::string detail) { return {std::move(check), RtStatus::kOk, std::move(detail), ""}; }

RtFinding Kernel(const RtFacts& f) {
  const std::string version = f.kernel_version ? std::string(Trim(*f.kernel_version)) : "unknown";
  const std::string release = f.kernel_release ? std::string(Trim(*f.kernel_release)) : "unknown";
  const std::string what = release + " (" + version + ")";
  if (f.kernel_realtime && Trim(*f.kernel_realtime) == "1") {
    return Ok("kernel", "PREEMPT_RT " + what);
  }
  if (version.find("PREEMPT_RT") != std::string::npos) return Ok("kernel", "PREEMPT_RT " + what);
  const std::string fix =
      "install and boot a PREEMPT_RT kernel (Debian: apt install linux-image-rt-amd64; reboot and "
      "pick it in GRUB); the loop runs without it but its 3 ms deadline is not guaranteed";
  if (version.find("PREEMPT") != std::string::npos) {
    return {"kernel", RtStatus::kWarn, "preemptible, not PREEMPT_RT: " + what, fix};
  }
  return {"kernel", RtStatus::kWarn, "not preemptible: " + what, fix};
}

RtFinding SchedFifo(const RtFacts& f, const RtRequirements& r, std::optional<std::uint64_t> caps) {
  const long long rtprio = LimitOr(f.proc_limits, "Max realtime priority");
  const bool cap_nice = HasCap(caps, kCapSysNice);
  const std::string have = "RLIMIT_RTPRIO " + LimitText(rtprio, 1) + ", CAP_SYS_NICE " + (cap_nice ? "yes" : "no");
  if (r.sched_fifo_priority <= 0) {
    return Ok("sched_fifo", "not requested (realtime.sched_fifo_priority = 0); " + have);
  }
  const bool granted = cap_nice || rtprio == kUnlimited || rtprio >= r.sched_fifo_priority;
  if (granted) return Ok("sched_fifo", "priority " + std::to_string(r.sched_fifo_priority) + " allowed: " + have);
  return {"sched_fifo", RtStatus::kFail, "priority " + std::to_string(r.sched_fifo_priority) + " not allowed: " + have,
          "run as allegro-fw.service (AmbientCapabilities=CAP_SYS_NICE, LimitRTPRIO) or add "
          "`allegro - rtprio 90` to /etc/security/limits.d/allegro.conf and log in again"};
}

RtFinding Memlock(const RtFacts& f, const RtRequirements& r, std::optional<std::uint64_t> caps) {
  const long long limit = LimitOr(f.proc_limits, "Max locked memory");
  const bool cap_lock = HasCap(caps, kCapIpcLock);
  const std::string have = "RLIMIT_MEMLOCK " + LimitText(limit, 1024) + ", CAP_IPC_LOCK " + (cap_lock ? "yes" : "no");
  if (!r.lock_memory) return Ok("memlock", "not requested (realtime.lock_memory = false); " + have);
  if (cap_lock || limit == kUnlimited) return Ok("memlock", "mlockall allowed: " + have);
  return {"memlock", RtStatus::kFail, "mlockall(MCL_CURRENT|MCL_FUTURE) would fail or fault later: " + have,
          "run as allegro-fw.service (LimitMEMLOCK=infinity, AmbientCapabilities=CAP_IPC_LOCK) or add "
          "`allegro - memlock unlimited` to /etc/security/limits.d/allegro.conf"};
}

std::vector<RtFinding> Cpu(const RtFacts& f, const RtRequirements& r) {
  std::vector<RtFinding> out;
  const auto online = f.cpus_online ? ParseCpuList(*f.cpus_online) : std::nullopt;
  auto isolated = f.cpus_isolated ? ParseCpuList(*f.cpus_isolated) : std::nullopt;
  const auto isolcpus = f.cmdline ? CmdlineValue(*f.cmdline, "isolcpus") : std::nullopt;
  const std::string boot = isolcpus ? "isolcpus=" + *isolcpus : "no isolcpus= on the kernel command line";
  if (r.cpu < 0) {
    out.push_back({"cpu", RtStatus::kWarn, "loop thread not pinned (realtime.cpu = -1)",
                   "pin it to an isolated CPU: realtime.cpu = N in the firmware config, and keep "
                   "the other threads off N with CPUAffinity= in allegro-fw.service"});
    return out;
  }
  const std::string cpu = std::to_string(r.cpu);
  if (online && !online->contains(r.cpu)) {
    out.push_back({"cpu", RtStatus::kFail, "CPU " + cpu + " is not online (online: " + Join(*online) + ")",
                   "set realtime.cpu and CPUAffinity to an online CPU"});
    return out;
  }
  out.push_back(Ok("cpu", "loop thread pinned to CPU " + cpu));
  if (isolated && isolated->contains(r.cpu)) {
    out.push_back(Ok("cpu_isolation", "CPU " + cpu + " isolated (" + boot + ")"));
  } else {
    out.push_back(
        {"cpu_isolation", RtStatus::kWarn,
         "CPU " + cpu + " is not isolated (isolated: " + (isolated ? Join(*isolated) : "unknown") + "; " + boot + ")",
         "add `isolcpus=" + cpu + " nohz_full=" + cpu + " rcu_nocbs=" + cpu +
             "` to GRUB_CMDLINE_LINUX in /etc/default/grub, run update-grub, reboot"});
  }
  if (!f.cpu_governor) {
    out.push_back(Ok("cpu_governor", "no cpufreq on CPU " + cpu + " (fixed frequency)"));
  } else if (Trim(*f.cpu_governor) == "performance") {
    out.push_back(Ok("cpu_governor", "CPU " + cpu + " governor performance"));
  } else {
    out.push_back(
        {"cpu_governor", RtStatus::kWarn,
         "CPU " + cpu + " governor " + std::string(Trim(*f.cpu_governor)) + " (frequency changes add latency)",
         "echo performance > /sys/devices/system/cpu/cpu" + cpu +
             "/cpufreq/scaling_governor (persist with cpufrequtils or a tmpfiles.d rule)"});
  }
  return out;
}

RtFinding Can(const RtFacts& f, const RtRequirements& r) {
  const std::string& can = r.can_interface;
  if (!f.can_exists) {
    return {"can", RtStatus::kFail, "no network interface " + can,
            "plug in the CAN adapter (PCAN-USB: `lsusb | grep -i peak`, `modprobe peak_usb`, "
            "`dmesg | grep -i can`), then `systemctl restart allegro-can-setup`"};
  }
  const auto type = f.can_type ? ParseNumber<long>(*f.can_type) : std::nullopt;
  if (type != kArphrdCan) {
    return {"can", RtStatus::kFail,
            can + " is not a CAN interface (type " + (f.can_type ? std::string(Trim(*f.can_type)) : "?") + ")",
            "name the adapter's interface with --can (ip -brief link lists them)"};
  }
  const auto flags = f.can_flags ? ParseNumber<unsigned long>(*f.can_flags, 16) : std::nullopt;
  const std::string operstate = f.can_operstate ? std::string(Trim(*f.can_operstate)) : "?";
  const std::string kind = f.can_is_virtual ? "virtual CAN (vcan, test rig)" : "CAN adapter";
  const long qlen = f.can_tx_queue_len ? ParseNumber<long>(*f.can_tx_queue_len).value_or(-1) : -1;
  const long mtu = f.can_mtu ? ParseNumber<long>(*f.can_mtu).value_or(-1) : -1;
  const auto known = [](long v) { return v < 0 ? std::string("?") : std::to_string(v); };
  const std::string have = kind + ", operstate " + operstate + ", txqueuelen " + known(qlen) + ", mtu " + known(mtu);
  if (!flags || (*flags & 1u) == 0) {
    return {
        "can", RtStatus::kFail, can + " is down: " + have,
        "systemctl start allegro-can-setup (or: ip link set " + can + " up type can bitrate 1000000 restart-ms 100)"};
  }
  if (operstate == "down" || operstate == "lowerlayerdown" || operstate == "dormant") {
    return {"can", RtStatus::kFail, can + " is up but has no carrier (bus-off or stopped): " + have,
            "check the hand is powered, the cable, 120 Ohm termination at both ends and the bitrate "
            "(1 Mbit/s); `ip -details -statistics link show " +
                can + "` shows the controller state"};
  }
  if (qlen >= 0 && qlen < kMinCanTxQueueLen) {
    return {"can", RtStatus::kWarn, can + " txqueuelen " + std::to_string(qlen) + " is short: " + have,
            "ip link set " + can + " txqueuelen 1000 (allegro-can-setup does this)"};
  }
  // vcan is FD-capable (mtu 72) by default and carries classic frames unchanged
  if (mtu >= 0 && mtu != 16 && !f.can_is_virtual) {
    return {"can", RtStatus::kWarn, can + " is in CAN FD mode: " + have,
            "the Allegro V4 speaks classic CAN: ip link set " + can + " type can fd off"};
  }
  return Ok("can", can + ": " + have + " (bitrate: `ip -details link show " + can + "`)");
}

std::string_view StatusName(RtStatus s) {
  switch (s) {
    case RtStatus::kOk: return "ok";
    case RtStatus::kWarn: return "warn";
    case RtStatus::kFail: return "fail";
  }
  return "?";
}

}  // namespace

int ResolveLoopCpu(const std::set<int>& isolated, const std::set<int>& online, const std::set<int>& allowed) {
  for (const int cpu : isolated) {
    if (online.contains(cpu)) return cpu;
  }
  return allowed.size() >= 2 ? *allowed.rbegin() : -1;
}

std::optional<std::set<int>> ParseCpuList(std::string_view text) {
  std::set<int> cpus;
  text = Trim(text);
  while (!text.empty()) {
    const auto comma = text.find(',');
    const std::string_view item = Trim(text.substr(0, comma));
    text = comma == std::string_view::npos ? std::string_view{} : text.substr(comma + 1);
    const auto dash = item.find('-');
    const auto lo = ParseNumber<int>(item.substr(0, dash));
    const auto hi = dash == std::string_view::npos ? lo : ParseNumber<int>(item.substr(dash + 1));
    if (!lo || !hi || *lo > *hi || *lo < 0 || *hi > 4095) return std::nullopt;
    for (int cpu = *lo; cpu <= *hi; ++cpu) cpus.insert(cpu);
  }
  return cpus;
}

std::optional<std::uint64_t> ParseCapEff(std::string_view proc_status) {
  const auto pos = proc_status.find("CapEff:");
  if (pos == std::string_view::npos) return std::nullopt;
  std::string_view rest = proc_status.substr(pos + 7);
  return ParseNumber<std::uint64_t>(rest.substr(0, rest.find('\n')), 16);
}

std::optional<long long> ParseSoftLimit(std::string_view proc_limits, std::string_view row) {
  const auto pos = proc_limits.find(row);
  if (pos == std::string_view::npos) return std::nullopt;
  std::string_view rest = Trim(proc_limits.substr(pos + row.size()));
  const std::string_view soft = rest.substr(0, rest.find_first_of(" \t"));
  if (soft == "unlimited") return -1;
  return ParseNumber<long long>(soft);
}

std::optional<std::string> CmdlineValue(std::string_view cmdline, std::string_view key) {
  std::optional<std::string> value;  // the last occurrence wins, as in the kernel
  std::istringstream words{std::string(cmdline)};
  std::string word;
  const std::string prefix = std::string(key) + "=";
  while (words >> word) {
    if (word.starts_with(prefix)) value = word.substr(prefix.size());
  }
  // isolcpus= may start with flags ("managed_irq,domain,2-3"): keep the CPU list only
  if (value && key == "isolcpus") {
    std::string_view v = *value;
    while (!v.empty() && !(v.front() >= '0' && v.front() <= '9')) {
      const auto comma = v.find(',');
      v = comma == std::string_view::npos ? std::string_view{} : v.substr(comma + 1);
    }
    value = std::string(v);
  }
  return value;
}

RtFacts ReadRtFacts(const std::filesystem::path& root, const RtRequirements& requirements) {
  RtFacts f;
  const auto at = [&](std::string_view rel) { return root / std::filesystem::path(rel).relative_path(); };
  f.kernel_realtime = ReadFile(at("/sys/kernel/realtime"));
  f.kernel_version = ReadFile(at("/proc/sys/kernel/version"));
  f.kernel_release = ReadFile(at("/proc/sys/kernel/osrelease"));
  f.proc_status = ReadFile(at("/proc/self/status"));
  f.proc_limits = ReadFile(at("/proc/self/limits"));
  f.cmdline = ReadFile(at("/proc/cmdline"));
  f.cpus_online = ReadFile(at("/sys/devices/system/cpu/online"));
  f.cpus_isolated = ReadFile(at("/sys/devices/system/cpu/isolated"));
  if (requirements.cpu >= 0) {
    f.cpu_governor =
        ReadFile(at("/sys/devices/system/cpu/cpu" + std::to_string(requirements.cpu) + "/cpufreq/scaling_governor"));
  }
  const auto net = at("/sys/class/net") / requirements.can_interface;
  std::error_code ec;
  f.can_exists = !requirements.can_interface.empty() && std::filesystem::is_directory(net, ec);
  if (f.can_exists) {
    f.can_is_virtual = !std::filesystem::exists(net / "device", ec);
    f.can_type = ReadFile(net / "type");
    f.can_operstate = ReadFile(net / "operstate");
    f.can_flags = ReadFile(net / "flags");
    f.can_tx_queue_len = ReadFile(net / "tx_queue_len");
    f.can_mtu = ReadFile(net / "mtu");
  }
  return f;
}

std::vector<RtFinding> EvaluateRt(const RtFacts& facts, const RtRequirements& requirements) {
  const auto caps = facts.proc_status ? ParseCapEff(*facts.proc_status) : std::nullopt;
  std::vector<RtFinding> out;
  out.push_back(Kernel(facts));
  out.push_back(SchedFifo(facts, requirements, caps));
  out.push_back(Memlock(facts, requirements, caps));
  for (auto& finding : Cpu(facts, requirements)) out.push_back(std::move(finding));
  out.push_back(Can(facts, requirements));
  return out;
}

std::string FormatRtText(const std::vector<RtFinding>& findings) {
  std::string out;
  for (const RtFinding& f : findings) {
    const std::string_view tag = f.status == RtStatus::kOk     ? "[ ok ] "
                                 : f.status == RtStatus::kWarn ? "[warn] "
                                                               : "[FAIL] ";
    std::string name = f.check;
    name.resize(std::max<std::size_t>(name.size(), 14), ' ');
    out += std::string(tag) + name + f.detail + "\n";
    if (!f.fix.empty()) out += "       " + std::string(14, ' ') + "fix: " + f.fix + "\n";
  }
  out += RtExitCode(findings) == 0 ? "real-time check: no failures\n" : "real-time check: FAILED\n";
  return out;
}

std::string FormatRtJson(const std::vector<RtFinding>& findings) {
  nlohmann::json j;
  j["ok"] = RtExitCode(findings) == 0;
  j["findings"] = nlohmann::json::array();
  for (const RtFinding& f : findings) {
    j["findings"].push_back(
        {{"check", f.check}, {"status", StatusName(f.status)}, {"detail", f.detail}, {"fix", f.fix}});
  }
  return j.dump(1) + "\n";
}

int RtExitCode(const std::vector<RtFinding>& findings) {
  for (const RtFinding& f : findings) {
    if (f.status == RtStatus::kFail) return 1;
  }
  return 0;
}

}  // namespace allegro::rt
