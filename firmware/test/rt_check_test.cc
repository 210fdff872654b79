#include "rt_check.h"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <unistd.h>
#include <fstream>
#include <map>

namespace allegro::rt {
namespace {

namespace fs = std::filesystem;

// A fake root with the files of a well set-up robot PC; tests change or remove single files.
class FakeRoot : public ::testing::Test {
 protected:
  void SetUp() override {
    root_ = fs::temp_directory_path() / ("rt_check_test_" + std::to_string(::getpid()) + "_" +
                                         ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(root_);
    Write("sys/kernel/realtime", "1\n");
    Write("proc/sys/kernel/version", "#1 SMP PREEMPT_RT Debian 6.1.158-1 (2025-11-10)\n");
    Write("proc/sys/kernel/osrelease", "6.1.0-41-rt-amd64\n");
    Write("proc/self/status",
          "Name:\tallegro-fw\nCapInh:\t0000000000000000\nCapPrm:\t0000000000804000\n"
          "CapEff:\t0000000000804000\nCapBnd:\t000001ffffffffff\n");
    Write("proc/self/limits",
          "Limit                     Soft Limit           Hard Limit           Units     \n"
          "Max locked memory         8388608              8388608              bytes     \n"
          "Max realtime priority     0                    0                                \n");
    Write("proc/cmdline",
          "BOOT_IMAGE=/vmlinuz-6.1.0-41-rt-amd64 root=UUID=x ro quiet isolcpus=managed_irq,domain,3 nohz_full=3\n");
    Write("sys/devices/system/cpu/online", "0-3\n");
    Write("sys/devices/system/cpu/isolated", "3\n");
    Write("sys/devices/system/cpu/cpu3/cpufreq/scaling_governor", "performance\n");
    Write("sys/class/net/can0/type", "280\n");
    Write("sys/class/net/can0/operstate", "up\n");
    Write("sys/class/net/can0/flags", "0x40c1\n");
    Write("sys/class/net/can0/tx_queue_len", "1000\n");
    Write("sys/class/net/can0/mtu", "16\n");
    fs::create_directories(root_ / "sys/class/net/can0/device");
    requirements_.sched_fifo_priority = 80;
    requirements_.cpu = 3;
  }
  void TearDown() override { fs::remove_all(root_); }

  void Write(const std::string& rel, const std::string& text) {
    fs::create_directories((root_ / rel).parent_path());
    std::ofstream(root_ / rel) << text;
  }
  void Remove(const std::string& rel) { fs::remove_all(root_ / rel); }

  std::map<std::string, RtFinding> Run() {
    std::map<std::string, RtFinding> by_check;
    for (auto& f : EvaluateRt(ReadRtFacts(root_, requirements_), requirements_)) by_check[f.check] = f;
    return by_check;
  }

  fs::path root_;
  RtRequirements requirements_;
};

TEST_F(FakeRoot, WellConfiguredMachinePasses) {
  const auto findings = EvaluateRt(ReadRtFacts(root_, requirements_), requirements_);
  ASSERT_EQ(findings.size(), 7u);
  for (const auto& f : findings) {
    EXPECT_EQ(f.status, RtStatus::kOk) << f.check << ": " << f.detail << " / " << f.fix;
    EXPECT_TRUE(f.fix.empty()) << f.check;
  }
  EXPECT_EQ(RtExitCode(findings), 0);
  EXPECT_NE(FormatRtText(findings).find("no failures"), std::string::npos);
  const auto j = nlohmann::json::parse(FormatRtJson(findings));
  EXPECT_TRUE(j["ok"].get<bool>());
  EXPECT_EQ(j["findings"].size(), 7u);
  EXPECT_EQ(j["findings"][0]["check"], "kernel");
}

TEST_F(FakeRoot, KernelWithoutPreemptRt) {
  Remove("sys/kernel/realtime");
  Write("proc/sys/kernel/version", "#1 SMP PREEMPT_DYNAMIC Debian 6.1.158-1\n");
  auto f = Run()["kernel"];
  EXPECT_EQ(f.status, RtStatus::kWarn);
  EXPECT_NE(f.detail.find("not PREEMPT_RT"), std::string::npos);
  EXPECT_NE(f.fix.find("linux-image-rt-amd64"), std::string::npos);
  // the uname version alone is enough on kernels without /sys/kernel/realtime
  Write("proc/sys/kernel/version", "#1 SMP PREEMPT_RT Thu\n");
  EXPECT_EQ(Run()["kernel"].status, RtStatus::kOk);
  Write("proc/sys/kernel/version", "#1 SMP Debian\n");
  EXPECT_NE(Run()["kernel"].detail.find("not preemptible"), std::string::npos);
}

TEST_F(FakeRoot, SchedFifoNeedsCapOrRlimit) {
  Write("proc/self/status", "CapEff:\t0000000000004000\n");  // IPC_LOCK only
  auto f = Run()["sched_fifo"];
  EXPECT_EQ(f.status, RtStatus::kFail);
  EXPECT_NE(f.fix.find("CAP_SYS_NICE"), std::string::npos);
  EXPECT_EQ(RtExitCode(EvaluateRt(ReadRtFacts(root_, requirements_), requirements_)), 1);
  Write("proc/self/limits", "Max realtime priority     90                   90\n");
  EXPECT_EQ(Run()["sched_fifo"].status, RtStatus::kOk);
  requirements_.sched_fifo_priority = 95;
  EXPECT_EQ(Run()["sched_fifo"].status, RtStatus::kFail);
  requirements_.sched_fifo_priority = 0;
  EXPECT_EQ(Run()["sched_fifo"].status, RtStatus::kOk);
}

TEST_F(FakeRoot, MemlockNeedsCapOrUnlimited) {
  Write("proc/self/status", "CapEff:\t0000000000800000\n");  // SYS_NICE only
  auto f = Run()["memlock"];
  EXPECT_EQ(f.status, RtStatus::kFail);
  EXPECT_NE(f.detail.find("8192 KiB"), std::string::npos);
  EXPECT_NE(f.fix.find("LimitMEMLOCK=infinity"), std::string::npos);
  Write("proc/self/limits", "Max locked memory         unlimited            unlimited            bytes\n");
  EXPECT_EQ(Run()["memlock"].status, RtStatus::kOk);
  Remove("proc/self/limits");
  Remove("proc/self/status");
  EXPECT_EQ(Run()["memlock"].status, RtStatus::kFail);  // unknown rights are not rights
  requirements_.lock_memory = false;
  EXPECT_EQ(Run()["memlock"].status, RtStatus::kOk);
}

TEST_F(FakeRoot, CpuPinningIsolationGovernor) {
  Write("sys/devices/system/cpu/isolated", "\n");
  auto f = Run()["cpu_isolation"];
  EXPECT_EQ(f.status, RtStatus::kWarn);
  EXPECT_NE(f.fix.find("isolcpus=3 nohz_full=3 rcu_nocbs=3"), std::string::npos);
  Write("sys/devices/system/cpu/cpu3/cpufreq/scaling_governor", "powersave\n");
  EXPECT_EQ(Run()["cpu_governor"].status, RtStatus::kWarn);
  Remove("sys/devices/system/cpu/cpu3/cpufreq");
  EXPECT_EQ(Run()["cpu_governor"].status, RtStatus::kOk);
  requirements_.cpu = 7;
  EXPECT_EQ(Run()["cpu"].status, RtStatus::kFail);
  requirements_.cpu = -1;
  const auto unpinned = Run();
  EXPECT_EQ(unpinned.at("cpu").status, RtStatus::kWarn);
  EXPECT_EQ(unpinned.count("cpu_isolation"), 0u);
}

TEST_F(FakeRoot, CanInterfaceStates) {
  EXPECT_NE(Run()["can"].detail.find("CAN adapter"), std::string::npos);
  Write("sys/class/net/can0/tx_queue_len", "10\n");
  EXPECT_EQ(Run()["can"].status, RtStatus::kWarn);
  Write("sys/class/net/can0/operstate", "down\n");  // IFF_UP but no carrier: bus-off
  auto f = Run()["can"];
  EXPECT_EQ(f.status, RtStatus::kFail);
  EXPECT_NE(f.detail.find("no carrier"), std::string::npos);
  EXPECT_NE(f.fix.find("termination"), std::string::npos);
  Write("sys/class/net/can0/flags", "0x80\n");
  f = Run()["can"];
  EXPECT_EQ(f.status, RtStatus::kFail);
  EXPECT_NE(f.fix.find("allegro-can-setup"), std::string::npos);
  Write("sys/class/net/can0/flags", "0x40c1\n");
  Write("sys/class/net/can0/operstate", "up\n");
  Write("sys/class/net/can0/tx_queue_len", "1000\n");
  Write("sys/class/net/can0/mtu", "72\n");
  EXPECT_NE(Run()["can"].detail.find("CAN FD"), std::string::npos);
  Write("sys/class/net/can0/type", "1\n");
  EXPECT_NE(Run()["can"].detail.find("not a CAN interface"), std::string::npos);
  Remove("sys/class/net/can0");
  f = Run()["can"];
  EXPECT_EQ(f.status, RtStatus::kFail);
  EXPECT_NE(f.fix.find("peak_usb"), std::string::npos);
}

TEST_F(FakeRoot, VcanWithUnknownOperstateIsFine) {
  Write("sys/class/net/vcan0/type", "280\n");
  Write("sys/class/net/vcan0/operstate", "unknown\n");
  Write("sys/class/net/vcan0/flags", "0xc1\n");
  Write("sys/class/net/vcan0/tx_queue_len", "1000\n");
  Write("sys/class/net/vcan0/mtu", "72\n");  // vcan's default: FD-capable
  requirements_.can_interface = "vcan0";
  const auto f = Run()["can"];
  EXPECT_EQ(f.status, RtStatus::kOk) << f.detail;
  EXPECT_NE(f.detail.find("vcan"), std::string::npos);
}

TEST(RtCheckParse, CpuList) {
  EXPECT_EQ(ParseCpuList("0-2,5\n"), (std::set<int>{0, 1, 2, 5}));
  EXPECT_EQ(ParseCpuList(""), std::set<int>{});
  EXPECT_EQ(ParseCpuList("3"), std::set<int>{3});
  EXPECT_FALSE(ParseCpuList("2-1"));
  EXPECT_FALSE(ParseCpuList("a"));
  EXPECT_FALSE(ParseCpuList("1,,2"));
}

TEST(RtCheckLoopCpu, IsolatedFirstElseTheHighestAllowedElseNone) {
  // an isolated CPU wins, the lowest online one; an offline isolated CPU does not count
  EXPECT_EQ(ResolveLoopCpu({3, 2}, {0, 1, 2, 3}, {0, 1}), 2);
  EXPECT_EQ(ResolveLoopCpu({7}, {0, 1, 2, 3}, {0, 1, 2, 3}), 3);
  // no isolation: the highest CPU the service may use, the others keep the rest
  EXPECT_EQ(ResolveLoopCpu({}, {0, 1, 2, 3}, {0, 1, 2, 3}), 3);
  EXPECT_EQ(ResolveLoopCpu({}, {0, 1, 2, 3}, {0, 2}), 2);
  // one CPU: nothing to own
  EXPECT_EQ(ResolveLoopCpu({}, {0}, {0}), -1);
  EXPECT_EQ(ResolveLoopCpu({}, {0, 1, 2, 3}, {1}), -1);
}

TEST(RtCheckParse, CapsLimitsCmdline) {
  EXPECT_EQ(ParseCapEff("CapPrm:\t1\nCapEff:\t0000000000804000\n"), 0x804000u);
  EXPECT_FALSE(ParseCapEff("Name: x\n"));
  const std::string limits =
      "Max realtime priority     90                   99\nMax locked memory         unlimited            unlimited     "
      "       bytes\n";
  EXPECT_EQ(ParseSoftLimit(limits, "Max realtime priority"), 90);
  EXPECT_EQ(ParseSoftLimit(limits, "Max locked memory"), -1);
  EXPECT_FALSE(ParseSoftLimit(limits, "Max open files"));
  EXPECT_EQ(CmdlineValue("ro isolcpus=2,3 quiet", "isolcpus"), "2,3");
  EXPECT_EQ(CmdlineValue("isolcpus=nohz,domain,1-3", "isolcpus"), "1-3");
  EXPECT_EQ(CmdlineValue("isolcpus=1 isolcpus=2", "isolcpus"), "2");
  EXPECT_FALSE(CmdlineValue("ro quiet", "isolcpus"));
  EXPECT_FALSE(CmdlineValue("xisolcpus=1", "isolcpus"));
}

// on the real machine the reader must not throw and every check must report
TEST(RtCheckLive, ReadsThisMachine) {
  RtRequirements r;
  r.can_interface = "no-such-can-if";
  const auto findings = EvaluateRt(ReadRtFacts("/", r), r);
  ASSERT_EQ(findings.back().check, "can");
  EXPECT_EQ(findings.back().status, RtStatus::kFail);
  for (const auto& f : findings) EXPECT_FALSE(f.detail.empty()) << f.check;
}

}  // namespace
}  // namespace allegro::rt
