// SocketCAN raw socket for one Allegro hand: kernel filters for exactly the hand's reply IDs,
// error frames enabled, kernel drop counting (SO_RXQ_OVFL), non-blocking I/O. Sends report
// back-pressure (ENOBUFS / EAGAIN) instead of blocking; the loop counts it and moves on. The
// CanBus (can_bus.h) the firmware runs on.
#pragma once

#include <cstdint>
#include <string>

#include "can_bus.h"
#include "can_codec.h"

namespace allegro {

/// Error-frame classes that latch the bus-off fault (a restart means frames queued before the
/// fault may still go out: the operator re-arms explicitly).
std::uint32_t BusOffErrorClasses();
/// Error-frame classes the socket subscribes to (all of them).
std::uint32_t SubscribedErrorClasses();
/// The classes counted on their own in the status: CAN_ERR_BUSERROR, CAN_ERR_LOSTARB, CAN_ERR_PROT.
std::uint32_t BusErrorClass();
std::uint32_t LostArbitrationClass();
std::uint32_t ProtocolErrorClass();

class CanSocket final : public CanBus {
 public:
  /// Opens `interface` for hand `device_id`. Throws std::runtime_error naming the step that
  /// failed (interface missing, permission, ...). Not for the real-time path.
  CanSocket(const std::string& interface, std::uint8_t device_id);
  ~CanSocket() override;
  CanSocket(const CanSocket&) = delete;
  CanSocket& operator=(const CanSocket&) = delete;

  int fd() const override { return fd_; }
  const std::string& interface() const override { return interface_; }

  /// Non-blocking receive of one frame. No allocation.
  RxResult Receive(can::Frame* frame, std::uint32_t* error_class) override;
  /// Non-blocking send. No allocation.
  TxResult Send(const can::Frame& frame) override;

  /// Frames the kernel dropped for this socket since it was opened (SO_RXQ_OVFL).
  std::uint32_t rx_dropped() const override { return rx_dropped_; }
  int last_errno() const override { return last_errno_; }

 private:
  int fd_{-1};
  std::string interface_;
  std::uint32_t rx_dropped_{0};
  int last_errno_{0};
};

}  // namespace allegro
