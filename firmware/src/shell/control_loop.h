// allegro-fw's control loop (the main thread, optionally SCHED_FIFO): waits on the CAN bus until
// a frame arrives or the earliest deadline (cycle, information poll, status tick), assembles the
// hand's four position frames into a cycle, runs the pure Step() on it with the newest setpoint
// and command from the LCM input, and sends Servo ON / the four torque frames / Servo OFF.
// Hands the state (every cycle) and status snapshots to the publisher latest-wins. No
// allocation, lock, log or exception on this path (test/no_alloc_test.cc for Step()).
#pragma once

#include <cstdint>

#include "can_bus.h"
#include "can_socket.h"
#include "controller.h"
#include "cycle_assembler.h"
#include "firmware_config.h"
#include "lcm_convert.h"
#include "shell_shared.h"
#include "timing_stats.h"

namespace allegro {

class ControlLoop {
 public:
  /// `arm_at_start`: arm as soon as every finger has reported (allegro-fw --arm).
  ControlLoop(const FirmwareConfig& config, bool arm_at_start, ShellShared& shared, CanBus& bus);

  /// Runs until `stop_fd` (allegro-fw: a signalfd of SIGINT / SIGTERM) becomes readable.
  void Run(int stop_fd);
  /// Marks the firmware as shutting down and publishes it.
  void EnterShutdown();

  const ControllerState& controller() const { return controller_; }

 private:
  void DrainBus();
  void HandleFrame(const can::Frame& frame, std::int64_t t_read);
  bool Send(const can::Message& m);
  bool SendFrame(const can::Frame& f);
  void RunCycle(const ClosedCycle& closed, std::int64_t t_close, std::int64_t t_start);
  void PublishStatus();

  const FirmwareConfig& config_;
  const bool arm_at_start_;
  ShellShared& shared_;
  CanBus& bus_;
  const std::uint8_t device_id_;
  ControllerState controller_;
  CycleAssemblerState assembler_;
  JointVector closed_q_{JointVector::Zero()};
  StateSnapshot state_snapshot_;
  StatusSnapshot status_snapshot_;
  TimingWindow compute_window_;
  TimingWindow period_window_;
  std::int64_t last_close_ns_{0};
  std::int64_t next_status_ns_{0};
  std::int64_t next_info_ns_{0};
  std::int32_t status_bits_{-1};
  std::int32_t pending_bus_faults_{0};
  bool tx_failed_{false};
  bool servo_failed_{false};  // the last cycle's Servo ON / OFF could not be sent
  bool auto_armed_{false};
  std::int64_t frames_rx_{0}, frames_tx_{0}, frames_malformed_{0}, rx_dropped_{0};
  std::int64_t tx_backpressure_{0}, tx_errors_{0}, error_frames_{0}, commands_refused_{0};
  std::int64_t error_frames_bus_error_{0}, error_frames_lost_arbitration_{0}, error_frames_protocol_{0};
  std::int64_t rx_drain_limited_{0};
};

}  // namespace allegro
