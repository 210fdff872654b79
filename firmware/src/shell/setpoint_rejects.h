// The one count of refused setpoints and the newest refusal, for lcmt_allegro_status
// (setpoints_rejected, last_reject_code / last_reject_reason). Two places refuse and both record
// here, in the order they refuse: the LCM input's admission (decode, authentication, not armed,
// another session, stale sequence, validation), and the loop's hand-over guard in Step() (a
// setpoint admitted for an arm session that ended before the loop took it). Lock-free, no
// allocation: the loop records too.
#pragma once

#include <atomic>
#include <cstdint>

#include "auth_reject.h"
#include "setpoint_validation.h"

namespace allegro {

class SetpointRejects {
 public:
  struct View {
    std::int64_t count{0};
    RejectReason reason{RejectReason::kNone};   ///< of the newest refusal; kNone before the first
    std::int8_t auth_code{auth_reject::kNone};  ///< its authentication reason, kNone if not one
  };

  /// One refusal. The reason is stored before the count grows: a reader that sees the new count
  /// sees its reason (or a newer one), never an older one.
  void Record(RejectReason reason, std::int8_t auth_code = auth_reject::kNone) {
    last_.store(Pack(reason, auth_code), std::memory_order_release);
    count_.fetch_add(1, std::memory_order_release);
  }

  View Read() const {
    View v;
    v.count = count_.load(std::memory_order_acquire);
    const std::uint16_t last = last_.load(std::memory_order_acquire);
    v.reason = static_cast<RejectReason>(static_cast<std::int8_t>(last & 0xff));
    v.auth_code = static_cast<std::int8_t>(last >> 8);
    return v;
  }

 private:
  // reason and authentication code in one word, so that they are always read as a pair
  static std::uint16_t Pack(RejectReason reason, std::int8_t auth_code) {
    return static_cast<std::uint16_t>((static_cast<std::uint8_t>(auth_code) << 8) |
                                      static_cast<std::uint8_t>(static_cast<std::int8_t>(reason)));
  }

  std::atomic<std::int64_t> count_{0};
  std::atomic<std::uint16_t> last_{Pack(RejectReason::kNone, auth_reject::kNone)};
};

}  // namespace allegro
