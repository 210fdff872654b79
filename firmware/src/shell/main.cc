// allegro-fw: joint-impedance firmware for the Allegro Hand V4 over SocketCAN, setpoints in and
// state out over LCM. See firmware/README.md.
#include <CLI/CLI.hpp>
#include <cstdio>
#include <cstdlib>
#include <iostream>
#include <string>

#include "fw_app.h"
#include "lcm_url.h"
#include "log.h"
#include "realtime.h"
#include "rt_check.h"

#ifndef ALLEGRO_DEFAULT_CONFIG
#define ALLEGRO_DEFAULT_CONFIG "firmware/config/allegro_v4_right.toml"
#endif

namespace {

constexpr const char* kFooter = R"(States: init -> idle (servo off) -> armed (holding the measured position) -> tracking
(setpoints); hold = no fresh setpoint within watchdog.setpoint_timeout_ms; fault = latched until
`allegro-ctl clear-fault`. Operate with allegro-ctl (status, arm, hold, disarm, clear-fault).

Exit codes:
  0  clean shut-down after SIGINT or SIGTERM (zero torque, reports stopped, servo off)
  1  internal error
  2  bad flags, configuration or model file (the message names the file and the key)
  3  realtime.require is set and a real-time setting was not granted
  4  the hand is not a V4 (bus.require_v4)
  5  the CAN interface cannot be opened, or the start-up / shut-down frames cannot be sent
  6  the LCM URL cannot be opened

Logs go to stderr with journald priority prefixes (<3> error ... <6> info).)";

void PrintConfig(const allegro::AppOptions& o) {
  const auto& c = o.config;
  const auto& cc = c.controller;
  std::printf("config            %s\nmodel             %s (%s)\ncan               %s, device %d\n", c.path.c_str(),
              c.model_file.c_str(), cc.model.source.c_str(), o.can_interface.c_str(), c.bus.device_id);
  std::printf("gravity (palm)    [%.4f %.4f %.4f] m/s^2, compensation %s\n", cc.g_palm_m_per_s2(0),
              cc.g_palm_m_per_s2(1), cc.g_palm_m_per_s2(2), cc.gravity_compensation ? "on" : "off");
  std::printf("k_q range         [%g, %g] Nm/rad, k_d range [%g, %g] Nm s/rad\n", cc.setpoint_limits.k_q_min_nm_per_rad,
              cc.setpoint_limits.k_q_max_nm_per_rad, cc.setpoint_limits.k_d_min_nm_s_per_rad,
              cc.setpoint_limits.k_d_max_nm_s_per_rad);
  std::printf("torque            %g counts/Nm, rate limit %g Nm/s\n", cc.torque.pwm_per_nm,
              cc.torque.tau_rate_limit_nm_per_s);
  std::printf("watchdogs         setpoint %lld ms, encoder %d cycles, tx %d cycles, deadline %lld us\n",
              static_cast<long long>(cc.setpoint_timeout_ns / 1'000'000), cc.encoder_timeout_cycles,
              cc.tx_failure_cycles, static_cast<long long>(c.bus.cycle_deadline_ns / 1000));
  std::printf("lcm               %s\nrealtime          priority %d, cpu %s, mlockall %s, require %s\n",
              c.lcm.url.c_str(), c.realtime.sched_fifo_priority,
              c.realtime.cpu == allegro::RealtimeConfig::kCpuAuto ? "auto" : std::to_string(c.realtime.cpu).c_str(),
              c.realtime.lock_memory ? "yes" : "no", c.realtime.require ? "yes" : "no");
  std::printf("auth              %s\n",
              c.auth.required
                  ? ("required, keys " + c.auth.key_file + ", window " + std::to_string(c.auth.window_ms) +
                     " ms, channels " + c.auth.signed_setpoint_channel + " / " + c.auth.signed_control_channel)
                        .c_str()
                  : "off (plain setpoints; lcm.url must not reach the network)");
}

}  // namespace

