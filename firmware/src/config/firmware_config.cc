#include "firmware_config.h"

#include <filesystem>
#include <stdexcept>

#include "hand_model_file.h"
#include "toml_helpers.h"

namespace allegro {

namespace th = toml_helpers;

namespace {

constexpr std::string_view kFormat = "allegro-fw-config/1";

const toml::table* Section(const toml::table& root, const char* name, const std::string& origin) {
  const toml::node* n = root.get(name);
  if (n == nullptr) return nullptr;
  const toml::table* t = n->as_table();
  if (t == nullptr) th::Fail(origin, name, "expected a table [" + std::string(name) + "]");
  return t;
}

// a number (same for every joint) or an array of 16 numbers in bus order
std::optional<JointVector> GetJointVector(const toml::table& t, const std::string& key, const std::string& origin,
                                          const std::string& prefix) {
  const toml::node* n = t.get(key);
  if (n == nullptr) return std::nullopt;
  if (n->is_array()) return th::GetVector<kNumJoints>(t, key, origin, prefix);
  return JointVector::Constant(th::GetDouble(t, key, origin, prefix));
}

int GetInt(const toml::table& t, const std::string& key, int fallback, std::int64_t lo, std::int64_t hi,
           const std::string& origin, const std::string& prefix) {
  const auto v = th::GetOptionalInt(t, key, origin, prefix);
  if (!v) return fallback;
  if (*v < lo || *v > hi) {
    th::Fail(origin, prefix + key,
             "must be in [" + std::to_string(lo) + ", " + std::to_string(hi) + "], got " + std::to_string(*v));
  }
  return static_cast<int>(*v);
}

double GetNumber(const toml::table& t, const std::string& key, double fallback, double lo, double hi,
                 const std::string& origin, const std::string& prefix) {
  const auto v = th::GetOptionalDouble(t, key, origin, prefix);
  if (!v) return fallback;
  if (*v < lo || *v > hi) {
    th::Fail(origin, prefix + key,
             "must be in [" + std::to_string(lo) + ", " + std::to_string(hi) + "], got " + std::to_string(*v));
  }
  return *v;
}

std::string GetString(const toml::table& t, const std::string& key, const std::string& fallback,
                      const std::string& origin, const std::string& prefix) {
  return th::GetOptionalString(t, key, origin, prefix).value_or(fallback);
}

}  // namespace

FirmwareConfig ParseFirmwareConfig(std::string_view toml_text, const std::string& origin, const std::string& base_dir) {
  const toml::table root = th::ParseToml(toml_text, origin);
  th::CheckKnownKeys(
      root, {"format", "hand", "bus", "gains", "torque", "watchdog", "filter", "lcm", "realtime", "auth"}, origin);
  const auto format = th::GetOptionalString(root, "format", origin);
  if (!format || *format != kFormat) {
    th::Fail(origin, "format", "expected \"" + std::string(kFormat) + "\"");
  }
  FirmwareConfig cfg;
  cfg.path = origin;
  ControllerConfig& cc = cfg.controller;
  const toml::table empty;

  // [hand] -------------------------------------------------------------------------------------
  const toml::table& hand = Section(root, "hand", origin) ? *Section(root, "hand", origin) : empty;
  th::CheckKnownKeys(hand,
                     {"device_id", "model_file", "palm_rpy_rad", "gravity_world_m_per_s2", "gravity_compensation"},
                     origin, "hand.");
  cfg.bus.device_id = GetInt(hand, "device_id", 0, 0, 3, origin, "hand.");
  const auto model_file = th::GetOptionalString(hand, "model_file", origin, "hand.");
  if (!model_file) th::Fail(origin, "hand.model_file", "missing (the hand's kinematic + mass model)");
  std::filesystem::path mp(*model_file);
  if (mp.is_relative()) mp = std::filesystem::path(base_dir) / mp;
  cfg.model_file = mp.lexically_normal().string();
  cfg.palm_rpy_rad = th::GetOptionalVector<3>(hand, "palm_rpy_rad", origin, "hand.").value_or(Eigen::Vector3d::Zero());
  cfg.g_world_m_per_s2 = th::GetOptionalVector<3>(hand, "gravity_world_m_per_s2", origin, "hand.")
                             .value_or(Eigen::Vector3d(0.0, 0.0, -9.81));
  cc.gravity_compensation = th::GetOptionalBool(hand, "gravity_compensation", origin, "hand.").value_or(true);
  cc.model = ReadHandModel(cfg.model_file);
  cc.g_palm_m_per_s2 = GravityInPalm(RotationFromRpy(cfg.palm_rpy_rad(0), cfg.palm_rpy_rad(1), cfg.palm_rpy_rad(2)),
                                     cfg.g_world_m_per_s2);

  // [bus] --------------------------------------------------------------------------------------
  const toml::table& bus = Section(root, "bus", origin) ? *Section(root, "bus", origin) : empty;
  th::CheckKnownKeys(bus,
                     {"position_period_ms", "temperature_period_ms", "cycle_deadline_us", "startup_reply_timeout_ms",
                      "startup_retries", "info_poll_period_ms", "require_v4"},
                     origin, "bus.");
  cfg.bus.position_period_ms = GetInt(bus, "position_period_ms", 3, 1, 100, origin, "bus.");
  cfg.bus.temperature_period_ms = GetInt(bus, "temperature_period_ms", 0, 0, 65535, origin, "bus.");
  const int deadline_us = GetInt(bus, "cycle_deadline_us", cfg.bus.position_period_ms * 1500,
                                 cfg.bus.position_period_ms * 1000, 1'000'000, origin, "bus.");
  cfg.bus.cycle_deadline_ns = static_cast<std::int64_t>(deadline_us) * 1000;
  cfg.bus.startup_reply_timeout_ms = GetInt(bus, "startup_reply_timeout_ms", 100, 1, 10000, origin, "bus.");
  cfg.bus.startup_retries = GetInt(bus, "startup_retries", 3, 0, 100, origin, "bus.");
  cfg.bus.info_poll_period_ms = GetInt(bus, "info_poll_period_ms", 500, 0, 60000, origin, "bus.");
  cfg.bus.require_v4 = th::GetOptionalBool(bus, "require_v4", origin, "bus.").value_or(true);
  const double period_s = cfg.bus.position_period_ms * 1e-3;

  // [gains] ------------------------------------------------------------------------------------
  const toml::table& gains = Section(root, "gains", origin) ? *Section(root, "gains", origin) : empty;
  th::CheckKnownKeys(
      gains,
      {"k_q_min_nm_per_rad", "k_q_max_nm_per_rad", "k_d_min_nm_s_per_rad", "k_d_max_nm_s_per_rad", "c_f",
       "hold_k_q_nm_per_rad", "hold_k_d_nm_s_per_rad", "default_interpolation_cycles", "max_interpolation_cycles"},
      origin, "gains.");
  SetpointLimits& sl = cc.setpoint_limits;
  sl.q_lower_rad = cc.model.LowerLimits();
  sl.q_upper_rad = cc.model.UpperLimits();
  sl.k_q_min_nm_per_rad = GetNumber(gains, "k_q_min_nm_per_rad", 0.0, 0.0, 1e3, origin, "gains.");
  sl.k_q_max_nm_per_rad = GetNumber(gains, "k_q_max_nm_per_rad", 10.0, 0.0, 1e3, origin, "gains.");
  sl.k_d_min_nm_s_per_rad = GetNumber(gains, "k_d_min_nm_s_per_rad", 0.0, 0.0, 1e2, origin, "gains.");
  sl.k_d_max_nm_s_per_rad = GetNumber(gains, "k_d_max_nm_s_per_rad", 0.5, 0.0, 1e2, origin, "gains.");
  if (sl.k_q_min_nm_per_rad > sl.k_q_max_nm_per_rad) th::Fail(origin, "gains.k_q_min_nm_per_rad", "above the maximum");
  if (sl.k_d_min_nm_s_per_rad > sl.k_d_max_nm_s_per_rad)
    th::Fail(origin, "gains.k_d_min_nm_s_per_rad", "above the maximum");
  // default: c_f = Kp / Kd^2 of the official ROS 2 V4 stack's shipped pd_gains.yaml, i.e. damping
  // that the vendor already found stable at its stiffness (paper IV-B "already stable c_f")
  sl.c_f << 963, 383, 358, 376, 963, 383, 358, 376, 963, 383, 358, 376, 479, 335, 288, 451;
  if (auto v = GetJointVector(gains, "c_f", origin, "gains.")) sl.c_f = *v;
  if (!(sl.c_f.array() > 0.0).all()) th::Fail(origin, "gains.c_f", "every c_f must be > 0");
  if (auto v = GetJointVector(gains, "hold_k_q_nm_per_rad", origin, "gains.")) cc.hold_k_q_nm_per_rad = *v;
  if (auto v = GetJointVector(gains, "hold_k_d_nm_s_per_rad", origin, "gains.")) {
    cc.hold_k_d_nm_s_per_rad = *v;
  } else {
    cc.hold_k_d_nm_s_per_rad = cc.hold_k_q_nm_per_rad.cwiseQuotient(sl.c_f).cwiseSqrt();
  }
  sl.max_interpolation_cycles = GetInt(gains, "max_interpolation_cycles", 3333, 1, 1'000'000, origin, "gains.");
  sl.default_interpolation_cycles =
      GetInt(gains, "default_interpolation_cycles", 5, 1, sl.max_interpolation_cycles, origin, "gains.");
  if (!HoldGainsWithinLimits(cc)) {
    th::Fail(origin, "gains.hold_k_q_nm_per_rad", "hold gains must lie inside the k_q / k_d ranges");
  }

  // [torque] -----------------------------------------------------------------------------------
  const toml::table& torque = Section(root, "torque", origin) ? *Section(root, "torque", origin) : empty;
  th::CheckKnownKeys(torque, {"pwm_per_nm", "pwm_limit", "rate_limit_nm_per_s"}, origin, "torque.");
  TorqueLimitsConfig& tl = cc.torque;
  tl.pwm_per_nm = GetNumber(torque, "pwm_per_nm", 1200.0, 1.0, 32767.0, origin, "torque.");
  // official per-joint limits (vendor drivers: fingers 375/675/450/285, thumb 525/405/270/270)
  tl.pwm_limit << 375, 675, 450, 285, 375, 675, 450, 285, 375, 675, 450, 285, 525, 405, 270, 270;
  if (auto v = GetJointVector(torque, "pwm_limit", origin, "torque.")) tl.pwm_limit = *v;
  if (!(tl.pwm_limit.array() >= 0.0).all() || !(tl.pwm_limit.array() <= 1200.0).all()) {
    th::Fail(origin, "torque.pwm_limit", "every limit must be in [0, 1200] counts (the V4 12 V maximum)");
  }
  tl.tau_rate_limit_nm_per_s = GetNumber(torque, "rate_limit_nm_per_s", 100.0, 0.0, 1e6, origin, "torque.");
  tl.period_s = period_s;
  tl.q_lower_rad = sl.q_lower_rad;
  tl.q_upper_rad = sl.q_upper_rad;

  // [watchdog] ---------------------------------------------------------------------------------
  const toml::table& wd = Section(root, "watchdog", origin) ? *Section(root, "watchdog", origin) : empty;
  th::CheckKnownKeys(wd,
                     {"setpoint_timeout_ms", "encoder_timeout_cycles", "tx_failure_cycles",
                      "joint_limit_fault_margin_rad", "max_joint_speed_rad_per_s"},
                     origin, "watchdog.");
  cc.setpoint_timeout_ns =
      static_cast<std::int64_t>(GetInt(wd, "setpoint_timeout_ms", 50, 1, 60000, origin, "watchdog.")) * 1'000'000;
  cc.encoder_timeout_cycles = GetInt(wd, "encoder_timeout_cycles", 10, 1, 10000, origin, "watchdog.");
  cc.tx_failure_cycles = GetInt(wd, "tx_failure_cycles", 10, 1, 10000, origin, "watchdog.");
  cc.joint_limit_fault_margin_rad = GetNumber(wd, "joint_limit_fault_margin_rad", 0.35, 0.0, 10.0, origin, "watchdog.");
  // twice the ~10 rad/s no-load speed the vendor's velocity-saturation controller assumes
  cc.max_joint_speed_rad_per_s = JointVector::Constant(20.0);
  if (auto v = GetJointVector(wd, "max_joint_speed_rad_per_s", origin, "watchdog.")) cc.max_joint_speed_rad_per_s = *v;
  if (!(cc.max_joint_speed_rad_per_s.array() > 0.0).all() || !(cc.max_joint_speed_rad_per_s.array() <= 1e4).all()) {
    th::Fail(origin, "watchdog.max_joint_speed_rad_per_s", "every speed must be in (0, 10000] rad/s");
  }

  // [filter] -----------------------------------------------------------------------------------
  const toml::table& filter = Section(root, "filter", origin) ? *Section(root, "filter", origin) : empty;
  th::CheckKnownKeys(filter, {"velocity_cutoff_hz"}, origin, "filter.");
  cc.velocity_filter.period_s = period_s;
  cc.velocity_filter.cutoff_hz = GetNumber(filter, "velocity_cutoff_hz", 30.0, 0.1, 1e4, origin, "filter.");

  // [lcm] --------------------------------------------------------------------------------------
  const toml::table& lcm = Section(root, "lcm", origin) ? *Section(root, "lcm", origin) : empty;
  th::CheckKnownKeys(
      lcm, {"url", "setpoint_channel", "control_channel", "state_channel", "status_channel", "status_period_ms"},
      origin, "lcm.");
  cfg.lcm.url = GetString(lcm, "url", cfg.lcm.url, origin, "lcm.");
  cfg.lcm.setpoint_channel = GetString(lcm, "setpoint_channel", cfg.lcm.setpoint_channel, origin, "lcm.");
  cfg.lcm.control_channel = GetString(lcm, "control_channel", cfg.lcm.control_channel, origin, "lcm.");
  cfg.lcm.state_channel = GetString(lcm, "state_channel", cfg.lcm.state_channel, origin, "lcm.");
  cfg.lcm.status_channel = GetString(lcm, "status_channel", cfg.lcm.status_channel, origin, "lcm.");
  cfg.lcm.status_period_ms = GetInt(lcm, "status_period_ms", 100, 10, 60000, origin, "lcm.");

  // [realtime] ---------------------------------------------------------------------------------
  const toml::table& rt = Section(root, "realtime", origin) ? *Section(root, "realtime", origin) : empty;
  th::CheckKnownKeys(rt, {"sched_fifo_priority", "cpu", "lock_memory", "require"}, origin, "realtime.");
  // capped at 90 like drake-iiwa-driver: above that the loop starves the IRQ threads that
  // deliver the CAN frames it waits for
  cfg.realtime.sched_fifo_priority = GetInt(rt, "sched_fifo_priority", 0, 0, 90, origin, "realtime.");
  if (const toml::node* cpu = rt.get("cpu"); cpu != nullptr && cpu->is_string()) {
    const std::string v = cpu->value<std::string>().value_or("");
    if (v != "auto")
      th::Fail(origin, "realtime.cpu", "must be an integer in [-1, 1023] or \"auto\", got \"" + v + "\"");
    cfg.realtime.cpu = RealtimeConfig::kCpuAuto;
  } else {
    cfg.realtime.cpu = GetInt(rt, "cpu", -1, -1, 1023, origin, "realtime.");
  }
  cfg.realtime.lock_memory = th::GetOptionalBool(rt, "lock_memory", origin, "realtime.").value_or(true);
  cfg.realtime.require = th::GetOptionalBool(rt, "require", origin, "realtime.").value_or(false);

  // [auth] -------------------------------------------------------------------------------------
  // the key file itself and the lcm.url rule are checked by PrepareAuth, after the flag overrides
  const toml::table& auth = Section(root, "auth", origin) ? *Section(root, "auth", origin) : empty;
  th::CheckKnownKeys(auth,
                     {"required", "key_file", "window_ms", "command_key_ids", "hand_id", "signed_setpoint_channel",
                      "signed_control_channel", "feedback_key_id", "signed_state_channel", "signed_status_channel"},
                     origin, "auth.");
  cfg.auth.required = th::GetOptionalBool(auth, "required", origin, "auth.").value_or(false);
  cfg.auth.key_file = GetString(auth, "key_file", cfg.auth.key_file, origin, "auth.");
  cfg.auth.window_ms = GetInt(auth, "window_ms", 500, 1, kMaxAuthWindowMs, origin, "auth.");
  if (const toml::node* ids = auth.get("command_key_ids")) {
    const toml::array* a = ids->as_array();
    if (a == nullptr) th::Fail(origin, "auth.command_key_ids", "must be an array of key ids, e.g. [2, 3]");
    for (const toml::node& e : *a) {
      const std::optional<std::int64_t> id = e.value<std::int64_t>();
      if (!id || *id < 0 || *id > 0xffffffffLL) {
        th::Fail(origin, "auth.command_key_ids", "every entry must be a key id (unsigned 32-bit integer)");
      }
      cfg.auth.command_key_ids.push_back(static_cast<std::uint32_t>(*id));
    }
  }
  cfg.auth.hand_id = GetString(auth, "hand_id", "", origin, "auth.");
  cfg.auth.signed_setpoint_channel =
      GetString(auth, "signed_setpoint_channel", cfg.auth.signed_setpoint_channel, origin, "auth.");
  cfg.auth.signed_control_channel =
      GetString(auth, "signed_control_channel", cfg.auth.signed_control_channel, origin, "auth.");
  if (const std::optional<std::int64_t> id = th::GetOptionalInt(auth, "feedback_key_id", origin, "auth.")) {
    if (*id < 0 || *id > 0xffffffffLL)
      th::Fail(origin, "auth.feedback_key_id", "must be a key id (unsigned 32-bit integer)");
    cfg.auth.feedback_key_id = *id;
  }
  cfg.auth.signed_state_channel =
      GetString(auth, "signed_state_channel", cfg.auth.signed_state_channel, origin, "auth.");
  cfg.auth.signed_status_channel =
      GetString(auth, "signed_status_channel", cfg.auth.signed_status_channel, origin, "auth.");
  return cfg;
}

FirmwareConfig ReadFirmwareConfig(const std::string& path) {
  const std::filesystem::path p(path);
  return ParseFirmwareConfig(th::ReadTextFile(path, "configuration file"), path, p.parent_path().string());
}

}  // namespace allegro
