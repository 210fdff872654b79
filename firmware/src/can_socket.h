// SocketCAN raw socket for one Allegro hand: kernel filters for exactly the hand's reply IDs,
// error frames enabled, kernel drop counting (SO_RXQ_OVFL), non-blocking I/O. Sends report
// back-pressure (ENOBUFS / EAGAIN) instead of blocking; the loop counts it and moves on.
#pragma once

#include <cstdint>
#include <string>

#include "can_codec.h"

namespace allegro {

/// Result of one receive.
enum class RxResult : std::uint8_t {
  kFrame,       ///< `frame` holds a data or remote frame that passed the kernel filter
  kErrorFrame,  ///< `error_class` holds the CAN_ERR_* class bits of an error frame
  kEmpty,       ///< nothing queued (EAGAIN)
  kMalformed,   ///< a frame the codec's frame check refused (DLC > 8, FD)
  kError,       ///< read failed (errno in `last_errno`)
};

/// Result of one send.
enum class TxResult : std::uint8_t { kOk, kBackpressure, kError };

/// Error-frame classes that latch the bus-off fault (a restart means frames queued before the
/// fault may still go out: the operator re-arms explicitly).
std::uint32_t BusOffErrorClasses();
/// Error-frame classes the socket subscribes to (all of them).
std::uint32_t SubscribedErrorClasses();
/// The classes counted on their own in the status: CAN_ERR_BUSERROR, CAN_ERR_LOSTARB, CAN_ERR_PROT.
std::uint32_t BusErrorClass();
std::uint32_t LostArbitrationClass();
std::uint32_t ProtocolErrorClass();

class CanSocket {
 public:
  /// Opens `interface` for hand `device_id`. Throws std::runtime_error naming the step that
  /// failed (interface missing, permission, ...). Not for the real-time path.
  CanSocket(const std::string& interface, std::uint8_t device_id);
  ~CanSocket();
  CanSocket(const CanSocket&) = delete;
  CanSocket& operator=(const CanSocket&) = delete;

  int fd() const { return fd_; }
  const std::string& interface() const { return interface_; }

  /// Non-blocking receive of one frame. No allocation.
  RxResult Receive(can::Frame* frame, std::uint32_t* error_class);
  /// Non-blocking send. No allocation.
  TxResult Send(const can::Frame& frame);

  /// Frames the kernel dropped for this socket since it was opened (SO_RXQ_OVFL).
  std::uint32_t rx_dropped() const { return rx_dropped_; }
  int last_errno() const { return last_errno_; }

 private:
  int fd_{-1};
  std::string interface_;
  std::uint32_t rx_dropped_{0};
  int last_errno_{0};
};

}  // namespace allegro