// Parsing and running catch what they throw; what is left is std::bad_alloc or CLI11's
// ConstructionError while the options are declared, before anything runs, where terminating is the
// right end.
// NOLINTNEXTLINE(bugprone-exception-escape)
int main(int argc, char** argv) {
  CLI::App app{
      "allegro-fw: the joint-impedance loop for the Allegro Hand V4.\n"
      "Owns the CAN bus, closes tau = k_q (q_d - q) - k_d qdot + tau_g at the hand's 333 Hz position\n"
      "stream, takes setpoints from the planner over LCM and publishes the hand's state; a bad\n"
      "setpoint, a silent planner or a sick bus never becomes an unsafe torque.",
      "allegro-fw"};
  app.footer(kFooter);
  app.set_version_flag("--version", "allegro-fw 0.1.0");

  allegro::AppOptions options;
  std::string config_path = ALLEGRO_DEFAULT_CONFIG;
  std::string lcm_url;
  int device_id = -1, rt_priority = -1;
  std::string cpu;
  bool print_config = false, check_config = false, check_rt = false, json = false;
  app.add_option("--can", options.can_interface,
                 "SocketCAN interface of the hand (can0 on the robot PC, vcan0 in the test rig). The firmware "
                 "must be the only program sending torque frames on it.")
      ->capture_default_str();
  app.add_option("--config", config_path,
                 "Hand configuration (TOML): device ID, palm orientation, gain ranges, limits, timeouts, model file. "
                 "The default documents every key; copy it per hand rather than passing many flags.")
      ->capture_default_str();
  app.add_option("--lcm-url", lcm_url,
                 "Override lcm.url (and $LCM_DEFAULT_URL, which overrides lcm.url). Keep ttl=0 unless the planner runs "
                 "on another machine: setpoints move the hand, "
                 "so a url that reaches the network is refused unless [auth] required = true (signed setpoints).");
  app.add_option("--device-id", device_id,
                 "Override hand.device_id (0..3), for several hands on one bus; the kernel filter then passes only "
                 "that hand's replies.")
      ->check(CLI::Range(0, 3));
  app.add_flag("--arm", options.arm_at_start,
               "Arm (servo on, hold the measured position) as soon as every finger has reported, instead of waiting "
               "for `allegro-ctl arm`. For scripted runs and the simulator; on a real hand prefer arming by hand.");
  app.add_option("--rt-priority", rt_priority,
                 "Override realtime.sched_fifo_priority (0 = normal scheduling). Capped at 90 so the CAN interrupt "
                 "threads the loop waits for are never starved.")
      ->check(CLI::Range(0, 90));
  app.add_option(
         "--cpu", cpu,
         "Override realtime.cpu: pin the loop to this CPU (-1 = no pinning), ideally an isolated one; \"auto\": "
         "the lowest isolated CPU, else the highest CPU the process may use (the other threads keep the rest).")
      ->check(CLI::IsMember({"auto"}) | CLI::Range(-1, 1023));
  app.add_flag("--print-config", print_config,
               "Print the resolved configuration and exit: check what will run before it runs.");
  app.add_flag("--check-config", check_config,
               "Only load and validate the configuration and model file (exit 0 or 2).");
  app.add_flag("--check-rt", check_rt,
               "Check this machine for the loop (PREEMPT_RT kernel, SCHED_FIFO and memlock rights, CPU isolation and "
               "governor, the CAN interface) against the configuration, print what to fix, exit 0 or 1. Run it once "
               "on a new robot PC: a stock kernel shows milliseconds of jitter.");
  app.add_flag("--json", json, "With --check-rt: one JSON object instead of text.");

  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForAllHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForVersion& e) {
    return app.exit(e);
  } catch (const CLI::ParseError& e) {
    app.exit(e);
    return allegro::exit_code::kUsage;
  }

  try {
    options.config = allegro::ReadFirmwareConfig(config_path);
  } catch (const std::exception& e) {
    allegro::Log(allegro::LogLevel::kError, "%s", e.what());
    return allegro::exit_code::kUsage;
  }
  options.config.lcm.url = allegro::EffectiveLcmUrl(lcm_url, std::getenv(allegro::kLcmUrlEnv), options.config.lcm.url);
  if (device_id >= 0) options.config.bus.device_id = device_id;
  if (rt_priority >= 0) options.config.realtime.sched_fifo_priority = rt_priority;
  if (!cpu.empty()) options.config.realtime.cpu = cpu == "auto" ? allegro::RealtimeConfig::kCpuAuto : std::stoi(cpu);
  if (print_config) {
    PrintConfig(options);
    return allegro::exit_code::kOk;
  }
  if (check_rt) {
    allegro::rt::RtRequirements req;
    req.can_interface = options.can_interface;
    req.sched_fifo_priority = options.config.realtime.sched_fifo_priority;
    req.cpu = options.config.realtime.cpu == allegro::RealtimeConfig::kCpuAuto ? allegro::AutoLoopCpu()
                                                                               : options.config.realtime.cpu;
    req.lock_memory = options.config.realtime.lock_memory;
    const auto findings = allegro::rt::EvaluateRt(allegro::rt::ReadRtFacts("/", req), req);
    std::fputs((json ? allegro::rt::FormatRtJson(findings) + "\n" : allegro::rt::FormatRtText(findings)).c_str(),
               stdout);
    return allegro::rt::RtExitCode(findings);
  }
  try {
    options.auth_keys = allegro::PrepareAuth(options.config);  // after --lcm-url: the url that runs
  } catch (const std::exception& e) {
    allegro::Log(allegro::LogLevel::kError, "%s", e.what());
    return allegro::exit_code::kUsage;
  }
  if (check_config) return allegro::exit_code::kOk;
  try {
    return allegro::RunFirmware(options);
  } catch (const std::exception& e) {
    allegro::Log(allegro::LogLevel::kError, "internal error: %s", e.what());
    return allegro::exit_code::kInternal;
  }
}
