// The hand session around the control loop: the start-up sequence that brings the hand into a
// known state before the first torque frame, and the shut-down sequence that leaves it safe.
//   start-up:  drain RX, Servo OFF, RTR Information, RTR Serial, Set Periodic Read (positions
//              every position_period_ms, IMU off, temperature as configured). Servo ON is sent
//              only when the operator arms (idle = servo off).
//   shut-down: zero torque on all four fingers, Set Periodic Read all zero, Servo OFF.
// The torque scaling and limits come from the configuration, so they are known before the first
// torque frame whether or not the information reply arrives (unlike the vendor driver).
#pragma once

#include <cstdint>
#include <optional>
#include <stdexcept>
#include <string>

#include "can_bus.h"
#include "firmware_config.h"

namespace allegro {

struct HandIdentity {
  std::optional<can::Information> information;  ///< nullopt: no reply after all retries
  std::optional<can::Serial> serial;
};

/// Thrown by StartHandSession when the hand is not what the configuration expects.
struct HandMismatch : std::runtime_error {
  using std::runtime_error::runtime_error;
};

/// Runs the start-up sequence. Throws HandMismatch if `require_v4` and the information reply
/// names another hardware version; std::runtime_error if a frame cannot be sent at all.
HandIdentity StartHandSession(CanBus& socket, const BusConfig& bus);

/// Runs the shut-down sequence; returns false if a frame could not be sent (logged).
bool StopHandSession(CanBus& socket, const BusConfig& bus);

/// Sends one frame outside the loop, retrying back-pressure for up to `timeout_ms`.
TxResult SendBlocking(CanBus& socket, const can::Frame& frame, int timeout_ms);

/// "SAH040" + serial, or "unknown".
std::string SerialText(const HandIdentity& id);

}  // namespace allegro
