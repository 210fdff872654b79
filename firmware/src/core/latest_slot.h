// Latest-wins, lock-free single-producer/single-consumer hand-over (a triple buffer): the writer
// never blocks the reader and the reader always gets the newest complete value. Used between the
// LCM thread and the real-time loop (setpoints) and from the loop to the publishers (state).
#pragma once

#include <array>
#include <atomic>
#include <cstdint>
#include <type_traits>

namespace allegro {

template <typename T>
class LatestSlot {
  // T must copy without allocating (fixed-size Eigen members are fine, std::string is not)
  static_assert(std::is_copy_assignable_v<T>, "LatestSlot holds plain fixed-size values only");

 public:
  /// Producer: publishes a copy of `value`, replacing any value the consumer has not taken yet.
  void Write(const T& value) {
    buffers_[back_] = value;
    // hand the back buffer over as the "middle" one, flagged fresh; take the old middle as back
    const std::uint8_t old = middle_.exchange(static_cast<std::uint8_t>(back_ | kFresh), std::memory_order_acq_rel);
    back_ = old & kIndexMask;
  }

  /// Consumer: if a value was written since the last successful Read, copies it to `out` and
  /// returns true; otherwise leaves `out` alone and returns false. Wait-free, no allocation.
  bool Read(T& out) {
    if ((middle_.load(std::memory_order_acquire) & kFresh) == 0) return false;
    const std::uint8_t old = middle_.exchange(front_, std::memory_order_acq_rel);
    front_ = old & kIndexMask;
    out = buffers_[front_];
    return true;
  }

 private:
  static constexpr std::uint8_t kFresh = 0x4;
  static constexpr std::uint8_t kIndexMask = 0x3;
  std::array<T, 3> buffers_{};
  std::uint8_t back_{0};                 // owned by the producer
  std::uint8_t front_{1};                // owned by the consumer
  std::atomic<std::uint8_t> middle_{2};  // shared: index | kFresh
};

}  // namespace allegro
