#include "firmware_config.h"

#include <gtest/gtest.h>

#include <fstream>
#include <sstream>

namespace allegro {
namespace {

const std::string kDir = ALLEGRO_CONFIG_DIR;

std::string DefaultText() {
  std::ifstream in(kDir + "/allegro_v4_right.toml");
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

std::string ErrorOf(const std::string& text) {
  try {
    ParseFirmwareConfig(text, "fw.toml", kDir);
  } catch (const std::runtime_error& e) {
    return e.what();
  }
  return "";
}

TEST(FirmwareConfig, DefaultFileEqualsBuiltInDefaults) {
  const FirmwareConfig file = ReadFirmwareConfig(kDir + "/allegro_v4_right.toml");
  const FirmwareConfig minimal = ParseFirmwareConfig(
      "format = \"allegro-fw-config/1\"\n[hand]\nmodel_file = \"allegro_v4_right.model.toml\"\n", "min.toml", kDir);
  // the documented file states the defaults: both must configure the same controller
  const ControllerConfig &a = file.controller, &b = minimal.controller;
  EXPECT_EQ(a.setpoint_limits.c_f, b.setpoint_limits.c_f);
  EXPECT_EQ(a.torque.pwm_limit, b.torque.pwm_limit);
  EXPECT_EQ(a.hold_k_q_nm_per_rad, b.hold_k_q_nm_per_rad);
  EXPECT_EQ(a.hold_k_d_nm_s_per_rad, b.hold_k_d_nm_s_per_rad);
  EXPECT_EQ(a.setpoint_timeout_ns, b.setpoint_timeout_ns);
  EXPECT_EQ(a.torque.tau_rate_limit_nm_per_s, b.torque.tau_rate_limit_nm_per_s);
  EXPECT_EQ(a.max_joint_speed_rad_per_s, b.max_joint_speed_rad_per_s);
  EXPECT_EQ(a.encoder_timeout_cycles, b.encoder_timeout_cycles);
  EXPECT_EQ(a.velocity_filter.cutoff_hz, b.velocity_filter.cutoff_hz);
  EXPECT_EQ(a.setpoint_limits.k_q_max_nm_per_rad, b.setpoint_limits.k_q_max_nm_per_rad);
  EXPECT_EQ(file.bus.cycle_deadline_ns, minimal.bus.cycle_deadline_ns);
  EXPECT_EQ(file.lcm.url, minimal.lcm.url);
  EXPECT_EQ(file.lcm.url, "udpm://239.255.76.67:7667?ttl=0");
  EXPECT_EQ(file.realtime.sched_fifo_priority, minimal.realtime.sched_fifo_priority);
  EXPECT_EQ(file.auth.required, minimal.auth.required);
  EXPECT_FALSE(file.auth.required);
  EXPECT_EQ(file.auth.key_file, minimal.auth.key_file);
  EXPECT_EQ(file.auth.window_ms, minimal.auth.window_ms);
  EXPECT_EQ(file.auth.signed_setpoint_channel, "ALLEGRO_SETPOINT_SIGNED");
  EXPECT_EQ(file.auth.signed_control_channel, minimal.auth.signed_control_channel);
  EXPECT_EQ(file.auth.hand_id, "");  // commented out in the shipped file: required only in network mode
  EXPECT_EQ(file.auth.feedback_key_id, -1);
  EXPECT_EQ(file.auth.signed_status_channel, minimal.auth.signed_status_channel);
}

TEST(FirmwareConfig, DerivedValues) {
  const FirmwareConfig c = ReadFirmwareConfig(kDir + "/allegro_v4_right.toml");
  EXPECT_EQ(c.bus.cycle_deadline_ns, 4'500'000);
  EXPECT_EQ(c.controller.torque.pwm_per_nm, 1200.0);
  EXPECT_EQ(c.controller.torque.pwm_limit(12), 525.0);
  EXPECT_DOUBLE_EQ(c.controller.torque.period_s, 0.003);
  EXPECT_EQ(c.controller.setpoint_limits.q_lower_rad, c.controller.model.LowerLimits());
  EXPECT_NEAR(c.controller.hold_k_d_nm_s_per_rad(0), std::sqrt(0.5 / 963.0), 1e-15);
  EXPECT_TRUE(c.controller.g_palm_m_per_s2.isApprox(Eigen::Vector3d(0, 0, -9.81)));
  EXPECT_TRUE(HoldGainsWithinLimits(c.controller));
  EXPECT_EQ(c.controller.max_joint_speed_rad_per_s, JointVector::Constant(20.0));
}

TEST(FirmwareConfig, PalmOrientationRotatesGravity) {
  const FirmwareConfig c = ParseFirmwareConfig(
      "format = \"allegro-fw-config/1\"\n[hand]\nmodel_file = \"allegro_v4_right.model.toml\"\n"
      "palm_rpy_rad = [0.0, 1.5707963267948966, 0.0]\n",
      "x.toml", kDir);
  EXPECT_TRUE(c.controller.g_palm_m_per_s2.isApprox(Eigen::Vector3d(9.81, 0, 0), 1e-9));
}

TEST(FirmwareConfig, ScalarOrPerJointVectors) {
  const FirmwareConfig c = ParseFirmwareConfig(
      "format = \"allegro-fw-config/1\"\n[hand]\nmodel_file = \"allegro_v4_right.model.toml\"\n"
      "[gains]\nc_f = 500\n[torque]\npwm_limit = 300\n"
      "[watchdog]\nmax_joint_speed_rad_per_s = [1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16]\n",
      "x.toml", kDir);
  EXPECT_EQ(c.controller.max_joint_speed_rad_per_s, JointVector::LinSpaced(1, 16));
  EXPECT_EQ(c.controller.setpoint_limits.c_f, JointVector::Constant(500));
  EXPECT_EQ(c.controller.torque.pwm_limit, JointVector::Constant(300));
}

TEST(FirmwareConfig, LoopCpuAuto) {
  const std::string base = "format = \"allegro-fw-config/1\"\n[hand]\nmodel_file = \"allegro_v4_right.model.toml\"\n";
  EXPECT_EQ(ParseFirmwareConfig(base + "[realtime]\ncpu = \"auto\"\n", "fw.toml", kDir).realtime.cpu,
            RealtimeConfig::kCpuAuto);
  EXPECT_EQ(ParseFirmwareConfig(base + "[realtime]\ncpu = 3\n", "fw.toml", kDir).realtime.cpu, 3);
}

TEST(FirmwareConfig, BadFilesFailWithTheKey) {
  const std::string t = DefaultText();
  auto with = [&](const std::string& from, const std::string& to) {
    std::string s = t;
    const auto p = s.find(from);
    EXPECT_NE(p, std::string::npos) << from;
    s.replace(p, from.size(), to);
    return ErrorOf(s);
  };
  EXPECT_EQ(ErrorOf(t), "");
  EXPECT_NE(with("device_id = 0", "device_id = 4").find("hand.device_id"), std::string::npos);
  EXPECT_NE(with("device_id = 0", "devise_id = 0").find("unknown key"), std::string::npos);
  EXPECT_NE(with("format = \"allegro-fw-config/1\"", "format = \"allegro-fw-config/2\"").find("format"),
            std::string::npos);
  EXPECT_NE(with("model_file = \"allegro_v4_right.model.toml\"", "model_file = \"nope.toml\"").find("cannot open"),
            std::string::npos);
  EXPECT_NE(with("pwm_per_nm = 1200", "pwm_per_nm = \"1200\"").find("torque.pwm_per_nm"), std::string::npos);
  EXPECT_NE(with("pwm_limit = [375, 675", "pwm_limit = [1375, 675").find("torque.pwm_limit"), std::string::npos);
  EXPECT_NE(with("hold_k_q_nm_per_rad = 0.5", "hold_k_q_nm_per_rad = 50.0").find("hold"), std::string::npos);
  EXPECT_NE(with("c_f = [963,", "c_f = [0,").find("gains.c_f"), std::string::npos);
  EXPECT_NE(with("c_f = [963,", "c_f = [").find("gains.c_f"), std::string::npos);  // 15 values
  EXPECT_NE(with("sched_fifo_priority = 0", "sched_fifo_priority = 99").find("realtime.sched_fifo_priority"),
            std::string::npos);
  EXPECT_NE(with("cpu = -1", "cpu = \"any\"").find("realtime.cpu"), std::string::npos);
  EXPECT_NE(with("cpu = -1", "cpu = 1024").find("realtime.cpu"), std::string::npos);
  EXPECT_NE(with("cycle_deadline_us = 4500", "cycle_deadline_us = 1000").find("bus.cycle_deadline_us"),
            std::string::npos);
  EXPECT_NE(with("[filter]", "[filtre]").find("filtre"), std::string::npos);
  EXPECT_NE(with("k_q_min_nm_per_rad = 0.0", "k_q_min_nm_per_rad = 20.0").find("k_q_min"), std::string::npos);
  EXPECT_NE(with("window_ms = 500", "window_ms = 0").find("auth.window_ms"), std::string::npos);
  // a window of an hour would reopen captured messages after a restart: seconds at most
  EXPECT_NE(with("window_ms = 500", "window_ms = 3600000").find("auth.window_ms"), std::string::npos);
  EXPECT_NE(with("window_ms = 500", "window_ms = 500\ncommand_key_ids = 2").find("auth.command_key_ids"),
            std::string::npos);
  EXPECT_NE(with("window_ms = 500", "window_ms = 500\ncommand_key_ids = [-1]").find("auth.command_key_ids"),
            std::string::npos);
  EXPECT_NE(with("required = false", "required = \"yes\"").find("auth.required"), std::string::npos);
  EXPECT_NE(with("window_ms = 500", "window_ms = 500\nhand_id = 7").find("auth.hand_id"), std::string::npos);
  EXPECT_NE(with("window_ms = 500", "window_ms = 500\nfeedback_key_id = -3").find("auth.feedback_key_id"),
            std::string::npos);
  EXPECT_NE(with("window_ms = 500", "window_s = 1").find("unknown key"), std::string::npos);
  EXPECT_NE(with("max_joint_speed_rad_per_s = 20.0", "max_joint_speed_rad_per_s = 0.0")
                .find("watchdog.max_joint_speed_rad_per_s"),
            std::string::npos);
  EXPECT_NE(with("max_joint_speed_rad_per_s = 20.0", "max_joint_speed_rad_per_s = [20.0, 20.0]")
                .find("watchdog.max_joint_speed_rad_per_s"),
            std::string::npos);
}

}  // namespace
}  // namespace allegro
