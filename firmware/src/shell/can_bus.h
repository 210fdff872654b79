// The CAN bus as the shell sees it: non-blocking receive and send of classic frames of one hand,
// with a file descriptor to wait on. CanSocket (can_socket.h) is the SocketCAN implementation;
// test/fake_hand.h answers like an Allegro V4, so that the loop and the hand session are tested
// without a kernel CAN interface.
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

class CanBus {
 public:
  virtual ~CanBus() = default;
  /// Readable (POLLIN) while frames are queued; what the loop and the hand session poll.
  virtual int fd() const = 0;
  /// The interface's name, for messages.
  virtual const std::string& interface() const = 0;
  /// Non-blocking receive of one frame. No allocation, no lock in an implementation the loop uses.
  virtual RxResult Receive(can::Frame* frame, std::uint32_t* error_class) = 0;
  /// Non-blocking send. No allocation.
  virtual TxResult Send(const can::Frame& frame) = 0;
  /// Frames dropped before they could be received, since the bus was opened.
  virtual std::uint32_t rx_dropped() const = 0;
  /// errno of the last failed receive or send.
  virtual int last_errno() const = 0;
};

}  // namespace allegro
