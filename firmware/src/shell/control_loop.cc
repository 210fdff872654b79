#include "control_loop.h"

#include <poll.h>
#include <time.h>

#include <algorithm>
#include <random>

#include "allegro_lcm/lcmt_allegro_state.hpp"
#include "shell_clock.h"

namespace allegro {

namespace {

// Frames read per loop wake-up. A cycle brings 4 position frames (plus a rare information or
// temperature reply); 32 is 8 cycles' worth, so a healthy stream never hits it, while a flood
// (or a BUSERROR storm) yields to the cycle deadline, the info poll and the status every 32 frames.
inline constexpr int kMaxFramesPerWake = 32;

// High bits of every arm session of this process (ControllerState::session_base): random, so a
// planner left running from an earlier allegro-fw process never names a current session.
std::int64_t RandomSessionBase() {
  std::random_device rd;
  return (static_cast<std::int64_t>(rd() & 0x3fffffffu) + 1) << 32;
}

// next periodic deadline after `now` without a catch-up burst (ros2_control's rule)
std::int64_t SkipMissed(std::int64_t next, std::int64_t period, std::int64_t now) {
  next += period;
  if (next <= now) next += ((now - next) / period + 1) * period;
  return next;
}

}  // namespace

ControlLoop::ControlLoop(const FirmwareConfig& config, bool arm_at_start, ShellShared& shared, CanBus& bus)
    : config_(config),
      arm_at_start_(arm_at_start),
      shared_(shared),
      bus_(bus),
      device_id_(static_cast<std::uint8_t>(config.bus.device_id)) {
  ResetController(controller_);
  controller_.session_base = RandomSessionBase();
  state_snapshot_.temperature_c.fill(allegro_lcm::lcmt_allegro_state::TEMPERATURE_UNKNOWN);
  state_snapshot_.device_id = static_cast<std::int8_t>(device_id_);
}

void ControlLoop::Run(int stop_fd) {
  const std::int64_t start = MonoNs();
  ResetCycleAssembler(assembler_, start);
  next_status_ns_ = start;
  const std::int64_t info_period_ns = static_cast<std::int64_t>(config_.bus.info_poll_period_ms) * 1'000'000;
  next_info_ns_ = start + info_period_ns;
  const std::int64_t status_period_ns = static_cast<std::int64_t>(config_.lcm.status_period_ms) * 1'000'000;
  pollfd fds[2] = {{bus_.fd(), POLLIN, 0}, {stop_fd, POLLIN, 0}};
  for (;;) {
    // wait until a frame arrives or the earliest absolute deadline (cycle, status, info poll)
    std::int64_t wake = CycleDeadline(assembler_, config_.bus.cycle_deadline_ns);
    wake = std::min(wake, next_status_ns_);
    if (info_period_ns > 0) wake = std::min(wake, next_info_ns_);
    const std::int64_t wait_ns = std::max<std::int64_t>(0, wake - MonoNs());
    const timespec timeout{static_cast<time_t>(wait_ns / 1'000'000'000), static_cast<long>(wait_ns % 1'000'000'000)};
    const int n = ::ppoll(fds, 2, &timeout, nullptr);
    shared_.loop_heartbeat.fetch_add(1, std::memory_order_relaxed);
    if (n > 0 && (fds[1].revents & POLLIN) != 0) return;
    // at most kMaxFramesPerWake frames, then the deadline, info poll and status below: a flood
    // on the bus delays them by one bounded batch, never until the queue runs dry
    if (n > 0 && (fds[0].revents & (POLLIN | POLLERR)) != 0) DrainBus();
    std::int64_t now = MonoNs();
    const ClosedCycle c = CheckDeadline(assembler_, now, config_.bus.cycle_deadline_ns, closed_q_);
    if (c.how != CycleClose::kNone) RunCycle(c, now, now);
    now = MonoNs();
    if (info_period_ns > 0 && now >= next_info_ns_) {
      // the hand's status bits (temperature, comm faults) come with the information reply
      Send({device_id_, can::Request{can::RequestTarget::kInformation, 0}});
      next_info_ns_ = SkipMissed(next_info_ns_, info_period_ns, now);
    }
    if (now >= next_status_ns_) {
      PublishStatus();
      next_status_ns_ = SkipMissed(next_status_ns_, status_period_ns, now);
    }
  }
}

void ControlLoop::EnterShutdown() {
  controller_.state = FwState::kShutdown;
  shared_.fw_state = static_cast<std::int8_t>(FwState::kShutdown);
  PublishStatus();
}

void ControlLoop::DrainBus() {
  int k = 0;
  for (; k < kMaxFramesPerWake; ++k) {
    const std::int64_t t_read = MonoNs();
    can::Frame frame;
    std::uint32_t error_class = 0;
    const RxResult r = bus_.Receive(&frame, &error_class);
    if (r == RxResult::kEmpty) break;
    switch (r) {
      case RxResult::kFrame:
        ++frames_rx_;
        HandleFrame(frame, t_read);
        break;
      case RxResult::kErrorFrame:
        ++error_frames_;
        if ((error_class & BusErrorClass()) != 0) ++error_frames_bus_error_;
        if ((error_class & LostArbitrationClass()) != 0) ++error_frames_lost_arbitration_;
        if ((error_class & ProtocolErrorClass()) != 0) ++error_frames_protocol_;
        if ((error_class & BusOffErrorClasses()) != 0) pending_bus_faults_ |= fault::kBusOff;
        break;
      case RxResult::kMalformed:
        ++frames_rx_;
        ++frames_malformed_;
        break;
      case RxResult::kError: ++error_frames_; return;  // e.g. ENETDOWN: the deadline keeps the cycles going
      case RxResult::kEmpty: break;
    }
  }
  // the bound was reached: frames may be left (the next ppoll returns at once for them)
  if (k == kMaxFramesPerWake) ++rx_drain_limited_;
  rx_dropped_ = bus_.rx_dropped();
}

void ControlLoop::HandleFrame(const can::Frame& frame, std::int64_t t_read) {
  can::Message m;
  if (can::Decode(frame, &m) != can::Status::kOk || m.device_id != device_id_) {
    ++frames_malformed_;  // wrong DLC, remote frame, unknown content: counted, never used
    return;
  }
  if (const auto* p = std::get_if<can::Position>(&m.payload)) {
    const std::array<double, 4> q = can::PositionRad(*p);
    const double q4[4] = {q[0], q[1], q[2], q[3]};
    const ClosedCycle c = AddFingerPositions(assembler_, p->finger, q4, t_read, closed_q_);
    if (c.how != CycleClose::kNone) RunCycle(c, t_read, t_read);
  } else if (const auto* info = std::get_if<can::Information>(&m.payload)) {
    status_bits_ = info->status_bits;
  } else if (const auto* st = std::get_if<can::HandStatus>(&m.payload)) {
    status_bits_ = st->status_bits;
  } else if (const auto* t = std::get_if<can::Temperature>(&m.payload)) {
    const auto first = static_cast<std::size_t>(kJointsPerFinger) * static_cast<std::size_t>(t->finger);
    for (std::size_t j = 0; j < static_cast<std::size_t>(kJointsPerFinger); ++j) {
      // the V4's temperature byte is signed degrees C (protocol/allegro_v4_can.md), a number, not a character
      state_snapshot_.temperature_c[first + j] = t->temperature_c[j];  // NOLINT(bugprone-signed-char-misuse)
    }
  }
}

bool ControlLoop::Send(const can::Message& m) {
  can::Frame f;
  if (can::Encode(m, &f) != can::Status::kOk) {
    ++tx_errors_;
    return false;
  }
  return SendFrame(f);
}

bool ControlLoop::SendFrame(const can::Frame& f) {
  switch (bus_.Send(f)) {
    case TxResult::kOk: ++frames_tx_; return true;
    case TxResult::kBackpressure: ++tx_backpressure_; return false;  // dropped, never retried in the loop
    case TxResult::kError: ++tx_errors_; return false;
  }
  return false;
}

void ControlLoop::RunCycle(const ClosedCycle& closed, std::int64_t t_close, std::int64_t t_start) {
  CycleInput in;
  in.now_mono_ns = t_close;
  in.q_rad = closed_q_;
  in.fresh_fingers = closed.fresh;
  in.all_fingers_seen = assembler_.seen == kAllFingersMask;
  Setpoint sp;
  in.setpoint = shared_.setpoints.Read(sp) ? &sp : nullptr;
  Command cmd = Command::kNone;
  if (arm_at_start_ && !auto_armed_ && in.all_fingers_seen && controller_.state == FwState::kIdle) {
    cmd = Command::kArm;
    auto_armed_ = true;
  } else {
    shared_.commands.Pop(cmd);
  }
  in.command = cmd;
  in.bus_faults = pending_bus_faults_;
  pending_bus_faults_ = 0;
  in.tx_failed = tx_failed_;
  in.servo_failed = servo_failed_;
  in.hand_status_bits = status_bits_;
  const FwState before = controller_.state;
  const std::int64_t session_before = controller_.session;

  const CycleOutput out = Step(config_.controller, controller_, in);
  std::array<can::Frame, kNumFingers> torque{};
  bool encoded = true;
  for (int f = 0; f < kNumFingers; ++f) {
    const std::array<std::int32_t, 4> pwm = {out.pwm(4 * f), out.pwm(4 * f + 1), out.pwm(4 * f + 2),
                                             out.pwm(4 * f + 3)};
    encoded =
        can::EncodeTorquePwm(device_id_, f, pwm, &torque[static_cast<std::size_t>(f)]) == can::Status::kOk && encoded;
  }
  const std::int64_t t_computed = MonoNs();

  bool sent = true;
  bool servo_sent = true;
  if (out.servo_on) servo_sent = Send({device_id_, can::ServoOn{}});
  if (out.send_torque && encoded) {
    for (const can::Frame& f : torque) sent = SendFrame(f) && sent;
  }
  if (out.servo_off) servo_sent = Send({device_id_, can::ServoOff{}}) && servo_sent;
  tx_failed_ = !sent || !servo_sent || !encoded;
  servo_failed_ = !servo_sent;  // Step sends it again next cycle

  compute_window_.Add(static_cast<float>(t_computed - t_start) * 1e-3f);
  if (last_close_ns_ != 0) period_window_.Add(static_cast<float>(t_close - last_close_ns_) * 1e-3f);
  last_close_ns_ = t_close;
  if (out.command_refused) ++commands_refused_;
  // the hand-over guard refused it (its session ended in flight): counted with the LCM input's
  if (out.setpoint_reject != RejectReason::kNone) shared_.setpoint_rejects.Record(out.setpoint_reject);
  shared_.fw_state = static_cast<std::int8_t>(controller_.state);
  shared_.session = controller_.session;

  Capture(controller_, &state_snapshot_);
  state_snapshot_.cycle_mono_ns = t_close;
  state_snapshot_.status_bits = status_bits_;
  shared_.state_out.Write(state_snapshot_);
  sem_post(&shared_.wake_publisher);
  // events go out at once, not at the next 10 Hz tick
  if (controller_.state != before || controller_.session != session_before || out.fault_latched || out.entered_hold) {
    PublishStatus();
  }
}

void ControlLoop::PublishStatus() {
  Capture(controller_, &status_snapshot_);
  status_snapshot_.status_bits = status_bits_;
  status_snapshot_.frames_rx = frames_rx_;
  status_snapshot_.frames_tx = frames_tx_;
  status_snapshot_.frames_malformed = frames_malformed_;
  status_snapshot_.rx_dropped = rx_dropped_;
  status_snapshot_.tx_backpressure = tx_backpressure_;
  status_snapshot_.tx_errors = tx_errors_;
  status_snapshot_.error_frames = error_frames_;
  status_snapshot_.error_frames_bus_error = error_frames_bus_error_;
  status_snapshot_.error_frames_lost_arbitration = error_frames_lost_arbitration_;
  status_snapshot_.error_frames_protocol = error_frames_protocol_;
  status_snapshot_.rx_drain_limited = rx_drain_limited_;
  status_snapshot_.commands_refused = commands_refused_;
  status_snapshot_.compute = compute_window_.TakeSummary();
  status_snapshot_.period = period_window_.TakeSummary();
  shared_.status_out.Write(status_snapshot_);
  sem_post(&shared_.wake_publisher);
}

}  // namespace allegro
